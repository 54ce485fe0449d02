"""The reference study's calibration campaign end to end, through the env:
Plackett-Burman -> screening -> steepest ascent -> Box-Behnken -> quadratic and reduced models ->
the parameters for the target angle -> verification runs -> a report in one folder.

    python scripts/reproduce_study.py --preset quick|paper|tiny [--out study_out] [--device cuda]
        [--target 30.82] [--seed 0] [--batch-size 16] [--steps 6] [--bbd-center-points 4] [--verify 3]

The output folder holds report.md, pareto.png, contours.png, ridge.png, verification.png,
summary.json, runs.csv and campaign.sqlite; rerunning with the same folder skips finished runs.
"""

from __future__ import annotations

import argparse
import json
import sys

from calibration.pipeline import StudyOptions, reproduce_study


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="quick", choices=["paper", "quick", "tiny"])
    ap.add_argument("--out", default="study_out")
    ap.add_argument("--device", default=None)
    ap.add_argument("--target", type=float, default=30.82)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch-size", type=int, default=16, help="worlds per simulation")
    ap.add_argument("--steps", type=int, default=6, help="steepest-ascent steps")
    ap.add_argument("--bbd-center-points", type=int, default=4)
    ap.add_argument("--verify", type=int, default=3, help="verification runs")
    args = ap.parse_args(argv)
    import warp as wp
    wp.config.log_level = wp.LOG_WARNING
    opts = StudyOptions(preset=args.preset, device=args.device, target=args.target, seed=args.seed,
                        batch_size=args.batch_size, steps=args.steps, bbd_center_points=args.bbd_center_points,
                        verification_runs=args.verify)
    summary = reproduce_study(args.out, opts)
    print(json.dumps(summary, indent=2))
    print(f"report written to {args.out}/report.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
