"""The "silhouette" method of :func:`warpdem.measure.repose_angle`: the pile's outline as a camera
far away at ``views`` azimuths sees it, both flanks of each view fitted with a straight line, as a
laboratory fits lines to a side photograph. Lengths in m, angles in degrees.

View k (k = 0 .. K-1) has its horizontal image axis e_k at azimuth (k + 1/2) 180 deg / K through the
pile axis (the camera looks along the horizontal perpendicular to e_k). Every sphere is projected
onto the view plane: u = (p - c) . e_k along e_k, z vertical; it covers the disc of its radius there.
The outline is the upper envelope of the discs in bins of half the ``bin_width`` along u (a 1-D
outline has many spheres behind every bin, so it can be finer than the surface map): each bin keeps
the highest point of any disc inside it, at that point's u. Half-view j is the flank towards azimuth
(j + 1/2) 360 deg / (2K): j < K the u > 0 side of view j, j >= K the u < 0 side of view j - K (so
with K = sectors / 2 half-view j looks along sector j's middle).

Each flank is walked outwards from the axis until the outline drops below the band's lower edge or
meets an empty bin (the toe; what lies beyond, such as bodies that rolled away, is not looked at);
the points with heights in ``flank`` = (lo, hi) fractions of the pile height (default 10 %-80 %:
leaving out the toe and the rounded top) are fitted with a line h = a + b s (s = |u|): a Theil-Sen
line (median of the pairwise slopes), then least squares over the points within 3 robust standard
deviations (1.4826 x the median absolute residual), or one median sphere diameter if more, of it:
this drops a body standing in front of the flank, as a person drawing the line on a photograph
would. The flank's angle is atan(-b) (= atan |b| for a descending outline). The result is the mean
over the half-views with at least ``min_points`` fitted points, its interval the 95 % t-interval
over them.
"""

from __future__ import annotations

import math

import numpy as np

from ._exact import line_fit
from .measure_base import ReposeAngle, sector_result

__all__ = ["outline", "silhouette_angle"]


def outline(u, zc, r, width):
    """Upper envelope of the discs (centre u, zc; radius r; m) in bins [j w, (j+1) w) of ``width``:
    returns the bin indices j (sorted), the highest disc point's u in each and its height (m)."""
    j_lo = np.floor((u - r) / width).astype(np.int64)
    j_hi = np.floor((u + r) / width).astype(np.int64)
    bins, at, tops = [], [], []
    for m in range(int(np.max(j_hi - j_lo)) + 1):
        sel = j_lo + m <= j_hi
        j = j_lo[sel] + m
        us = np.clip(u[sel], j * width, (j + 1) * width)  # the disc's highest point inside bin j
        dz = np.sqrt(np.maximum(r[sel] ** 2 - (us - u[sel]) ** 2, 0.0))
        bins.append(j), at.append(us), tops.append(zc[sel] + dz)
    j, us, h = np.concatenate(bins), np.concatenate(at), np.concatenate(tops)
    order = np.lexsort((-h, j))
    j, us, h = j[order], us[order], h[order]
    first = np.ones(len(j), dtype=bool)
    first[1:] = j[1:] != j[:-1]
    return j[first], us[first], h[first]


def _walk(bins, s, h, direction, low):
    """The outline from the axis outwards (direction +1: bins 0, 1, ..; -1: bins -1, -2, ..) up to the
    toe: the first bin below ``low`` (kept) or the first empty bin after the outline started."""
    lookup = dict(zip(bins.tolist(), range(len(bins))))
    start = 0 if direction > 0 else -1
    end = bins.max() if direction > 0 else bins.min()
    pr, ph = [], []
    for j in range(start, end + direction, direction):
        i = lookup.get(j)
        if i is None:
            if pr:
                break
            continue
        pr.append(s[i]), ph.append(h[i])
        if h[i] < low:
            break
    return np.array(pr), np.array(ph)


def _robust_line(s, h, floor):
    """Line h = a + b s: Theil-Sen, then least squares over the points within 3 robust SDs (and at
    least ``floor``, m) of it."""
    from scipy.stats import theilslopes

    b, a = theilslopes(h, s)[:2]
    res = h - (a + b * s)
    res -= np.median(res)  # the line through the median residual
    sigma = 1.4826 * float(np.median(np.abs(res)))
    keep = np.abs(res) <= max(3.0 * sigma, floor)
    if keep.sum() < 2:
        keep = np.ones(len(s), dtype=bool)
    a, b = line_fit(s[keep], h[keep])  # exact sums: the same bits on every CPU (np.polyfit calls LAPACK)
    return float(a), float(b), keep


def silhouette_angle(x, r, top, c, height, width, lo, hi, views, min_points) -> ReposeAngle:
    """The "silhouette" measurement (module docstring) on sphere centres ``x`` (n, 3), radii ``r``,
    sphere tops ``top`` above the floor (m), pile axis ``c``, pile height ``height`` (m)."""
    rel = x[:, :2] - c
    zc = top - r  # centre heights above the floor
    n_half = 2 * views
    angles = np.full(n_half, np.nan)
    profiles, flanks, fits = [None] * n_half, [None] * n_half, [None] * n_half
    excluded, toes, used = {}, [], 0
    for k in range(views):
        theta = (k + 0.5) * math.pi / views
        u = rel[:, 0] * math.cos(theta) + rel[:, 1] * math.sin(theta)  # in order (rel @ e calls BLAS)
        bins, at, h = outline(u, zc, r, 0.5 * width)
        for j, direction in ((k, 1), (k + views, -1)):
            pr, ph = _walk(bins, direction * at, h, direction, lo * height)
            profiles[j] = np.stack([pr, ph], axis=1) if len(pr) else np.zeros((0, 2))
            keep = (ph >= lo * height) & (ph <= hi * height) if len(pr) else np.zeros(0, dtype=bool)
            if keep.sum() < max(min_points, 2):
                excluded[j] = f"{int(keep.sum())} outline points, fewer than min_points={min_points}"
                flanks[j] = np.stack([pr[keep], ph[keep]], axis=1) if keep.any() else np.zeros((0, 2))
                continue
            a, b, inl = _robust_line(pr[keep], ph[keep], 2.0 * float(np.median(r)))
            flanks[j] = np.stack([pr[keep][inl], ph[keep][inl]], axis=1)
            fits[j] = (a, b)
            used += int(inl.sum())
            angles[j] = math.degrees(math.atan(-b))
            toes.append(-a / b if b < 0 else np.nan)
    return sector_result("silhouette", angles, c, height, toes, profiles, flanks, fits, excluded, used)
