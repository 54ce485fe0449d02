"""The specification of valid values (predicates, independent of the code under test) and the
Hypothesis strategies that draw values: valid ones, the edges of a range and just beyond them, and a
pool of wrong values (:data:`JUNK`)."""

from __future__ import annotations

import math
import numbers
import os
from typing import Callable

import numpy as np
import warp as wp
from hypothesis import strategies as st

from .fixtures import fixtures

LENGTH = (1e-9, 1e6)  # the engine's range of lengths, m
COORD = 1e6  # the largest coordinate, m
SPEED = 1e6  # the largest velocity component, m/s
ANGULAR_SPEED = 1e9  # the largest angular velocity component, rad/s
INT32 = 2**31 - 1


# -- the specification of valid values -----------------------------------------------------------------

def is_bool(v) -> bool:
    """A Python or NumPy bool."""
    return isinstance(v, (bool, np.bool_))


def is_real_scalar(v) -> bool:
    """An int, float or NumPy integer/floating scalar (or a 0-d array of one); not a bool."""
    if isinstance(v, np.ndarray):
        return v.ndim == 0 and v.dtype.kind in "iuf"
    return isinstance(v, numbers.Real) and not is_bool(v)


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
    return is_bool(v)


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


def items_ok(v, ok: Callable[[list], bool]) -> bool:
    """None, or a list, tuple, range, 1-D array or other iterable (not a string, bytes or mapping) whose
    items (as a list) satisfy ``ok``."""
    if v is None:
        return True
    if isinstance(v, (str, bytes, dict)) or (isinstance(v, np.ndarray) and v.ndim != 1):
        return False
    try:
        items = list(v)
    except TypeError:
        return False
    return ok(items)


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


def device_names() -> set:
    """The Warp device names here ("cpu", "cuda:0", ..., and "cuda" when CUDA is available)."""
    wp.init()
    names = {d.alias for d in wp.get_devices()}
    if wp.is_cuda_available():
        names.add("cuda")
    return names


def device_ok(v) -> bool:
    return v is None or isinstance(v, wp.Device) or (isinstance(v, str) and v in device_names())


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
