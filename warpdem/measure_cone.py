"""The "cone" method of :func:`warpdem.measure.repose_angle`: one cone fitted robustly to the whole
free surface. Lengths in m, angles in degrees.

1. **Surface.** The surface map (square bins of ``bin_width``, each keeping its highest sphere top),
   first restricted to the bins with heights in ``flank`` = (lo, hi) fractions of the pile height
   (default 10 %-80 %: leaving out the toe and the rounded top).
2. **Fit.** h = H - t |p - c| over those bins, with the apex c = (x, y) free (held at ``center`` when
   one is given), with a soft-L1 loss (quadratic for residuals under the scale, linear beyond: a body
   lying on the flank's band, or a stray column, pulls it little), minimised by Levenberg-Marquardt
   steps on the loss's reweighted least squares in exact host arithmetic (:mod:`warpdem._exact`: the
   same bits on every CPU, where ``scipy.optimize.least_squares`` called LAPACK), whose scale is 2
   robust standard deviations (2 x 1.4826 x the median absolute residual) of the current fit's
   residuals. Then the bins are chosen again, now those where the *fitted* cone's height lies in the
   band, and the cone refitted, until the choice repeats (at most 8 fits). Choosing by the measured
   heights alone would select on the noisy quantity being fitted: a rough surface (bins scattered by 1.5
   mm on a 20 deg pile of stems) then reads 2.6 deg flat in the band (0.3, 0.7), and an elliptical base
   gives the pooled slope of all azimuths, below their mean; chosen by the fitted height, i.e. by
   radius, neither happens, and strays beyond the toe drop out. The angle is atan(t).
3. **Interval.** Delete-one-sector jackknife: the band bins are cut into ``sectors`` azimuthal sectors
   around the fitted apex; the fit is repeated without each sector in turn (sectors with fewer than
   ``min_points`` bins are not left out alone but reported in ``excluded``); with the n repeated
   angles a_k, the standard error is sqrt((n - 1) / n sum (a_k - mean)^2) and the interval
   angle -/+ t(0.975, n - 1) x that error.
4. **Sector angles** (for display and ``spread``): per sector the slope t_k with the apex (c, H) held,
   by the fit's soft-L1 weights, atan(t_k).
"""

from __future__ import annotations

import math

import numpy as np

from ._exact import gram, line_fit, solve, transpose_times
from .measure_base import ReposeAngle, sector_result, t_interval

__all__ = ["cone_angle"]


class _Cone:
    """Residuals h_model - h of the cone over points (p, h); parameters (cx, cy, H, t) or, with the
    apex held at c, (H, t)."""

    def __init__(self, p, h, c=None):
        self.p, self.h, self.c = p, h, c

    def split(self, q):
        return (q[:2], q[2], q[3]) if self.c is None else (self.c, q[0], q[1])

    def residual(self, q):
        c, top, t = self.split(q)
        return top - t * np.linalg.norm(self.p - c, axis=1) - self.h

    def jacobian(self, q):
        c, _, t = self.split(q)
        d = self.p - c
        rho = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        cols = [np.ones_like(rho), -rho]
        if self.c is None:
            cols = [t * d[:, 0] / rho, t * d[:, 1] / rho] + cols
        return np.stack(cols, axis=1)

    def cost(self, q, scale) -> float:
        """The soft-L1 cost sum f^2 rho((r / f)^2), rho(z) = 2 (sqrt(1 + z) - 1), summed exactly (m^2)."""
        z = (self.residual(q) / scale) ** 2
        return math.fsum((2.0 * (np.sqrt(1.0 + z) - 1.0)).tolist()) * scale * scale

    def fit(self, q0, scale, iterations: int = 200):
        """The soft-L1 fit from ``q0``: each iteration weighs the residuals by rho'(z) = 1 / sqrt(1 + z) and
        takes the Levenberg-Marquardt step of the weighted least squares (damping lam diag(J^T W J)), kept
        only if the cost falls; it stops when a step no longer changes the parameters beyond 1e-12 of their
        size or the cost by 1e-15 of itself."""
        q = np.array(q0, dtype=np.float64)
        cost, lam = self.cost(q, scale), 1e-3
        for _ in range(iterations):
            r, jac = self.residual(q), self.jacobian(q)
            root_w = 1.0 / np.sqrt(np.sqrt(1.0 + (r / scale) ** 2))
            jw = jac * root_w[:, None]
            a, g = gram(jw), transpose_times(jw, r * root_w)
            damping = np.diag(np.maximum(np.diag(a), 1e-300))
            for _ in range(40):
                try:
                    step = solve(a + lam * damping, -g)
                except ValueError:  # singular: damp harder
                    lam *= 10.0
                    continue
                trial = q + step
                new = self.cost(trial, scale)
                if new < cost:
                    break
                lam *= 10.0
            else:
                return q  # no step lowers the cost: a minimum to rounding
            change = float(np.max(np.abs(step) / (np.abs(q) + 1e-12)))
            q, old, cost, lam = trial, cost, new, max(lam * 0.3, 1e-12)
            if change < 1e-12 or old - cost <= 1e-15 * cost:
                break
        return q


