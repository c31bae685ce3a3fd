"""How often ``adapt servo scan`` misses a servo of the emulated hexapod, and what a scan costs.

    .venv/bin/python bench/bench_scan.py [--scans 20] [--corrupt-rate 0.02] [--protocol 2] [--load 2 --nice 10]

``adapt emulate --robot hexapod`` runs in another process (factory return delay, as a user starts
it); each scan is ``adapt servo scan --json`` in this one. A scan misses when it finds fewer than the
18 servos. ``--load N`` keeps N other processes busy meanwhile and ``--nice K`` runs the emulator at
niceness K: a busy machine, where replies come late. Reported: misses, exit codes (with the errors),
corrupt replies the scans counted, seconds per scan.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tools.cli import main

REPO = Path(__file__).resolve().parents[1]


def bench(scans: int, corrupt_rate: float, protocol: float, load: int = 0, nice: int = 0) -> dict[str, object]:
    link = Path(tempfile.mkdtemp()) / "hexapod"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
    emulator = subprocess.Popen(
        ["nice", "-n", str(nice), sys.executable, "-m", "tools.cli", "emulate", "--robot", "hexapod",
         "--protocol", str(protocol), "--corrupt-rate", str(corrupt_rate), "--link", str(link), "--json"],
        stdout=subprocess.PIPE, cwd=REPO, env=env, text=True)
    try:
        expected = len(json.loads(emulator.stdout.readline())["ids"])
        misses, codes, errors, corrupt, seconds = 0, [], [], [], []
        for _ in range(scans):
            out = io.StringIO()
            t0 = time.monotonic()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
                code = main(["servo", "scan", "--port", str(link), "--protocol", str(protocol), "--json"])
            seconds.append(time.monotonic() - t0)
            doc = json.loads(out.getvalue())
            codes.append(code)
            if "error" in doc:
                errors.append(doc["error"])
            corrupt.append(doc.get("corrupt_replies"))
            misses += len(doc.get("servos", [])) < expected
    finally:
        for proc in [*busy, emulator]:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    return {"protocol": protocol, "corrupt_rate": corrupt_rate, "load": load, "nice": nice, "scans": scans,
            "misses": misses, "exit_codes": codes, "errors": errors, "corrupt_replies": corrupt,
            "seconds_mean": round(sum(seconds) / scans, 3), "seconds_max": round(max(seconds), 3)}


def main_() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scans", type=int, default=20)
    parser.add_argument("--corrupt-rate", type=float, default=0.02)
    parser.add_argument("--protocol", type=float, choices=(1.0, 2.0), default=2.0)
    parser.add_argument("--load", type=int, default=0, metavar="N", help="busy processes during the scans")
    parser.add_argument("--nice", type=int, default=0, metavar="K", help="niceness of the emulator process")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result = bench(args.scans, args.corrupt_rate, args.protocol, args.load, args.nice)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"protocol {result['protocol']:.1f}, corrupt rate {result['corrupt_rate']}, load {result['load']}, "
              f"nice {result['nice']}: {result['misses']} of "
              f"{result['scans']} scans missed a servo; exit codes {sorted(set(result['exit_codes']))}; "
              f"corrupt replies counted {result['corrupt_replies']}; {result['seconds_mean']} s per scan "
              f"(max {result['seconds_max']})" + "".join(f"\n  {e}" for e in sorted(set(result["errors"]))))


if __name__ == "__main__":
    main_()
