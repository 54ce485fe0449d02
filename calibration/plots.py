"""PNG figures for calibration reports (matplotlib, imported when used, Agg backend)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

__all__ = ["consistent_set_plot", "contour_plot", "pareto_plot", "ridge_plot", "verification_plot"]


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def pareto_plot(anova: pd.DataFrame, path, alpha: float = 0.05, title: str = "Pareto of effects"):
    """Bars of |t| = sqrt(F) per factor, largest first, with the two-sided t critical value."""
    plt = _plt()
    rows = anova.drop(index=[i for i in ("residual", "curvature") if i in anova.index])
    t = np.sqrt(rows["F"].to_numpy()) * np.sign(rows["effect"].to_numpy())
    order = np.argsort(-np.abs(t))
    df_e = float(anova.loc["residual", "df"])
    crit = stats.t.ppf(1 - alpha / 2, df_e)
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(rows) + 1.5))
    names = rows.index.to_numpy()[order]
    ax.barh(range(len(order)), np.abs(t[order]), color=["#c0392b" if v > 0 else "#2980b9" for v in t[order]])
    ax.axvline(crit, color="k", ls="--", lw=1, label=f"t crit ({alpha:g}, {df_e:.0f} df) = {crit:.2f}")
    ax.set_yticks(range(len(order)), names)
    ax.invert_yaxis()
    ax.set_xlabel("|t| (red: positive effect, blue: negative)")
    ax.set_title(title)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def contour_plot(result, path, at: dict, target: float | None = None, levels: int = 12):
    """Contours of the predicted response for every pair of factors, the others at ``at`` (natural)."""
    plt = _plt()
    names = result.names
    pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))]
    fig, axes = plt.subplots(1, len(pairs), figsize=(4.6 * len(pairs), 4.0), squeeze=False)
    for ax, (i, j) in zip(axes[0], pairs):
        lo_i, hi_i = result.factors[names[i]]
        lo_j, hi_j = result.factors[names[j]]
        gi, gj = np.meshgrid(np.linspace(lo_i, hi_i, 41), np.linspace(lo_j, hi_j, 41))
        frame = pd.DataFrame({n: np.full(gi.size, at[n]) for n in names})
        frame[names[i]], frame[names[j]] = gi.ravel(), gj.ravel()
        z = result.predict(frame).reshape(gi.shape)
        cs = ax.contourf(gi, gj, z, levels=levels, cmap="viridis")
        fig.colorbar(cs, ax=ax, label="predicted angle (deg)")
        if target is not None and z.min() < target < z.max():
            ax.contour(gi, gj, z, levels=[target], colors="w", linewidths=2)
        ax.plot(at[names[i]], at[names[j]], "r*", ms=12)
        ax.set_xlabel(names[i])
        ax.set_ylabel(names[j])
    fig.suptitle("response surface (white: the target; star: the chosen setting)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def ridge_plot(ridge: pd.DataFrame, names, path, target: float | None = None):
    """Ridge trace: the factor settings and the predicted response against the coded radius."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for n in names:
        a1.plot(ridge["radius"], ridge[f"{n}_coded"], marker="o", label=n)
    a1.set_xlabel("coded radius")
    a1.set_ylabel("coded level")
    a1.legend()
    a2.plot(ridge["radius"], ridge["predicted"], marker="o", color="k")
    if target is not None:
        a2.axhline(target, color="r", ls="--", label=f"target {target}")
        a2.legend()
    a2.set_xlabel("coded radius")
    a2.set_ylabel("predicted angle (deg)")
    fig.suptitle("ridge analysis")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def verification_plot(angles, target: float, interval, path):
    """Verification runs against the target and the model's prediction interval."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.axhspan(interval[0], interval[1], color="#d5e8d4", label="95 % prediction interval")
    ax.axhline(target, color="r", ls="--", label=f"target {target}")
    ax.plot(range(1, len(angles) + 1), angles, "ko", label="verification runs")
    ax.axhline(np.mean(angles), color="k", lw=1, label=f"mean {np.mean(angles):.2f}")
    ax.set_xlabel("run")
    ax.set_ylabel("angle of repose (deg)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def consistent_set_plot(samples: pd.DataFrame, names, path, runs: pd.DataFrame | None = None, target=None):
    """Pairwise scatter of posterior samples (the settings consistent with the measurement), coloured
    by their predicted angle, with the histogram of each coefficient on the diagonal and the runs
    made (black dots) where given."""
    plt = _plt()
    names = list(names)
    d = len(names)
    fig, axes = plt.subplots(d, d, figsize=(2.6 * d + 1.2, 2.6 * d), squeeze=False)
    sc = None
    for i, yi in enumerate(names):
        for j, xj in enumerate(names):
            ax = axes[i, j]
            if i == j:
                ax.hist(samples[xj], bins=30, color="#7f8c8d")
            elif i > j:
                sc = ax.scatter(samples[xj], samples[yi], c=samples["angle"], s=4, cmap="viridis", alpha=0.6)
                if runs is not None:
                    ax.scatter(runs[xj], runs[yi], c="k", s=8, marker="o")
            else:
                ax.axis("off")
            if i == d - 1:
                ax.set_xlabel(xj, fontsize=7)
            if j == 0 and i > 0:
                ax.set_ylabel(yi, fontsize=7)
            ax.tick_params(labelsize=6)
    if sc is not None:
        cb = fig.colorbar(sc, ax=axes, shrink=0.6)
        cb.set_label("predicted angle (deg)" + (f"; target {target:g}" if target is not None else ""))
    fig.suptitle("settings consistent with the measurement (posterior samples)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
