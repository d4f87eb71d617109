"""How many augmented variants of the tasks' demonstrations the coordinator validates.

Run: ``python benchmarks/augment_success.py [--demos 3 | --demo-seeds 5 7 9] [--variants 10]
[--seed 0] [--move-support] [--distractors N] [--yaw-deg 180] [--out augment.json]``.

For each task, ``--demos`` noisy synthetic demonstrations (seeds 0, 1, ..., or the
``--demo-seeds``) are each made into
``--variants`` variants (``retarget.augment.make_variants``) and every variant is retargeted
(``retarget.augment.measure``). Prints validated / total per source demo with the failure
reasons, and writes the whole summary as JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from retarget.augment import AugmentOptions
from retarget.augment.measure import measure
from tasks.synthetic.demos import TASKS, noisy_synthetic_demo


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    parser.add_argument("--demos", type=int, default=3)
    parser.add_argument("--demo-seeds", type=int, nargs="+", help="instead of 0 .. demos-1")
    parser.add_argument("--variants", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--move-support", action="store_true")
    parser.add_argument("--distractors", type=int, default=0)
    parser.add_argument("--yaw-deg", type=float, default=180.0, help="yaw drawn in +-this")
    parser.add_argument("--out", type=Path, default=Path("augment_success.json"))
    args = parser.parse_args()
    yaw = np.deg2rad(args.yaw_deg)
    options = AugmentOptions(
        yaw_range_rad=(-yaw, yaw), move_support=args.move_support, distractors=args.distractors
    )
    summaries = {}
    for task in args.tasks:
        seeds = args.demo_seeds or range(args.demos)
        demos = [noisy_synthetic_demo(task, s)[0] for s in seeds]
        start = time.perf_counter()
        summary = measure(task, demos, args.variants, args.seed, options)
        summary["time_s"] = round(time.perf_counter() - start, 1)
        summaries[task] = summary
        print(
            f"{task}: {summary['validated']}/{summary['total']} variants validated "
            f"({100 * summary['rate']:.0f}%) in {summary['time_s']} s"
        )
        for row in summary["demos"]:
            own = "validated" if row["source_result"]["success"] else "failed"
            print(f"  {row['source']} (source {own}): {row['validated']}/{row['total']}")
            for reason, count in row["failures"].items():
                print(f"    {count}x {reason}")
    args.out.write_text(json.dumps(summaries, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
