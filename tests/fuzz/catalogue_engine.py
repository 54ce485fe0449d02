"""The catalogue's entry points that build a model (:mod:`warpdem`: materials, shapes, walls,
factories, the scene), each argument with its strategy and its specification."""

from __future__ import annotations

import math

import numpy as np

from warpdem._checks import MAX_TIME
from hypothesis import strategies as st

import warpdem as wd

from .fixtures import fixtures
from .outcomes import Arg, Entry, kwargs_call
from .strategies import (ANGULAR_SPEED, COORD, INT32, LENGTH, SPEED, as_array, as_float, as_int, flags, int_ok, ints, is_bool, junk,
                         real_ok, reals, row_arrays, rows_ok, vec_ok, vectors)

__all__ = ["model_entries"]


def _length_arg(*names) -> Arg:
    return Arg(lambda: reals(*LENGTH), lambda v: real_ok(v, *LENGTH), names)


def _material_entries() -> list[Entry]:
    mat = dict(poisson=0.3, shear_modulus=1e7, density=1000.0)
    inter = dict(restitution=0.5, static_friction=0.3, rolling_friction=0.1)
    return [
        Entry("Material", kwargs_call(wd.Material, mat), {
            "poisson": Arg(lambda: reals(-1, 0.5, lo_open=True), lambda v: real_ok(v, -1, 0.5, lo_open=True)),
            "shear_modulus": Arg(lambda: reals(1e-3, 1e15), lambda v: real_ok(v, 1e-3, 1e15)),
            "density": Arg(lambda: reals(1e-3, 1e6), lambda v: real_ok(v, 1e-3, 1e6)),
        }),
        Entry("Interaction", kwargs_call(wd.Interaction, inter), {
            "restitution": Arg(lambda: reals(0, 1, lo_open=True), lambda v: real_ok(v, 0, 1, lo_open=True)),
            "static_friction": Arg(lambda: reals(0, 1e6), lambda v: real_ok(v, 0, 1e6)),
            "rolling_friction": Arg(lambda: reals(0, 1e6), lambda v: real_ok(v, 0, 1e6)),
        }),
        Entry("rayleigh_time_step", kwargs_call(wd.rayleigh_time_step, lambda: dict(material=fixtures().glass,
                                                                                     radius=1e-3)), {
            "material": Arg(lambda: st.one_of(st.just(fixtures().glass), junk),
                            lambda v: isinstance(v, wd.Material)),
            "radius": _length_arg(),
        }),
    ]


def _centers_ok(v):
    a = rows_ok(v, 3, COORD)
    return a is not None and len(a) == 2  # the baseline radii are two


def _radii_ok(v):
    a = as_array(v)
    if a is None:
        return False
    a = np.atleast_1d(a)
    return a.shape == (2,) and bool(np.all(np.isfinite(a))) and bool(np.all((a >= LENGTH[0]) & (a <= LENGTH[1])))


def _stem_ok(kw) -> bool:
    """hollow_stem's specification: lengths in range, wall at most half the diameter, length at least the wall,
    integer counts, at most 100000 spheres."""
    d, t, L = (as_float(kw[k]) for k in ("outer_diameter", "wall_thickness", "length"))
    if None in (d, t, L) or not (LENGTH[0] <= d <= LENGTH[1] and LENGTH[0] <= t <= d / 2 and t <= L <= LENGTH[1]):
        return False
    if not is_bool(kw["stagger"]):
        return False
    n_ring = max(3, math.ceil(2 * math.pi * (d - t) / 2 / t - 1e-9)) if kw["spheres_per_ring"] is None else \
        as_int(kw["spheres_per_ring"])
    n_rings = (1 + math.ceil((L - t) / (1.15 * t) - 1e-9) if L > t else 1) if kw["rings"] is None else \
        as_int(kw["rings"])
    if n_ring is None or n_rings is None or n_ring < 3 or n_rings < 1:
        return False
    return n_ring * n_rings <= 100_000


def _inertia_ok(v) -> bool:
    a = as_array(v)
    if a is None or a.shape != (3, 3) or not np.all(np.isfinite(a)):
        return False
    if not np.allclose(a, a.T, rtol=1e-9, atol=1e-30):
        return False
    return float(np.linalg.eigvalsh(a).min()) > 0


