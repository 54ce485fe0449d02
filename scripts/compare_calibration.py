"""Simulations needed to calibrate: the study's DOE path against Bayesian calibration (and Optuna's
TPE sampler, the library alternative), on the same target and env, over several seeds.

    python scripts/compare_calibration.py [--stand-in | --preset tiny --device cpu] [--seeds 10]
        [--methods doe,bayes,optuna,grainlearning] [--tolerance 0.1] [--batch 8] [--max-runs 96] [--replicates 1]
        [--target 30.82] [--noise-sd 0.1] [--out compare_out]

A method has *reached* the target when a run at the setting it recommends lies within
``--tolerance`` (deg; default the stand-in's noise SD, or give the preset's replicate SD) of the
target; the count is the simulations spent until then:

- ``doe``: the whole study path (Plackett-Burman, steepest ascent, Box-Behnken, verification:
  38 runs by default); reached if the verification mean is within the tolerance.
- ``bayes``: :func:`calibration.bayes.calibrate` with that tolerance; the runs until its best
  guess's mean was within it (or the budget ``--max-runs``).
- ``optuna``: batches of ``--batch`` settings from Optuna's TPE sampler (``study.ask``) minimising
  |angle - target|; the runs until any run lay within the tolerance (optimistic: a lucky run
  counts). Needs ``pip install optuna``.
- ``grainlearning``: GrainLearning's iterative Bayesian filter, ``--batch`` samples an iteration; the runs
  until a new run at its most probable sample (one setting after each iteration, counted) was within the
  tolerance. GrainLearning 2.0.5 pins numpy < 2 and this project's pydoe asks for numpy >= 2.2.6, so it
  is no extra of this project: run it in an environment of its own (``python -m venv gl && gl/bin/pip
  install grainlearning optuna scikit-learn statsmodels gymnasium warp-lang pandas pydoe && gl/bin/pip
  install "numpy<2" && gl/bin/pip install --no-deps -e .``; docs/calibration.md).

Trial t starts at seed 100,000 t, so no two trials share a pile. Every run goes through a
campaign store (one per method and trial under ``--out``). Prints a table
(per method: how often it reached the target, mean and median runs, mean |error| of its final
recommendation) and writes ``OUT/compare.json``.

Tiny mode on a CPU (a few seconds):

    python scripts/compare_calibration.py --stand-in --seeds 1 --methods doe,bayes --out compare_tiny
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
from pathlib import Path

import pandas as pd

from calibration import bayes, standin
from calibration.campaign import Campaign
from calibration.designs import natural_design
from calibration.pipeline import StudyOptions, reproduce_study
from warpdem.scenarios import PRESETS
from warpdem.study import MEASURED_ANGLE, STUDY_SPACE


def _campaign(path, args, batch):
    if args.stand_in:
        return Campaign(path, env_factory=standin.env_factory(args.noise_sd), batch_size=batch, progress=False)
    return Campaign(path, preset=args.preset, device=args.device, batch_size=batch, progress=False)


def _doe(args, seed, out):
    opts = StudyOptions(preset=standin.LABEL if args.stand_in else args.preset,
                        device=None if args.stand_in else args.device, target=args.target, seed=seed,
                        batch_size=args.batch, replicates=args.replicates,
                        env_factory=standin.env_factory(args.noise_sd) if args.stand_in else None)
    s = reproduce_study(out, opts)
    runs = (13 + 6 + 16) * args.replicates + 3
    err = abs(s["verification_mean"] - args.target)
    return {"reached": err <= args.tolerance, "runs": runs, "error": err, "setting": s["solution"]}


def _bayes(args, seed, out):
    camp = _campaign(out / "campaign.sqlite", args, args.batch * args.replicates)
    try:
        r = bayes.calibrate(camp, target=args.target, target_sd=args.tolerance, batch=args.batch,
                            replicates=args.replicates, max_runs=args.max_runs, tolerance=args.tolerance, seed=seed,
                            progress=False)
    finally:
        camp.close()
    return {"reached": r.converged, "runs": r.runs, "error": abs(r.best_mean - args.target), "setting": r.best}


def _optuna(args, seed, out):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    names = list(bayes.DEFAULT_PARAMS)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
    camp = _campaign(out / "campaign.sqlite", args, args.batch * args.replicates)
    spent, i, best = 0, 0, (math.inf, None)
    try:
        while spent + args.batch * args.replicates <= args.max_runs:
            trials = [study.ask({n: optuna.distributions.FloatDistribution(*STUDY_SPACE.ranges[n]) for n in names})
                      for _ in range(args.batch)]
            coded = natural_design([[t.params[n] for n in names] for t in trials], names)
            runs = camp.run(coded, f"optuna/{i}", replicates=args.replicates, seed=seed + i * args.batch * args.replicates)
            spent += len(runs)
            for row, t in enumerate(trials):
                err = abs(float(runs.loc[runs["row"] == row, "angle"].mean()) - args.target)
                study.tell(t, err)
                if err < best[0]:
                    best = (err, t.params)
            i += 1
            if best[0] <= args.tolerance:
                break
    finally:
        camp.close()
    return {"reached": best[0] <= args.tolerance, "runs": spent, "error": best[0], "setting": best[1]}


def _grainlearning(args, seed, out):
    """GrainLearning's iterative Bayesian filter (sequential Monte Carlo, Gaussian-mixture resampling): each
    iteration runs its ensemble of ``--batch`` settings, weighs them by their likelihood of the target (its
    uncertainty tuned to GrainLearning's default effective sample size, 0.3) and draws the next ensemble. Its
    recommendation is the ensemble's most probable sample (what GrainLearning's own stop tests; on the stand-in it
    reached the target in 8 of 10 trials against 5 for the posterior mean, which can lie off a curved consistent
    set), and the check is honest: after each iteration that setting runs again on new seeds (``--replicates``,
    counted as runs) and the method has reached the target when that run's mean lies within the tolerance."""
    import numpy as np
    from grainlearning import DynamicSystem, IterativeBayesianFilter

    names = list(bayes.DEFAULT_PARAMS)
    lo = [float(STUDY_SPACE.ranges[n][0]) for n in names]
    hi = [float(STUDY_SPACE.ranges[n][1]) for n in names]
    system = DynamicSystem(obs_data=np.array([[args.target]]), num_samples=args.batch, param_min=lo, param_max=hi,
                           param_names=names, obs_names=["angle"], ctrl_data=np.array([0.0]), ctrl_name="iteration")
    ibf = IterativeBayesianFilter.from_dict({"Bayes_filter": {"ess_target": 0.3},
                                             "sampling": {"max_num_components": 2, "random_state": seed % 2**31}})
    ibf.initialize(system)
    camp = _campaign(out / "campaign.sqlite", args, args.batch * args.replicates)
    spent, i, err, setting = 0, 0, math.inf, None  # spent: runs so far, and the next run's seed offset
    try:
        while spent + (args.batch + 1) * args.replicates <= args.max_runs:
            params = np.asarray(ibf.param_data_list[-1], dtype=float)
            runs = camp.run(natural_design(params.tolist(), names), f"grainlearning/{i}", replicates=args.replicates,
                            seed=seed + spent)
            spent += len(runs)
            means = [float(runs.loc[runs["row"] == row, "angle"].mean()) for row in range(len(params))]
            system.param_data, system.num_samples = params, len(params)
            system.set_sim_data(np.array(means).reshape(len(params), 1, 1))
            ibf.solve(system)
            guess = params[int(np.argmax(ibf.posterior))]
            check = camp.run(natural_design([guess.tolist()], names), f"grainlearning/{i}/check",
                             replicates=args.replicates, seed=seed + spent)
            spent += len(check)
            err, setting = abs(float(check["angle"].mean()) - args.target), dict(zip(names, map(float, guess)))
            i += 1
            if err <= args.tolerance:
                break
    finally:
        camp.close()
    return {"reached": err <= args.tolerance, "runs": spent, "error": err, "setting": setting}


