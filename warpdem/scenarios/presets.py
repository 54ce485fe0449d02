"""Presets of the cylinder-lifting test: the study's protocol and its scaled-down demonstrations."""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import ClassVar

from .._checks import LENGTH_RANGE, SPEED_LIMIT, boolean, integer, real_in, sequence
from ..materials import MODULUS_RANGE, ROLLING_ARMS
from ..factory import MAX_SPHERES
from ..measure import MAX_SECTORS, METHODS
from ..shapes import hollow_stem
from ..simulation import MAX_RAYLEIGH_FRACTION
from ..state import MAX_STEPS
from ..study import STUDY_SPACE, stiffest_rayleigh_step

__all__ = ["CATCH_DEPTH", "PLATE_THICKNESS", "PRESETS", "REPEATABILITY", "Preset", "preset_variant", "resolve_preset"]

#: the fields that are lengths (m, in :data:`~warpdem._checks.LENGTH_RANGE`) and speeds (m/s, at most
#: :data:`~warpdem._checks.SPEED_LIMIT`; ``fill_velocity`` may be 0)
_LENGTHS = ("stem_outer_diameter", "stem_wall_thickness", "stem_length", "tube_radius", "tube_height", "tube_thickness",
            "fill_height", "fill_radius", "fill_slab")
_SPEEDS = ("lift_speed", "rest_speed", "fill_velocity")
#: s: the latest ``Preset.settle_until`` accepted
MAX_SETTLE_UNTIL = 1e4
#: m: the largest ``Preset.floor_radius`` accepted
MAX_FLOOR_RADIUS = 10.0
#: m: the thickness of a finite floor (``Preset.floor_radius``)
PLATE_THICKNESS = 0.01
#: m: how far below the plate's top the catch floor lies, under a finite floor
CATCH_DEPTH = 0.1


