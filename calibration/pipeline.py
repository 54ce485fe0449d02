"""The reference study's campaign end to end, driven through the env:

Plackett-Burman (8 factors + 3 dummies, 12 runs + centre) -> screening -> steepest ascent on the
significant factors (the study's equal-step path) -> Box-Behnken around the best step -> full and
reduced quadratic models -> the setting for the target angle -> verification runs -> a report
(markdown and PNGs) in one folder. Every simulation goes through a :class:`Campaign`, so a killed
run resumes where it stopped, and a campaign given a ``wall_limit`` stops with
:class:`~calibration.campaign.CampaignPaused` when its time is up (the batch in flight saved to
``checkpoint_dir``): run it again, as often as needed, and it continues without rerunning anything.

The verification runs (and the transfer check: the study's own optimum) may use another preset than
the design stages (``verify_preset``: e.g. the full paper preset after designs at a cheaper scale);
they then live in a second store, ``campaign_verify.sqlite``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from warpdem.atomic import write_atomically
from warpdem.replicates import summarize
from warpdem.study import MEASURED_ANGLE, SIMULATED_OPTIMUM_ANGLE, STUDY_OPTIMUM, STUDY_SPACE

from . import designs, plots
from .analysis import main_effects_anova, response_surface
from .campaign import Campaign

__all__ = ["StudyOptions", "reproduce_study"]


@dataclass
class StudyOptions:
    """Settings of a campaign (the defaults are the study's). ``env_factory``: passed to the
    :class:`Campaign` (None: the real env at ``preset`` on ``device``; the stand-in's
    ``calibration.standin.env_factory()`` with ``preset`` "stand-in" for a dry run). ``preset`` and
    ``verify_preset`` are names or :class:`~warpdem.scenarios.Preset` variants; ``verify_preset``
    (None: ``preset``) runs the verification and ``transfer_runs`` runs of the study's own optimum
    (:data:`~warpdem.study.STUDY_OPTIMUM`; 0: none). ``wall_limit`` (s for the whole call) and
    ``checkpoint_dir`` (None: ``checkpoints`` in the output folder) run the campaign in pieces;
    ``executor`` (a :class:`~calibration.ray_runner.RayRunner`) runs its batches as Ray tasks."""

    preset: object = "quick"
    device: str | None = None
    target: float = MEASURED_ANGLE
    seed: int = 0
    alpha: float = 0.05
    steps: int = 6
    bbd_center_points: int = 4
    verification_runs: int = 3
    replicates: int = 1
    rolling_arm: str | None = None
    batch_size: int = 16
    min_factors: int = 3
    notes: list = field(default_factory=list)
    env_factory: Callable | None = None
    verify_preset: object = None
    transfer_runs: int = 0
    wall_limit: float | None = None
    checkpoint_dir: str | None = None
    executor: object = None


def _label(preset) -> str:
    return str(getattr(preset, "name", preset))


def _choose_factors(anova: pd.DataFrame, opts: StudyOptions) -> list[str]:
    effects = anova.loc[list(STUDY_SPACE.names)]
    significant = list(effects.index[effects["p"] < opts.alpha])
    if len(significant) < opts.min_factors:
        extra = [n for n in effects["effect"].abs().sort_values(ascending=False).index if n not in significant]
        added = extra[:opts.min_factors - len(significant)]
        opts.notes.append(f"{len(significant)} factor(s) significant at p < {opts.alpha}; added the largest "
                          f"remaining |effect| ({', '.join(added)}) to have {opts.min_factors} for the Box-Behnken design")
        significant += added
    return list(STUDY_SPACE.subset(significant).names)


def reproduce_study(out_dir, opts: StudyOptions | None = None) -> dict:
    """Run the whole campaign; write ``report.md``, the figures and ``campaign.sqlite`` into ``out_dir``."""
    opts = opts or StudyOptions()
    if not isinstance(opts.transfer_runs, int) or isinstance(opts.transfer_runs, bool) or opts.transfer_runs < 0:
        raise ValueError(f"transfer_runs must be an integer >= 0, got {opts.transfer_runs!r}")
    separate = opts.verify_preset is not None and _label(opts.verify_preset) != _label(opts.preset)
    if separate and opts.env_factory is not None:
        raise ValueError("verify_preset needs the real env: an env_factory runs one preset")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    checkpoints = opts.checkpoint_dir if opts.checkpoint_dir is not None else out / "checkpoints"
    camp = Campaign(out / "campaign.sqlite", preset=opts.preset, device=opts.device, batch_size=opts.batch_size,
                    env_factory=opts.env_factory, rolling_arm=opts.rolling_arm, wall_limit=opts.wall_limit,
                    checkpoint_dir=checkpoints, executor=opts.executor)
    vcamp = camp
    try:
        # 1. screening
        pb = designs.plackett_burman(8, n_runs=12, center_points=1, seed=opts.seed, factors=STUDY_SPACE.ranges)
        print("Plackett-Burman screening (13 runs)", flush=True)
        k = opts.replicates
        pb_runs = camp.run(pb, "plackett_burman", replicates=k, seed=opts.seed)
        pb_rep, y_pb = _stacked(pb, pb_runs)
        screening = main_effects_anova(pb_rep, y_pb, factors=list(STUDY_SPACE.names))
        chosen = _choose_factors(screening, opts)
        plots.pareto_plot(screening, out / "pareto.png")
        # 2. steepest ascent (the study's equal-step path)
        effects = {n: float(screening.loc[n, "effect"]) for n in chosen}
        path = designs.steepest_ascent(effects, STUDY_SPACE.ranges, steps=opts.steps, method="equal")
        print(f"steepest ascent over {', '.join(chosen)} ({opts.steps} steps)", flush=True)
        sa_runs = camp.run(path, "steepest_ascent", replicates=k, seed=opts.seed + 10_000)
        sa_nat = designs.to_natural(path)
        per_step = [summarize(sa_runs.loc[sa_runs["row"] == i, "angle"].to_numpy()) for i in range(len(path))]
        sa_nat["angle"] = [m.mean for m in per_step]
        if k > 1:
            sa_nat["sd"] = [m.sd for m in per_step]
            sa_nat["ci95_low"], sa_nat["ci95_high"] = [m.ci95[0] for m in per_step], [m.ci95[1] for m in per_step]
        sa_nat["relative_error"] = np.abs(sa_nat["angle"] - opts.target) / opts.target
        best = int(np.argmin(sa_nat["relative_error"].to_numpy()))
        # 3. Box-Behnken around the best step: its neighbours on the path are the low and high levels
        ranges = {}
        for n in chosen:
            lo_i, hi_i = max(best - 1, 0), min(best + 1, opts.steps - 1)
            a, b = sorted((sa_nat[n].iloc[lo_i], sa_nat[n].iloc[hi_i]))
            if best in (0, opts.steps - 1):
                half = abs(sa_nat[n].iloc[1] - sa_nat[n].iloc[0])
                centre = sa_nat[n].iloc[best]
                lo, hi = STUDY_SPACE.ranges[n]
                a, b = max(lo, centre - half), min(hi, centre + half)
                opts.notes.append(f"the best steepest-ascent step is at the end of the path: {n} ranges "
                                  f"[{a:.4g}, {b:.4g}] around it, inside the study's range")
            ranges[n] = (float(a), float(b))
        bbd = designs.box_behnken(len(chosen), center_points=opts.bbd_center_points, seed=opts.seed, factors=ranges)
        print(f"Box-Behnken design ({len(bbd)} runs)", flush=True)
        bbd_runs = camp.run(bbd, "box_behnken", replicates=k, seed=opts.seed + 20_000)
        bbd_rep, y_bbd = _stacked(bbd, bbd_runs)
        data = designs.to_natural(bbd_rep)[chosen].reset_index(drop=True)
        data["angle"] = y_bbd  # every replicate: the lack-of-fit test's pure error is real
        # 4. models
        full = response_surface(data, ranges, "angle")
        reduced = full.reduce(opts.alpha)
        model = reduced
        try:
            solution = model.solve(opts.target)
        except ValueError:
            opts.notes.append(f"the reduced model does not reach {opts.target} deg inside the design; used the full one")
            model = full
            solution = model.solve(opts.target)
        ridge = model.ridge(np.linspace(0.0, 1.0, 11), descent=model.predict(
            pd.DataFrame([model.space.resolve()]))[0] > opts.target)
        plots.contour_plot(model, out / "contours.png", at=solution["natural"], target=opts.target)
        plots.ridge_plot(ridge, chosen, out / "ridge.png", target=opts.target)
        # 5. verification
        verify = pd.DataFrame([solution["coded"]] * opts.verification_runs, columns=chosen)
        verify.attrs["factors"] = ranges
        if separate:  # the same deadline as the design stages (one clock for the call)
            vcamp = Campaign(out / "campaign_verify.sqlite", preset=opts.verify_preset, device=opts.device,
                             batch_size=opts.batch_size, rolling_arm=opts.rolling_arm, checkpoint_dir=checkpoints,
                             executor=opts.executor, clock=camp.clock)
        print(f"verification ({opts.verification_runs} runs at preset {_label(vcamp.preset)})", flush=True)
        ver = vcamp.run(verify, "verification", seed=opts.seed + 30_000)
        angles = ver.sort_values("row")["angle"].to_numpy()
        verified = summarize(angles)
        transfer = None
        if opts.transfer_runs:
            own = pd.DataFrame([STUDY_SPACE.subset(list(STUDY_OPTIMUM)).to_coded(
                [STUDY_OPTIMUM[n] for n in STUDY_OPTIMUM])] * opts.transfer_runs, columns=list(STUDY_OPTIMUM))
            own.attrs["factors"] = {n: STUDY_SPACE.ranges[n] for n in STUDY_OPTIMUM}
            print(f"transfer check: the study's optimum ({opts.transfer_runs} runs at preset {_label(vcamp.preset)})",
                  flush=True)
            tr = vcamp.run(own, "study_optimum", seed=opts.seed + 40_000)
            transfer = summarize(tr.sort_values("row")["angle"].to_numpy())
        plots.verification_plot(angles, opts.target, solution["prediction_interval"], out / "verification.png")
        camp.export_csv(out / "runs.csv")
        if vcamp is not camp:
            vcamp.export_csv(out / "runs_verify.csv")
    finally:
        camp.close()
        if vcamp is not camp:
            vcamp.close()
    summary = {
        "preset": _label(opts.preset), "verify_preset": _label(vcamp.preset), "device": str(opts.device),
        "target": opts.target, "seed": opts.seed,
        "chosen_factors": chosen, "best_step": best, "bbd_ranges": ranges,
        "solution": {k: float(v) for k, v in solution["natural"].items()},
        "predicted": solution["predicted"], "prediction_interval": solution["prediction_interval"],
        "replicates": opts.replicates, "rolling_arm": opts.rolling_arm or "preset's",
        "steepest_ascent_angles": sa_nat["angle"].tolist(),
        "verification_angles": angles.tolist(), "verification_mean": float(np.mean(angles)),
        "verification_sd": verified.sd, "verification_ci95": list(verified.ci95),
        "target_in_verification_ci": bool(verified.ci95[0] <= opts.target <= verified.ci95[1]),
        "relative_error": float(abs(np.mean(angles) - opts.target) / opts.target),
        "model_terms": [t for t in model.coefficients.index if t != "intercept"], "notes": opts.notes,
        "study_optimum": None if transfer is None else {"angles": list(transfer.angles), "mean": transfer.mean,
                                                        "sd": transfer.sd, "ci95": list(transfer.ci95)},
    }
    write_atomically(out / "summary.json", json.dumps(summary, indent=2))
    write_atomically(out / "report.md", _report(opts, screening, sa_nat, best, data, full, reduced, model, solution,
                                                ridge, angles, summary))
    return summary


def _stacked(design: pd.DataFrame, runs: pd.DataFrame) -> tuple[pd.DataFrame, np.ndarray]:
    """The design's rows once per stored run (replicate-major) and the runs' angles in the same order."""
    runs = runs.sort_values(["replicate", "row"])
    rows = design.iloc[runs["row"].to_numpy()].reset_index(drop=True)
    rows.attrs = dict(design.attrs)
    return rows, runs["angle"].to_numpy(dtype=np.float64)


def _table(df: pd.DataFrame, fmt="{:.4g}") -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join([""] + [str(c) for c in cols]) + " |", "|" + "---|" * (len(cols) + 1)]
    for idx, row in df.iterrows():
        cells = [fmt.format(v) if isinstance(v, (float, np.floating)) else str(v) for v in row]
        lines.append("| " + " | ".join([str(idx)] + cells) + " |")
    return "\n".join(lines)


def _report(opts, screening, sa, best, data, full, reduced, model, solution, ridge, angles, summary) -> str:
    lof = full.lack_of_fit
    parts = [
        f"# Calibration campaign: target angle of repose {opts.target} deg", "",
        f"Preset `{_label(opts.preset)}` (verification at `{summary['verify_preset']}`), device `{opts.device}`, seed {opts.seed}, {opts.replicates} replicate(s) of every "
        f"design point on distinct seeds, rolling-torque lever arm {opts.rolling_arm or 'of the preset'}. "
        "Every run went through the `warpdem/CylinderLift-v0` vector env; all runs are in `campaign.sqlite` and `runs.csv`.", "",
        "## 1. Plackett-Burman screening", "", _table(screening[["sum_sq", "df", "F", "p", "effect"]]), "",
        f"Chosen for the next stages: {', '.join(summary['chosen_factors'])}. ![Pareto](pareto.png)", "",
        "## 2. Steepest ascent (equal steps)", "", _table(sa.drop(columns=["std_order", "run_order", "point_type"])), "",
        f"Smallest relative error at step {best}; the Box-Behnken design spans its neighbours:", "",
        _table(pd.DataFrame(summary["bbd_ranges"], index=["low", "high"]).T), "",
        "## 3. Box-Behnken design and response surface", "", _table(data), "",
        "Full quadratic model (coded and natural coefficients):", "", _table(full.coefficients), "",
        _table(full.anova), "",
        f"R^2 {full.rsquared:.4f}, adjusted {full.rsquared_adj:.4f}, predicted {full.predicted_rsquared:.4f}, "
        f"residual SE {full.residual_se:.4f}; lack of fit F {lof['F']:.3g}, p {lof['p']:.3g}.", "",
        "Reduced model (non-significant terms dropped, hierarchy kept):", "", _table(reduced.coefficients), "",
        f"R^2 {reduced.rsquared:.4f}, adjusted {reduced.rsquared_adj:.4f}, residual SE {reduced.residual_se:.4f}.", "",
        "## 4. The setting for the target", "",
        "The setting closest to the design centre that the " + ("reduced" if model is reduced else "full") +
        f" model predicts at {opts.target} deg: " + ", ".join(f"{k} = {v:.4g}" for k, v in solution["natural"].items()) +
        f" (95 % prediction interval {solution['prediction_interval'][0]:.2f} - {solution['prediction_interval'][1]:.2f} deg).",
        "", "![contours](contours.png) ![ridge](ridge.png)", "", "Ridge trace:", "", _table(ridge), "",
        "## 5. Verification", "",
        "Runs at that setting on new seeds: " + ", ".join(f"{a:.2f}" for a in angles) +
        f" deg: mean {np.mean(angles):.2f} deg, SD {summary['verification_sd']:.2f} deg, 95 % CI of the mean "
        f"{summary['verification_ci95'][0]:.2f} - {summary['verification_ci95'][1]:.2f} deg ({len(angles)} seeds), "
        f"relative error {summary['relative_error']:.2%}; the target {opts.target} deg is "
        f"{'inside' if summary['target_in_verification_ci'] else 'outside'} that interval. "
        "![verification](verification.png)", "",
    ]
    if summary["study_optimum"] is not None:
        t = summary["study_optimum"]
        parts += ["## 6. Transfer check: the study's own optimum", "",
                  "The study's optimum (" + ", ".join(f"{k} = {v:g}" for k, v in STUDY_OPTIMUM.items()) +
                  f") at preset `{summary['verify_preset']}`: " + ", ".join(f"{a:.2f}" for a in t["angles"]) +
                  f" deg, mean {t['mean']:.2f} deg, SD {t['sd']:.2f} deg, 95 % CI of the mean {t['ci95'][0]:.2f} - "
                  f"{t['ci95'][1]:.2f} deg ({len(t['angles'])} seeds); the study's simulations gave "
                  f"{SIMULATED_OPTIMUM_ANGLE} deg there.", ""]
    if summary["notes"]:
        parts += ["## Notes", ""] + [f"- {n}" for n in summary["notes"]] + [""]
    return "\n".join(parts)
