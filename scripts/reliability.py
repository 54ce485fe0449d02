"""Throw randomized bad (and good) inputs at every public entry point and classify what comes back.

    python scripts/reliability.py [--examples 200] [--seed 0] [--only NAME ...] [--time-limit 20]
                                  [--markdown table.md] [--show 3] [--no-isolate]

Tiny mode: ``python scripts/reliability.py --examples 5`` (a few seconds on two CPU cores; the
tests run it so).

Each entry point (a constructor, a method, a function, the Gymnasium envs' constructors and
``step``, the ``warpdem pile`` command line) is called with one argument varied at a time, the
others at a valid baseline. The varied value is drawn by Hypothesis from the argument's
specification (valid values, edges of its range and just beyond them) and from a pool of wrong
values: None, bools, strings, bytes, lists, dicts, complex numbers, NumPy arrays of the wrong shape
or dtype, NaN, +-inf, 0, negatives, 1e-200, 1e200, 10**400, 2.5 where an integer is needed,
vectors of shape (2, 3). An independent *specification* (in this file, not the code under test)
says whether the input is valid; the outcome is classified as

- ``accepted-valid``: a valid input accepted;
- ``refused-clearly``: an invalid input refused with ValueError (or a warpdem error, or, for the
  command line, an exit with a message) that names the argument;
- ``silent``: an invalid input accepted (a silent coercion);
- ``wrong-type``: an exception other than ValueError (TypeError, IndexError, ...);
- ``unnamed``: a ValueError whose message does not name the argument;
- ``refused-valid``: a valid input refused;
- ``hang``: a call that ran past ``--time-limit``;
- ``crash``: the process running the entry point died (each entry point runs in a forked child
  unless ``--no-isolate``).

Calls that would simulate are cut short where they would start: ``scenarios.cylinder_lift``'s
``Simulation``, the envs' ``_run`` and the command line's ``scenarios.cylinder_lift`` are replaced
by stubs, so only the checks made before a run starts are exercised (fast on the CPU). The table
(one row per entry point) goes to stdout and, with ``--markdown``, to a file; the exit code is 1 if
a class other than accepted-valid and refused-clearly is non-empty. ``tests/test_properties.py``
runs the same catalogue as Hypothesis property tests.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import math
import numbers
import os
import signal
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable
from unittest import mock

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import warp as wp  # noqa: E402

wp.config.quiet = True

import warpdem as wd  # noqa: E402
from warpdem.errors import WarpDemError  # noqa: E402

GOOD = ("accepted-valid", "refused-clearly")
BAD = ("silent", "wrong-type", "unnamed", "refused-valid", "hang", "crash", "oracle-error")
CLASSES = GOOD + BAD
LENGTH = (1e-9, 1e6)
COORD = 1e6
INT32 = 2**31 - 1


class Accepted(Exception):
    """Raised by a stub where a valid call would start simulating: the call was accepted."""


class Timeout(BaseException):
    """A call ran past the time limit."""


# -- the specification of valid values -----------------------------------------------------------------

def _is_bool(v) -> bool:
    return isinstance(v, (bool, np.bool_))


def is_real_scalar(v) -> bool:
    """An int, float or NumPy integer/floating scalar (or a 0-d array of one); not a bool."""
    if isinstance(v, np.ndarray):
        return v.ndim == 0 and v.dtype.kind in "iuf"
    return isinstance(v, numbers.Real) and not _is_bool(v)


def as_float(v) -> float | None:
    """``v`` as a finite float, or None if it is not a real number or not finite."""
    if not is_real_scalar(v):
        return None
    try:
        x = float(v)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def as_int(v) -> int | None:
    if not is_real_scalar(v):
        return None
    if isinstance(v, np.ndarray):
        v = v[()]
    if isinstance(v, numbers.Integral):
        return int(v)
    x = as_float(v)
    return int(x) if x is not None and x.is_integer() else None


def _nested_bool(v) -> bool:
    if isinstance(v, (list, tuple)):
        return any(_nested_bool(x) for x in v)
    return _is_bool(v)


def as_array(v) -> np.ndarray | None:
    """``v`` as a float64 array if it is an array of real numbers (no bools, complex, strings, objects)."""
    if v is None or isinstance(v, (str, bytes, dict, set)):
        return None
    try:
        a = np.asarray(v)
    except (TypeError, ValueError, OverflowError):
        return None
    if a.dtype.kind not in "iuf" or _nested_bool(v):
        return None
    return a.astype(np.float64)


def vec_ok(v, n=3, limit=None, nonzero=False) -> bool:
    a = as_array(v)
    if a is None or a.shape != (n,) or not np.all(np.isfinite(a)):
        return False
    if limit is not None and np.any(np.abs(a) > limit):
        return False
    return not nonzero or bool(np.any(a != 0))


def rows_ok(v, cols, limit=None, min_rows=1, rows=None) -> np.ndarray | None:
    """``v`` as (N, cols) (a 1-D (cols,) is one row) if valid, else None."""
    a = as_array(v)
    if a is None:
        return None
    if a.ndim == 1 and a.shape == (cols,):
        a = a[None]
    if a.ndim != 2 or a.shape[1] != cols or len(a) < min_rows or (rows is not None and len(a) != rows):
        return None
    if not np.all(np.isfinite(a)) or (limit is not None and a.size and np.max(np.abs(a)) > limit):
        return None
    return a


def real_ok(v, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, inf_ok=False) -> bool:
    if inf_ok and is_real_scalar(v) and not isinstance(v, numbers.Integral) and float(v) == math.inf:
        return True
    x = as_float(v)
    if x is None:
        return False
    return (x > lo if lo_open else x >= lo) and (x < hi if hi_open else x <= hi)


def int_ok(v, lo=None, hi=None) -> bool:
    x = as_int(v)
    return x is not None and (lo is None or x >= lo) and (hi is None or x <= hi)


# -- value strategies -----------------------------------------------------------------------------------

JUNK = [None, True, False, "abc", "0.5", "", b"1", [], [0.5], (), {}, {"a": 1}, set(), 1 + 2j, np.complex128(1),
        math.nan, math.inf, -math.inf, 0, 0.0, -0.0, -1, -0.5, 1e-200, -1e-200, 1e200, -1e200, 2.5, 10**400,
        -(10**400), np.float32(0.25), np.int64(2), np.bool_(True), np.array(0.5), np.array([1.0, 2.0]),
        np.zeros((2, 3)), np.array([1 + 1j, 0, 0]), np.array([True, False, True]), np.array(["1", "2", "3"]),
        np.array([1, None, 2], dtype=object), (0, 0), (0, 0, 0, 0), [[0, 0, 1], [0, 1, 0]], [[1, 2], [3]],
        (1e200, 0, 0), (1e-200, 0, 0), (1e-200, 1e-200, 1e-200), (math.nan, 0, 0), (0, 0, 0), (0, 0, 1 + 0j),
        ["0", "0", "1"], [True, False, False], object()]
junk = st.sampled_from(JUNK)


def _edges(lo, hi):
    out = []
    for b in (lo, hi):
        if b is not None and math.isfinite(b):
            out += [b, float(np.nextafter(b, -math.inf)), float(np.nextafter(b, math.inf)), b - 1, b + 1, b * 10,
                    b / 10]
    return st.sampled_from(out) if out else st.nothing()


def reals(lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False) -> st.SearchStrategy:
    """Valid floats of the range, its edges, any float, and junk."""
    inside = st.floats(None if lo == -math.inf else lo, None if hi == math.inf else hi, exclude_min=lo_open
                       and lo != -math.inf, exclude_max=hi_open and hi != math.inf, allow_nan=False,
                       allow_infinity=False)
    return st.one_of(inside, _edges(lo, hi), st.floats(), st.integers(-10, 10), junk)


def ints(lo=None, hi=None, sample_hi=None) -> st.SearchStrategy:
    """Valid integers (at most ``sample_hi`` where a large valid one would be slow), edges, non-integers, junk."""
    top = hi if sample_hi is None else sample_hi
    edges = [e for b in (lo,) if b is not None for e in (b - 1, b, float(b), b + 0.5)]
    if hi is not None:
        edges += [hi + 1, float(hi + 1), hi + 0.5] + ([hi] if sample_hi is None else [])

    def fast(x) -> bool:  # not a valid value above sample_hi
        if sample_hi is None or not (isinstance(x, int) or (math.isfinite(x) and float(x).is_integer())):
            return True
        return not (sample_hi < x and (hi is None or x <= hi))

    small = st.integers(lo, top)
    return st.one_of(small, small.filter(lambda x: -2**63 <= x < 2**63).map(np.int64),
                     st.sampled_from(edges) if edges else st.nothing(), st.floats().filter(fast),
                     st.integers(-2**70, 2**70).filter(fast), junk)


def vectors(n=3, scale=1.0) -> st.SearchStrategy:
    """(n,) vectors as lists, tuples and arrays (valid and not), wrong shapes and dtypes, junk."""
    comp = st.one_of(st.floats(-10 * scale, 10 * scale), st.floats(), st.sampled_from([1e200, -1e200, 1e-200, 0.0]))
    good = st.lists(comp, min_size=n, max_size=n)
    return st.one_of(good, good.map(tuple), good.map(np.array), st.lists(comp, min_size=0, max_size=n + 2),
                     st.lists(good, min_size=1, max_size=3).map(np.array), junk)


def row_arrays(cols, scale=1.0, max_rows=4) -> st.SearchStrategy:
    comp = st.one_of(st.floats(-scale, scale), st.floats(), st.sampled_from([1e200, 1e-200, 2e6]))
    row = st.lists(comp, min_size=cols, max_size=cols)
    return st.one_of(st.lists(row, min_size=0, max_size=max_rows).map(lambda r: np.array(r).reshape(-1, cols)),
                     st.lists(row, min_size=1, max_size=max_rows), row, st.lists(comp, min_size=0, max_size=cols + 2),
                     junk)


def flags() -> st.SearchStrategy:
    return st.sampled_from([True, False, np.bool_(False), 0, 1, "yes", "False", None, 2.5])


def choices(values) -> st.SearchStrategy:
    return st.one_of(st.sampled_from(list(values)), st.sampled_from([v.upper() for v in values if isinstance(v, str)]
                                                                     + ["", " ", "none"]), junk)


# -- the catalogue ----------------------------------------------------------------------------------------

@dataclass
class Case:
    """One call: ``arg`` given ``value``, the others at the baseline."""

    entry: str
    arg: str
    value: Any

    def __repr__(self) -> str:
        text = repr(self.value)
        return f"{self.entry}({self.arg}={text if len(text) < 100 else text[:97] + '...'})"


@dataclass
class Arg:
    """An argument: its values (a strategy), whether a value is valid, the names a refusal may give."""

    strategy: Callable[[], st.SearchStrategy]
    valid: Callable[[Any], bool]
    names: tuple = ()


@dataclass
class Entry:
    """An entry point: ``call(arg, value)`` makes the call (raising :class:`Accepted` or returning on
    acceptance); ``args`` specifies each argument varied."""

    name: str
    call: Callable[[str, Any], Any]
    args: dict[str, Arg]
    cli: bool = False

    def cases(self) -> st.SearchStrategy:
        names = sorted(self.args)
        return st.sampled_from(names).flatmap(
            lambda a: self.args[a].strategy().map(lambda v, a=a: Case(self.name, a, v)))

    def names_for(self, arg: str) -> tuple:
        return (arg,) + tuple(self.args[arg].names)


@dataclass
class Outcome:
    case: Case
    cls: str
    detail: str = ""


class _Fixtures:
    """Valid objects the entry points need, made once."""

    def __init__(self):
        self.glass = wd.Material(poisson=0.25, shear_modulus=2.0e7, density=2500.0)
        self.steel = wd.Material(poisson=0.30, shear_modulus=7.9e10, density=7800.0)
        self.contact = wd.Interaction(0.5, 0.3, 0.1)
        self.ball = wd.MultiSphere([[0, 0, 0]], [1e-3])
        self.pair = wd.MultiSphere([[0, 0, 0], [1.5e-3, 0, 0]], [1e-3, 1e-3])
        self.box = wd.Box((-0.01, -0.01, 0.01), (0.01, 0.01, 0.03))
        self.tmp = Path(tempfile.mkdtemp(prefix="warpdem-reliability-"))
        self._sim = None
        rng = np.random.default_rng(0)  # a synthetic cone of spheres for repose_angle
        r = np.sqrt(rng.random(400)) * 0.05
        a = rng.uniform(0, 2 * np.pi, 400)
        z = np.maximum(0.0, (0.05 - r) * math.tan(math.radians(30.0)))
        self.pile = np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)
        self.pile_radii = np.full(400, 1e-3)

    def scene(self, particles=True):
        s = wd.Scene(gravity=(0.0, 0.0, -9.81))
        s.add_material("glass", self.glass)
        s.add_material("steel", self.steel)
        s.set_interaction("glass", "glass", self.contact)
        s.set_interaction("glass", "steel", self.contact)
        s.add_wall(wd.Plane(), material="steel")
        if particles:
            s.add_particles(self.ball, "glass", positions=[[0, 0, 0.01]])
        return s

    def factory(self, **kw):
        base = dict(shape=self.ball, material="glass", region=self.box, rate=100.0, count=3)
        return wd.Factory(**{**base, **kw})

    @property
    def sim(self):
        """A simulation of two worlds (one floor each) on the CPU, shared by the method entry points."""
        if self._sim is None:
            self._sim = wd.Simulation([self.scene(), self.scene()], device="cpu")
        return self._sim


FIX: _Fixtures | None = None


def fixtures() -> _Fixtures:
    global FIX
    if FIX is None:
        FIX = _Fixtures()
    return FIX


def _devices() -> set:
    wp.init()
    names = {d.alias for d in wp.get_devices()}
    if wp.is_cuda_available():
        names.add("cuda")
    return names


def device_ok(v) -> bool:
    return v is None or isinstance(v, wp.Device) or (isinstance(v, str) and v in _devices())


def devices() -> st.SearchStrategy:
    return st.one_of(st.sampled_from([None, "cpu", "cuda", "cuda:0", "cuda:7", "gpu", "CPU", "cpu:0", "", " cpu",
                                      5, 0, b"cpu", ["cpu"]]), junk)


def log_ok(v) -> bool:
    if v is None or (isinstance(v, str) and v == "spawn"):
        return True
    if not isinstance(v, (str, os.PathLike)) or isinstance(v, bytes):
        return False
    p = os.fspath(v)
    if not p or os.path.isdir(p):
        return False
    folder = os.path.dirname(os.path.abspath(p))
    return os.path.isdir(folder) and os.access(folder, os.W_OK)


def logs() -> st.SearchStrategy:
    tmp = fixtures().tmp
    return st.one_of(st.sampled_from([None, "spawn", str(tmp / "run.rrd"), tmp / "run.rrd", str(tmp),
                                      "/no/such/folder/run.rrd", "", "SPAWN", b"run.rrd", 5]), junk)


def _kwargs_call(fn, base: dict | Callable[[], dict]):
    def call(arg, value):
        kw = base() if callable(base) else dict(base)
        kw[arg] = value
        return fn(**kw)
    return call


def _length_arg(*names) -> Arg:
    return Arg(lambda: reals(*LENGTH), lambda v: real_ok(v, *LENGTH), names)


def _material_entries() -> list[Entry]:
    mat = dict(poisson=0.3, shear_modulus=1e7, density=1000.0)
    inter = dict(restitution=0.5, static_friction=0.3, rolling_friction=0.1)
    return [
        Entry("Material", _kwargs_call(wd.Material, mat), {
            "poisson": Arg(lambda: reals(-1, 0.5, lo_open=True), lambda v: real_ok(v, -1, 0.5, lo_open=True)),
            "shear_modulus": Arg(lambda: reals(1e-3, 1e15), lambda v: real_ok(v, 1e-3, 1e15)),
            "density": Arg(lambda: reals(1e-3, 1e6), lambda v: real_ok(v, 1e-3, 1e6)),
        }),
        Entry("Interaction", _kwargs_call(wd.Interaction, inter), {
            "restitution": Arg(lambda: reals(0, 1, lo_open=True), lambda v: real_ok(v, 0, 1, lo_open=True)),
            "static_friction": Arg(lambda: reals(0, 1e6), lambda v: real_ok(v, 0, 1e6)),
            "rolling_friction": Arg(lambda: reals(0, 1e6), lambda v: real_ok(v, 0, 1e6)),
        }),
        Entry("rayleigh_time_step", _kwargs_call(wd.rayleigh_time_step, lambda: dict(material=fixtures().glass,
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
    if not _is_bool(kw["stagger"]):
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
        Entry("MultiSphere", _kwargs_call(wd.MultiSphere, dict(centers=[[0, 0, 0], [1e-3, 0, 0]],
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
        Entry("hollow_stem", _kwargs_call(wd.hollow_stem, stem), {
            "outer_diameter": stem_arg("outer_diameter", lambda: reals(2e-3, 0.5)),
            "wall_thickness": stem_arg("wall_thickness", lambda: reals(1e-4, 2.6e-3)),
            "length": stem_arg("length", lambda: reals(1e-3, 1.0)),
            "rings": stem_arg("rings", lambda: st.one_of(st.none(), ints(1, 100_000, sample_hi=200))),
            "spheres_per_ring": stem_arg("spheres_per_ring", lambda: st.one_of(st.none(),
                                                                                ints(3, 100_000, sample_hi=200))),
            "stagger": Arg(flags, _is_bool),
        }),
        Entry("tube_mass_properties", _kwargs_call(wd.tube_mass_properties, dict(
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
        Entry("Plane", _kwargs_call(wd.Plane, dict(point=(0, 0, 0), normal=(0, 0, 1))), {
            "point": Arg(vectors, lambda v: vec_ok(v, 3, COORD)),
            "normal": Arg(vectors, unit_ok),
        }),
        Entry("Cylinder", _kwargs_call(wd.Cylinder, dict(center=(0, 0, 0), radius=0.05, height=0.18, thickness=2e-3,
                                                         axis=(0, 0, 1))), {
            "center": Arg(vectors, lambda v: vec_ok(v, 3, COORD)),
            "axis": Arg(vectors, unit_ok),
            "radius": _length_arg(), "height": _length_arg(), "thickness": _length_arg(),
        }),
        Entry("Box", _kwargs_call(wd.Box, dict(lower=(0, 0, 0), upper=(1, 1, 1))), {
            "lower": Arg(vectors, box_ok("lower"), ("upper",)),
            "upper": Arg(vectors, box_ok("upper"), ("lower",)),
        }),
        Entry("Disc", _kwargs_call(wd.Disc, dict(center=(0, 0, 0), radius=0.01, height=0.0)), {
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
        "velocity": Arg(vectors, lambda v: vec_ok(v, 3)),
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

    def vel_ok(v):
        if v is None:
            return True
        a = rows_ok(v, 3)
        return a is not None and len(a) in (1, 2)

    unit_q = st.lists(st.lists(st.floats(-1, 1), min_size=4, max_size=4), min_size=1, max_size=3).map(
        lambda r: np.array(r) / np.maximum(np.linalg.norm(np.array(r), axis=1, keepdims=True), 1e-3))

    def wall_time_ok(name):
        def ok(v):
            if not real_ok(v, 0, inf_ok=True):
                return False
            start, stop = (float(v), math.inf) if name == "start_time" else (0.0, float(v))
            return stop >= start
        return ok

    times = lambda: st.one_of(reals(0, math.inf), st.just(math.inf))  # noqa: E731
    return [
        Entry("Scene", _kwargs_call(wd.Scene, dict(gravity=(0, 0, -9.81))), {"gravity": Arg(vectors, vec_ok)}),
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
            "geometry": Arg(lambda: st.one_of(st.just(wd.Cylinder()), st.just(fixtures().box), junk),
                            lambda v: isinstance(v, (wd.Plane, wd.Cylinder)), ("wall geometry",)),
            "material": Arg(lambda: names, known),
            "velocity": Arg(vectors, vec_ok),
            "start_time": Arg(times, wall_time_ok("start_time")),
            "stop_time": Arg(times, wall_time_ok("stop_time"), ("start_time",)),
        }),
        Entry("Scene.add_particles", scene_call("add_particles", lambda: dict(
            shape=fixtures().ball, material="glass", positions=[[0, 0, 0.01], [0, 0, 0.02]])), {
            "shape": Arg(lambda: st.one_of(st.just(fixtures().pair), junk), lambda v: isinstance(v, wd.MultiSphere)),
            "material": Arg(lambda: names, known),
            "positions": Arg(lambda: row_arrays(3, 0.1), lambda v: rows_ok(v, 3, COORD) is not None),
            "orientations": Arg(lambda: st.one_of(st.none(), unit_q, row_arrays(4)), quats_ok),
            "velocities": Arg(lambda: st.one_of(st.none(), row_arrays(3)), vel_ok),
            "angular_velocities": Arg(lambda: st.one_of(st.none(), row_arrays(3)), vel_ok),
        }),
        Entry("Scene.add_factory", scene_call("add_factory", lambda: dict(factory=fixtures().factory())), {
            "factory": Arg(lambda: st.one_of(st.just(fixtures().factory()),
                                             st.just(fixtures().factory(material="sand")), st.just(fixtures().box),
                                             junk),
                           lambda v: isinstance(v, wd.Factory) and v.material in ("glass", "steel"),
                           ("factory material",)),
        }),
    ]


def _simulation_entries() -> list[Entry]:
    def construct(arg, value):
        return wd.Simulation(fixtures().scene(), **{"device": "cpu", arg: value})

    def method(name, base):
        def call(arg, value):
            kw = dict(base)
            kw[arg] = value
            return getattr(fixtures().sim, name)(**kw)
        return call

    worlds = lambda: ints(0, 1)  # noqa: E731  (two worlds)

    def worlds_list_ok(v):
        if v is None:
            return True
        if isinstance(v, (str, bytes, dict)) or (isinstance(v, np.ndarray) and v.ndim != 1):
            return False
        try:
            items = list(v)
        except TypeError:
            return False
        return all(int_ok(w, 0, 1) for w in items)

    time_ok = lambda v: v is None or real_ok(v, 0, inf_ok=True)  # noqa: E731
    times = lambda: st.one_of(st.none(), reals(0, math.inf), st.just(math.inf))  # noqa: E731
    return [
        Entry("Simulation", construct, {
            "device": Arg(devices, device_ok),
            "contact_capacity": Arg(lambda: ints(1, 1024, sample_hi=64), lambda v: int_ok(v, 1, _max_capacity())),
            "skin": Arg(lambda: reals(0, 1000), lambda v: real_ok(v, 0, 1000)),
            "cell_size_factor": Arg(lambda: reals(1, 1000), lambda v: real_ok(v, 1, 1000)),
            "max_speed": Arg(lambda: reals(0, math.inf, lo_open=True), lambda v: real_ok(v, 0, lo_open=True)),
            "overlap_limit": Arg(lambda: reals(0, 1, lo_open=True), lambda v: real_ok(v, 0, 1, lo_open=True)),
            "check_interval": Arg(lambda: ints(1, INT32, sample_hi=1000), lambda v: int_ok(v, 1, INT32)),
            "use_graphs": Arg(flags, _is_bool),
        }),
        Entry("Simulation.step", method("step", {}), {
            "n": Arg(lambda: ints(0, INT32, sample_hi=3), lambda v: int_ok(v, 0, INT32 - fixtures().sim.step_count)),
        }),
        Entry("Simulation.state", method("state", {}), {"world": Arg(worlds, lambda v: int_ok(v, 0, 1))}),
        Entry("Simulation.states", method("states", {}), {
            "worlds": Arg(lambda: st.one_of(st.none(), st.lists(worlds(), max_size=3), st.lists(worlds()).map(tuple),
                                            st.sampled_from([range(2), np.arange(2), "01", 1, 1.0]), junk),
                          worlds_list_ok)}),
        Entry("Simulation.wall_origins", method("wall_origins", {}), {"world": Arg(worlds, lambda v: int_ok(v, 0, 1))}),
        Entry("Simulation.factory_reports", method("factory_reports", {}),
              {"world": Arg(worlds, lambda v: int_ok(v, 0, 1))}),
        Entry("Simulation.set_wall_motion", method("set_wall_motion", dict(world=0, wall=0, start_time=None)), {
            "world": Arg(worlds, lambda v: int_ok(v, 0, 1)),
            "wall": Arg(lambda: ints(0, 0), lambda v: int_ok(v, 0, 0)),
            "start_time": Arg(times, time_ok),
            "stop_time": Arg(times, time_ok),
        }),
    ]


def _max_capacity() -> int:
    from warpdem.state import MAX_CAPACITY
    return MAX_CAPACITY


def _measure_entries() -> list[Entry]:
    METHODS = getattr(wd.measure, "METHODS", ("flank",))  # noqa: N806

    def base():
        f = fixtures()
        return dict(sphere_positions=f.pile, sphere_radii=f.pile_radii)

    span = float(np.max(np.ptp(fixtures().pile[:, :2], axis=0)))

    def flank_ok(v):
        if v is None:
            return True
        if isinstance(v, (str, bytes, dict)) or (isinstance(v, np.ndarray) and v.ndim != 1) \
                or not hasattr(v, "__len__") or len(v) != 2:
            return False
        lo, hi = v
        return real_ok(lo, 0, 1, hi_open=True) and real_ok(hi, 0, 1) and as_float(hi) > as_float(lo)

    def radii_ok(v):
        a = as_array(v)
        if a is None:
            return False
        a = a.reshape(-1)
        return len(a) == 400 and bool(np.all(np.isfinite(a))) and bool(np.all((a >= LENGTH[0]) & (a <= LENGTH[1])))

    def positions_ok(v):
        a = rows_ok(v, 3, COORD)
        return a is not None and len(a) == 400

    pile = fixtures().pile
    top = float(np.max(pile[:, 2] + fixtures().pile_radii))
    return [Entry("measure.repose_angle", _kwargs_call(wd.measure.repose_angle, base), {
        "sphere_positions": Arg(lambda: st.one_of(st.just(pile), st.just(pile[:10]), st.just(pile * 1e200),
                                                  st.just(pile + 2e6), st.just(pile.astype(complex)),
                                                  st.just(np.zeros((0, 3))), row_arrays(3)), positions_ok,
                                ("sphere_radii",)),
        "sphere_radii": Arg(lambda: st.one_of(st.just(np.full(400, 1e-3)), st.just(np.full(400, 1e-200)),
                                              st.just(np.full(400, True)), st.just(np.full(400, -1e-3)),
                                              st.just(np.full(399, 1e-3)), st.just(np.full(400, 2e6)), junk),
                            radii_ok),
        "floor_z": Arg(lambda: st.one_of(reals(-COORD, COORD), st.floats(0.0, 0.05)),
                       lambda v: real_ok(v, -COORD, COORD) and float(v) < top),
        "center": Arg(lambda: st.one_of(st.none(), vectors(2, 0.01)), lambda v: v is None or vec_ok(v, 2, COORD)),
        "sectors": Arg(lambda: ints(1, 3600, sample_hi=64), lambda v: int_ok(v, 1, 3600)),
        "views": Arg(lambda: ints(1, 3600, sample_hi=16), lambda v: int_ok(v, 1, 3600)),
        "min_points": Arg(lambda: ints(2, None, sample_hi=50), lambda v: int_ok(v, 2)),
        "method": Arg(lambda: choices(METHODS), lambda v: isinstance(v, str) and v in METHODS),
        "bin_width": Arg(lambda: st.one_of(st.none(), reals(1e-3, 0.05), st.just(1e-8)),
                         lambda v: v is None or (real_ok(v, *LENGTH) and span / float(v) <= 1e6)),
        "flank": Arg(lambda: st.one_of(st.none(), st.tuples(st.floats(), st.floats()),
                                       st.tuples(st.floats(0, 1), st.floats(0, 1)), st.lists(st.floats(0, 1)), junk),
                     flank_ok, ("flank[0]", "flank[1]")),
    })]


def _study_params(names):
    from warpdem.study import STUDY_SPACE
    keys = st.sampled_from(list(STUDY_SPACE.names) + ["poisson", ""] + ([5] if "int" in names else []))
    vals = st.one_of(st.floats(0.0, 1.0), st.floats(), st.sampled_from([7e7, 1e9, True, "0.3", None, 1 + 0j]))
    return st.dictionaries(keys, vals, max_size=3)


def _params_ok(v) -> bool:
    from warpdem.study import STUDY_SPACE
    if v is None:
        return True
    if not isinstance(v, dict):
        return False
    for k, x in v.items():
        if not isinstance(k, str) or k not in STUDY_SPACE.names:
            return False
        lo, hi = STUDY_SPACE.ranges[k]
        if not real_ok(x, lo, hi):
            return False
    return True


def _scenario_entries() -> list[Entry]:
    from warpdem.scenarios import PRESETS
    module = importlib.import_module("warpdem.scenarios.cylinder_lift")

    def stub(*args, **kwargs):
        raise Accepted()

    def call(fn_name, base):
        def run(arg, value):
            kw = dict(base)
            if arg == "wall_limit":
                kw["checkpoint"] = str(fixtures().tmp / "run.npz")
            kw[arg] = value
            with mock.patch.object(module, "Simulation", stub):
                return getattr(module, fn_name)(**kw)
        return run

    keys_named = ("params", "unknown parameter")
    positive_time = lambda v: real_ok(v, 0, lo_open=True, inf_ok=True)  # noqa: E731
    common = {
        "preset": Arg(lambda: choices(PRESETS), lambda v: isinstance(v, str) and v in PRESETS),
        "device": Arg(devices, device_ok),
        "log": Arg(logs, log_ok),
        "progress": Arg(flags, _is_bool),
        "checkpoint_interval": Arg(lambda: st.one_of(reals(0, math.inf, lo_open=True), st.just(math.inf)),
                                   positive_time),
        "wall_limit": Arg(lambda: st.one_of(st.none(), reals(0, math.inf, lo_open=True), st.just(math.inf)),
                          lambda v: v is None or positive_time(v)),
    }

    single = dict(common, params=Arg(lambda: st.one_of(st.none(), _study_params(()), junk), _params_ok,
                                     keys_named + tuple(STUDY_NAMES)),
                  seed=Arg(lambda: ints(0, None), lambda v: int_ok(v, 0)))

    def seeds_ok(v):
        if isinstance(v, np.ndarray) and v.ndim != 1:
            return False
        if isinstance(v, (list, tuple, np.ndarray)):
            return len(v) == 2 and all(int_ok(s, 0) for s in v)
        return int_ok(v, 0)

    def plist_ok(v):
        return isinstance(v, (list, tuple)) and len(v) >= 1 and all(_params_ok(p) for p in v)

    batch = {
        "params_list": Arg(lambda: st.one_of(st.lists(st.one_of(st.none(), _study_params(("int",))), max_size=3),
                                             junk), plist_ok, keys_named + tuple(STUDY_NAMES)),
        "seeds": Arg(lambda: st.one_of(ints(0, None), st.lists(ints(0, None), max_size=3)), seeds_ok),
        "log_world": Arg(lambda: ints(0, 1), lambda v: int_ok(v, 0, 1)),
    }
    return [
        Entry("scenarios.cylinder_lift", call("cylinder_lift", dict(params=None, preset="tiny", device="cpu",
                                                                    progress=False)), single),
        Entry("scenarios.cylinder_lift_batch", call("cylinder_lift_batch", dict(params_list=[None, None], preset="tiny",
                                                                                device="cpu", progress=False)),
              batch),
    ]


def _fake_results(params, seeds):
    return [SimpleNamespace(angle=30.0, spread=1.0, sector_angles=[30.0, 30.0], pile_height=0.01, pile_radius=0.02,
                            simulated_time=1.0, wall_time=0.0, excluded_sectors={}) for _ in params]


def _env_entries() -> list[Entry]:
    import gymnasium as gym

    import envs
    from envs import CylinderLiftVectorEnv
    from warpdem.scenarios import PRESETS
    from warpdem.study import STUDY_SPACE

    def make(arg, value):
        kw = dict(preset="tiny", device="cpu")
        if arg == "fixed":
            kw["params"] = [ACTION_NAME]
        kw[arg] = value
        with warnings_off():
            return gym.make(envs.ENV_ID, **kw)

    def make_vec(arg, value):
        kw = dict(num_envs=2, preset="tiny", device="cpu")
        kw[arg] = value
        return CylinderLiftVectorEnv(**kw)

    def params_ok(v):
        if v is None:
            return True
        if isinstance(v, (str, bytes, dict)) or (isinstance(v, np.ndarray) and v.ndim != 1):
            return False
        try:
            items = list(v)
        except TypeError:
            return False
        return (len(items) >= 1 and all(isinstance(n, str) and n in STUDY_SPACE.names for n in items)
                and len(set(items)) == len(items))

    low, high = STUDY_SPACE.low, STUDY_SPACE.high

    def action_ok(rows):
        def ok(v):
            a = as_array(v)
            if a is None:
                return False
            if rows == 1 and a.shape == (8,):
                a = a[None]
            return a.shape == (rows, 8) and bool(np.all(np.isfinite(a) & (a >= low) & (a <= high)))
        return ok

    def actions(rows):
        inside = st.lists(st.floats(0, 1), min_size=8, max_size=8).map(lambda u: low + np.array(u) * (high - low))
        beyond = st.lists(st.floats(-0.5, 1.5), min_size=8, max_size=8).map(lambda u: low + np.array(u) * (high - low))
        shaped = st.one_of(inside, beyond)
        one = st.one_of(shaped, shaped.map(list), shaped.map(lambda a: a.astype(complex)),
                        shaped.map(lambda a: a + 1j), shaped.map(lambda a: a.astype(str)), shaped.map(lambda a: a[:7]),
                        shaped.map(lambda a: a > 0))
        return st.one_of(one, st.lists(shaped, min_size=rows, max_size=rows).map(np.array),
                         st.lists(shaped, min_size=1, max_size=3).map(np.array), junk)

    def step_single(arg, value):
        with warnings_off():
            env = gym.make(envs.ENV_ID, preset="tiny", device="cpu")
        env.unwrapped._vec._run = _fake_results
        env.reset(seed=0)
        with warnings_off():
            return env.step(value)

    def step_vec(arg, value):
        env = CylinderLiftVectorEnv(2, preset="tiny", device="cpu")
        env._run = _fake_results
        env.reset(seed=0)
        return env.step(value)

    fixed_ok = lambda v: v is None or (isinstance(v, dict) and _params_ok(v) and ACTION_NAME not in v)  # noqa: E731
    named = ("unknown parameter",)
    return [
        Entry("env CylinderLift-v0 (gym.make)", make, {
            "preset": Arg(lambda: choices(PRESETS), lambda v: isinstance(v, str) and v in PRESETS),
            "device": Arg(devices, device_ok),
            "params": Arg(lambda: st.one_of(st.none(), st.lists(st.sampled_from(list(STUDY_SPACE.names) + ["friction"]),
                                                                max_size=3), junk), params_ok, named),
            "fixed": Arg(lambda: st.one_of(st.none(), _study_params(()), junk), fixed_ok, named + STUDY_NAMES),
            "target_angle": Arg(lambda: reals(0, 90), lambda v: real_ok(v, 0, 90)),
            "log": Arg(logs, log_ok),
            "render_mode": Arg(lambda: st.sampled_from([None, "human", "rgb_array", ""]), lambda v: v is None),
        }),
        Entry("env CylinderLiftVectorEnv", make_vec, {
            "render_mode": Arg(lambda: st.one_of(st.sampled_from([None, "human", ""]), junk), lambda v: v is None),
            "num_envs": Arg(lambda: ints(1, 1 << 20, sample_hi=64), lambda v: int_ok(v, 1, 1 << 20)),
            "target_angle": Arg(lambda: reals(0, 90), lambda v: real_ok(v, 0, 90)),
        }),
        Entry("env.step (single)", step_single, {"action": Arg(lambda: actions(1), action_ok(1))}),
        Entry("env.step (vector, 2 envs)", step_vec, {"actions": Arg(lambda: actions(2), action_ok(2), ("action",))}),
    ]


@contextlib.contextmanager
def warnings_off():
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _cli_entries() -> list[Entry]:
    from warpdem import cli
    from warpdem.scenarios import PRESETS
    from warpdem.study import STUDY_SPACE

    def stub(*args, **kwargs):
        raise Accepted()

    def run(arg, value):
        argv = ["pile", "--preset", "tiny", "--quiet"] + list(value)
        cwd = os.getcwd()
        os.chdir(fixtures().tmp)
        try:
            with mock.patch("warpdem.scenarios.cylinder_lift", stub):
                return cli.main(argv)
        finally:
            os.chdir(cwd)

    def numbers_text():
        return st.one_of(st.floats().map(repr), st.integers(-3, 10**6).map(str), st.floats(0, 1).map(str),
                         st.sampled_from(["2.5", "-1", "", "abc", "1e3", " 7 ", "+3", "0x1f", "nan", "inf", "-inf",
                                          "1e999", "99999999999999999999999", "0.3 ", "1_0", "\u0661"]))

    def seed_ok(argv):
        text = argv[0].partition("=")[2]
        try:
            return int(text) >= 0
        except ValueError:
            return False

    def set_ok(argv):
        seen = set()
        for item in argv:
            name, sep, value = item.partition("=")[2].partition("=")
            name = name.strip()
            if not sep or name in seen or name not in STUDY_SPACE.names:
                return False
            seen.add(name)
            try:
                x = float(value)
            except ValueError:
                return False
            lo, hi = STUDY_SPACE.ranges[name]
            if not (math.isfinite(x) and lo <= x <= hi):
                return False
        return True

    set_items = st.builds(lambda n, sep, v: f"--set={n}{sep}{v}",
                          st.sampled_from(list(STUDY_SPACE.names) + ["stem_friction", "", " stem_poisson"]),
                          st.sampled_from(["=", "=", ":", ""]), numbers_text())
    devices_text = st.sampled_from(["cpu", "cuda", "cuda:0", "cuda:7", "gpu", "CPU", "", " cpu", "0"])
    return [Entry("cli: warpdem pile", run, {
        "--seed": Arg(lambda: numbers_text().map(lambda t: [f"--seed={t}"]), seed_ok),
        "--set": Arg(lambda: st.lists(set_items, min_size=1, max_size=2), set_ok, ("unknown parameter",)
                     + tuple(STUDY_SPACE.names)),
        "--preset": Arg(lambda: st.one_of(st.sampled_from(list(PRESETS)), st.text(max_size=5)).map(
            lambda t: [f"--preset={t}"]), lambda v: v[0].partition("=")[2] in PRESETS),
        "--device": Arg(lambda: devices_text.map(lambda t: [f"--device={t}"]),
                        lambda v: v[0].partition("=")[2] in _devices()),
    }, cli=True)]


STUDY_NAMES: tuple = ()
ACTION_NAME = "stem_stem_static_friction"  # the env's action when ``fixed`` is varied


def catalogue() -> list[Entry]:
    """Every entry point with its arguments' specifications."""
    global STUDY_NAMES
    from warpdem.study import STUDY_SPACE
    STUDY_NAMES = tuple(STUDY_SPACE.names)
    return (_material_entries() + _shape_entries() + _wall_entries() + _factory_entries() + _scene_entries()
            + _simulation_entries() + _measure_entries() + _scenario_entries() + _env_entries() + _cli_entries())


