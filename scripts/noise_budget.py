"""Noise budget of the pile angle: N seeds of one parameter set as N worlds of one batch.

    python scripts/noise_budget.py --preset quick --replicates 16 [--set stem_stem_static_friction=0.27 ...]
        [--override stiffness_scale=0.1 ...] [--seed 0] [--device cpu|cuda] [--out budget.json]
        [--piles piles.npz] [--checkpoint run.npz [--wall-limit S]] [--quiet]

Runs the cylinder-lifting test of the preset for seeds seed .. seed + N - 1 at one parameter set
(``--set`` as in ``warpdem pile``; the others at the middle of the study's ranges; ``--optimum``
sets the study's claimed optimum) and reports each world's angle and sector angles, the mean, the
replicate SD, the 95 % t-interval of the mean, the variance between seeds and between sectors of
one pile (:func:`warpdem.replicates.summarize`), and the wall time (in all and per world).
``--override FIELD=VALUE`` changes a field of the preset (e.g. ``stiffness_scale=0.1``, ``stems=250``)
and names the variant after it. ``--piles`` keeps every world's final pile (each stem's pose, :mod:`warpdem.piles`) so
the piles can be measured again later by other methods. With ``--checkpoint`` a run cut off by ``--wall-limit``
(exit code 3) continues where it stopped when run again with the same arguments.

Tiny mode on a CPU (a few seconds):

    python scripts/noise_budget.py --preset tiny --replicates 2 --override stems=8 --device cpu --quiet
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time

import numpy as np

import warpdem as wd
from warpdem.cli import parse_set
from warpdem.piles import save_piles
from warpdem.replicates import summarize
from warpdem.scenarios import PRESETS, RunPaused, cylinder_lift_batch, preset_variant, stem_template
from warpdem.study import STUDY_OPTIMUM, STUDY_SPACE


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="quick", choices=list(PRESETS))
    ap.add_argument("--replicates", type=int, default=16, help="seeds, each a world of the batch")
    ap.add_argument("--set", action="append", metavar="NAME=VALUE", help="a coefficient (repeatable)")
    ap.add_argument("--optimum", action="store_true", help="the study's claimed optimum (0.27 / 0.07 / 0.26)")
    ap.add_argument("--override", action="append", default=[], metavar="FIELD=VALUE", help="a preset field")
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default=None, help="write the budget as JSON here")
    ap.add_argument("--piles", default=None, help="keep each world's final spheres in this .npz")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--wall-limit", type=float, default=None)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if args.replicates < 1:
        raise SystemExit(f"noise_budget: --replicates must be >= 1, got {args.replicates}")
    params = dict(STUDY_OPTIMUM) if args.optimum else {}
    params.update(parse_set(args.set, prog="noise_budget"))
    params = STUDY_SPACE.resolve(params)
    try:
        pr = preset_variant(args.preset, args.override)
    except ValueError as e:
        raise SystemExit(f"noise_budget: --override: {e}") from None
    seeds = list(range(args.seed, args.seed + args.replicates))
    print(f"noise budget: preset {pr.name!r}, {args.replicates} seeds ({seeds[0]}..{seeds[-1]}), "
          + ", ".join(f"{k}={v:g}" for k, v in params.items()), flush=True)
    t0 = time.perf_counter()
    try:
        results = cylinder_lift_batch([params] * args.replicates, preset=pr, seeds=seeds, device=args.device,
                                      progress=not args.quiet, checkpoint=args.checkpoint, wall_limit=args.wall_limit)
    except RunPaused as paused:
        print(f"paused: {paused}")
        return 3
    wall = time.perf_counter() - t0
    summary = summarize([r.angle for r in results], [r.sector_angles for r in results])
    for r in results:
        sectors = ", ".join("-" if not np.isfinite(a) else f"{a:.1f}" for a in r.sector_angles)
        print(f"  seed {r.seed:4d}: {r.angle:6.2f} deg  (sectors {sectors}; {r.simulated_time:.3f} s simulated; "
              f"{'; '.join(p['name'] + ' ' + p['reason'] for p in r.phases)})")
    print(f"angle {summary.line()}")
    print(f"variance between seeds {summary.var_between_seeds:.3g} deg^2, between sectors of a pile "
          f"{summary.var_between_sectors:.3g} deg^2 (seeds' share {summary.seed_share:.0%})")
    print(f"wall time {wall:.1f} s for {args.replicates} worlds ({wall / args.replicates:.1f} s per world) on "
          f"{results[0].device}")
    if args.out:
        import warp as wp
        record = {"preset": pr.name, "preset_settings": pr.to_dict(), "params": params, "seeds": seeds,
                  "device": results[0].device, "wall_time": wall, "wall_time_per_world": wall / args.replicates,
                  "date": datetime.date.today().isoformat(), "warp": wp.config.version, "warpdem": wd.__version__,
                  "summary": summary.to_dict(), "runs": [json.loads(r.to_json()) for r in results]}
        with open(args.out, "w") as fh:
            json.dump(record, fh, indent=2)
        print(f"written to {args.out}")
    if args.piles:
        save_piles(args.piles, [r.final_state for r in results], stem_template(pr), seeds)
        print(f"final piles written to {args.piles}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
