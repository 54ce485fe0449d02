"""Non-overlapping initial placements of elongated bodies inside a round container."""

from __future__ import annotations

import math

import numpy as np

from ._checks import real_in
from ._exact import cos_sin

__all__ = ["layered_rods"]


def _horizontal(theta: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) turning the body z axis to the horizontal direction at azimuth theta."""
    qy = np.array([0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)])  # z -> x
    cos, sin = cos_sin(theta / 2)  # the math module's (NumPy's SIMD sine rounds otherwise on other CPUs)
    qz = np.stack([np.zeros_like(theta), np.zeros_like(theta), sin, cos], axis=1)
    x1, y1, z1, w1 = qz.T
    x2, y2, z2, w2 = qy
    return np.stack([
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    ], axis=1)


def layered_rods(count: int, container_radius: float, length: float, diameter: float, *, gap: float = 3e-4,
                 z0: float = 0.0, seed: int = 0):
    """Positions (m) and orientations of ``count`` rods (body axis z) lying in horizontal layers.

    Each layer holds parallel rows of rods at a random azimuth; rods are ``gap`` apart and fit
    inside a circle of ``container_radius`` less ``gap``; layers are stacked from ``z0`` (the lowest
    rod surface) upwards. The rods never overlap each other or the container. The same seed gives
    the same placement.
    """
    n = int(real_in("count", count, 1, math.inf, low_open=False, high_open=True))
    R = real_in("container_radius", container_radius, 0.0, math.inf, low_open=True, high_open=True)
    L = real_in("length", length, 0.0, math.inf, low_open=True, high_open=True)
    D = real_in("diameter", diameter, 0.0, math.inf, low_open=True, high_open=True)
    if math.hypot(L / 2, D / 2) > R - gap:
        raise ValueError(f"length {L:g} m and diameter {D:g} m do not fit in container_radius {R:g} m")
    rng = np.random.default_rng(seed)
    pos, ang = [], []
    z = z0 + D / 2
    reach = R - gap
    while len(pos) < n:
        theta = rng.uniform(0.0, math.pi)
        u = np.array([math.cos(theta), math.sin(theta)])
        w = np.array([-u[1], u[0]])
        pitch_u, pitch_w = L + gap, D + gap
        off_u, off_w = rng.uniform(0, pitch_u), rng.uniform(0, pitch_w)
        rows = np.arange(-math.ceil(R / pitch_w) - 1, math.ceil(R / pitch_w) + 2)
        cols = np.arange(-math.ceil(R / pitch_u) - 1, math.ceil(R / pitch_u) + 2)
        for j in rows:
            for i in cols:
                c = u * (i * pitch_u + off_u) + w * (j * pitch_w + off_w)
                corners = [c + su * u * L / 2 + sw * w * D / 2 for su in (-1, 1) for sw in (-1, 1)]
                if all(np.hypot(*p) <= reach for p in corners):
                    pos.append((c[0], c[1], z))
                    ang.append(theta)
        z += D + gap
    pos = np.array(pos[:n])
    return pos, _horizontal(np.array(ang[:n]))
