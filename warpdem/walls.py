"""Analytic walls: an infinite plane, a finite open cylinder (a steel tube) and a round plate.

Walls are value objects; their motion (a prescribed constant velocity between a start and a
stop time) and material are given when they are added to a :class:`~warpdem.Scene`. Each geometry
class carries everything the engine knows of it:

- ``kind``: its code in the device wall table (``kernels_walls.wall_distance`` dispatches on it);
- ``origin``: its reference point (m), the point that moves with the wall;
- ``bounds(origin)``: the box it occupies (m), which the broadphase grid must cover (None: unbounded);
- ``distance(points, origin)``: the host twin of its device distance function (m);
- ``device_row()``: its (axis, size) row of the device wall table.

Adding a geometry is one class here and one device function in ``kernels_walls``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._checks import COORDINATE_LIMIT, LENGTH_RANGE, real_in, vector
from ._exact import dot3, norm

__all__ = ["CYLINDER", "Cylinder", "PLANE", "PLATE", "Plane", "Plate", "WallGeometry"]

PLANE = 0  #: device code of a :class:`Plane`
CYLINDER = 1  #: device code of a :class:`Cylinder`
PLATE = 2  #: device code of a :class:`Plate`


def _unit(name: str, v) -> np.ndarray:
    """``v`` (exactly shape (3,), finite) scaled to unit length. A vector whose norm would overflow or
    underflow (components of 1e200 or 1e-200) is first divided by its largest component, so it is
    normalised safely; only the zero vector is refused."""
    a = vector(name, v)
    with np.errstate(over="ignore", under="ignore"):
        n = norm(a)  # its squares summed in order: np.linalg.norm's BLAS sum differs from one CPU to another
    if 1e-150 < n < 1e150:  # the plain division, as always (bit for bit) where the norm is safe
        return a / n
    big = float(np.max(np.abs(a)))
    if big == 0.0:
        raise ValueError(f"{name} must be a non-zero vector")
    a = a / big
    return a / norm(a)


def _check_axial(wall, lengths: tuple) -> None:
    """A round wall's fields checked and normalised in place: ``center`` (within +-1e6 m), ``axis`` (to unit
    length) and ``lengths`` (m, in [1e-9, 1e6]: stored in float32 on the device)."""
    object.__setattr__(wall, "center", tuple(vector("center", wall.center, limit=COORDINATE_LIMIT)))
    object.__setattr__(wall, "axis", tuple(_unit("axis", wall.axis)))
    for name in lengths:
        object.__setattr__(wall, name, real_in(name, getattr(wall, name), *LENGTH_RANGE, low_open=False,
                                               high_open=False, unit="m"))


def _axial(points, origin, axis) -> tuple[np.ndarray, np.ndarray]:
    """Points' (n, 3) heights along ``axis`` from ``origin`` and distances from the axis (m): the host twin
    of ``kernels_walls.axial_coordinates``."""
    rel = np.asarray(points) - np.asarray(origin)
    a = np.asarray(axis)
    z = dot3(rel, a)
    return z, np.linalg.norm(rel - z[:, None] * a, axis=1)


def _round_box(origin, span, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """The box holding a round wall: ``reach`` (m) around the segment from ``origin`` to ``origin + span``."""
    c = np.asarray(origin)
    end = c + span
    return np.minimum(c, end) - reach, np.maximum(c, end) + reach


class WallGeometry(ABC):
    """What every wall geometry provides (see the module docstring)."""

    kind: ClassVar[int]

    @property
    @abstractmethod
    def origin(self) -> np.ndarray:
        """The reference point that moves with the wall, m."""

    @abstractmethod
    def bounds(self, origin) -> tuple[np.ndarray, np.ndarray] | None:
        """The (low, high) corners of the box the wall occupies with its reference point at ``origin``
        (m), or None for an unbounded wall."""

    @abstractmethod
    def distance(self, points: np.ndarray, origin) -> np.ndarray:
        """Signed distance (m) of points (n, 3) from the wall with its reference point at ``origin``,
        negative inside the wall or behind it."""

    @abstractmethod
    def device_row(self) -> tuple[tuple, tuple]:
        """(axis, size): the unit axis (3,) and three sizes (m) of the device wall table's row."""