def _shape_entries() -> list[Entry]:
    stem = dict(outer_diameter=5.2e-3, wall_thickness=1e-3, length=25e-3, rings=None, spheres_per_ring=None,
                stagger=True)

    def stem_arg(name, strategy):
        return Arg(strategy, lambda v, name=name: _stem_ok({**stem, name: v}),
                   ("outer_diameter", "wall_thickness", "length", "rings", "spheres_per_ring"))

    def with_mass(arg, value):
        kw = dict(mass=1e-3, center_of_mass=(0, 0, 0), inertia=np.diag([1e-9, 1e-9, 1e-9]))
        kw[arg] = value
        return fixtures().pair.with_mass_properties(**kw)

    spd = st.lists(st.floats(1e-12, 1e3), min_size=3, max_size=3).map(np.diag)
    return [
        Entry("MultiSphere", kwargs_call(wd.MultiSphere, dict(centers=[[0, 0, 0], [1e-3, 0, 0]],
                                                               radii=[1e-3, 1e-3])), {
            "centers": Arg(lambda: st.one_of(row_arrays(3, 1e-2), st.just(np.zeros((0, 3)))), _centers_ok,
                           ("radii",)),
            "radii": Arg(lambda: st.one_of(st.lists(st.floats(1e-9, 1.0), min_size=2, max_size=2),
                                           st.lists(st.floats(), min_size=0, max_size=3), reals(*LENGTH)),
                         _radii_ok),
        }),
        Entry("MultiSphere.mass_properties", lambda arg, v: fixtures().pair.mass_properties(v), {
            "density": Arg(lambda: reals(1e-3, 1e6), lambda v: real_ok(v, 1e-3, 1e6)),
        }),
        Entry("MultiSphere.with_mass_properties", with_mass, {
            "mass": Arg(lambda: reals(0, math.inf, lo_open=True), lambda v: real_ok(v, 0, math.inf, lo_open=True)),
            "center_of_mass": Arg(lambda: vectors(3, 1e-2), lambda v: vec_ok(v, 3, COORD)),
            "inertia": Arg(lambda: st.one_of(spd, spd.map(lambda a: -a), spd.map(lambda a: a + np.triu(a, 1) + 1.0),
                                             spd.map(lambda a: a.astype(complex)), row_arrays(3), junk), _inertia_ok),
        }),
        Entry("hollow_stem", kwargs_call(wd.hollow_stem, stem), {
            "outer_diameter": stem_arg("outer_diameter", lambda: reals(2e-3, 0.5)),
            "wall_thickness": stem_arg("wall_thickness", lambda: reals(1e-4, 2.6e-3)),
            "length": stem_arg("length", lambda: reals(1e-3, 1.0)),
            "rings": stem_arg("rings", lambda: st.one_of(st.none(), ints(1, 100_000, sample_hi=200))),
            "spheres_per_ring": stem_arg("spheres_per_ring", lambda: st.one_of(st.none(),
                                                                                ints(3, 100_000, sample_hi=200))),
            "stagger": Arg(flags, is_bool),
        }),
        Entry("tube_mass_properties", kwargs_call(wd.tube_mass_properties, dict(
            outer_diameter=5.2e-3, wall_thickness=1e-3, length=25e-3, density=758.0)), {
            "outer_diameter": Arg(lambda: reals(2e-3, 1.0), lambda v: real_ok(v, 2e-3, LENGTH[1]),
                                  ("wall_thickness",)),
            "wall_thickness": Arg(lambda: reals(1e-9, 2.6e-3), lambda v: real_ok(v, LENGTH[0], 2.6e-3)),
            "length": _length_arg(),
            "density": Arg(lambda: reals(1e-3, 1e6), lambda v: real_ok(v, 1e-3, 1e6)),
        }),
    ]


