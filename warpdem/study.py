"""The reference study's materials, coefficient space, angles and test geometry (SI units).

Highland barley stems in EDEM (the seed study): hollow stems of 5.2 mm outer diameter, 1 mm wall
and 25 mm length as multi-sphere bodies; a steel tube of 100 mm inner diameter and 180 mm height
on a steel floor. :data:`STUDY_SPACE` holds the study's eight coefficients (Table 1/2, in Table 2's
order X1..X8) with their ranges; fixed values are its materials. :class:`ParameterSpace` is the one
implementation of named ranges, their middle, coded levels and range checks: the envs, the
scenarios and the calibration designs and models all use it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import MappingProxyType

import numpy as np

from ._checks import real
from .materials import Interaction, Material
from .packing import layered_rods
from .scene import Scene
from .shapes import hollow_stem
from .timestep import rayleigh_time_step
from .walls import Cylinder, Plane

__all__ = ["BBD_COEFFICIENTS", "MEASURED_ANGLE", "SIMULATED_OPTIMUM_ANGLE", "STEEL", "STEM_DENSITY", "STUDY_OPTIMUM", "stiffest_rayleigh_step",
           "STUDY_SPACE", "ParameterSpace", "settling_bed_scene", "study_scene"]


class ParameterSpace:
    """Named parameters in a fixed order, each with a closed range [low, high] (immutable).

    Values carry each parameter's own unit. Coded levels are x = (X - X0) / dX with X0 the middle
    (low + high) / 2 and dX the half-width (high - low) / 2: -1 at the low end, 0 at the middle,
    +1 at the high end. Arrays hold the parameters along their last axis, in :attr:`names` order.

    Args:
        ranges: name -> (low, high), finite with high > low, in the space's order.
    """

    __slots__ = ("_ranges", "half_width", "high", "low", "middle")

    def __init__(self, ranges: Mapping[str, tuple[float, float]]):
        checked = {}
        for name, bounds in ranges.items():
            try:
                lo, hi = bounds
            except (TypeError, ValueError):
                raise ValueError(f"the range of {name!r} must be a pair (low, high), got {bounds!r}") from None
            lo, hi = real(f"low of {name!r}", lo), real(f"high of {name!r}", hi)
            if not hi > lo:
                raise ValueError(f"the range of {name!r} must have high > low, got ({lo:g}, {hi:g})")
            checked[str(name)] = (lo, hi)
        if not checked:
            raise ValueError("ranges must name at least one parameter")
        low = np.array([b[0] for b in checked.values()])
        high = np.array([b[1] for b in checked.values()])
        arrays = {"low": low, "high": high, "middle": 0.5 * (low + high), "half_width": 0.5 * (high - low)}
        for key, a in arrays.items():
            a.setflags(write=False)
            object.__setattr__(self, key, a)
        object.__setattr__(self, "_ranges", MappingProxyType(checked))

    def __setattr__(self, key, value):
        raise AttributeError(f"a ParameterSpace is immutable: cannot set {key!r}")

    def __repr__(self) -> str:
        return f"ParameterSpace({dict(self._ranges)!r})"

    @property
    def names(self) -> tuple[str, ...]:
        """The parameter names, in order."""
        return tuple(self._ranges)

    @property
    def ranges(self) -> Mapping[str, tuple[float, float]]:
        """name -> (low, high), a read-only view, in order."""
        return self._ranges

    def _require(self, name, where: str | None) -> tuple[float, float]:
        if name not in self._ranges:
            place = f" in {where}" if where else ""
            raise ValueError(f"unknown parameter {name!r}{place}; known: {', '.join(self._ranges)}")
        return self._ranges[name]

    def check(self, name: str, value, label: str | None = None) -> float:
        """``value`` as a float inside the range of ``name``; ValueError naming ``label`` (default the
        name) and the range otherwise, or the known names if ``name`` is not one of them."""
        lo, hi = self._require(name, None)
        label = name if label is None else label
        v = real(label, value)
        if not lo <= v <= hi:
            raise ValueError(f"{label} must lie in [{lo:g}, {hi:g}], got {v:g}")
        return v

    def resolve(self, params: Mapping[str, float] | None = None, where: str | None = None) -> dict[str, float]:
        """Every parameter in order: those in ``params`` checked, the others at their middle.

        ``where`` names the argument in messages (``fixed`` gives "unknown parameter 'x' in fixed"
        and "fixed['x'] must lie in ...").
        """
        full = dict(zip(self._ranges, self.middle.tolist()))
        for name, value in (params or {}).items():
            self._require(name, where)
            full[name] = self.check(name, value, f"{where}[{name!r}]" if where else None)
        return full

    def subset(self, names: Iterable[str], where: str | None = None) -> ParameterSpace:
        """The space of ``names`` (each once, at least one), in this space's order."""
        names = list(names)
        for name in names:
            self._require(name, where)
        if len(set(names)) != len(names) or not names:
            raise ValueError(f"{where or 'names'} must name each parameter at most once and at least one, got {names}")
        return ParameterSpace({n: b for n, b in self._ranges.items() if n in names})

    def _values(self, values, what: str) -> np.ndarray:
        x = np.asarray(values, dtype=np.float64)
        if x.ndim == 0 or x.shape[-1] != len(self._ranges):
            raise ValueError(f"{what} must have {len(self._ranges)} values along the last axis "
                             f"({', '.join(self._ranges)}), got shape {x.shape}")
        return x

    def to_coded(self, natural) -> np.ndarray:
        """Natural values -> coded levels x = (X - X0) / dX."""
        return (self._values(natural, "natural values") - self.middle) / self.half_width

    def to_natural(self, coded) -> np.ndarray:
        """Coded levels -> natural values, exact at -1, 0 and +1."""
        x = self._values(coded, "coded levels")
        return self.low * (1.0 - x) / 2.0 + self.high * (1.0 + x) / 2.0


