"""Pieces shared by the angle-of-repose methods of :mod:`warpdem.measure`: the result object, the
surface map, the pile axis and the 95 % interval. Lengths in m, angles in degrees."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._exact import gram, line_fit, norm, solve, transpose_times

__all__ = ["ReposeAngle", "fit_cone_axis", "pile_axis", "sector_result", "surface_map", "t_interval"]


@dataclass(frozen=True)
class ReposeAngle:
    """Result of :func:`warpdem.measure.repose_angle`.

    angle: the pile's angle of repose, degrees. method: "flank", "silhouette" or "cone".
    sector_angles: per sector ("flank", "cone") or per half-view ("silhouette": one flank of one view),
    degrees, NaN where left out. spread: their standard deviation, degrees. interval: (low, high) 95 %
    interval of ``angle``, degrees ((nan, nan) with fewer than two sectors or views measured).
    points: number of points the fit used (profile bins, outline bins or surface bins). center: the
    pile axis (x, y), m. height: pile height H, m. radius: mean over the fitted flanks of where the
    fitted line meets the floor, m. profiles: per sector or half-view the (r, h) points up to the toe,
    m (r: distance from the axis). flanks: per sector or half-view the (r, h) points fitted, m.
    fits: per sector or half-view (a, b) of h = a + b r (m, dimensionless), or None. excluded:
    {sector or half-view: reason}.
    """

    angle: float
    sector_angles: np.ndarray
    spread: float
    center: np.ndarray
    height: float
    radius: float
    profiles: list
    flanks: list
    fits: list
    excluded: dict = field(default_factory=dict)
    method: str = "flank"
    interval: tuple = (float("nan"), float("nan"))
    points: int = 0

    @property
    def valid_sectors(self) -> int:
        return int(np.sum(np.isfinite(self.sector_angles)))


def sector_result(method, angles, center, height, toes, profiles, flanks, fits, excluded, points, angle=None,
                  interval=None) -> ReposeAngle:
    """The :class:`ReposeAngle` of ``method`` from its per-sector (or per-half-view) ``angles`` (degrees,
    NaN where left out): ``angle`` is their mean unless given, ``spread`` their standard deviation,
    ``interval`` their :func:`t_interval` unless given, ``radius`` the mean of the ``toes`` that are not NaN
    (where the fitted lines meet the floor, m; NaN if there are none)."""
    valid = np.isfinite(angles)
    if angle is None:
        angle = float(np.mean(angles[valid])) if valid.any() else float("nan")
    return ReposeAngle(
        angle=angle, sector_angles=angles,
        spread=float(np.std(angles[valid], ddof=1)) if valid.sum() > 1 else 0.0,
        center=np.asarray(center, dtype=np.float64), height=float(height),
        radius=float(np.nanmean(toes)) if toes and not np.all(np.isnan(toes)) else float("nan"),
        profiles=profiles, flanks=flanks, fits=fits, excluded=excluded,
        method=method, interval=t_interval(angles) if interval is None else interval, points=points,
    )


def t_interval(values, center: float | None = None, scale: float | None = None) -> tuple[float, float]:
    """95 % Student-t interval of the mean of the finite ``values`` (degrees), ``(nan, nan)`` with fewer
    than two. ``center`` replaces their mean as the interval's centre; ``scale`` replaces the standard
    error sd / sqrt(n) (a jackknife standard error, say)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if len(v) < 2:
        return (float("nan"), float("nan"))
    from scipy.stats import t

    mid = float(np.mean(v)) if center is None else float(center)
    se = float(np.std(v, ddof=1) / math.sqrt(len(v))) if scale is None else float(scale)
    half = float(t.ppf(0.975, len(v) - 1)) * se
    return (mid - half, mid + half)


def surface_map(xy, top, width):
    """Square bins of ``width`` (m) over the horizontal plane: each bin's centre (x, y) and the highest
    sphere top in it (m)."""
    keys = np.floor(xy / width).astype(np.int64)
    order = np.lexsort((-top, keys[:, 1], keys[:, 0]))
    k = keys[order]
    first = np.ones(len(k), dtype=bool)
    first[1:] = np.any(k[1:] != k[:-1], axis=1)
    return (k[first] + 0.5) * width, top[order][first]


def fit_cone_axis(xy, h, c0):
    """Least-squares fit of h = H - t |xy - c| (Levenberg-Marquardt from c0): returns c (m)."""

    def linear(c):  # h = H - t rho: a line in rho, by exact sums (LAPACK's lstsq rounds by the host's CPU)
        rho = np.linalg.norm(xy - c, axis=1)
        top, slope = line_fit(rho, h)
        return np.array([top, -slope])

    h0, t0 = linear(c0)
    p = np.array([c0[0], c0[1], h0, t0], dtype=np.float64)

    def residual(q):
        return h - (q[2] - q[3] * np.linalg.norm(xy - q[:2], axis=1))

    cost, lam = float(np.sum(residual(p) ** 2)), 1e-3
    for _ in range(50):
        d = xy - p[:2]
        rho = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        jac = np.stack([-p[3] * d[:, 0] / rho, -p[3] * d[:, 1] / rho, np.ones_like(rho), -rho], axis=1)
        res = residual(p)
        jtj = gram(jac)
        step = solve(jtj + lam * np.diag(np.diag(jtj)), transpose_times(jac, res))
        trial = p + step
        new = float(np.sum(residual(trial) ** 2))
        if new < cost:
            p, cost, lam = trial, new, lam * 0.3
            if norm(step[:2]) < 1e-9:
                break
        else:
            lam *= 10.0
    return p[:2]


def top_centroid(surf_xy, surf_h, height):
    """Height-weighted centroid (x, y) of the surface bins in the top 20 % of the pile height, m."""
    high = surf_h >= 0.8 * height
    return np.average(surf_xy[high], axis=0, weights=surf_h[high])


def pile_axis(surf_xy, surf_h, height, lo, hi):
    """The pile axis (x, y), m: the top centroid, then the apex of a cone fitted to the surface bins
    with heights in [lo, hi] x ``height`` (when there are at least 8 of them)."""
    c0 = top_centroid(surf_xy, surf_h, height)
    band = (surf_h >= lo * height) & (surf_h <= hi * height)
    return fit_cone_axis(surf_xy[band], surf_h[band], c0) if band.sum() >= 8 else c0