@dataclass(frozen=True)
class Preset:
    """Everything that sets the size and length of a cylinder-lifting run (SI units).

    The stem template is ``hollow_stem(stem_outer_diameter, stem_wall_thickness, stem_length,
    rings=stem_rings, spheres_per_ring=stem_spheres_per_ring, stagger=stem_stagger)`` (None: the
    template's defaults, rings gapped by 0.15 sphere diameters and the fewest spheres that close a ring); ``stiffness_scale`` multiplies the stem's shear modulus (1 = as given);
    the factory fills a disc slab above the tube at ``fill_rate`` bodies/s with ``fill_velocity``
    downwards; a phase ends when the mean kinetic energy per stem falls below that of a stem moving
    at ``rest_speed`` (after ``min_phase_time``), or at its time limit (which is reported); with
    ``settle_until`` (s of simulated time from the start of the fill; the study simulated 6 s in all)
    the settle ends at that time instead, whether or not the pile is at rest.
    ``measure_method`` is the measurement a result's ``angle`` is (every method is recorded): the
    one with the smallest replicate SD at the preset's scale in docs/precision.md, the cone fit at the
    paper geometry and the flank fit for the small demonstration piles. ``rolling_arm`` is the
    rolling-torque lever-arm convention of both interactions ("body", EDEM's wording, or "sphere":
    :class:`~warpdem.Interaction`); a preset with another convention is another run.
    ``floor_radius`` (m; None: an infinite steel floor) makes the floor a round steel plate of that
    radius (:class:`~warpdem.Plate`, :data:`PLATE_THICKNESS` thick) with a catch floor
    :data:`CATCH_DEPTH` below its top; stems that leave the plate land there and are left out of
    the measured pile (a result counts them, ``fallen_stems``).
    """

    name: str
    stems: int
    stem_outer_diameter: float
    stem_wall_thickness: float
    stem_length: float
    stem_rings: int | None
    stiffness_scale: float
    tube_radius: float
    tube_height: float
    tube_thickness: float
    lift_speed: float
    fill_height: float
    fill_radius: float
    fill_slab: float
    fill_rate: float
    fill_velocity: float
    rest_speed: float
    min_phase_time: float
    fill_time_limit: float
    lift_time_limit: float
    settle_time_limit: float
    rayleigh_fraction: float
    check_period: float
    frame_rate: float
    measure_sectors: int
    measure_bin_width: float
    measure_min_points: int
    demonstration: str | None
    measure_method: str = "cone"
    rolling_arm: str = "body"
    stem_spheres_per_ring: int | None = None
    stem_stagger: bool = True
    settle_until: float | None = None
    floor_radius: float | None = None

    #: fields added after campaign stores were committed: left out of :meth:`to_dict` (so of every run
    #: key) while at their default, so that the keys of runs stored before them still hold
    _KEY_STABLE: ClassVar[tuple] = ("floor_radius",)

    def __post_init__(self):
        for f in dataclasses.fields(self):  # every number: finite and positive (a speed may be 0)
            v, kind = getattr(self, f.name), str(f.type).replace(" ", "")
            if v is None or kind in ("str", "str|None", "bool") or f.name in ("settle_until", "floor_radius"):  # below
                continue
            if kind.startswith("int"):
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise ValueError(f"{f.name} must be an integer >= 1, got {v!r}")
            elif f.name in _LENGTHS:  # the walls' and the factory's sizes
                real_in(f.name, v, *LENGTH_RANGE, low_open=False, high_open=False, unit="m")
            elif f.name in _SPEEDS:
                real_in(f.name, v, 0.0, SPEED_LIMIT, low_open=f.name != "fill_velocity", high_open=False, unit="m/s")
            else:
                real_in(f.name, v, 0.0, 1e12, low_open=True, high_open=False)
        if not isinstance(self.measure_method, str) or self.measure_method not in METHODS:
            raise ValueError(f"measure_method must be one of {', '.join(METHODS)}, got {self.measure_method!r}")
        if not isinstance(self.rolling_arm, str) or self.rolling_arm not in ROLLING_ARMS:
            raise ValueError(f"rolling_arm must be one of {', '.join(ROLLING_ARMS)}, got {self.rolling_arm!r}")
        if self.settle_until is not None:
            real_in("settle_until", self.settle_until, 0.0, MAX_SETTLE_UNTIL, low_open=True, high_open=False, unit="s")
        if self.floor_radius is not None:  # the tube stands on the plate
            real_in("floor_radius", self.floor_radius, self.tube_radius + self.tube_thickness, MAX_FLOOR_RADIUS,
                    low_open=False, high_open=False, unit="m")
        self._check_run()

    def _check_run(self) -> None:
        """What a run of this preset would refuse later, refused now and named by the preset's field: the
        stem template, the stems it makes, the time step and the steps it gives, the measurement."""
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        if self.demonstration is not None and not isinstance(self.demonstration, str):
            raise ValueError(f"demonstration must be a string or None, got {self.demonstration!r}")
        boolean("stem_stagger", self.stem_stagger)
        try:
            stem = hollow_stem(self.stem_outer_diameter, self.stem_wall_thickness, self.stem_length,
                               rings=self.stem_rings, spheres_per_ring=self.stem_spheres_per_ring, stagger=self.stem_stagger)
        except ValueError as e:  # named by hollow_stem's arguments, which are these fields less their stem_
            fields = r"\b(outer_diameter|wall_thickness|length|rings|spheres_per_ring|stagger)\b"
            raise ValueError("stem template: " + re.sub(fields, r"stem_\1", str(e))) from None
        integer("stems", self.stems, 1, MAX_SPHERES // stem.sphere_count)
        shear = STUDY_SPACE.ranges["stem_shear_modulus"]
        real_in("stiffness_scale", self.stiffness_scale, MODULUS_RANGE[0] / shear[0], MODULUS_RANGE[1] / shear[1],
                low_open=False, high_open=False)
        real_in("rayleigh_fraction", self.rayleigh_fraction, 0.0, MAX_RAYLEIGH_FRACTION, low_open=True, high_open=False)
        dt, total = self.time_step(stem), self.time_limit
        if total / dt > MAX_STEPS:
            raise ValueError(f"the time limits (fill_time_limit + lift_time_limit + settle_time_limit, or settle_until: "
                             f"{total:g} s) at the preset's step of {dt:.3g} s (rayleigh_fraction {self.rayleigh_fraction:g} "
                             f"of the stem's Rayleigh step at stiffness_scale {self.stiffness_scale:g}) would take "
                             f"{total / dt:.3g} steps, more than {MAX_STEPS}")
        real_in("check_period", self.check_period, 0.0, total, low_open=True, high_open=False, unit="s")
        integer("measure_sectors", self.measure_sectors, 1, MAX_SECTORS)
        integer("measure_min_points", self.measure_min_points, 2)  # a line needs two points
        real_in("measure_bin_width", self.measure_bin_width, *LENGTH_RANGE, low_open=False, high_open=False, unit="m")

    def time_step(self, stem) -> float:
        """The run's time step (s) with the preset's template ``stem``: ``rayleigh_fraction`` of the Rayleigh
        step of the stiffest stem the study's ranges allow, so a world's run never depends on its batch."""
        return self.rayleigh_fraction * stiffest_rayleigh_step(float(stem.radii.min()), self.stiffness_scale)

    @property
    def time_limit(self) -> float:
        """The longest a run may last (s of simulated time): the phases' limits, or ``settle_until``."""
        if self.settle_until is not None:
            return max(self.fill_time_limit + self.lift_time_limit, self.settle_until)
        return self.fill_time_limit + self.lift_time_limit + self.settle_time_limit

    def to_dict(self) -> dict:
        d = asdict(self)
        for name in self._KEY_STABLE:
            if d[name] is None:
                del d[name]
        return d


def _parse_field(field: dataclasses.Field, text: str):
    """``text`` read as the value of the preset field ``field`` (by its annotation)."""
    kind = str(field.type).replace(" ", "")
    optional = kind.endswith("|None")
    base = kind[:-len("|None")] if optional else kind
    value = text.strip()
    if optional and value.lower() == "none":
        return None
    if base == "str":
        return value
    if base == "bool":
        flags = {"true": True, "1": True, "yes": True, "on": True, "false": False, "0": False, "no": False,
                 "off": False}
        if value.lower() not in flags:
            raise ValueError(f"{field.name} takes true or false, got {text!r}")
        return flags[value.lower()]
    try:
        return int(value) if base == "int" else float(value)
    except ValueError:
        raise ValueError(f"{field.name} takes {'an integer' if base == 'int' else 'a number'}"
                         f"{' or none' if optional else ''}, got {text!r}") from None


def resolve_preset(preset: str | Preset) -> Preset:
    """``preset`` itself if it is a :class:`Preset`, else the preset of :data:`PRESETS` it names;
    ValueError naming the presets otherwise."""
    if isinstance(preset, Preset):
        return preset
    if not isinstance(preset, str) or preset not in PRESETS:
        raise ValueError(f"preset must be one of {', '.join(PRESETS)} or a Preset, got {preset!r}")
    return PRESETS[preset]


def preset_variant(preset: str | Preset, overrides: Iterable[str]) -> Preset:
    """The preset (a name of :data:`PRESETS` or a :class:`Preset`) with ``overrides`` ("FIELD=VALUE",
    each value read by the field's type: ``stems=250``, ``stem_stagger=false``, ``stem_rings=none``)
    applied and named after them, e.g. ``paper[stiffness_scale=0.1]``. Every check a run of the
    variant would make is made here (:class:`Preset`), each naming its field."""
    overrides = sequence("overrides", overrides, "a list of FIELD=VALUE strings")
    pr = resolve_preset(preset)
    fields = {f.name: f for f in dataclasses.fields(pr) if f.name != "name"}
    changes = {}
    for item in overrides:
        if not isinstance(item, str):
            raise ValueError(f"an override is a FIELD=VALUE string, got {item!r}")
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in fields:
            raise ValueError(f"an override is FIELD=VALUE with FIELD a preset field ({', '.join(fields)}), "
                             f"got {item!r}")
        if key in changes:
            raise ValueError(f"the preset field {key} is overridden twice")
        changes[key] = _parse_field(fields[key], value)
    if not changes:
        return pr
    label = ",".join(f"{k}={v!r}" if isinstance(v, float) else f"{k}={v}" for k, v in changes.items())  # exact
    # a variant of a variant joins its bracket: tiny[stems=10] + rolling_arm=sphere is tiny[stems=10,rolling_arm=sphere],
    # the name (and so the run key) that both overrides at once give
    name = f"{pr.name[:-1]},{label}]" if pr.name.endswith("]") and "[" in pr.name else f"{pr.name}[{label}]"
    try:
        return dataclasses.replace(pr, name=name, **changes)
    except ValueError as e:
        raise ValueError(f"preset {name}: {e}") from None


PRESETS = {
    "paper": Preset(
        name="paper", stems=500, stem_outer_diameter=5.2e-3, stem_wall_thickness=1e-3, stem_length=25e-3,
        stem_rings=None, stiffness_scale=1.0, tube_radius=0.05, tube_height=0.18, tube_thickness=2e-3,
        lift_speed=0.05, fill_height=0.185, fill_radius=0.035, fill_slab=0.08, fill_rate=5000.0, fill_velocity=0.5,
        rest_speed=0.005, min_phase_time=0.2, fill_time_limit=2.5, lift_time_limit=4.0, settle_time_limit=1.5,
        rayleigh_fraction=0.2, check_period=2e-3, frame_rate=30.0,
        measure_sectors=8, measure_bin_width=5.2e-3, measure_min_points=4, demonstration=None,
    ),
    "quick": Preset(
        name="quick", stems=60, stem_outer_diameter=5.2e-3, stem_wall_thickness=2e-3, stem_length=25e-3,
        stem_rings=None, stiffness_scale=0.03, tube_radius=0.025, tube_height=0.06, tube_thickness=2e-3,
        lift_speed=0.1, fill_height=0.063, fill_radius=0.012, fill_slab=0.05, fill_rate=2000.0, fill_velocity=0.2,
        rest_speed=0.01, min_phase_time=0.1, fill_time_limit=1.0, lift_time_limit=1.0, settle_time_limit=0.6,
        rayleigh_fraction=0.2, check_period=2e-3, frame_rate=30.0,
        measure_sectors=8, measure_bin_width=4e-3, measure_min_points=4, measure_method="flank",
        demonstration=("demonstration scale: 60 stems instead of 500; coarse stems of 66 spheres (2 mm spheres, "
                       "6 per ring) instead of 308; stem shear modulus x 0.03; tube 50 mm x 60 mm instead of "
                       "100 mm x 180 mm, lifted at 0.1 m/s instead of 0.05 m/s"),
    ),
    "tiny": Preset(
        name="tiny", stems=40, stem_outer_diameter=5.2e-3, stem_wall_thickness=2e-3, stem_length=10e-3,
        stem_rings=4, stiffness_scale=0.01, tube_radius=0.016, tube_height=0.03, tube_thickness=2e-3,
        lift_speed=0.1, fill_height=0.033, fill_radius=0.009, fill_slab=0.03, fill_rate=2000.0, fill_velocity=0.1,
        rest_speed=0.02, min_phase_time=0.05, fill_time_limit=0.6, lift_time_limit=0.6, settle_time_limit=0.4,
        rayleigh_fraction=0.2, check_period=2e-3, frame_rate=30.0,
        measure_sectors=4, measure_bin_width=3e-3, measure_min_points=3, measure_method="flank",
        demonstration=("test scale: 40 short stems (10 mm, 24 spheres) instead of 500 stems of 308 spheres; stem "
                       "shear modulus x 0.01; tube 32 mm x 30 mm; lifted at 0.1 m/s instead of 0.05 m/s"),
    ),
}

#: each preset's measured repeatability (by its own method, ``Preset.measure_method``) and distance from the paper
#: preset, from the tables of
#: docs/precision.md (what ``warpdem pile`` prints); not part of what determines a run
REPEATABILITY = {
    "paper": ("replicate SD 3.7 deg at the study's optimum and 2.2 deg at its middle by the cone fit (8 seeds "
              "each, H200, 2026-12-20): 36.4 deg at the optimum (95 % CI 33.3-39.5), 45.5 at the middle "
              "(43.6-47.4)"),
    "quick": ("replicate SD 6.5 deg at the study's middle and 5.0 deg at its optimum by the flank fit (16 seeds "
              "each, the preset's fixed time step): 26.0 and 21.5 deg, 17.4 deg below the paper preset at the middle and 13.5 "
              "deg at the optimum by the same fit"),
    "tiny": ("replicate SD 6.3 deg at the study's middle and 5.5 deg at its optimum by the flank fit (16 seeds "
             "each, the preset's fixed time step): 20.8 and 20.2 deg, 22.6 deg below the paper preset at the middle and 14.7 "
             "deg at the optimum by the same fit"),
}
