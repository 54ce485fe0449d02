"""Replicate statistics of a pile angle: N piles of one parameter set on N seeds.

:func:`summarize` gives the mean angle, the replicate SD, the 95 % t-interval of the mean, and how the
scatter splits between seeds (one pile to the next) and sectors (around one pile): a one-way
random-effects ANOVA of the sector angles grouped by pile, with unequal group sizes where sectors
were left out. All angles in degrees.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

__all__ = ["ReplicateSummary", "summarize", "t_interval"]


def t_interval(values, confidence: float = 0.95) -> tuple[float, float]:
    """The two-sided ``confidence`` t-interval of the mean of ``values`` (NaN, NaN with fewer than 2)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if len(v) < 2:
        return math.nan, math.nan
    half = stats.t.ppf(0.5 + confidence / 2.0, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v))
    return float(v.mean() - half), float(v.mean() + half)


@dataclass(frozen=True)
class ReplicateSummary:
    """``n`` piles: ``mean`` and ``sd`` (ddof 1) of their angles, ``ci95`` of the mean, and the variance
    components of the sector angles: ``var_between_seeds`` (of the piles' true angles) and
    ``var_between_sectors`` (of sectors around one pile), deg^2, with the share of the first."""

    n: int
    mean: float
    sd: float
    ci95: tuple
    angles: tuple
    var_between_seeds: float
    var_between_sectors: float
    seed_share: float

    def to_dict(self) -> dict:
        d = asdict(self)
        d["ci95"], d["angles"] = list(self.ci95), list(self.angles)
        return d

    def line(self) -> str:
        return (f"{self.mean:.2f} deg, replicate SD {self.sd:.2f} deg, 95 % CI of the mean "
                f"{self.ci95[0]:.2f}-{self.ci95[1]:.2f} deg ({self.n} seeds)")


def summarize(angles, sector_angles=None) -> ReplicateSummary:
    """Statistics of the pile ``angles`` (deg, one per seed) and their ``sector_angles`` (one list per
    pile, NaN for a sector left out; optional, for the variance components)."""
    a = np.asarray(angles, dtype=np.float64)
    if a.ndim != 1 or len(a) < 1 or not np.all(np.isfinite(a)):
        raise ValueError(f"angles must be a non-empty list of finite angles, got {angles!r}")
    sd = float(a.std(ddof=1)) if len(a) > 1 else math.nan
    between, within = math.nan, math.nan
    if sector_angles is not None:
        groups = [np.asarray(s, dtype=np.float64) for s in sector_angles]
        groups = [g[np.isfinite(g)] for g in groups]
        groups = [g for g in groups if len(g)]
        sizes = np.array([len(g) for g in groups])
        total = int(sizes.sum())
        if len(groups) > 1 and total > len(groups):
            grand = np.concatenate(groups).mean()
            ms_within = sum(float(((g - g.mean()) ** 2).sum()) for g in groups) / (total - len(groups))
            ms_between = sum(len(g) * (g.mean() - grand) ** 2 for g in groups) / (len(groups) - 1)
            k0 = (total - float((sizes ** 2).sum()) / total) / (len(groups) - 1)
            within = float(ms_within)
            between = float(max(0.0, (ms_between - ms_within) / k0))
    share = between / (between + within) if between + within > 0 else math.nan
    return ReplicateSummary(n=len(a), mean=float(a.mean()), sd=sd, ci95=t_interval(a), angles=tuple(float(x) for x in a),
                            var_between_seeds=between, var_between_sectors=within, seed_share=share)