# -- running and classifying -----------------------------------------------------------------------------

@contextlib.contextmanager
def time_limit(seconds: float):
    """Raise :class:`Timeout` in the main thread after ``seconds`` (SIGALRM; no-op elsewhere)."""
    if seconds is None or not hasattr(signal, "setitimer"):
        yield
        return

    def alarm(signum, frame):
        raise Timeout()

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _named(message: str, names) -> bool:
    return any(n and n in message for n in names)


def run_case(entry: Entry, case: Case, seconds: float | None = 20.0) -> Outcome:
    """Make the call of ``case`` and classify what came back."""
    try:
        valid = bool(entry.args[case.arg].valid(case.value))
    except Exception as e:  # noqa: BLE001 - a flaw of this file's specification, reported as such
        return Outcome(case, "oracle-error", f"{type(e).__name__}: {e}")
    names = entry.names_for(case.arg)
    err = io.StringIO()
    try:
        with time_limit(seconds), contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err), \
                warnings_off():
            entry.call(case.arg, case.value)
    except Timeout:
        return Outcome(case, "hang", f"ran past {seconds} s")
    except Accepted:
        pass
    except SystemExit as e:
        code = e.code
        if code in (0, None):
            pass
        else:
            message = code if isinstance(code, str) else err.getvalue()
            if valid:
                return Outcome(case, "refused-valid", message.strip()[-300:])
            return Outcome(case, "refused-clearly" if _named(message, names) else "unnamed", message.strip()[-300:])
    except (ValueError, WarpDemError) as e:
        if valid:
            return Outcome(case, "refused-valid", f"{type(e).__name__}: {e}")
        return Outcome(case, "refused-clearly" if _named(str(e), names) else "unnamed", f"{type(e).__name__}: {e}")
    except Exception as e:  # noqa: BLE001 - classifying is the point
        return Outcome(case, "wrong-type", f"{type(e).__name__}: {e}")
    return Outcome(case, "accepted-valid" if valid else "silent")


