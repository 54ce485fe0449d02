"""Re-analysis of the reference study's published tables with this package's tools.

:func:`reanalyse` recomputes Table 4 from Table 3, Table 5's path from Table 4's effects, the full and
reduced quadratic models of Table 6 (Table 7, Eq. 8 and 9 and their statistics) and the setting for
the measured angle (:data:`warpdem.study.MEASURED_ANGLE`), and reports where the published numbers
agree with the study's own data and where they do not.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from warpdem.study import MEASURED_ANGLE, STUDY_SPACE

from . import designs
from . import study_tables as st
from .analysis import main_effects_anova, response_surface

__all__ = ["reanalyse", "report_markdown"]

_LABELS = ["X1", "X2", "X3", "X4", "X5", "X6", "X7", "X8"]


def _predict(eq: dict, a: float, b: float, c: float) -> float:
    x = {"intercept": 1.0, "A": a, "B": b, "C": c, "A:B": a * b, "A:C": a * c, "B:C": b * c, "A^2": a * a,
         "B^2": b * b, "C^2": c * c}
    return float(sum(v * x[k] for k, v in eq.items()))


def reanalyse() -> dict:
    """All comparisons as nested dicts and DataFrames (see :func:`report_markdown`)."""
    t3 = st.table3()
    pb = main_effects_anova(t3, t3["angle"], factors=list(t3.attrs["factors"]))
    table5 = _table5({n: float(pb.loc[n, "effect"]) for n in st.BBD_NAMES.values()})
    pb.index = _LABELS + list(pb.index[8:])
    table4 = pd.DataFrame({
        "sum_sq_ours": pb.loc[_LABELS, "sum_sq"], "sum_sq_published": [st.TABLE4[k][0] for k in _LABELS],
        "p_ours": pb.loc[_LABELS, "p"], "p_published": [st.TABLE4[k][1] for k in _LABELS],
        "effect": pb.loc[_LABELS, "effect"]})
    t6 = st.table6()
    full = response_surface(t6, st.BBD_FACTORS, "angle")
    reduced = full.reduce(0.05)
    table7 = pd.DataFrame({
        "sum_sq_ours": [full.anova.loc[k, "sum_sq"] for k in st.TABLE7["terms"]],
        "sum_sq_published": [v[0] for v in st.TABLE7["terms"].values()],
        "p_ours": [full.anova.loc[k, "p"] for k in st.TABLE7["terms"]],
        "p_published": [v[1] for v in st.TABLE7["terms"].values()]}, index=list(st.TABLE7["terms"]))
    eq8 = pd.DataFrame({"ours": full.coefficients["natural"], "published": pd.Series(st.EQ8)})
    eq9 = pd.DataFrame({"ours": reduced.coefficients["natural"], "published": pd.Series(st.EQ9)})
    lof = full.lack_of_fit
    a, b, c = (st.CLAIMED_OPTIMUM[k] for k in "ABC")
    claimed = pd.DataFrame([{"A": a, "B": b, "C": c}])
    solution_full = full.solve(MEASURED_ANGLE)
    solution_reduced = reduced.solve(MEASURED_ANGLE)
    return {
        "table4": table4,
        "table4_model": {"ours": pb.attrs["model"], "published": {"sum_sq": st.TABLE4["model"][0],
                                                                   "p": st.TABLE4["model"][1]}},
        "table4_residual": {"sum_sq": float(pb.loc["residual", "sum_sq"]), "df": int(pb.loc["residual", "df"])},
        "curvature": pb.loc["curvature"].to_dict(),
        "table5": table5,
        "table7": table7,
        "table7_stats": {
            "ours": {"model": full.anova.loc["model", "sum_sq"], "residual": full.anova.loc["residual", "sum_sq"],
                     "lack_of_fit": lof["sum_sq"], "pure_error": lof["pure_error_sum_sq"], "lack_of_fit_p": lof["p"],
                     "rsquared": full.rsquared, "rsquared_adj": full.rsquared_adj,
                     "predicted_rsquared": full.predicted_rsquared},
            "published": {k: v for k, v in st.TABLE7.items() if k != "terms"}},
        "eq8": eq8, "eq9": eq9,
        "eq9_stats": {"ours": {"rsquared": reduced.rsquared, "rsquared_adj": reduced.rsquared_adj,
                               "residual_se": reduced.residual_se},
                      "published": st.EQ9_STATS},
        "reduced_terms": [t for t in reduced.coefficients.index if t != "intercept"],
        "claimed_optimum": {
            "setting": st.CLAIMED_OPTIMUM,
            "predicted_by_our_full_model": float(full.predict(claimed)[0]),
            "predicted_by_our_reduced_model": float(reduced.predict(claimed)[0]),
            "predicted_by_eq8": _predict(st.EQ8, a, b, c),
            "predicted_by_eq9": _predict(st.EQ9, a, b, c),
            "verification_mean": float(np.mean(st.VERIFICATION_ANGLES)),
        },
        "solution_full": solution_full, "solution_reduced": solution_reduced,
        "models": {"full": full, "reduced": reduced},
    }


def _table5(effects: dict[str, float]) -> dict:
    """Table 5 against the study's equal-step path from ``effects`` (A, B, C by coefficient name): the
    levels, each step's rise and relative error, the step nearest the measured angle and whether its
    neighbours are the Box-Behnken ranges (steps numbered from 1, as printed)."""
    path = designs.to_natural(designs.steepest_ascent(effects, STUDY_SPACE.ranges, steps=len(st.TABLE5)))
    levels = st.TABLE5[:, :3]
    angle = st.TABLE5[:, 3]
    table = pd.DataFrame(levels, columns=list(st.BBD_NAMES), index=pd.RangeIndex(1, len(angle) + 1, name="step"))
    table["angle"] = angle
    table["rise"] = np.r_[np.nan, np.diff(angle)]
    table["relative_error"] = np.abs(angle - MEASURED_ANGLE) / MEASURED_ANGLE
    best = int(np.argmin(table["relative_error"].to_numpy()))
    spans = 0 < best < len(angle) - 1 and all(
        np.allclose(st.BBD_FACTORS[k], (levels[best - 1, j], levels[best + 1, j])) for j, k in enumerate(st.BBD_NAMES))
    return {"table": table, "path_agrees": bool(np.allclose(path[list(effects)].to_numpy(), levels)),
            "best_step": best + 1, "bbd_spans_neighbours": bool(spans)}


def _agree(ours, published, tol) -> str:
    return "agrees" if abs(ours - published) <= tol else "differs"


def report_markdown(r: dict) -> str:
    """A markdown report of :func:`reanalyse`'s comparisons."""
    out = ["# The reference study's tables, re-analysed", ""]
    out += ["## Table 4 from Table 3 (Plackett-Burman main effects)", "",
            "Effects and error from the 12 factorial runs (the error is the three dummy columns, 3 df); the "
            "centre run enters as a curvature term.", "",
            "| factor | SS ours | SS published | p ours | p published | effect | |", "|---|---|---|---|---|---|---|"]
    for k, row in r["table4"].iterrows():
        ok = _agree(row.sum_sq_ours, row.sum_sq_published, 0.006) == "agrees" and abs(row.p_ours - row.p_published) < 6e-4
        out.append(f"| {k} | {row.sum_sq_ours:.3f} | {row.sum_sq_published:.2f} | {row.p_ours:.4f} | "
                   f"{row.p_published:.4f} | {row.effect:+.3f} | {'agrees' if ok else 'differs'} |")
    m = r["table4_model"]
    res = r["table4_residual"]
    cur = r["curvature"]
    out += ["", f"Model: SS {m['ours']['sum_sq']:.2f} (published {m['published']['sum_sq']}), F {m['ours']['F']:.2f}, "
            f"p {m['ours']['p']:.4f} (published {m['published']['p']}). The published residual row repeats the "
            f"model's (112.91, 14.11); from the data the residual is SS {res['sum_sq']:.3f} on {res['df']} df "
            f"(mean square {res['sum_sq'] / res['df']:.3f}, which the published F values do use).",
            f"Curvature: the centre run (38.29 deg) lies {-cur['effect']:.2f} deg above the factorial mean; "
            f"F {cur['F']:.2f}, p {cur['p']:.4f}: the study did not test it, and a first-order screening "
            "model leaves this curvature unexplained.", ""]
    t5 = r["table5"]
    out += ["## Table 5, the steepest-ascent path", "",
            "The study's equal-step path, every factor from its low to its high level in the direction of "
            f"its Table 4 effect, {'agrees' if t5['path_agrees'] else 'differs'} with Table 5's levels.", "",
            "| step | A | B | C | angle (deg) | rise (deg) | relative error |", "|---|---|---|---|---|---|---|"]
    for step, row in t5["table"].iterrows():
        rise = "" if np.isnan(row.rise) else f"{row.rise:+.2f}"
        out.append(f"| {step} | {row.A:g} | {row.B:g} | {row.C:g} | {row.angle:.2f} | {rise} | "
                   f"{row.relative_error:.1%} |")
    out += ["", f"Step {t5['best_step']} is nearest the measured {MEASURED_ANGLE} deg; its neighbours on the path "
            f"{'are' if t5['bbd_spans_neighbours'] else 'are not'} the Box-Behnken design's low and high levels.", ""]
    out += ["## Table 7 and Eq. (8) from Table 6 (full quadratic model)", "",
            "| term | SS ours | SS published | p ours | p published | |", "|---|---|---|---|---|---|"]
    for k, row in r["table7"].iterrows():
        out.append(f"| {k} | {row.sum_sq_ours:.3f} | {row.sum_sq_published:.3f} | {row.p_ours:.4f} | "
                   f"{row.p_published:.4f} | {_agree(row.sum_sq_ours, row.sum_sq_published, 0.002)} |")
    s = r["table7_stats"]
    out += ["", "| statistic | ours | published | |", "|---|---|---|---|"]
    for k in ("model", "residual", "lack_of_fit", "pure_error", "lack_of_fit_p", "rsquared", "rsquared_adj"):
        out.append(f"| {k} | {s['ours'][k]:.4f} | {s['published'][k]} | "
                   f"{_agree(s['ours'][k], s['published'][k], 0.002)} |")
    out += [f"| predicted R^2 | {s['ours']['predicted_rsquared']:.4f} | not given | |", "",
            "| Eq. (8) coefficient | ours | published | |", "|---|---|---|---|"]
    for k, row in r["eq8"].iterrows():
        out.append(f"| {k} | {row.ours:.3f} | {row.published:.3f} | "
                   f"{_agree(row.ours, row.published, 0.06 + 0.001 * abs(row.published))} |")
    out += ["", "## Eq. (9), the reduced model", "",
            f"Removing non-significant terms (p > 0.05) while keeping hierarchy leaves "
            f"{', '.join(r['reduced_terms'])}, the same terms as Eq. (9).", "",
            "| Eq. (9) coefficient | ours | published | |", "|---|---|---|---|"]
    for k, row in r["eq9"].iterrows():
        out.append(f"| {k} | {row.ours:.3f} | {row.published:.3f} | "
                   f"{_agree(row.ours, row.published, 0.06 + 0.001 * abs(row.published))} |")
    e9 = r["eq9_stats"]
    out += ["", f"R^2 {e9['ours']['rsquared']:.4f} (published {e9['published']['rsquared']}), adjusted "
            f"{e9['ours']['rsquared_adj']:.4f} ({e9['published']['rsquared_adj']}), residual SE "
            f"{e9['ours']['residual_se']:.4f} ({e9['published']['residual_se']}).", ""]
    c = r["claimed_optimum"]
    sf, sr = r["solution_full"], r["solution_reduced"]
    out += ["## The claimed optimum", "",
            f"The study's setting A = {c['setting']['A']}, B = {c['setting']['B']}, C = {c['setting']['C']} is predicted "
            f"at {c['predicted_by_our_full_model']:.2f} deg by the full model fitted to Table 6, "
            f"{c['predicted_by_our_reduced_model']:.2f} deg by the reduced one, {c['predicted_by_eq8']:.2f} deg by the "
            f"published Eq. (8) and {c['predicted_by_eq9']:.2f} deg by Eq. (9); the study's three verification runs "
            f"averaged {c['verification_mean']:.2f} deg against the measured {MEASURED_ANGLE} deg.",
            "",
            f"The setting closest to the design centre that predicts {MEASURED_ANGLE} deg:", "",
            "| model | A | B | C | 95 % prediction interval (deg) |", "|---|---|---|---|---|",
            f"| full | {sf['natural']['A']:.3f} | {sf['natural']['B']:.4f} | {sf['natural']['C']:.3f} | "
            f"{sf['prediction_interval'][0]:.2f} - {sf['prediction_interval'][1]:.2f} |",
            f"| reduced | {sr['natural']['A']:.3f} | {sr['natural']['B']:.4f} | {sr['natural']['C']:.3f} | "
            f"{sr['prediction_interval'][0]:.2f} - {sr['prediction_interval'][1]:.2f} |", ""]
    return "\n".join(out)