@dataclass(frozen=True)
class Plane(WallGeometry):
    """An infinite plane through ``point`` (m); bodies are kept on the side ``normal`` points to.

    ``point``: exactly 3 components, each within +-1e6 m; ``normal``: any non-zero 3-vector, scaled to
    unit length (safely for components as large as 1e200 or as small as 1e-200)."""

    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)
    kind: ClassVar[int] = PLANE

    def __post_init__(self):
        object.__setattr__(self, "point", tuple(vector("point", self.point, limit=COORDINATE_LIMIT)))
        object.__setattr__(self, "normal", tuple(_unit("normal", self.normal)))

    @property
    def origin(self) -> np.ndarray:
        return np.asarray(self.point)

    def bounds(self, origin) -> None:
        return None

    def distance(self, points: np.ndarray, origin) -> np.ndarray:
        """Signed distance (m), positive on the side ``normal`` points to."""
        return dot3(np.asarray(points) - np.asarray(origin), self.normal)

    def device_row(self) -> tuple[tuple, tuple]:
        return self.normal, (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Cylinder(WallGeometry):
    """A finite open tube: inside and outside faces and the two annular rims.

    ``center`` is the centre of the bottom rim (m), ``axis`` points from the bottom to the top rim,
    ``radius`` is the inner radius, ``height`` the length along the axis and ``thickness`` the wall
    thickness (all m). In the plane through the axis the wall is the rectangle
    ``[radius, radius + thickness] x [0, height]``; a sphere touches its closest point, which may lie
    on a face, a rim or a rim's edge. ``center`` and ``axis`` are 3-vectors as a :class:`Plane`'s
    ``point`` and ``normal``; ``radius``, ``height`` and ``thickness`` lie in [1e-9, 1e6] m.
    """

    center: tuple = (0.0, 0.0, 0.0)
    radius: float = 0.05
    height: float = 0.18
    thickness: float = 2e-3
    axis: tuple = (0.0, 0.0, 1.0)
    kind: ClassVar[int] = CYLINDER

    def __post_init__(self):
        _check_axial(self, ("radius", "height", "thickness"))

    @property
    def origin(self) -> np.ndarray:
        return np.asarray(self.center)

    def bounds(self, origin) -> tuple[np.ndarray, np.ndarray]:
        """A box holding the tube: the outer radius around the bottom centre, and the top centre."""
        return _round_box(origin, np.asarray(self.axis) * self.height, self.radius + self.thickness)

    def distance(self, points: np.ndarray, origin) -> np.ndarray:
        """Distance (m), negative inside the wall material (host twin of ``kernels_walls.cylinder_distance``)."""
        z, rho = _axial(points, origin, self.axis)
        r_in, r_out = self.radius, self.radius + self.thickness
        d_rho = rho - np.clip(rho, r_in, r_out)
        d_z = z - np.clip(z, 0.0, self.height)
        outside = np.hypot(d_rho, d_z)
        depth = np.minimum.reduce([rho - r_in, r_out - rho, z, self.height - z])
        return np.where(outside > 0.0, outside, -depth)

    def device_row(self) -> tuple[tuple, tuple]:
        return self.axis, (self.radius, self.height, self.thickness)


@dataclass(frozen=True)
class Plate(WallGeometry):
    """A round solid plate (a finite floor): its top face, its rim and its bottom face.

    ``center`` is the centre of the top face (m) and ``axis`` the top face's outward normal. In the
    plane through the axis the plate is the rectangle ``[0, radius] x [-thickness, 0]``; a sphere
    touches its closest point (the top face, the rim's edge, the rim, the bottom). Spheres beyond the
    rim fall past it. ``center`` and ``axis`` are 3-vectors as a :class:`Plane`'s ``point`` and
    ``normal``; ``radius`` and ``thickness`` lie in [1e-9, 1e6] m.
    """

    center: tuple = (0.0, 0.0, 0.0)
    radius: float = 0.15
    thickness: float = 0.01
    axis: tuple = (0.0, 0.0, 1.0)
    kind: ClassVar[int] = PLATE

    def __post_init__(self):
        _check_axial(self, ("radius", "thickness"))

    @property
    def origin(self) -> np.ndarray:
        return np.asarray(self.center)

    def bounds(self, origin) -> tuple[np.ndarray, np.ndarray]:
        """A box holding the plate: its radius around the top centre and the bottom centre."""
        return _round_box(origin, -np.asarray(self.axis) * self.thickness, self.radius)

    def distance(self, points: np.ndarray, origin) -> np.ndarray:
        """Distance (m), negative inside the plate (host twin of ``kernels_walls.plate_distance``)."""
        z, rho = _axial(points, origin, self.axis)
        d_rho = np.maximum(rho - self.radius, 0.0)
        d_z = z - np.clip(z, -self.thickness, 0.0)
        outside = np.hypot(d_rho, d_z)
        depth = np.minimum.reduce([-z, self.radius - rho, z + self.thickness])
        return np.where(outside > 0.0, outside, -depth)

    def device_row(self) -> tuple[tuple, tuple]:
        return self.axis, (self.radius, self.thickness, 0.0)