def explore(entry: Entry, examples: int, seed: int = 0, seconds: float | None = 20.0, report=None) -> list[Outcome]:
    """``examples`` Hypothesis-drawn cases of ``entry``, each run and classified (nothing is asserted)."""
    outcomes: list[Outcome] = []

    @hypothesis_seed(seed)
    @settings(max_examples=examples, database=None, deadline=None, phases=[Phase.explicit, Phase.generate],
              suppress_health_check=list(HealthCheck), derandomize=False)
    @given(entry.cases())
    def run(case):
        out = run_case(entry, case, seconds)
        outcomes.append(out)
        if report is not None:
            report(out)

    run()
    return outcomes


def _explore_isolated(entry: Entry, examples: int, seed: int, seconds: float) -> list[tuple[str, str, str]]:
    """:func:`explore` in a forked child; a child that dies is one ``crash`` (one ``hang`` if it stops answering)."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        os.close(read)
        out = os.fdopen(write, "w")
        code = 0
        try:
            explore(entry, examples, seed, seconds, report=lambda o: (out.write(json.dumps(
                [o.cls, repr(o.case), o.detail[:300]]) + "\n"), out.flush()))
        except BaseException as e:  # noqa: BLE001
            out.write(json.dumps(["crash", entry.name, f"harness: {type(e).__name__}: {e}"]) + "\n")
            code = 1
        out.flush()
        os._exit(code)
    os.close(write)
    records, buf = [], b""
    deadline = time.monotonic() + max(60.0, examples * (seconds or 20.0))
    import select
    while True:
        ready, _, _ = select.select([read], [], [], 1.0)
        if ready:
            chunk = os.read(read, 65536)
            if not chunk:
                break
            buf += chunk
        elif time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            records.append(["hang", entry.name, "the child stopped answering"])
            break
    os.close(read)
    _, status = os.waitpid(pid, 0)
    records += [json.loads(line) for line in buf.decode().splitlines() if line.strip()]
    if os.WIFSIGNALED(status):
        records.append(["crash", entry.name, f"killed by signal {os.WTERMSIG(status)}"])
    return [tuple(r) for r in records]


@dataclass
class Row:
    name: str
    counts: Counter = field(default_factory=Counter)
    examples: dict = field(default_factory=dict)


def run_all(entries, examples, seed, seconds, isolate, show=3) -> list[Row]:
    rows = []
    for entry in entries:
        row = Row(entry.name)
        if isolate:
            records = _explore_isolated(entry, examples, seed, seconds)
        else:
            records = [(o.cls, repr(o.case), o.detail) for o in explore(entry, examples, seed, seconds)]
        for cls, case, detail in records:
            row.counts[cls] += 1
            if cls in BAD:
                row.examples.setdefault(cls, [])
                if len(row.examples[cls]) < show:
                    row.examples[cls].append(f"{case} -> {detail}")
        rows.append(row)
    return rows


def table(rows: list[Row]) -> str:
    head = ["entry point", "tried", "accepted-valid", "refused-clearly", "silent", "wrong-type", "unnamed",
            "refused-valid", "hangs", "crashes", "oracle errors"]
    keys = ["accepted-valid", "refused-clearly", "silent", "wrong-type", "unnamed", "refused-valid", "hang", "crash",
            "oracle-error"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    total = Counter()
    for r in rows:
        total.update(r.counts)
        lines.append(f"| {r.name} | {sum(r.counts.values())} | " + " | ".join(str(r.counts[k]) for k in keys) + " |")
    lines.append(f"| **all** | **{sum(total.values())}** | " + " | ".join(f"**{total[k]}**" for k in keys) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=200, help="cases per entry point (tiny mode: 5)")
    ap.add_argument("--seed", type=int, default=0, help="Hypothesis seed (the same seed draws the same cases)")
    ap.add_argument("--only", nargs="*", default=None, help="entry points whose name contains one of these")
    ap.add_argument("--time-limit", type=float, default=20.0, help="seconds one call may take before it is a hang")
    ap.add_argument("--markdown", default=None, help="also write the table to this file")
    ap.add_argument("--show", type=int, default=3, help="examples of each bad class to print per entry point")
    ap.add_argument("--no-isolate", action="store_true", help="run in this process (a crash then ends the run)")
    args = ap.parse_args(argv)
    entries = catalogue()
    if args.only:
        entries = [e for e in entries if any(o in e.name for o in args.only)]
    isolate = not args.no_isolate and hasattr(os, "fork")
    wp.init()  # once, before any child is forked
    fixtures()
    t0 = time.perf_counter()
    rows = run_all(entries, args.examples, args.seed, args.time_limit, isolate, args.show)
    wall = time.perf_counter() - t0
    text = table(rows)
    print(text)
    total = Counter()
    for r in rows:
        total.update(r.counts)
    print(f"\n{sum(total.values())} calls at {len(rows)} entry points in {wall:.1f} s "
          f"(--examples {args.examples} --seed {args.seed}; warpdem {wd.__version__}, warp {wp.config.version}, "
          f"{'isolated' if isolate else 'in process'})")
    bad = {k: total[k] for k in BAD if total[k]}
    for r in rows:
        for cls, ex in r.examples.items():
            for line in ex:
                print(f"  {cls}: {line}")
    if args.markdown:
        Path(args.markdown).write_text(text + "\n")
    print("every class closed" if not bad else f"open: {bad}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
