"""``adapt emulate``: serve a robot's emulated servo chain on a pseudo-terminal until Ctrl-C.

The servos are those of the robot description (shipped ``hexapod`` or ``arm``, or a TOML file): its
models, ids and baud rate, starting at the calibrated zero pose, with factory settings otherwise
(return delay 500 us, status return level 2). Any serial client can open the printed path, or the
``--link`` symlink: ``adapt servo``, ``adapt robot check``, ``hal.dynamixel.open_robot``, the ROBOTIS SDK.
With --json the document describing the port is printed once the port is ready.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys

from hal.description import RobotDescription, resolve_description
from hal.dynamixel.emulator import Faults, PtyServer, ServoChain
from hal.dynamixel.plant import KinematicPlant
from hal.dynamixel.tables import RegisterError
from hal.errors import AdaptError
from tools.common import FRACTION, Result, add_command, integer, real, to_jsonable


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "emulate", "serve a robot's emulated Dynamixel servos on a pseudo-terminal", cmd_emulate,
                    description=__doc__)
    p.add_argument("--robot", required=True, metavar="ROBOT", help="hexapod, arm, or a robot description file")
    p.add_argument("--protocol", type=float, choices=(1.0, 2.0), default=None,
                   help="protocol (default: the description's; 1 gives MX servos their 1.0 firmware)")
    p.add_argument("--link", default=None, metavar="PATH",
                   help="also make PATH a symlink to the port (PATH must not exist, or be a stale link of an "
                        "earlier emulator; it is removed on exit)")
    p.add_argument("--speed", type=real(above=0.0, high=100.0), default=6.0, metavar="RAD_S", help="joint speed (default 6 rad/s)")
    p.add_argument("--return-delay", type=integer(0, 254), default=None, metavar="UNITS",
                   help="return delay register of every servo, 2 us units (default: factory 250)")
    p.add_argument("--wire-time", action="store_true", help="pace replies as the line's baud rate would")
    p.add_argument("--drop-rate", type=FRACTION, default=0.0, metavar="P", help="fraction of replies dropped")
    p.add_argument("--corrupt-rate", type=FRACTION, default=0.0, metavar="P", help="fraction of replies corrupted")
    p.add_argument("--duration", type=real(above=0.0), default=None, metavar="S", help="stop after S seconds")


def _protocol_hint(description: RobotDescription, protocol: float) -> str | None:
    """``--protocol`` as the fix only where every servo of the description has a firmware for the other one."""
    other = 1.0 if protocol >= 2.0 else 2.0
    try:
        ServoChain.from_description(description, other)
    except RegisterError:
        return None
    return f"run with --protocol {other:g}"


def cmd_emulate(args: argparse.Namespace) -> Result:
    description = resolve_description(args.robot)
    protocol = float(args.protocol if args.protocol is not None else description.bus.protocol)
    plant = KinematicPlant(len(description.joints), speed=args.speed,
                           initial=[float(j.to_servo(0.0)) for j in description.joints])
    try:
        chain = ServoChain.from_description(description, protocol, plant=plant, return_delay=args.return_delay,
                                            faults=Faults(drop_rate=args.drop_rate, corrupt_rate=args.corrupt_rate))
    except RegisterError as exc:
        raise AdaptError(f"cannot emulate {description.name} on protocol {protocol:.1f}: {exc}",
                         "; or ".join(h for h in (exc.hint, _protocol_hint(description, protocol)) if h)) from None
    server = PtyServer(chain, link=args.link, wire_time=args.wire_time)
    models = sorted({s.model.label for s in chain.servos})
    ids = [s.id for s in chain.servos]
    doc = {"port": server.path, "link": str(server.link) if server.link else None, "robot": description.name,
           "protocol": protocol, "baud": description.bus.baud, "ids": ids, "models": models}
    where = f"{server.path}" + (f" (link {server.link})" if server.link else "")
    started = f"emulating {description.name}: {len(ids)} x {', '.join(models)}, protocol {protocol:.1f}, " \
              f"ids {ids[0]}..{ids[-1]}, {description.bus.baud} baud on {where}; Ctrl-C to stop"
    if args.json:
        json.dump(to_jsonable(doc), sys.stdout)
        sys.stdout.write("\n")
        sys.stdout.flush()
    else:
        print(started, flush=True)
    previous = signal.signal(signal.SIGTERM, lambda *_: server.request_stop())
    try:
        server.serve_forever(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        signal.signal(signal.SIGTERM, previous)
    if args.json:
        raise SystemExit(0)  # the one document went out at start-up
    return Result(doc, f"stopped after {chain.received} instruction packets")