#: The study's eight coefficients in Table 2's order X1..X8, (low, high) in physical units (the
#: shear modulus in Pa, the others dimensionless), as its Table 1/2 gives them.
STUDY_SPACE = ParameterSpace({
    "stem_poisson": (0.2, 0.5),
    "stem_shear_modulus": (50e6, 90e6),
    "stem_stem_restitution": (0.1, 0.6),
    "stem_stem_static_friction": (0.2, 0.6),
    "stem_stem_rolling_friction": (0.05, 0.15),
    "stem_steel_restitution": (0.4, 0.8),
    "stem_steel_static_friction": (0.3, 0.6),
    "stem_steel_rolling_friction": (0.2, 0.4),
})

#: The angle of repose the study measured in the laboratory, degrees: the calibration's target.
MEASURED_ANGLE = 30.82
#: The mean angle of the study's three verification simulations at its optimum, degrees.
SIMULATED_OPTIMUM_ANGLE = 30.66
#: The study's three significant factors (its Table 4), in the order of its Box-Behnken factors A, B, C (Tables 5-7).
BBD_COEFFICIENTS = ("stem_stem_static_friction", "stem_stem_rolling_friction", "stem_steel_rolling_friction")
#: The study's optimum for :data:`MEASURED_ANGLE`: its three Box-Behnken factors (:data:`BBD_COEFFICIENTS`).
STUDY_OPTIMUM = MappingProxyType(dict(zip(BBD_COEFFICIENTS, (0.27, 0.07, 0.26))))

STEM_DENSITY = 758.0
STEEL = Material(poisson=0.30, shear_modulus=7.9e10, density=7800.0)

TUBE_INNER_RADIUS = 0.05
TUBE_HEIGHT = 0.18


def stiffest_rayleigh_step(radius: float, stiffness_scale: float = 1.0) -> float:
    """The smallest Rayleigh step (s) a stem sphere of ``radius`` (m) has anywhere in :data:`STUDY_SPACE`:
    at its highest shear modulus (times ``stiffness_scale``) and highest Poisson's ratio. A time step
    set from it is the same for every parameter set, so a world's run never depends on the others
    batched with it."""
    poisson = STUDY_SPACE.ranges["stem_poisson"][1]
    shear = STUDY_SPACE.ranges["stem_shear_modulus"][1] * stiffness_scale
    return rayleigh_time_step(Material(poisson=poisson, shear_modulus=shear, density=STEM_DENSITY), radius)


def study_scene(params: Mapping[str, float] | None = None, gravity=(0.0, 0.0, -9.81),
                stiffness_scale: float = 1.0, rolling_arm: str = "body") -> Scene:
    """A scene with the stem and steel materials and the stem-stem and stem-steel interactions.

    ``params`` sets any of :data:`STUDY_SPACE`'s coefficients by name, inside their ranges; the others
    take the middle. ``stiffness_scale`` multiplies the stem's shear modulus (a scaled-down demonstration).
    ``rolling_arm`` is both interactions' rolling-torque lever arm (:class:`~warpdem.Interaction`).
    """
    p = STUDY_SPACE.resolve(params)
    scene = Scene(gravity=gravity)
    scene.add_material("stem", Material(poisson=p["stem_poisson"],
                                        shear_modulus=p["stem_shear_modulus"] * stiffness_scale, density=STEM_DENSITY))
    scene.add_material("steel", STEEL)
    scene.set_interaction("stem", "stem", Interaction(p["stem_stem_restitution"], p["stem_stem_static_friction"],
                                                      p["stem_stem_rolling_friction"], rolling_arm=rolling_arm))
    scene.set_interaction("stem", "steel", Interaction(p["stem_steel_restitution"], p["stem_steel_static_friction"],
                                                       p["stem_steel_rolling_friction"], rolling_arm=rolling_arm))
    return scene


def settling_bed_scene(stems: int, seed: int = 0, params: dict[str, float] | None = None,
                       tube_radius: float = TUBE_INNER_RADIUS, tube_height: float = TUBE_HEIGHT,
                       gap: float = 3e-4) -> Scene:
    """``stems`` study stems laid in layers inside the steel tube, ``gap`` (m) apart and above the floor,
    free to settle."""
    scene = study_scene(params)
    scene.add_wall(Plane(point=(0, 0, 0), normal=(0, 0, 1)), material="steel")
    scene.add_wall(Cylinder(center=(0, 0, 0), radius=tube_radius, height=tube_height), material="steel")
    stem = hollow_stem()
    pos, q = layered_rods(stems, tube_radius, 25e-3, 5.2e-3, gap=gap, z0=gap, seed=seed)
    scene.add_particles(stem, "stem", positions=pos, orientations=q)
    return scene


