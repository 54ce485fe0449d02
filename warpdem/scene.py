"""The host-side description of one world: materials, interactions, walls and particles (SI units)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import ANGULAR_SPEED_LIMIT, COORDINATE_LIMIT, SPEED_LIMIT, finite_array, time_or_never, vector
from .factory import Factory
from .materials import Interaction, Material
from .shapes import MultiSphere
from .walls import WallGeometry
from .timestep import rayleigh_time_step

__all__ = ["ParticleGroup", "Scene", "WallSpec"]


@dataclass(frozen=True)
class WallSpec:
    """A wall in a scene: its geometry, material name and prescribed motion.

    The wall moves with ``velocity`` (m/s) from ``start_time`` to ``stop_time`` (s) and rests otherwise.
    """

    geometry: WallGeometry
    material: str
    velocity: np.ndarray
    start_time: float
    stop_time: float


@dataclass(frozen=True)
class ParticleGroup:
    """Bodies of one template and material: poses and velocities (world frame, SI)."""

    shape: MultiSphere
    material: str
    positions: np.ndarray
    orientations: np.ndarray
    velocities: np.ndarray
    angular_velocities: np.ndarray

    @property
    def count(self) -> int:
        return len(self.positions)


def _quaternions(value, n: int) -> np.ndarray:
    if value is None:
        q = np.zeros((n, 4))
        q[:, 3] = 1.0
        return q
    q = finite_array("orientations", value, (4,))
    if len(q) != n:
        raise ValueError(f"orientations must have one row per position ({n}), got {len(q)}")
    norm = np.linalg.norm(q, axis=1)
    if np.any(np.abs(norm - 1.0) > 1e-3):
        raise ValueError(f"orientations must be unit quaternions (x, y, z, w); norms range {norm.min():g}..{norm.max():g}")
    return q / norm[:, None]


def _vectors(name: str, value, n: int, limit: float, unit: str) -> np.ndarray:
    if value is None:
        return np.zeros((n, 3))
    v = finite_array(name, value, (3,), limit=limit, unit=unit)
    if len(v) == 1 and n > 1:
        v = np.repeat(v, n, axis=0)
    if len(v) != n:
        raise ValueError(f"{name} must have one row per position ({n}) or a single row, got {len(v)}")
    return v


class Scene:
    """One world to simulate.

    Args:
        gravity: gravitational acceleration, m/s^2: exactly 3 finite components.

    Materials are referred to by their names (strings); every method raises ValueError naming the
    argument it refuses.
    """

    def __init__(self, gravity=(0.0, 0.0, -9.81)):
        self.gravity = vector("gravity", gravity)
        self.materials: dict[str, Material] = {}
        self.interactions: dict[tuple[str, str], Interaction] = {}
        self.walls: list[WallSpec] = []
        self.particles: list[ParticleGroup] = []
        self.factories: list[Factory] = []

    # -- materials -------------------------------------------------------------------------------
    def add_material(self, name: str, material: Material) -> None:
        """Register ``material`` under ``name``."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"material name must be a non-empty string, got {name!r}")
        if not isinstance(material, Material):
            raise ValueError(f"material must be a warpdem.Material, got {type(material).__name__}")
        self.materials[name] = material

    def _known(self, name: str, field: str = "material") -> str:
        if not isinstance(name, str):
            raise ValueError(f"{field} must be a material name (a string), got {name!r} of type {type(name).__name__}")
        if name not in self.materials:
            known = ", ".join(sorted(self.materials)) or "none yet"
            raise ValueError(f"{field} {name!r} is not a known material (known: {known})")
        return name

    def set_interaction(self, a: str, b: str, interaction: Interaction) -> None:
        """Set the contact coefficients of materials ``a`` and ``b`` (symmetric)."""
        self._known(a, "material a")
        self._known(b, "material b")
        if not isinstance(interaction, Interaction):
            raise ValueError(f"interaction must be a warpdem.Interaction, got {type(interaction).__name__}")
        self.interactions[tuple(sorted((a, b)))] = interaction

    def interaction(self, a: str, b: str) -> Interaction:
        """The interaction of ``a`` and ``b``; ValueError if it was never set."""
        for field, name in (("material a", a), ("material b", b)):
            if not isinstance(name, str):
                raise ValueError(f"{field} must be a material name (a string), got {name!r}")
        key = tuple(sorted((a, b)))
        if key not in self.interactions:
            raise ValueError(f"interaction between {a!r} and {b!r} is missing: call scene.set_interaction({a!r}, {b!r}, ...)")
        return self.interactions[key]

    # -- walls -----------------------------------------------------------------------------------
    def add_wall(self, geometry, material: str, velocity=(0.0, 0.0, 0.0), start_time: float = 0.0,
                 stop_time: float = math.inf) -> int:
        """Add a wall (a :class:`~warpdem.walls.WallGeometry`: plane, cylinder or plate) moving with ``velocity`` (m/s) between ``start_time`` and
        ``stop_time`` (s); ``start_time=math.inf`` keeps it at rest until
        :meth:`Simulation.set_wall_motion` starts it (``stop_time=math.inf``: it never stops; NaN is
        refused). Returns the wall's index in the scene."""
        if not isinstance(geometry, WallGeometry):
            raise ValueError(f"wall geometry must be a warpdem.WallGeometry (one of {', '.join(c.__name__ for c in WallGeometry.__subclasses__())}), got {type(geometry).__name__}")
        self._known(material)
        v = vector("velocity", velocity, limit=SPEED_LIMIT, unit="m/s")
        t0 = time_or_never("start_time", start_time)
        t1 = time_or_never("stop_time", stop_time)
        if t1 < t0:
            raise ValueError(f"stop_time must be >= start_time ({t0:g}), got {t1:g}")
        self.walls.append(WallSpec(geometry, material, v, t0, t1))
        return len(self.walls) - 1

    # -- particles -------------------------------------------------------------------------------
    def add_particles(self, shape: MultiSphere, material: str, positions, orientations=None, velocities=None,
                      angular_velocities=None) -> range:
        """Add bodies of template ``shape``.

        ``positions`` (n, 3) place the origin of the template's body frame (m); ``orientations``
        (n, 4) are unit quaternions (x, y, z, w), default identity; ``velocities`` (m/s) and
        ``angular_velocities`` (rad/s, world frame) default to zero. Returns the bodies' indices.
        At least one position; each coordinate within +-1e6 m.
        """
        if not isinstance(shape, MultiSphere):
            raise ValueError(f"shape must be a warpdem.MultiSphere, got {type(shape).__name__}")
        self._known(material)
        p = finite_array("positions", positions, (3,), limit=COORDINATE_LIMIT)
        n = len(p)
        if n == 0:
            raise ValueError("positions must hold at least one body, got none")
        group = ParticleGroup(shape, material, p, _quaternions(orientations, n), _vectors("velocities", velocities, n, SPEED_LIMIT, "m/s"),
                              _vectors("angular_velocities", angular_velocities, n, ANGULAR_SPEED_LIMIT, "rad/s"))
        first = self.body_count
        self.particles.append(group)
        return range(first, first + n)

    def add_factory(self, factory: Factory) -> range:
        """Add a factory; its ``count`` bodies are reserved now (indices returned) and created in the run."""
        if not isinstance(factory, Factory):
            raise ValueError(f"factory must be a warpdem.Factory, got {type(factory).__name__}")
        self._known(factory.material, "factory material")
        first = self.body_count
        self.factories.append(factory)
        return range(first, first + factory.count)

    @property
    def body_count(self) -> int:
        return sum(g.count for g in self.particles) + sum(f.count for f in self.factories)

    @property
    def sphere_count(self) -> int:
        return (sum(g.count * g.shape.sphere_count for g in self.particles)
                + sum(f.count * f.shape.sphere_count for f in self.factories))

    def rayleigh_step(self) -> float:
        """The smallest Rayleigh step (s) over the materials of the scene's bodies, its factories' included,
        each at its smallest sphere (:func:`~warpdem.rayleigh_time_step`)."""
        bodies = [(g.material, g.shape) for g in self.particles] + [(f.material, f.shape) for f in self.factories]
        if not bodies:
            raise ValueError("scene has no particles: call scene.add_particles(...) or scene.add_factory(...) first")
        steps = []
        for name in {m for m, _ in bodies}:
            r_min = min(float(shape.radii.min()) for m, shape in bodies if m == name)
            steps.append(rayleigh_time_step(self.materials[name], r_min))
        return min(steps)

    def check(self) -> None:
        """Raise ValueError if the scene cannot be simulated (no bodies, a missing interaction)."""
        if not self.particles and not self.factories:
            raise ValueError("scene has no particles: call scene.add_particles(...) or scene.add_factory(...) first")
        body_materials = sorted({g.material for g in self.particles} | {f.material for f in self.factories})
        for i, a in enumerate(body_materials):
            for b in body_materials[i:]:
                self.interaction(a, b)
            for w in self.walls:
                self.interaction(a, w.material)
