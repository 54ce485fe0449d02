"""Find contact coefficients that reproduce a target angle of repose, through the Gymnasium env.

    python scripts/optimize_angle.py [--preset quick] [--override FIELD=VALUE ...] [--target 30.82]
        [--params stem_stem_static_friction stem_stem_rolling_friction stem_steel_rolling_friction]
        [--popsize 4] [--generations 4] [--seed 0] [--replicates 1] [--device cpu|cuda] [--out evaluations.csv]
        [--stand-in]

SciPy's differential evolution over the chosen coefficients (the others at the middle of their
ranges), minimising (angle - target)^2. It is vectorised: each generation is one step of the
native vector env, i.e. the whole population runs as worlds of one simulation. Every candidate is
simulated with the same particle seed (common random numbers), so differences between candidates
come from the coefficients rather than from the packing. With ``--replicates k`` each candidate is
k piles on the same k seeds, and the objective is their mean angle (the CSV keeps the replicate
SD beside it). ``--override FIELD=VALUE`` (repeatable) changes a field of the preset, as in
scripts/noise_budget.py (e.g. ``stiffness_scale=0.1``, ``stems=250``). Prints a progress line per generation
and a table of the best evaluations; writes every evaluation to a CSV file.

``--stand-in``: a dry run of the optimiser on calibration.standin's known-response stand-in
(a made-up angle plus seeded noise of SD 0.1 deg) instead of simulations; ``--preset`` and
``--device`` are then ignored and nothing it writes is a result.

Tiny modes on a CPU: one generation of the smallest population (5 worlds) on the tiny preset with
24 stems, about 10 s of simulation,

    python scripts/optimize_angle.py --preset tiny --override stems=24 --params stem_stem_static_friction \
        --popsize 1 --generations 0 --device cpu --out evaluations.csv

and a dry run of six generations, a couple of seconds:

    python scripts/optimize_angle.py --stand-in --popsize 2 --generations 5 --out evaluations.csv
"""

from __future__ import annotations

import argparse
import csv
import sys
import time

import gymnasium as gym
import numpy as np
from scipy.optimize import differential_evolution

import envs
from calibration.standin import StandInVectorEnv
from warpdem.scenarios import PRESETS, preset_variant
from warpdem.study import BBD_COEFFICIENTS, MEASURED_ANGLE

SIGNIFICANT = list(BBD_COEFFICIENTS)


class BatchedObjective:
    """(angle - target)^2 of a whole population, evaluated as one vector-env step."""

    def __init__(self, args):
        self.args = args
        self.env = None
        self.rows: list[dict] = []
        self.generation = 0
        self.start = time.perf_counter()

    def __call__(self, x: np.ndarray) -> np.ndarray:  # x: (k, population) in physical units
        population = x.T
        if self.env is None or self.env.num_envs != len(population):
            if self.args.stand_in:
                self.env = StandInVectorEnv(len(population), params=self.args.params, target_angle=self.args.target,
                                            replicates=self.args.replicates)
            else:
                self.env = gym.make_vec(envs.ENV_ID, num_envs=len(population), preset=self.args.preset,
                                        device=self.args.device, params=self.args.params,
                                        target_angle=self.args.target, replicates=self.args.replicates)
        self.env.reset(seed=[self.args.seed] * len(population))
        obs, reward, _, _, info = self.env.step(population)
        angles = info["angle"].astype(np.float64)  # replicate means
        for i, a in enumerate(angles):
            row = {"generation": self.generation, "angle": float(a), "error": float(a - self.args.target),
                   "angle_sd": float(info["angle_sd"][i]), "replicates": self.args.replicates}
            row.update({n: float(info[n][i]) for n in self.env.param_names})
            self.rows.append(row)
        best = min(self.rows, key=lambda r: abs(r["error"]))
        print(f"generation {self.generation}: {len(population)} worlds, best |error| so far "
              f"{abs(best['error']):.3f} deg (angle {best['angle']:.2f}), wall {time.perf_counter() - self.start:.0f} s",
              flush=True)
        self.generation += 1
        return (angles - self.args.target) ** 2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="quick", choices=list(PRESETS))
    ap.add_argument("--override", action="append", default=[], metavar="FIELD=VALUE", help="a preset field")
    ap.add_argument("--target", type=float, default=MEASURED_ANGLE, help="target angle of repose, degrees")
    ap.add_argument("--params", nargs="+", default=SIGNIFICANT, help="coefficients to optimise")
    ap.add_argument("--popsize", type=int, default=4, help="population per coefficient (scipy's popsize)")
    ap.add_argument("--generations", type=int, default=4, help="generations after the initial one")
    ap.add_argument("--seed", type=int, default=0, help="particle seed of every run, and the optimiser's seed")
    ap.add_argument("--replicates", type=int, default=1,
                    help="piles per candidate on distinct seeds; the objective is their mean angle")
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default="evaluations.csv")
    ap.add_argument("--stand-in", action="store_true",
                    help="dry run on the known-response stand-in (calibration.standin) instead of simulations")
    args = ap.parse_args(argv)
    if args.stand_in and args.override:
        raise SystemExit("optimize_angle: --stand-in runs no preset: --override does not apply")
    try:
        args.preset = preset_variant(args.preset, args.override)
    except ValueError as e:
        raise SystemExit(f"optimize_angle: --override: {e}") from None
    import warp as wp
    wp.config.log_level = wp.LOG_WARNING

    if args.stand_in:
        probe = StandInVectorEnv(1, params=args.params, target_angle=args.target)
        space = probe.single_action_space
        where = "calibration.standin's known response (DRY RUN: no simulation, nothing here is a result)"
    else:
        probe = envs.CylinderLiftEnv(preset=args.preset, device=args.device, params=args.params)
        space = probe.action_space
        where = f"the {args.preset.name} preset"
    args.params = list(probe.param_names)
    bounds = list(zip(space.low, space.high))
    objective = BatchedObjective(args)
    print(f"optimising {', '.join(args.params)} for {args.target} deg on {where}", flush=True)
    result = differential_evolution(objective, bounds, vectorized=True, updating="deferred", popsize=args.popsize,
                                    maxiter=args.generations, seed=args.seed, polish=False, tol=0.0)
    rows = sorted(objective.rows, key=lambda r: abs(r["error"]))
    names = args.params
    print("\nbest evaluations:")
    header = f"{'rank':>4}  {'gen':>3}  " + "  ".join(f"{n:>27}" for n in names) + f"  {'angle':>7}  {'error':>7}"
    print(header)
    for k, r in enumerate(rows[:10]):
        print(f"{k + 1:>4}  {r['generation']:>3}  " + "  ".join(f"{r[n]:>27.4g}" for n in names)
              + f"  {r['angle']:>7.2f}  {r['error']:>+7.2f}")
    print("\nbest: " + ", ".join(f"{n}={v:.4g}" for n, v in zip(names, result.x))
          + f" -> angle error {np.sqrt(result.fun):.3f} deg after {len(objective.rows)} "
          + ("stand-in evaluations (dry run)" if args.stand_in else "simulated tests"))
    with open(args.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["generation", *names, "angle", "error", "angle_sd", "replicates"])
        w.writeheader()
        w.writerows(objective.rows)
    print(f"evaluations written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
