"""Simulator throughput: batched 5-s hexapod episodes against a plain mujoco.rollout over the same
model with precomputed controls (same run, interleaved), and arm kinematics evaluations.

    MUJOCO_GL=egl .venv/bin/python bench/bench_sim.py [--episodes 256] [--repeats 5] [--threads N]
"""

from __future__ import annotations

import argparse
import json

from sim.bench import bench_arm, bench_batch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = {"single_thread": bench_batch(args.episodes, args.repeats, nthread=1),
               "all_threads": bench_batch(args.episodes, args.repeats, nthread=args.threads)}
    results["arm"] = bench_arm()
    if args.json:
        print(json.dumps(results, indent=2))
        return
    for name in ("single_thread", "all_threads"):
        r = results[name]
        print(f"{name:13s} {r['threads']} thread(s): {r['episodes_per_s']:7.1f} episodes/s "
              f"(plain rollout {r['baseline_episodes_per_s']:7.1f}/s, overhead {100 * r['overhead']:+5.1f}% end to end, "
              f"{100 * r['overhead_parts']:.1f}% controls + descriptors over the rollout), "
              f"{r['us_per_step_per_core']:.1f} us per step per core at dt {1000 * r['timestep_s']:g} ms")
    print(f"arm kinematics: {results['arm']['arm_evaluations_per_s']:,.0f} evaluations/s")


if __name__ == "__main__":
    main()
