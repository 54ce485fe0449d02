"""Angle of repose of a pile from its sphere positions: automated, reproducible methods.

:func:`repose_angle` measures by one of three methods (``method=``), :func:`repose_angles` by all:

- ``"flank"`` (the only method of earlier versions, and the demonstration presets' measurement): a line
  fitted to each of ``sectors`` azimuthal sectors' radial profile of the free surface; below.
- ``"silhouette"``: the outline of the pile as a camera at ``views`` azimuths sees it, a line fitted
  to both flanks of each view, as on a laboratory's side photograph
  (:mod:`warpdem.measure_silhouette`).
- ``"cone"``: one cone fitted robustly to the whole free surface (:mod:`warpdem.measure_cone`).

Every result carries ``method``, ``interval`` (95 %, degrees, over the sectors or views) and
``points`` (how many points the fits used). The default, :data:`DEFAULT_METHOD` = "cone", was chosen
from replicate piles (the smallest replicate SD at the paper geometry and the smallest bias on
synthetic piles: docs/precision.md); piles only a few stems high, which have no straight free
surface, measure better by "flank" (the demonstration presets use it). docs/cylinder_lift.md
compares the methods on synthetic piles.

The "flank" method, in the order it runs; heights are sphere tops (z + r) above the floor, lengths
in m, angles in degrees:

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
   left out. The result is the mean over the remaining sectors, with their standard deviation;
   ``interval`` is the 95 % Student-t interval of that mean over the sectors.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import COORDINATE_LIMIT, LENGTH_RANGE, finite_array, integer, real_array, real_in, sequence, vector
from ._exact import line_fit
from .measure_base import ReposeAngle, pile_axis, sector_result, surface_map

__all__ = ["DEFAULT_METHOD", "METHODS", "ReposeAngle", "repose_angle", "repose_angles"]

MAX_SECTORS = 3600  #: most sectors or views
_MAX_BINS = 1_000_000  # most bins across the pile

#: The measurement methods; see the module docstring.
METHODS = ("flank", "silhouette", "cone")
#: the method used where none is named: the smallest replicate SD and bias measured (docs/precision.md)
DEFAULT_METHOD = "cone"
#: Default ``flank`` band (fractions of the pile height) of each method.
DEFAULT_BAND = {"flank": (0.2, 0.8), "silhouette": (0.1, 0.8), "cone": (0.1, 0.8)}


def repose_angle(sphere_positions, sphere_radii, floor_z: float = 0.0, center=None, sectors: int = 8,
                 bin_width: float | None = None, flank=None, min_points: int = 4, method: str = DEFAULT_METHOD,
                 views: int = 4) -> ReposeAngle:
    """Measure the angle of repose of the pile formed by spheres (see the module docstring).

    Args:
        sphere_positions: (n, 3) sphere centres, m; sphere_radii: (n,), m.
        floor_z: height of the floor, m. center: pile axis (x, y) in m, found from the data if None
            (for "cone": the apex is then fitted; given, it is held fixed).
        sectors: number of azimuthal sectors (>= 1) of "flank" and "cone". bin_width: radial, outline
            and surface bin width, m (default: 3 median sphere diameters, at least 1/40 of the pile's
            horizontal extent).
        flank: (lo, hi) fractions of the pile height bounding the fitted part of the pile; default
            (0.2, 0.8) for "flank", (0.1, 0.8) for "silhouette" and "cone".
        min_points: fewest fitted points for a sector or half-view to count.
        method: "flank" (sector profiles of the free surface), "silhouette" (the outline seen from
            ``views`` horizontal directions, both flanks of each) or "cone" (one cone fitted to the
            free surface). The default is :data:`DEFAULT_METHOD` ("cone", chosen in docs/precision.md;
            "flank" was the only method of earlier versions).
        views: number of silhouette views (>= 1), each giving two flanks.

    Returns:
        :class:`ReposeAngle`, angles in degrees, lengths in m.
    """
    x = finite_array("sphere_positions", sphere_positions, (3,), limit=COORDINATE_LIMIT)
    if len(x) == 0:
        raise ValueError("sphere_positions must hold at least one sphere, got none")
    r = real_array("sphere_radii", sphere_radii).reshape(-1)
    if len(r) != len(x) or np.any(~np.isfinite(r)) or np.any(r <= 0):
        raise ValueError("sphere_radii must be finite, > 0 and one per sphere position")
    if r.min() < LENGTH_RANGE[0] or r.max() > LENGTH_RANGE[1]:
        raise ValueError(f"sphere_radii must lie in [{LENGTH_RANGE[0]:g}, {LENGTH_RANGE[1]:g}] m, got "
                         f"{r.min():g} to {r.max():g}")
    floor_z = real_in("floor_z", floor_z, -COORDINATE_LIMIT, COORDINATE_LIMIT, low_open=False, high_open=False,
                      unit="m")
    if not float(np.max(x[:, 2] + r)) > floor_z:
        raise ValueError(f"floor_z ({floor_z:g} m) must lie below the highest sphere top "
                         f"({float(np.max(x[:, 2] + r)):g} m): there is no pile above it")
    n_sec = integer("sectors", sectors, 1)
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    n_views = integer("views", views, 1)
    for name, n in (("sectors", n_sec), ("views", n_views)):
        if n > MAX_SECTORS:
            raise ValueError(f"{name} must be at most {MAX_SECTORS}, got {n}")
    integer("min_points", min_points, 2)  # a line needs two points
    if center is not None:
        center = vector("center", center, 2, limit=COORDINATE_LIMIT)
    if flank is None:
        flank = DEFAULT_BAND[method]
    pair = sequence("flank", flank, "a pair (lo, hi) of fractions of the pile height")
    if len(pair) != 2:
        raise ValueError(f"flank must be a pair (lo, hi) of fractions of the pile height, got {flank!r}")
    flank = pair
    if bin_width is not None:
        bin_width = real_in("bin_width", bin_width, *LENGTH_RANGE, low_open=False, high_open=False, unit="m")
        span = float(np.max(np.ptp(x[:, :2], axis=0)))
        if center is not None:
            span += float(np.max(np.abs(np.clip(center, x[:, :2].min(axis=0), x[:, :2].max(axis=0)) - center)))
        if span / bin_width > _MAX_BINS:
            raise ValueError(f"bin_width {bin_width:g} m is too small for a pile {span:g} m across: "
                             f"{span / bin_width:.3g} bins, at most {_MAX_BINS:.0e}")
    lo = real_in("flank[0]", flank[0], 0.0, 1.0, low_open=False, high_open=True)
    hi = real_in("flank[1]", flank[1], lo, 1.0, low_open=True, high_open=False)
    top = x[:, 2] + r - float(floor_z)
    xy = x[:, :2]
    height = float(top.max())
    if bin_width is None:
        extent = float(np.max(np.ptp(xy, axis=0))) if len(xy) > 1 else 0.0
        bin_width = max(6.0 * float(np.median(r)), extent / 40.0)
    w = real_in("bin_width", bin_width, 0.0, math.inf, low_open=True, high_open=True)

    surf_xy, surf_h = surface_map(xy, top, w)
    fixed = center is not None
    c = finite_array("center", center, (2,))[0] if fixed else pile_axis(surf_xy, surf_h, height, lo, hi)
    if method == "silhouette":
        from .measure_silhouette import silhouette_angle
        return silhouette_angle(x, r, top, c, height, w, lo, hi, n_views, min_points)
    if method == "cone":
        from .measure_cone import cone_angle
        return cone_angle(surf_xy, surf_h, c, fixed, height, lo, hi, n_sec, min_points)

    d = surf_xy - c
    rho = np.linalg.norm(d, axis=1)
    phi = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
    sector = np.minimum((phi / (2 * np.pi) * n_sec).astype(np.int64), n_sec - 1)
    ring = np.floor(rho / w).astype(np.int64)
    angles = np.full(n_sec, np.nan)
    profiles, flanks, fits, excluded, toes, used = [], [], [], {}, [], 0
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
        a, b = line_fit(pr[keep], ph[keep])  # exact sums: the same bits on every CPU (np.polyfit calls LAPACK)
        fits.append((float(a), float(b)))
        used += int(keep.sum())
        angles[k] = math.degrees(math.atan(-b))
        toes.append(-a / b if b < 0 else np.nan)
    return sector_result("flank", angles, c, height, toes, profiles, flanks, fits, excluded, used)


def repose_angles(sphere_positions, sphere_radii, methods=METHODS, **kwargs) -> dict[str, ReposeAngle]:
    """:func:`repose_angle` by each of ``methods`` (default all of :data:`METHODS`) on the same pile:
    ``{method: ReposeAngle}``. ``kwargs`` go to every call (``flank=None`` gives each method its own
    default band)."""
    if isinstance(methods, str) or not methods:
        raise ValueError(f"methods must be a non-empty sequence of {', '.join(METHODS)}, got {methods!r}")
    return {m: repose_angle(sphere_positions, sphere_radii, method=m, **kwargs) for m in methods}