def _empty(c, height, sectors, reason, points) -> ReposeAngle:
    nothing = [np.zeros((0, 2)) for _ in range(sectors)]
    return sector_result("cone", np.full(sectors, np.nan), c, height, [], nothing, list(nothing), [None] * sectors,
                         {k: reason for k in range(sectors)}, points)


def cone_angle(surf_xy, surf_h, c, fixed, height, lo, hi, sectors, min_points) -> ReposeAngle:
    """The "cone" measurement (module docstring) on the surface map (bin centres ``surf_xy``, m; highest
    sphere tops ``surf_h`` above the floor, m), starting at (or, ``fixed``, held at) the axis ``c``."""
    band = (surf_h >= lo * height) & (surf_h <= hi * height)
    p, h = surf_xy[band], surf_h[band]
    if len(h) < max(min_points, 5):
        need = max(min_points, 5)
        return _empty(c, height, sectors, f"{len(h)} surface points in the band, fewer than {need}", len(h))
    c = np.asarray(c, dtype=np.float64)
    rho = np.linalg.norm(p - c, axis=1)
    h0, slope = line_fit(rho, h)  # h = H - t rho, by exact sums
    t0 = -slope
    q = np.array([h0, t0]) if fixed else np.array([c[0], c[1], h0, t0])
    chosen = band
    for _ in range(8):  # fit, then choose the bins by the fitted cone's height there, until it settles
        model = _Cone(p, h, c if fixed else None)
        res = model.residual(q)
        scale = max(2.0 * 1.4826 * float(np.median(np.abs(res - np.median(res)))), 1e-9)
        q = model.fit(q, scale)
        apex, top, t = model.split(q)
        level = top - t * np.linalg.norm(surf_xy - apex, axis=1)
        new = (level >= lo * height) & (level <= hi * height)
        if np.array_equal(new, chosen) or new.sum() < max(min_points, 5):
            break
        chosen = new
        p, h = surf_xy[chosen], surf_h[chosen]
    else:  # the choice still moved at the last fit: fit the last choice
        model = _Cone(p, h, c if fixed else None)
        apex, top, t = model.split(q := model.fit(q, scale))
    angle = math.degrees(math.atan(t))

    d = p - apex
    rho = np.linalg.norm(d, axis=1)
    phi = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
    sector = np.minimum((phi / (2 * np.pi) * sectors).astype(np.int64), sectors - 1)
    weight = 1.0 / np.sqrt(1.0 + ((top - t * rho - h) / scale) ** 2)  # soft-L1 weights of the fit
    angles = np.full(sectors, np.nan)
    jack, profiles, flanks, fits, excluded = [], [], [], [], {}
    for k in range(sectors):
        sel = sector == k
        order = np.argsort(rho[sel])
        pts = np.stack([rho[sel][order], h[sel][order]], axis=1)
        profiles.append(pts)
        flanks.append(pts.copy())
        if sel.sum() < min_points:
            excluded[k] = f"{int(sel.sum())} surface points, fewer than min_points={min_points}"
            fits.append(None)
            continue
        wk, rk = weight[sel], rho[sel]
        tk = float(np.sum(wk * rk * (top - h[sel])) / np.sum(wk * rk ** 2))
        angles[k] = math.degrees(math.atan(tk))
        fits.append((float(top), -tk))
        if sel.sum() < len(h) - 4:
            rest = _Cone(p[~sel], h[~sel], model.c)
            jack.append(math.degrees(math.atan(rest.split(rest.fit(q, scale))[2])))
    interval = (float("nan"), float("nan"))
    if len(jack) >= 2:
        a = np.array(jack)
        se = math.sqrt((len(a) - 1) / len(a) * float(np.sum((a - a.mean()) ** 2)))
        interval = t_interval(a, center=angle, scale=se)
    return sector_result("cone", angles, apex, height, [top / t] if t > 0 else [], profiles, flanks, fits, excluded,
                         len(h), angle=angle, interval=interval)
