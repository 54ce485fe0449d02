"""Angle of repose of a pile from its sphere positions: an automated, reproducible method.

The method (:func:`repose_angle`), in the order it runs; heights are sphere tops (z + r) above
the floor, lengths in m, angles in degrees:

1. **Surface map.** The horizontal plane is cut into square bins of ``bin_width``; each bin keeps
   the highest sphere top in it. Only this surface enters the next steps.
2. **Pile axis.** If ``center`` is not given: a first guess is the centroid of the surface bins in
   the top 20 % of the height; then a cone h = H - t |p - c| is fitted by Levenberg-Marquardt to the
   surface bins whose height lies in the flank band, giving the apex position c.
3. **Profiles.** Around the axis the plane is cut into ``sectors`` equal azimuthal sectors. In each,
   radial bins of ``bin_width`` take the mean of the surface-map heights (highest sphere tops) of
   the bins whose centres fall in them: the sector's surface profile h(r). Averaging equal-area
   surface bins, rather than taking one maximum over a radial bin whose area grows with r, keeps a
   rough surface from flattening the profile near the apex.
4. **Flank.** Walking outwards from the axis, the profile is followed until it first drops below
   the band's lower edge or has an empty bin: that is the toe; whatever lies beyond (stray bodies)
   is ignored. The flank is the part of that profile with h inside ``flank`` = (lo, hi) fractions of
   the pile height H (the highest sphere top), leaving out the rounded apex and the toe.
5. **Fit.** A straight line h = a + b r is fitted by least squares to each sector's flank; the
   sector's angle is atan(-b). A sector with fewer than ``min_points`` flank bins is reported and
   left out. The result is the mean over the remaining sectors, with their standard deviation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._checks import finite_array, real_in

__all__ = ["ReposeAngle", "repose_angle"]


@dataclass(frozen=True)
class ReposeAngle:
    """Result of :func:`repose_angle`.

    angle: mean flank angle over the valid sectors, degrees. sector_angles: per sector (NaN where left
    out). spread: their standard deviation (degrees). center: the pile axis (x, y), m. height: pile
    height H, m. radius: mean over valid sectors of where the fitted flank line meets the floor, m. profiles: per sector the (r, h) profile
    points up to the toe (m). flanks: per sector the (r, h) points fitted. fits: per sector (a, b) of
    h = a + b r, or None. excluded: {sector: reason}.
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

    @property
    def valid_sectors(self) -> int:
        return int(np.sum(np.isfinite(self.sector_angles)))


def _surface_map(xy, top, width):
    keys = np.floor(xy / width).astype(np.int64)
    order = np.lexsort((-top, keys[:, 1], keys[:, 0]))
    k = keys[order]
    first = np.ones(len(k), dtype=bool)
    first[1:] = np.any(k[1:] != k[:-1], axis=1)
    return (k[first] + 0.5) * width, top[order][first]


def _fit_cone(xy, h, c0):
    """Least-squares fit of h = H - t |xy - c| (Levenberg-Marquardt from c0): returns c."""

    def linear(c):
        rho = np.linalg.norm(xy - c, axis=1)
        a = np.stack([np.ones_like(rho), -rho], axis=1)
        sol, *_ = np.linalg.lstsq(a, h, rcond=None)
        return sol, float(np.sum((h - a @ sol) ** 2))

    (h0, t0), _ = linear(c0)
    p = np.array([c0[0], c0[1], h0, t0], dtype=np.float64)

    def residual(q):
        return h - (q[2] - q[3] * np.linalg.norm(xy - q[:2], axis=1))

    cost, lam = float(np.sum(residual(p) ** 2)), 1e-3
    for _ in range(50):
        d = xy - p[:2]
        rho = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        jac = np.stack([-p[3] * d[:, 0] / rho, -p[3] * d[:, 1] / rho, np.ones_like(rho), -rho], axis=1)
        res = residual(p)
        jtj = jac.T @ jac
        step = np.linalg.solve(jtj + lam * np.diag(np.diag(jtj)), jac.T @ res)
        trial = p + step
        new = float(np.sum(residual(trial) ** 2))
        if new < cost:
            p, cost, lam = trial, new, lam * 0.3
            if np.linalg.norm(step[:2]) < 1e-9:
                break
        else:
            lam *= 10.0
    return p[:2]


