"""The reference study's materials, coefficient ranges and test geometry (SI units).

Highland barley stems in EDEM (the seed study): hollow stems of 5.2 mm outer diameter, 1 mm wall
and 25 mm length as multi-sphere bodies; a steel tube of 100 mm inner diameter and 180 mm height
on a steel floor. Coefficient ranges are the study's Table 1/2; fixed values its materials.
"""

from __future__ import annotations

from .materials import Interaction, Material
from .packing import layered_rods
from .scene import Scene
from .shapes import hollow_stem
from .walls import Cylinder, Plane

__all__ = ["PARAMETER_RANGES", "STEEL", "STEM_DENSITY", "middle_parameters", "settling_bed_scene", "study_scene"]

STEM_DENSITY = 758.0
STEEL = Material(poisson=0.30, shear_modulus=7.9e10, density=7800.0)

#: Table 2's order X1..X8, (low, high) in physical units. One deviation: the study's upper Poisson's
#: ratio 0.5 is the incompressible limit, which :class:`~warpdem.Material` refuses (v must lie in
#: (-1, 0.5)), so the range ends at 0.49 (its middle is 0.345 instead of the study's 0.35).
PARAMETER_RANGES = {
    "stem_poisson": (0.2, 0.49),
    "stem_shear_modulus": (50e6, 90e6),
    "stem_stem_restitution": (0.1, 0.6),
    "stem_stem_static_friction": (0.2, 0.6),
    "stem_stem_rolling_friction": (0.05, 0.15),
    "stem_steel_restitution": (0.4, 0.8),
    "stem_steel_static_friction": (0.3, 0.6),
    "stem_steel_rolling_friction": (0.2, 0.4),
}

TUBE_INNER_RADIUS = 0.05
TUBE_HEIGHT = 0.18


def middle_parameters() -> dict[str, float]:
    """Each coefficient at the middle of its range."""
    return {k: 0.5 * (lo + hi) for k, (lo, hi) in PARAMETER_RANGES.items()}


def study_scene(params: dict[str, float] | None = None, gravity=(0.0, 0.0, -9.81),
                stiffness_scale: float = 1.0) -> Scene:
    """A scene with the stem and steel materials and the stem-stem and stem-steel interactions.

    ``params`` overrides any of :data:`PARAMETER_RANGES` by name; the others take the middle.
    ``stiffness_scale`` multiplies the stem's shear modulus (a scaled-down demonstration).
    """
    p = middle_parameters()
    for k, v in (params or {}).items():
        if k not in p:
            raise ValueError(f"unknown parameter {k!r}; known: {', '.join(PARAMETER_RANGES)}")
        p[k] = float(v)
    scene = Scene(gravity=gravity)
    scene.add_material("stem", Material(poisson=p["stem_poisson"],
                                        shear_modulus=p["stem_shear_modulus"] * stiffness_scale, density=STEM_DENSITY))
    scene.add_material("steel", STEEL)
    scene.set_interaction("stem", "stem", Interaction(p["stem_stem_restitution"], p["stem_stem_static_friction"],
                                                      p["stem_stem_rolling_friction"]))
    scene.set_interaction("stem", "steel", Interaction(p["stem_steel_restitution"], p["stem_steel_static_friction"],
                                                       p["stem_steel_rolling_friction"]))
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


