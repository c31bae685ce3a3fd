"""Dynamixel bus figures: CPU cost of an 18-servo cycle, and a 100 Hz loop against the pty emulator.

    .venv/bin/python bench/bench_dynamixel.py [--cycles 5000] [--seconds 10] [--rate 100] [--json]

1. One cycle = SYNC WRITE of 18 goal positions + FAST SYNC READ of 18 present positions (hexapod,
   protocol 2.0), through codec and bus, no wire: (a) bus alone, replies replayed from a recording;
   (b) bus plus the emulator answering in-process (``MemoryTransport``); (c) the ROBOTIS DynamixelSDK
   doing the same encode/decode (GroupSyncWrite + GroupSyncRead.fastSyncRead) against the same
   replayed bytes, in the same run.
2. A control loop at --rate Hz for --seconds against ``adapt emulate --robot hexapod`` in another
   process (pseudo-terminal, return delay 0): a cycle is late when it ends after the next tick.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from hal import WallClock, shipped
from hal.dynamixel import DynamixelBus, MemoryTransport, ServoChain
from hal.dynamixel.transport import Transport

REPO = Path(__file__).resolve().parents[1]


class Replay(Transport):
    """Answers each instruction with the bytes the emulator gave it the first time: no emulator cost."""

    name = "replay"

    def __init__(self, chain: ServoChain):
        self.chain = chain
        self.recorded: dict[bytes, bytes] = {}
        self.reply = b""

    def write(self, data: bytes) -> None:
        if data not in self.recorded:
            self.recorded[data] = b"".join(chunk for _, chunk in self.chain.receive(data))
        self.reply = self.recorded[data]

    def read(self, deadline: float) -> bytes:
        reply, self.reply = self.reply, b""
        return reply

    def discard_input(self) -> None:
        self.reply = b""

    def set_baud(self, baud: int) -> None:
        self.baud = baud

    def close(self) -> None:
        self.reply = b""


class SdkReplayPort:
    """The slice of ``dynamixel_sdk.PortHandler`` the packet handlers use, fed by the replay."""

    def __init__(self, replay: Replay):
        self.replay = replay
        self.is_using = False
        self.pending = b""

    def clearPort(self) -> None:  # noqa: N802 - the SDK's names
        self.pending = b""

    def writePort(self, packet: list[int]) -> int:  # noqa: N802
        self.replay.write(bytes(packet))
        self.pending = self.replay.read(0.0)
        return len(packet)

    def readPort(self, length: int) -> bytes:  # noqa: N802
        out, self.pending = self.pending[:length], self.pending[length:]
        return out

    def setPacketTimeout(self, length: int) -> None:  # noqa: N802
        pass

    def isPacketTimeout(self) -> bool:  # noqa: N802
        return True


def _per_cycle(fns: dict[str, object], cycles: int, repeats: int = 7) -> dict[str, float]:
    """Best-of-``repeats`` seconds per call of each function, interleaved so load hits all alike."""
    best = {name: float("inf") for name in fns}
    for fn in fns.values():
        fn()
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(cycles):
                fn()
            best[name] = min(best[name], (time.perf_counter() - t0) / cycles)
    return best


def bench_cpu(cycles: int) -> dict[str, float]:
    d = shipped("hexapod")
    goals = np.linspace(-0.2, 0.2, 18)

    def bus_cycle(bus: DynamixelBus):
        def cycle():
            bus.write_positions(goals)
            bus.read_positions()
        return cycle

    chain = ServoChain.from_description(d, return_delay=0)
    replay = Replay(chain)
    bus_only = DynamixelBus.from_description(d, transport=replay)
    with_emulator = DynamixelBus.from_description(d, transport=MemoryTransport(chain))
    import dynamixel_sdk as sdk

    port, packets = SdkReplayPort(replay), sdk.PacketHandler(2.0)
    writer, reader = sdk.GroupSyncWrite(port, packets, 116, 4), sdk.GroupSyncRead(port, packets, 132, 4)
    reg = bus_only.models[0].register("goal_position")
    for i, j in enumerate(d.joints):
        writer.addParam(j.id, int(reg.from_si(j.to_servo(goals[i]))).to_bytes(4, "little", signed=True))
        reader.addParam(j.id)

    def sdk_cycle():
        writer.txPacket()
        assert reader.fastSyncRead() == sdk.COMM_SUCCESS
        [reader.getData(j.id, 132, 4) for j in d.joints]

    best = _per_cycle({"bus_ms": bus_cycle(bus_only), "sdk_ms": sdk_cycle}, cycles)
    best |= _per_cycle({"bus_and_emulator_ms": bus_cycle(with_emulator)}, max(1, cycles // 5))
    return {name: seconds * 1e3 for name, seconds in best.items()}


def bench_loop(seconds: float, rate: float) -> dict[str, float]:
    link = Path(f"/tmp/bench-dynamixel-{os.getpid()}")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    server = subprocess.Popen([sys.executable, "-m", "tools.cli", "emulate", "--robot", "hexapod", "--return-delay",
                               "0", "--link", str(link), "--json"], stdout=subprocess.PIPE, cwd=REPO, env=env,
                              text=True)
    try:
        json.loads(server.stdout.readline())
        d = shipped("hexapod")
        clock = WallClock()
        with DynamixelBus.from_description(d, port=str(link), clock=clock) as bus:
            bus.set_torque(True)
            period, n = 1.0 / rate, int(seconds * rate)
            late, durations = 0, []
            t_next = clock.now() + period
            for k in range(n):
                t0 = clock.now()
                bus.write_positions(0.3 * np.sin(2 * np.pi * 0.5 * k * period + np.arange(18)))
                bus.read_positions()
                done = clock.now()
                durations.append(done - t0)
                late += done > t_next
                clock.sleep_until(t_next)
                t_next += period
    finally:
        server.terminate()
        server.wait(timeout=10)
    ms = np.array(durations) * 1e3
    return {"cycles": n, "late_percent": 100.0 * late / n, "cycle_ms_median": float(np.median(ms)),
            "cycle_ms_p99": float(np.percentile(ms, 99)), "cycle_ms_max": float(ms.max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cycles", type=int, default=5000)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=100.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = {"cpu": bench_cpu(args.cycles), "loop": bench_loop(args.seconds, args.rate)}
    if args.json:
        print(json.dumps(results, indent=2))
        return
    c, loop = results["cpu"], results["loop"]
    print("18-servo cycle (SYNC WRITE goals + FAST SYNC READ positions), CPU per cycle, best of 7:")
    print(f"  bus (codec + calibration), replayed replies  {c['bus_ms']:.3f} ms   (target <= 0.3 ms)")
    print(f"  DynamixelSDK encode/decode, same replies     {c['sdk_ms']:.3f} ms")
    print(f"  bus + in-process emulator                    {c['bus_and_emulator_ms']:.3f} ms")
    print(f"{args.rate:.0f} Hz loop for {args.seconds:.0f} s against the pty emulator (separate process):")
    print(f"  late cycles {loop['late_percent']:.2f} % of {loop['cycles']} (target <= 1 %), cycle median "
          f"{loop['cycle_ms_median']:.2f} ms, p99 {loop['cycle_ms_p99']:.2f} ms, max {loop['cycle_ms_max']:.2f} ms")


if __name__ == "__main__":
    main()