def repose_angle(sphere_positions, sphere_radii, floor_z: float = 0.0, center=None, sectors: int = 8,
                 bin_width: float | None = None, flank=(0.2, 0.8), min_points: int = 4) -> ReposeAngle:
    """Measure the angle of repose of the pile formed by spheres (see the module docstring).

    Args:
        sphere_positions: (n, 3) sphere centres, m; sphere_radii: (n,), m.
        floor_z: height of the floor, m. center: pile axis (x, y) in m, found from the data if None.
        sectors: number of azimuthal sectors (>= 1). bin_width: radial and surface bin width, m
            (default: 3 median sphere diameters, at least 1/40 of the pile's horizontal extent).
        flank: (lo, hi) fractions of the pile height bounding the fitted part of each profile.
        min_points: fewest flank bins for a sector to count.
    """
    x = finite_array("sphere_positions", sphere_positions, (3,))
    r = np.asarray(sphere_radii, dtype=np.float64).reshape(-1)
    if len(r) != len(x) or np.any(~np.isfinite(r)) or np.any(r <= 0):
        raise ValueError("sphere_radii must be finite, > 0 and one per sphere position")
    n_sec = int(real_in("sectors", sectors, 1, math.inf, low_open=False, high_open=True))
    lo = real_in("flank[0]", flank[0], 0.0, 1.0, low_open=False, high_open=True)
    hi = real_in("flank[1]", flank[1], lo, 1.0, low_open=True, high_open=False)
    top = x[:, 2] + r - float(floor_z)
    xy = x[:, :2]
    height = float(top.max())
    if bin_width is None:
        extent = float(np.max(np.ptp(xy, axis=0))) if len(xy) > 1 else 0.0
        bin_width = max(6.0 * float(np.median(r)), extent / 40.0)
    w = real_in("bin_width", bin_width, 0.0, math.inf, low_open=True, high_open=True)

    surf_xy, surf_h = _surface_map(xy, top, w)
    if center is None:
        high = surf_h >= 0.8 * height
        c0 = np.average(surf_xy[high], axis=0, weights=surf_h[high])
        band = (surf_h >= lo * height) & (surf_h <= hi * height)
        c = _fit_cone(surf_xy[band], surf_h[band], c0) if band.sum() >= 8 else c0
    else:
        c = finite_array("center", center, (2,))[0]

    d = surf_xy - c
    rho = np.linalg.norm(d, axis=1)
    phi = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
    sector = np.minimum((phi / (2 * np.pi) * n_sec).astype(np.int64), n_sec - 1)
    ring = np.floor(rho / w).astype(np.int64)
    angles = np.full(n_sec, np.nan)
    profiles, flanks, fits, excluded, toes = [], [], [], {}, []
    for k in range(n_sec):
        sel = sector == k
        prof_r, prof_h = [], []
        if np.any(sel):
            size = ring[sel].max() + 1
            total = np.bincount(ring[sel], weights=surf_h[sel], minlength=size)
            count = np.bincount(ring[sel], minlength=size)
            for j in range(size):
                if count[j] == 0:
                    if prof_r:  # an empty bin after the pile started: the toe
                        break
                    continue
                hj = total[j] / count[j]
                prof_r.append((j + 0.5) * w)
                prof_h.append(hj)
                if hj < lo * height:
                    break
        pr, ph = np.array(prof_r), np.array(prof_h)
        profiles.append(np.stack([pr, ph], axis=1) if len(pr) else np.zeros((0, 2)))
        keep = (ph >= lo * height) & (ph <= hi * height)
        flanks.append(np.stack([pr[keep], ph[keep]], axis=1) if keep.any() else np.zeros((0, 2)))
        if keep.sum() < min_points:
            excluded[k] = f"{int(keep.sum())} flank points, fewer than min_points={min_points}"
            fits.append(None)
            continue
        b, a = np.polyfit(pr[keep], ph[keep], 1)
        fits.append((float(a), float(b)))
        angles[k] = math.degrees(math.atan(-b))
        toes.append(-a / b if b < 0 else np.nan)
    valid = np.isfinite(angles)
    return ReposeAngle(
        angle=float(np.mean(angles[valid])) if valid.any() else float("nan"),
        sector_angles=angles,
        spread=float(np.std(angles[valid], ddof=1)) if valid.sum() > 1 else 0.0,
        center=np.asarray(c, dtype=np.float64),
        height=height,
        radius=float(np.nanmean(toes)) if toes else float("nan"),
        profiles=profiles, flanks=flanks, fits=fits, excluded=excluded,
    )
