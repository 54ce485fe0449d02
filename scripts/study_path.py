"""The study's path as a benchmark: our angle beside the study's at its Plackett-Burman centre run
(Table 3, run 13) and its six steepest-ascent steps (Table 5), with replicates.

    python scripts/study_path.py --preset paper --replicates 3 [--override FIELD=VALUE ...]
        [--points centre,1,2,3,4,5,6] [--seed 0] [--device cuda] [--batch-size 21] [--out path_out]
        [--wall-limit S] [--checkpoint-dir DIR] [--quiet]

Every (point, replicate) is a run of a :class:`calibration.campaign.Campaign` whose store is
``OUT/campaign.sqlite``: point i, replicate r runs on seed ``seed + r * points + i``, the other five
coefficients at their middle. ``--override`` runs a variant of the preset (``rolling_arm=sphere``,
``stiffness_scale=0.1``, ``stem_rings=25``, ``tube_thickness=1e-9``, ``settle_until=6``: see
``warpdem.scenarios.preset_variant``); each variant needs its own ``--out``. ``--wall-limit S`` stops
after S seconds (exit status 3; the batch in flight saved to ``--checkpoint-dir``, default
``OUT/checkpoints``): run the same command again to continue. At the end the table (per point the
study's angle, our mean +- SD, the 95 % CI, the offset; over the path the mean offset, the RMS
difference and the slope in deg per step, :func:`calibration.fidelity.compare_path`) is printed
and written to ``OUT/path.md`` and ``OUT/path.json``.

Tiny mode on a CPU (a few seconds):

    python scripts/study_path.py --preset tiny --override stems=8 --replicates 1 --points centre,1 --device cpu
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
from pathlib import Path

from calibration.campaign import Campaign, CampaignPaused, StoreSettingsError
from calibration.fidelity import compare_path, path_design, select_points
from warpdem._checks import output_folder
from warpdem.atomic import write_atomically
from warpdem.cli import check_wall_limit, device_arg, seed_arg
from warpdem.errors import EXIT_PAUSED, EXIT_SETTINGS
from warpdem.scenarios import PRESETS, preset_variant


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="paper", choices=list(PRESETS))
    ap.add_argument("--override", action="append", default=[], metavar="FIELD=VALUE", help="a preset field")
    ap.add_argument("--replicates", type=int, default=3)
    ap.add_argument("--points", default=None, help="comma-separated labels (centre, 1..6; default all)")
    ap.add_argument("--seed", type=seed_arg, default=0, help="an integer >= 0")
    ap.add_argument("--device", type=device_arg, default=None)
    ap.add_argument("--batch-size", type=int, default=21, help="worlds per simulation")
    ap.add_argument("--out", default="path_out")
    ap.add_argument("--wall-limit", type=float, default=None)
    ap.add_argument("--checkpoint-dir", default=None)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    try:
        preset = preset_variant(args.preset, args.override)
        points = select_points(None if args.points is None else [p.strip() for p in args.points.split(",")])
    except ValueError as e:
        raise SystemExit(f"study_path.py: {e}") from None
    if args.replicates < 1:
        raise SystemExit(f"study_path.py: --replicates must be >= 1, got {args.replicates}")
    if args.batch_size < 1:
        raise SystemExit(f"study_path.py: --batch-size must be >= 1, got {args.batch_size}")
    check_wall_limit("study_path.py", args.wall_limit)  # saved in --checkpoint-dir (default: in --out)
    for option, folder in (("--out", args.out), ("--checkpoint-dir", args.checkpoint_dir)):
        try:
            if folder is not None:
                output_folder(option, folder)
        except ValueError as e:
            raise SystemExit(f"study_path.py: {e}") from None
    import warp as wp
    wp.config.log_level = wp.LOG_WARNING
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        camp = Campaign(out / "campaign.sqlite", preset=preset, device=args.device, batch_size=args.batch_size,
                        progress=not args.quiet, wall_limit=args.wall_limit,
                        checkpoint_dir=args.checkpoint_dir or out / "checkpoints")
    except StoreSettingsError as e:
        print(f"study_path.py: {e}", file=sys.stderr)
        return EXIT_SETTINGS
    print(f"study path: preset {preset.name!r}, {len(points)} points x {args.replicates} replicates", flush=True)
    try:
        runs = camp.run(path_design(points), "study_path", replicates=args.replicates, seed=args.seed)
    except CampaignPaused as e:
        print(f"study_path.py: paused: {e}")
        return EXIT_PAUSED
    finally:
        camp.close()
    wall = time.perf_counter() - t0
    angles = [runs.loc[runs["row"] == i, "angle"].tolist() for i in range(len(points))]
    cmp = compare_path(points, angles)
    text = cmp.markdown()
    print(text)
    import warpdem as wd
    record = {"preset": preset.name, "preset_settings": preset.to_dict(), "replicates": args.replicates,
              "seed": args.seed, "device": str(runs["device"].iloc[0]) if "device" in runs else args.device,
              "date": datetime.date.today().isoformat(), "warp": wp.config.version, "warpdem": wd.__version__,
              "wall_time_this_call": wall, "comparison": cmp.to_dict(),
              "runs": runs[["row", "replicate", "seed", "angle"]].to_dict("records")}
    write_atomically(out / "path.json", json.dumps(record, indent=2))
    write_atomically(out / "path.md", f"Preset `{preset.name}`, {args.replicates} replicate(s) per point.\n\n{text}\n")
    print(f"written to {out}/path.md and {out}/path.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
