"""The reference study's calibration campaign end to end, through the env:
Plackett-Burman -> screening -> steepest ascent -> Box-Behnken -> quadratic and reduced models ->
the parameters for the target angle -> verification runs -> a report in one folder.

    python scripts/reproduce_study.py --preset quick|paper|tiny [--out study_out] [--device cuda]
        [--target 30.82] [--seed 0] [--batch-size 16] [--steps 6] [--bbd-center-points 4] [--verify 3] [--replicates 1]
        [--rolling-arm body|sphere] [--override FIELD=VALUE ...]
        [--verify-preset paper [--verify-override FIELD=VALUE ...]] [--transfer 3]
        [--wall-limit S] [--checkpoint-dir DIR]
        [--stand-in]

The output folder holds report.md, pareto.png, contours.png, ridge.png, verification.png,
summary.json, runs.csv and campaign.sqlite; rerunning with the same folder skips finished runs.

``--stand-in``: a dry run of the whole pipeline on the known-response stand-in
(calibration.standin: a made-up angle of three coefficients plus seeded noise of SD 0.1 deg)
instead of simulations, in seconds. ``--preset`` and ``--device`` are then ignored; the runs are
stored under the preset "stand-in", report.md opens with a DRY RUN banner, and a folder whose
campaign store was filled on the stand-in is refused for a real campaign (and the reverse): the
store records its settings and refuses others, naming the difference (exit status 2). Nothing it
writes is a result.

``--override`` runs the design stages at a variant of the preset (e.g. ``stiffness_scale=0.1``, the
cheap scale of docs/precision.md), ``--verify-preset`` / ``--verify-override`` the verification and
the transfer check (``--transfer N``: N runs of the study's own optimum) at another (their runs then
live in campaign_verify.sqlite). ``--wall-limit S`` stops the campaign after S seconds (exit status 3,
the batch in flight saved to ``--checkpoint-dir``, default ``OUT/checkpoints``): run the same command
again, as often as needed, and it continues; the finished runs are in the stores, which can be
committed with the results so that a later session (or machine) goes on from them.

Tiny modes on a CPU: the tiny preset, a real campaign of 38 simulations (about 16 minutes),

    python scripts/reproduce_study.py --preset tiny --device cpu --batch-size 8 --out study_tiny

and the dry run, a few seconds:

    python scripts/reproduce_study.py --stand-in --batch-size 8 --out study_dry_run
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from calibration import standin
from calibration.campaign import CampaignPaused, StoreSettingsError
from calibration.pipeline import StudyOptions, reproduce_study
from warpdem.errors import EXIT_PAUSED, EXIT_SETTINGS
from warpdem.materials import ROLLING_ARMS
from warpdem.scenarios import PRESETS, preset_variant
from warpdem.study import MEASURED_ANGLE

DRY_RUN_BANNER = ("> **DRY RUN on the known-response stand-in (calibration.standin), not simulations:** every "
                  "angle below is a made-up function of the coefficients plus noise of SD {sd} deg. "
                  "Nothing in this folder is a result.")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="quick", choices=list(PRESETS))
    ap.add_argument("--out", default="study_out")
    ap.add_argument("--device", default=None)
    ap.add_argument("--target", type=float, default=MEASURED_ANGLE)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch-size", type=int, default=16, help="worlds per simulation")
    ap.add_argument("--steps", type=int, default=6, help="steepest-ascent steps")
    ap.add_argument("--bbd-center-points", type=int, default=4)
    ap.add_argument("--verify", type=int, default=3, help="verification runs")
    ap.add_argument("--rolling-arm", choices=list(ROLLING_ARMS), default=None,
                    help="the rolling torque's lever arm (default: the preset's, body)")
    ap.add_argument("--replicates", type=int, default=1,
                    help="runs of every design point on distinct seeds (the fits use every replicate)")
    ap.add_argument("--override", action="append", default=[], metavar="FIELD=VALUE",
                    help="a field of the preset for the design stages (repeatable)")
    ap.add_argument("--verify-preset", default=None, choices=list(PRESETS),
                    help="the preset of the verification and transfer runs (default: the design stages')")
    ap.add_argument("--verify-override", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--transfer", type=int, default=0, help="runs of the study's own optimum (transfer check)")
    ap.add_argument("--wall-limit", type=float, default=None, help=f"stop after this many seconds (exit status {EXIT_PAUSED})")
    ap.add_argument("--checkpoint-dir", default=None, help="where a batch cut off by --wall-limit is saved")
    ap.add_argument("--stand-in", action="store_true",
                    help="dry run of the whole pipeline on the known-response stand-in instead of simulations")
    args = ap.parse_args(argv)
    import warp as wp
    wp.config.log_level = wp.LOG_WARNING
    out = Path(args.out)
    try:
        preset = preset_variant(args.preset, args.override)
        verify = None
        if args.verify_preset is not None or args.verify_override:
            verify = preset_variant(args.verify_preset or args.preset, args.verify_override)
    except ValueError as e:
        raise SystemExit(f"reproduce_study.py: {e}") from None
    if args.stand_in and (args.override or verify is not None):
        raise SystemExit("reproduce_study.py: --stand-in runs no preset: --override and --verify-preset do not apply")
    opts = StudyOptions(preset=standin.LABEL if args.stand_in else preset,
                        device=None if args.stand_in else args.device, target=args.target, seed=args.seed,
                        batch_size=args.batch_size, steps=args.steps, bbd_center_points=args.bbd_center_points,
                        verification_runs=args.verify, replicates=args.replicates, rolling_arm=args.rolling_arm,
                        env_factory=standin.env_factory() if args.stand_in else None, verify_preset=verify,
                        transfer_runs=args.transfer, wall_limit=args.wall_limit, checkpoint_dir=args.checkpoint_dir)
    if args.stand_in:
        opts.notes.append(f"DRY RUN: every run is calibration.standin's known response plus seeded noise of SD "
                          f"{standin.NOISE_SD} deg, not a simulation")
    try:
        summary = reproduce_study(out, opts)
    except StoreSettingsError as e:  # raised when the store opens, before anything runs
        print(f"reproduce_study.py: {e}", file=sys.stderr)
        return EXIT_SETTINGS
    except CampaignPaused as e:
        print(f"reproduce_study.py: paused: {e}")
        return EXIT_PAUSED
    if args.stand_in:  # the banner under the report's title; its "went through the env" is then untrue
        report = out / "report.md"
        title, _, rest = report.read_text().partition("\n")
        rest = rest.replace("Every run went through the `warpdem/CylinderLift-v0` vector env",
                            "Every run went through the stand-in, not the `warpdem/CylinderLift-v0` vector env")
        report.write_text(f"{title}\n\n{DRY_RUN_BANNER.format(sd=standin.NOISE_SD)}\n{rest}")
    print(json.dumps(summary, indent=2))
    print(f"report written to {out}/report.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
