"""``warpdem calibrate doe|bayes``: a calibration to a measured angle from the command line.

``doe`` runs the study's path (:func:`calibration.pipeline.reproduce_study`: Plackett-Burman ->
steepest ascent -> Box-Behnken -> response surface -> verification); ``bayes`` runs
:func:`calibration.bayes.calibrate`. Both keep every run in ``OUT/campaign.sqlite``, so the same
command run again resumes (``--wall-limit S`` stops after S seconds with exit status 3, the batch in
flight saved to ``OUT/checkpoints``), and write a report, figures and a JSON summary to ``OUT``.
``--stand-in`` runs the known-response stand-in instead of simulations (a dry run in seconds);
``--ray [ADDRESS]`` runs the batches as Ray tasks (:class:`calibration.ray_runner.RayRunner`).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

__all__ = ["add_arguments", "calibrate_command"]


def add_arguments(parser, presets) -> None:
    from warpdem.cli import device_arg, seed_arg
    from warpdem.errors import EXIT_PAUSED
    from warpdem.study import MEASURED_ANGLE
    parser.add_argument("method", choices=["doe", "bayes"], help="the study's DOE path or Bayesian calibration")
    parser.add_argument("--target", type=float, default=None, help=f"the measured angle, deg (default {MEASURED_ANGLE:g})")
    parser.add_argument("--target-sd", type=float, default=0.5,
                        help="bayes: the measurement's standard uncertainty, deg (default 0.5)")
    parser.add_argument("--preset", default="quick", choices=list(presets))
    parser.add_argument("--override", action="append", default=[], metavar="FIELD=VALUE",
                        help="a field of the preset (repeatable): a variant, e.g. stiffness_scale=0.1")
    parser.add_argument("--replicates", type=int, default=1, help="runs of every setting on distinct seeds")
    parser.add_argument("--batch", type=int, default=8, help="worlds per simulation (bayes: settings per batch)")
    parser.add_argument("--max-runs", type=int, default=64, help="bayes: the budget of simulations")
    parser.add_argument("--seed", type=seed_arg, default=0, help="an integer >= 0 (default 0)")
    parser.add_argument("--device", type=device_arg, default=None, help="cpu or cuda (default: cuda if present)")
    parser.add_argument("--out", default="calibration_out", help="the output folder (and its campaign store)")
    parser.add_argument("--wall-limit", type=float, default=None, metavar="S",
                        help=f"stop after S s (exit status {EXIT_PAUSED}); run again to continue")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="run batches as Ray tasks: a local Ray (no ADDRESS), 'auto' or a cluster address")
    parser.add_argument("--ray-gpus", type=float, default=0.0, help="with --ray: GPUs per task (1: a batch per GPU)")
    parser.add_argument("--stand-in", action="store_true", help="a dry run on the known-response stand-in")


def calibrate_command(args) -> int:
    from warpdem.errors import EXIT_PAUSED, EXIT_SETTINGS
    from warpdem.scenarios import preset_variant
    from warpdem.study import MEASURED_ANGLE

    from . import standin
    from .campaign import CampaignPaused, StoreSettingsError

    target = MEASURED_ANGLE if args.target is None else args.target
    if not (math.isfinite(target) and 0 < target < 90):
        raise SystemExit(f"warpdem calibrate: --target must lie in (0, 90) deg, got {target}")
    if args.replicates < 1:
        raise SystemExit(f"warpdem calibrate: --replicates must be >= 1, got {args.replicates}")
    if args.batch < (2 if args.method == "bayes" else 1):
        raise SystemExit(f"warpdem calibrate: --batch must be >= {2 if args.method == 'bayes' else 1} for "
                         f"{args.method}, got {args.batch}")
    if args.stand_in and args.override:
        raise SystemExit("warpdem calibrate: --stand-in runs no preset: --override does not apply")
    _check_options(args, target)
    try:
        preset = preset_variant(args.preset, args.override)
    except ValueError as e:
        raise SystemExit(f"warpdem calibrate: --override: {e}") from None
    import warp as wp
    wp.config.log_level = wp.LOG_WARNING
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    factory = standin.env_factory() if args.stand_in else None
    label = standin.LABEL if args.stand_in else preset.name
    executor = None
    if args.ray is not None:
        from .ray_runner import RayRunner
        try:
            executor = RayRunner(address=None if args.ray == "local" else args.ray, num_gpus=args.ray_gpus)
        except ValueError as e:
            raise SystemExit(f"warpdem calibrate: --ray: {e}") from None
        print(f"Ray: {executor.capacity} batch(es) at once", flush=True)
    print(f"warpdem calibrate {args.method}: target {target:g} deg, preset {label!r}, {args.replicates} "
          f"replicate(s), output {out}", flush=True)
    try:
        if args.method == "doe":
            from .pipeline import StudyOptions, reproduce_study
            opts = StudyOptions(preset=standin.LABEL if args.stand_in else preset,
                                device=None if args.stand_in else args.device, target=target, seed=args.seed,
                                batch_size=args.batch, replicates=args.replicates, env_factory=factory,
                                wall_limit=args.wall_limit, executor=executor)
            summary = reproduce_study(out, opts)
            print(f"DOE path: setting {summary['solution']}; verification {summary['verification_mean']:.2f} deg "
                  f"(SD {summary['verification_sd']:.2f}, {len(summary['verification_angles'])} runs) against "
                  f"{target:g} deg")
        else:
            summary = _bayes(args, out, target, factory, preset, executor)
    except StoreSettingsError as e:
        print(f"warpdem calibrate: {e}", file=sys.stderr)
        return EXIT_SETTINGS
    except CampaignPaused as e:
        print(f"warpdem calibrate: paused: {e}")
        return EXIT_PAUSED
    except ValueError as e:  # a setting out of range (named by the check that refused it)
        raise SystemExit(f"warpdem calibrate: {e}") from None
    finally:
        if executor is not None:
            executor.shutdown()
    print(f"report written to {out}/report.md")
    return 0


def _check_options(args, target: float) -> None:
    """The options the campaign and the calibration would refuse, refused before anything is created."""
    from warpdem.cli import check_wall_limit

    check_wall_limit("warpdem calibrate", args.wall_limit)  # saved in the output folder's checkpoints
    if args.ray is None and args.ray_gpus != 0.0:
        raise SystemExit("warpdem calibrate: --ray-gpus applies to Ray tasks: give --ray too")
    if not (math.isfinite(args.ray_gpus) and args.ray_gpus >= 0):
        raise SystemExit(f"warpdem calibrate: --ray-gpus must be a finite number >= 0, got {args.ray_gpus}")
    from warpdem._checks import output_folder

    try:
        output_folder("--out", args.out)
    except ValueError as e:
        raise SystemExit(f"warpdem calibrate: {e}") from None
    if args.method == "bayes":
        from .bayes import DEFAULT_PARAMS, check_settings
        try:
            check_settings(target, args.target_sd, args.batch, args.replicates, args.max_runs, None, DEFAULT_PARAMS)
        except ValueError as e:  # named by the calibration's arguments: target_sd, batch, replicates, max_runs
            raise SystemExit(f"warpdem calibrate: {e} (--{str(e).split()[0].replace('_', '-')})") from None


def _bayes(args, out: Path, target: float, factory, preset, executor=None) -> dict:
    from warpdem.atomic import write_atomically

    from . import bayes
    from .campaign import Campaign
    from .plots import consistent_set_plot

    per_batch = args.batch * args.replicates  # one design per iteration: split over the Ray tasks
    size = per_batch if executor is None else max(1, math.ceil(per_batch / executor.capacity))
    camp = Campaign(out / "campaign.sqlite", preset=None if factory is not None else preset,
                    device=None if factory is not None else args.device, batch_size=size,
                    env_factory=factory, wall_limit=args.wall_limit, checkpoint_dir=out / "checkpoints",
                    executor=executor)
    try:
        res = bayes.calibrate(camp, target=target, target_sd=args.target_sd, batch=args.batch,
                              replicates=args.replicates, max_runs=args.max_runs, seed=args.seed)
        runs = [camp.results(h.design) for h in res.history]
    finally:
        camp.close()
    import pandas as pd
    ran = pd.concat(runs, ignore_index=True)
    consistent_set_plot(res.samples, res.params, out / "consistent_set.png", runs=ran, target=target)
    res.samples.to_csv(out / "posterior_samples.csv", index=False)
    summary = res.summary()
    write_atomically(out / "summary.json", json.dumps(summary, indent=2))
    ident = res.identified
    lines = [f"# Bayesian calibration: target angle of repose {target:g} +- {args.target_sd:g} deg", "",
             f"Preset `{camp.preset}`, {args.replicates} replicate(s) per setting, batches of {args.batch} "
             f"settings, budget {args.max_runs} runs, seed {args.seed}. Every run went through the campaign store "
             "`campaign.sqlite` (run the command again to resume).", "",
             f"{'Converged' if res.converged else 'Not converged'} after {res.runs} runs: best guess "
             + ", ".join(f"{k} = {v:.4g}" for k, v in res.best.items())
             + f", its runs {res.best_mean:.2f} deg" + ("" if not math.isfinite(res.best_sd) else
                                                       f" (SD {res.best_sd:.2f})")
             + f", tolerance {res.tolerance:.2f} deg; the emulator's replicate SD of one pile {res.replicate_sd:.2f} deg.",
             "", "## What the data identify", "",
             "| coefficient | prior SD | posterior SD | ratio | 90 % credible interval | identified |",
             "|---|---|---|---|---|---|"]
    for n, r in ident.iterrows():
        lines.append(f"| {n} | {r.prior_sd:.4g} | {r.posterior_sd:.4g} | {r.ratio:.2f} | {r.ci90_low:.4g} - "
                     f"{r.ci90_high:.4g} | {'yes' if r.identified else 'no'} |")
    lines += ["", "![consistent set](consistent_set.png)", "", "## Iterations", "",
              "| design | runs so far | best guess predicted (deg) | its runs (deg) |", "|---|---|---|---|"]
    for h in res.history:
        pred = "-" if not math.isfinite(h.predicted) else f"{h.predicted:.2f} +- {h.predicted_sd:.2f}"
        got = "-" if not math.isfinite(h.best_mean) else f"{h.best_mean:.2f}"
        lines.append(f"| {h.design} | {h.runs_so_far} | {pred} | {got} |")
    if factory is not None:
        lines.insert(2, "> **DRY RUN on the known-response stand-in (calibration.standin), not simulations.**\n")
    write_atomically(out / "report.md", "\n".join(lines) + "\n")
    print(f"Bayesian calibration: {'converged' if res.converged else 'not converged'} after {res.runs} runs; best "
          + ", ".join(f"{k} = {v:.4g}" for k, v in res.best.items()) + f" gives {res.best_mean:.2f} deg; identified: "
          + (", ".join(ident.index[ident["identified"]]) or "none"))
    return summary
