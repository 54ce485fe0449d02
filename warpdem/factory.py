"""Particle factories: bodies created over time inside a region, never overlapping what exists.

A :class:`Factory` in a scene reserves ``count`` bodies; the simulation creates them from
``start_time`` at ``rate`` bodies per second, each at a uniformly random point of the region with
a uniformly random orientation, retrying a pose that would overlap a sphere or a wall. A body that
cannot be placed waits for the next try; the factory's report says how many it placed and when.
The same seed places the same bodies (for the same existing bodies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._checks import COORDINATE_LIMIT, LENGTH_RANGE, SPEED_LIMIT, integer, name_string, real_in, vector
from ._exact import cos_sin
from .shapes import MultiSphere

__all__ = ["Box", "Disc", "Factory", "FactoryReport", "MAX_ATTEMPTS", "random_quaternions"]

#: most random poses tried per body at each try
MAX_ATTEMPTS = 1_000_000
#: the most spheres a batch can hold: sphere indices are int32 on the device
MAX_SPHERES = 2**31 - 1


@dataclass(frozen=True)
class Box:
    """An axis-aligned box from ``lower`` to ``upper`` corner (m): 3-vectors, components within +-1e6 m."""

    lower: tuple
    upper: tuple

    def __post_init__(self):
        lo = vector("lower", self.lower, limit=COORDINATE_LIMIT)
        hi = vector("upper", self.upper, limit=COORDINATE_LIMIT)
        if np.any(hi < lo):
            raise ValueError(f"upper must be >= lower on every axis, got lower {lo} upper {hi}")
        object.__setattr__(self, "lower", tuple(lo))
        object.__setattr__(self, "upper", tuple(hi))

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.lower, self.upper)

    def sample_many(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` points (n, 3): the same draws and the same bits as ``n`` calls of :meth:`sample`."""
        return rng.uniform(self.lower, self.upper, size=(n, 3))

    def bounds(self):
        return np.array(self.lower), np.array(self.upper)


@dataclass(frozen=True)
class Disc:
    """A horizontal disc of ``radius`` (m) centred at ``center``, or a slab of ``height`` above it
    (``center`` a 3-vector within +-1e6 m; ``radius`` in (0, 1e6] m, ``height`` in [0, 1e6] m)."""

    center: tuple
    radius: float
    height: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "center", tuple(vector("center", self.center, limit=COORDINATE_LIMIT)))
        object.__setattr__(self, "radius", real_in("radius", self.radius, 0.0, LENGTH_RANGE[1], low_open=True,
                                                   high_open=False, unit="m"))
        object.__setattr__(self, "height", real_in("height", self.height, 0.0, LENGTH_RANGE[1], low_open=False,
                                                   high_open=False, unit="m"))

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        r = self.radius * math.sqrt(rng.random())
        a = rng.uniform(0.0, 2.0 * math.pi)
        c = np.array(self.center)
        return c + np.array([r * math.cos(a), r * math.sin(a), self.height * rng.random()])

    def sample_many(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` points (n, 3): the same draws and the same bits as ``n`` calls of :meth:`sample` (each point
        draws its radius, angle and height in that order; ``uniform(0, 2 pi)`` is 0 + 2 pi u; the cosine
        and sine are the math module's, as there, since numpy's may round otherwise)."""
        u = rng.random((n, 3))
        r = self.radius * np.sqrt(u[:, 0])
        a = 0.0 + 2.0 * math.pi * u[:, 1]
        cos = np.array([math.cos(x) for x in a.tolist()])
        sin = np.array([math.sin(x) for x in a.tolist()])
        return np.array(self.center) + np.stack([r * cos, r * sin, self.height * u[:, 2]], axis=1)

    def bounds(self):
        c = np.array(self.center)
        return c - [self.radius, self.radius, 0.0], c + [self.radius, self.radius, self.height]


def random_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` uniformly distributed unit quaternions (x, y, z, w) (Shoemake's method)."""
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1.0 - u1), np.sqrt(u1)
    # sines and cosines by the math module: NumPy's SIMD ones round otherwise on an AVX-512 CPU, so a host's
    # vector units would choose the poses
    cos2, sin2 = cos_sin(2 * np.pi * u2)
    cos3, sin3 = cos_sin(2 * np.pi * u3)
    return np.stack([a * sin2, a * cos2, b * sin3, b * cos3], axis=1)


@dataclass(frozen=True)
class Factory:
    """Create ``count`` bodies of ``shape`` at ``rate`` bodies/s from ``start_time`` (s) in ``region``.

    ``velocity`` (m/s) is every created body's initial velocity; ``max_attempts`` random poses are
    tried per body at each try. ``material`` is a material's name (a string); ``count`` (>= 1, at most
    2^31 - 1 spheres in all), ``seed`` (>= 0, as NumPy's ``default_rng`` needs) and ``max_attempts``
    (1 to 1e6) are integers: 2.5 is refused, not truncated.
    """

    shape: MultiSphere
    material: str
    region: Box | Disc
    rate: float
    count: int
    start_time: float = 0.0
    velocity: tuple = (0.0, 0.0, 0.0)
    seed: int = 0
    max_attempts: int = 200

    def __post_init__(self):
        if not isinstance(self.shape, MultiSphere):
            raise ValueError(f"shape must be a warpdem.MultiSphere, got {type(self.shape).__name__}")
        name_string("material", self.material)
        if not isinstance(self.region, (Box, Disc)):
            raise ValueError(f"region must be a warpdem.Box or warpdem.Disc, got {type(self.region).__name__}")
        object.__setattr__(self, "rate", real_in("rate", self.rate, 0.0, math.inf, low_open=True, high_open=True))
        most = MAX_SPHERES // self.shape.sphere_count
        object.__setattr__(self, "count", integer("count", self.count, 1, most))
        object.__setattr__(self, "start_time", real_in("start_time", self.start_time, 0.0, math.inf, low_open=False,
                                                       high_open=True))
        object.__setattr__(self, "velocity", tuple(vector("velocity", self.velocity, limit=SPEED_LIMIT, unit="m/s")))
        object.__setattr__(self, "max_attempts", integer("max_attempts", self.max_attempts, 1, MAX_ATTEMPTS))
        object.__setattr__(self, "seed", integer("seed", self.seed, 0))

    def due(self, time: float) -> int:
        """How many bodies the schedule asks for by ``time`` (s)."""
        if time < self.start_time:
            return 0
        return min(self.count, int(math.floor((time - self.start_time) * self.rate + 1e-9)) + 1)

    def due_time(self, k: int) -> float:
        """When body ``k`` (0-based) is scheduled, s."""
        return self.start_time + k / self.rate


@dataclass
class FactoryReport:
    """What a factory did: ``placed`` of ``count`` bodies, each one's creation time (s), the failed
    attempts, and whether it fell behind its rate (``behind_since``: the first time it could not place
    a due body, or None)."""

    count: int
    placed: int = 0
    times: list = field(default_factory=list)
    failed_attempts: int = 0
    behind_since: float | None = None

    @property
    def done(self) -> bool:
        return self.placed == self.count

    def summary(self) -> str:
        s = f"placed {self.placed} of {self.count}"
        if self.times:
            s += f" between t = {self.times[0]:.4g} s and {self.times[-1]:.4g} s"
        if self.behind_since is not None:
            s += f"; fell behind its rate from t = {self.behind_since:.4g} s ({self.failed_attempts} rejected poses)"
        return s