METHODS = {"doe": _doe, "bayes": _bayes, "optuna": _optuna, "grainlearning": _grainlearning}
#: each method's optional library (module, the extra that installs it; None: its own environment, see the docstring)
NEEDS = {"bayes": ("sklearn", "bayes"), "optuna": ("optuna", "compare"), "grainlearning": ("grainlearning", None)}
#: the first seeds of consecutive trials lie this far apart, so that no two trials share a run seed
#: (each method's runs of one trial use seeds below its first + 50,000)
SEED_SPACING = 100_000


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stand-in", action="store_true")
    ap.add_argument("--noise-sd", type=float, default=standin.NOISE_SD, help="the stand-in's noise SD, deg")
    ap.add_argument("--preset", default="tiny", choices=list(PRESETS))
    ap.add_argument("--device", default=None)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--methods", default="doe,bayes,optuna")
    ap.add_argument("--tolerance", type=float, default=None)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--max-runs", type=int, default=96)
    ap.add_argument("--replicates", type=int, default=1)
    ap.add_argument("--target", type=float, default=MEASURED_ANGLE)
    ap.add_argument("--out", default="compare_out")
    args = ap.parse_args(argv)
    methods = [m.strip() for m in args.methods.split(",")]
    if not methods or any(m not in METHODS for m in methods):
        raise SystemExit(f"compare_calibration.py: --methods takes some of {', '.join(METHODS)}, got {args.methods!r}")
    if args.tolerance is None:
        if not args.stand_in:
            raise SystemExit("compare_calibration.py: give --tolerance (the preset's replicate SD, docs/precision.md)")
        args.tolerance = args.noise_sd
    if not (args.tolerance > 0 and args.seeds >= 1):
        raise SystemExit("compare_calibration.py: --tolerance must be > 0 and --seeds >= 1")
    for m in methods:  # a missing optional library stops the run now, not after the other methods' trials
        module, extra = NEEDS.get(m, (None, None))
        if module is not None and importlib.util.find_spec(module) is None:
            how = f"pip install '.[{extra}]'" if extra else f"pip install {module} in an environment of its own"
            raise SystemExit(f"compare_calibration.py: --methods {m} needs {module}: {how} "
                             f"(or leave {m} out of --methods)")
    import warp as wp
    wp.config.log_level = wp.LOG_WARNING
    out = Path(args.out)
    rows = []
    for m in methods:
        for seed in range(args.seeds):
            where = out / f"{m}_{seed}"
            where.mkdir(parents=True, exist_ok=True)
            r = METHODS[m](args, SEED_SPACING * seed, where)  # trials on disjoint run seeds
            rows.append({"method": m, "seed": seed, **r})
            print(f"  {m} seed {seed}: {'reached' if r['reached'] else 'not reached'} after {r['runs']} runs "
                  f"(|error| {r['error']:.3f} deg)", flush=True)
    df = pd.DataFrame(rows)
    label = "the stand-in (noise SD %g deg)" % args.noise_sd if args.stand_in else f"preset {args.preset}"
    print(f"\ntarget {args.target} deg, tolerance {args.tolerance:g} deg, {label}, {args.seeds} seed(s), batches of "
          f"{args.batch}, {args.replicates} replicate(s)")
    print("| method | reached | mean runs | median runs | mean abs error of the recommendation (deg) |")
    print("|---|---|---|---|---|")
    table = []
    for m in methods:
        d = df[df["method"] == m]
        table.append({"method": m, "reached": int(d["reached"].sum()), "of": len(d), "mean_runs": float(d["runs"].mean()),
                      "median_runs": float(d["runs"].median()), "mean_error": float(d["error"].mean())})
        t = table[-1]
        print(f"| {m} | {t['reached']}/{t['of']} | {t['mean_runs']:.1f} | {t['median_runs']:.0f} | {t['mean_error']:.3f} |")
    record = {"target": args.target, "tolerance": args.tolerance, "env": label, "batch": args.batch,
              "replicates": args.replicates, "max_runs": args.max_runs, "table": table,
              "runs": json.loads(df.to_json(orient="records"))}
    (out / "compare.json").write_text(json.dumps(record, indent=2))
    print(f"written to {out}/compare.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