def _wall_entries() -> list[Entry]:
    def unit_ok(v):
        return vec_ok(v, 3, nonzero=True)

    def box_ok(name):
        def ok(v):
            lo, hi = ((v, (1, 1, 1)) if name == "lower" else ((0, 0, 0), v))
            return vec_ok(v, 3, COORD) and bool(np.all(np.asarray(as_array(hi)) >= np.asarray(as_array(lo))))
        return ok

    return [
        Entry("Plane", kwargs_call(wd.Plane, dict(point=(0, 0, 0), normal=(0, 0, 1))), {
            "point": Arg(vectors, lambda v: vec_ok(v, 3, COORD)),
            "normal": Arg(vectors, unit_ok),
        }),
        Entry("Cylinder", kwargs_call(wd.Cylinder, dict(center=(0, 0, 0), radius=0.05, height=0.18, thickness=2e-3,
                                                         axis=(0, 0, 1))), {
            "center": Arg(vectors, lambda v: vec_ok(v, 3, COORD)),
            "axis": Arg(vectors, unit_ok),
            "radius": _length_arg(), "height": _length_arg(), "thickness": _length_arg(),
        }),
        Entry("Plate", kwargs_call(wd.Plate, dict(center=(0, 0, 0), radius=0.15, thickness=0.01, axis=(0, 0, 1))), {
            "center": Arg(vectors, lambda v: vec_ok(v, 3, COORD)),
            "axis": Arg(vectors, unit_ok),
            "radius": _length_arg(), "thickness": _length_arg(),
        }),
        Entry("Box", kwargs_call(wd.Box, dict(lower=(0, 0, 0), upper=(1, 1, 1))), {
            "lower": Arg(vectors, box_ok("lower"), ("upper",)),
            "upper": Arg(vectors, box_ok("upper"), ("lower",)),
        }),
        Entry("Disc", kwargs_call(wd.Disc, dict(center=(0, 0, 0), radius=0.01, height=0.0)), {
            "center": Arg(vectors, lambda v: vec_ok(v, 3, COORD)),
            "radius": Arg(lambda: reals(0, 1e6, lo_open=True), lambda v: real_ok(v, 0, 1e6, lo_open=True)),
            "height": Arg(lambda: reals(0, 1e6), lambda v: real_ok(v, 0, 1e6)),
        }),
    ]


def _factory_entries() -> list[Entry]:
    def call(arg, value):
        f = fixtures()
        kw = dict(shape=f.ball, material="glass", region=f.box, rate=100.0, count=3)
        kw[arg] = value
        return wd.Factory(**kw)

    return [Entry("Factory", call, {
        "shape": Arg(lambda: st.one_of(st.just(fixtures().pair), st.just(fixtures().box), junk),
                     lambda v: isinstance(v, wd.MultiSphere)),
        "material": Arg(lambda: st.one_of(st.sampled_from(["glass", "x", ""]), junk),
                        lambda v: isinstance(v, str) and v != ""),
        "region": Arg(lambda: st.one_of(st.just(wd.Disc((0, 0, 0), 0.01)), st.just(fixtures().ball), junk),
                      lambda v: isinstance(v, (wd.Box, wd.Disc))),
        "rate": Arg(lambda: reals(0, math.inf, lo_open=True), lambda v: real_ok(v, 0, math.inf, lo_open=True)),
        "count": Arg(lambda: ints(1, INT32, sample_hi=1000), lambda v: int_ok(v, 1, INT32)),
        "start_time": Arg(lambda: reals(0, math.inf), lambda v: real_ok(v, 0)),
        "velocity": Arg(vectors, lambda v: vec_ok(v, 3, SPEED)),
        "seed": Arg(lambda: ints(0, None), lambda v: int_ok(v, 0)),
        "max_attempts": Arg(lambda: ints(1, 10**6, sample_hi=1000), lambda v: int_ok(v, 1, 10**6)),
    })]


