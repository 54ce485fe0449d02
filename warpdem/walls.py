"""Analytic walls: an infinite plane and a finite open cylinder (a steel tube).

Walls are value objects; their motion (a prescribed constant velocity between a start and a
stop time) and material are given when they are added to a :class:`~warpdem.Scene`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import finite_array, real_in

__all__ = ["Cylinder", "Plane"]


def _unit(name: str, v) -> np.ndarray:
    a = finite_array(name, v, (3,))[0]
    n = float(np.linalg.norm(a))
    if n == 0.0:
        raise ValueError(f"{name} must be a non-zero vector")
    return a / n


@dataclass(frozen=True)
class Plane:
    """An infinite plane through ``point`` (m); bodies are kept on the side ``normal`` points to."""

    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "point", tuple(finite_array("point", self.point, (3,))[0]))
        object.__setattr__(self, "normal", tuple(_unit("normal", self.normal)))


@dataclass(frozen=True)
class Cylinder:
    """A finite open tube: inside and outside faces and the two annular rims.

    ``center`` is the centre of the bottom rim (m), ``axis`` points from the bottom to the top rim,
    ``radius`` is the inner radius, ``height`` the length along the axis and ``thickness`` the wall
    thickness (all m). In the plane through the axis the wall is the rectangle
    ``[radius, radius + thickness] x [0, height]``; a sphere touches its closest point, which may lie
    on a face, a rim or a rim's edge.
    """

    center: tuple = (0.0, 0.0, 0.0)
    radius: float = 0.05
    height: float = 0.18
    thickness: float = 2e-3
    axis: tuple = (0.0, 0.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "center", tuple(finite_array("center", self.center, (3,))[0]))
        object.__setattr__(self, "axis", tuple(_unit("axis", self.axis)))
        for name in ("radius", "height", "thickness"):
            object.__setattr__(self, name, real_in(name, getattr(self, name), 0.0, math.inf, low_open=True, high_open=True))


def plane_distance(points: np.ndarray, point, normal) -> np.ndarray:
    """Signed distance (m) of points (n, 3) from a plane, positive on the side ``normal`` points to."""
    return (np.asarray(points) - np.asarray(point)) @ np.asarray(normal)


def cylinder_distance(points: np.ndarray, center, axis, radius: float, height: float, thickness: float) -> np.ndarray:
    """Distance (m) of points (n, 3) from a tube wall, negative inside the wall material (host twin of
    ``kernels_walls.cylinder_distance``)."""
    rel = np.asarray(points) - np.asarray(center)
    a = np.asarray(axis)
    z = rel @ a
    rho = np.linalg.norm(rel - z[:, None] * a, axis=1)
    d_rho = rho - np.clip(rho, radius, radius + thickness)
    d_z = z - np.clip(z, 0.0, height)
    outside = np.hypot(d_rho, d_z)
    depth = np.minimum.reduce([rho - radius, radius + thickness - rho, z, height - z])
    return np.where(outside > 0.0, outside, -depth)