def _scene_entries() -> list[Entry]:
    def scene_call(method, base):
        def call(arg, value):
            s = fixtures().scene(particles=False)
            kw = base() if callable(base) else dict(base)
            kw[arg] = value
            return getattr(s, method)(**kw)
        return call

    known = lambda v: isinstance(v, str) and v in ("glass", "steel")  # noqa: E731
    names = st.one_of(st.sampled_from(["glass", "steel", "sand", "", "GLASS"]), junk)

    def quats_ok(v):
        if v is None:
            return True
        a = rows_ok(v, 4, rows=2)
        return a is not None and bool(np.all(np.abs(np.linalg.norm(a, axis=1) - 1.0) <= 1e-3))

    def vel_ok(limit):
        def ok(v):
            if v is None:
                return True
            a = rows_ok(v, 3, limit)
            return a is not None and len(a) in (1, 2)
        return ok

    unit_q = st.lists(st.lists(st.floats(-1, 1), min_size=4, max_size=4), min_size=1, max_size=3).map(
        lambda r: np.array(r) / np.maximum(np.linalg.norm(np.array(r), axis=1, keepdims=True), 1e-3))

    def wall_time_ok(name):
        def ok(v):
            if not real_ok(v, 0, MAX_TIME, inf_ok=True):
                return False
            start, stop = (float(v), math.inf) if name == "start_time" else (0.0, float(v))
            return stop >= start
        return ok

    times = lambda: st.one_of(reals(0, math.inf), st.just(math.inf))  # noqa: E731
    return [
        Entry("Scene", kwargs_call(wd.Scene, dict(gravity=(0, 0, -9.81))), {"gravity": Arg(vectors, vec_ok)}),
        Entry("Scene.add_material", scene_call("add_material", lambda: dict(name="sand", material=fixtures().glass)), {
            "name": Arg(lambda: names, lambda v: isinstance(v, str) and v != "", ("material name",)),
            "material": Arg(lambda: st.one_of(st.just(fixtures().steel), st.just(fixtures().contact), junk),
                            lambda v: isinstance(v, wd.Material)),
        }),
        Entry("Scene.set_interaction", scene_call("set_interaction", lambda: dict(a="glass", b="steel",
                                                                                 interaction=fixtures().contact)), {
            "a": Arg(lambda: names, known, ("material a",)),
            "b": Arg(lambda: names, known, ("material b",)),
            "interaction": Arg(lambda: st.one_of(st.just(fixtures().contact), st.just(fixtures().glass), junk),
                               lambda v: isinstance(v, wd.Interaction)),
        }),
        Entry("Scene.add_wall", scene_call("add_wall", lambda: dict(geometry=wd.Plane(), material="steel")), {
            "geometry": Arg(lambda: st.one_of(st.just(wd.Cylinder()), st.just(wd.Plate()), st.just(fixtures().box), junk),
                            lambda v: isinstance(v, (wd.Plane, wd.Cylinder, wd.Plate)), ("wall geometry",)),
            "material": Arg(lambda: names, known),
            "velocity": Arg(vectors, lambda v: vec_ok(v, 3, SPEED)),
            "start_time": Arg(times, wall_time_ok("start_time")),
            "stop_time": Arg(times, wall_time_ok("stop_time"), ("start_time",)),
        }),
        Entry("Scene.add_particles", scene_call("add_particles", lambda: dict(
            shape=fixtures().ball, material="glass", positions=[[0, 0, 0.01], [0, 0, 0.02]])), {
            "shape": Arg(lambda: st.one_of(st.just(fixtures().pair), junk), lambda v: isinstance(v, wd.MultiSphere)),
            "material": Arg(lambda: names, known),
            "positions": Arg(lambda: row_arrays(3, 0.1), lambda v: rows_ok(v, 3, COORD) is not None),
            "orientations": Arg(lambda: st.one_of(st.none(), unit_q, row_arrays(4)), quats_ok),
            "velocities": Arg(lambda: st.one_of(st.none(), row_arrays(3)), vel_ok(SPEED)),
            "angular_velocities": Arg(lambda: st.one_of(st.none(), row_arrays(3)), vel_ok(ANGULAR_SPEED)),
        }),
        Entry("Scene.add_factory", scene_call("add_factory", lambda: dict(factory=fixtures().factory())), {
            "factory": Arg(lambda: st.one_of(st.just(fixtures().factory()),
                                             st.just(fixtures().factory(material="sand")), st.just(fixtures().box),
                                             junk),
                           lambda v: isinstance(v, wd.Factory) and v.material in ("glass", "steel"),
                           ("factory material",)),
        }),
    ]


def model_entries() -> list[Entry]:
    """The entry points that build a model, in the table's order."""
    return _material_entries() + _shape_entries() + _wall_entries() + _factory_entries() + _scene_entries()
