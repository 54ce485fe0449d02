"""Input validation shared by the public value objects and entry points.

Every check raises :class:`ValueError` naming the argument and the allowed range, so that bad
input never reaches the device and nothing is clamped, cast or truncated silently:

- a real number is an ``int``, ``float`` or NumPy integer/floating scalar (or a 0-d array of one);
  ``bool``, ``complex``, ``None``, strings and containers are refused, and so is an ``int`` too
  large for a float;
- an integer is an ``int`` or NumPy integer, or a float with an integral value (``2.0``); ``2.5``
  and ``bool`` are refused (never truncated);
- an array holds real numbers only (no booleans, complex values, strings or objects) and has the
  exact shape asked for; a vector is exactly (n,), never the first row of a larger array.

The ranges below are those the engine can represent: sizes and coordinates stay far inside
float32 (the device stores radii, wall sizes and the broadphase positions in float32) and keep
every derived quantity (masses, Rayleigh steps, grid dimensions) finite and non-zero.
"""

from __future__ import annotations

import math
import numbers
import os
import tempfile

import numpy as np

__all__ = ["ANGULAR_SPEED_LIMIT", "COORDINATE_LIMIT", "LENGTH_RANGE", "SPEED_LIMIT", "finite_array", "integer", "name_string", "output_path", "real",
           "MAX_TIME", "real_array", "real_in", "sequence", "time_or_never", "vector", "warp_device"]

#: smallest and largest size (sphere radius, wall size, length), m
LENGTH_RANGE = (1e-9, 1e6)
#: largest magnitude of a coordinate (a point, a position), m
COORDINATE_LIMIT = 1e6
#: largest magnitude of a velocity component (a body's, a wall's, a factory's), m/s
SPEED_LIMIT = 1e6
#: largest magnitude of an angular velocity component, rad/s
ANGULAR_SPEED_LIMIT = 1e9


def _show(value) -> str:
    """``repr(value)``, shortened for messages."""
    try:
        text = repr(value)
    except Exception:  # pragma: no cover - a repr that fails
        text = f"<{type(value).__name__}>"
    return text if len(text) <= 80 else text[:77] + "..."


def _is_bool(value) -> bool:
    return isinstance(value, (bool, np.bool_))


def _scalar(name: str, value, what: str):
    """``value`` as a Python int or float if it is a real scalar, else raise naming ``name``."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        value = value[()]
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be {what}, got {_show(value)} of type {type(value).__name__}")
    if isinstance(value, numbers.Integral):
        return int(value)
    try:
        return float(value)
    except (OverflowError, TypeError, ValueError):
        raise ValueError(f"{name} must be {what}, got {_show(value)}") from None


def boolean(name: str, value) -> bool:
    """Return ``value`` as a bool, or raise naming ``name`` (1, "yes" and the like are refused)."""
    if not _is_bool(value):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def real(name: str, value) -> float:
    """Return ``value`` as a finite float or raise naming ``name``."""
    x = _scalar(name, value, "a real number")
    try:
        x = float(x)
    except OverflowError:
        raise ValueError(f"{name} must be finite, got {_show(value)}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return x


def _interval(low, high, low_open: bool, high_open: bool) -> str:
    lb = "(" if low_open else "["
    rb = ")" if high_open else "]"
    return f"{lb}{low:g}, {high:g}{rb}"


def real_in(name: str, value, low: float, high: float, *, low_open: bool, high_open: bool, unit: str = "") -> float:
    """Return ``value`` as a float inside the interval, else raise with the interval written out."""
    x = real(name, value)
    below = x <= low if low_open else x < low
    above = x >= high if high_open else x > high
    if below or above:
        u = f" {unit}" if unit else ""
        shown = f"{x:g}" if float(f"{x:g}") != low and float(f"{x:g}") != high else repr(x)  # 0.5000001, not 0.5
        raise ValueError(f"{name} must lie in {_interval(low, high, low_open, high_open)}{u}, got {shown}")
    return x


#: s: the longest finite time (math.inf means never; the device's "never" is a larger finite number)
MAX_TIME = 1e200


def time_or_never(name: str, value, low: float = 0.0, *, low_open: bool = False) -> float:
    """A time (s) >= ``low`` (> ``low`` with ``low_open``) and <= :data:`MAX_TIME`, or ``math.inf`` for
    "never"; NaN and -inf are refused."""
    x = _scalar(name, value, "a time in s (a real number, or math.inf for never)")
    if x == math.inf:
        return math.inf
    try:
        return real_in(name, x, low, MAX_TIME, low_open=low_open, high_open=False, unit="s")
    except ValueError as e:  # the range's message, with "never" beside it
        raise ValueError(str(e).replace(" s, got ", " s (or math.inf: never), got ", 1)) from None


def integer(name: str, value, low: int | None = None, high: int | None = None) -> int:
    """Return ``value`` as an int (an integral float such as 2.0 is accepted; 2.5 and bools are
    refused, never truncated), inside ``[low, high]`` where given."""
    x = _scalar(name, value, "an integer")
    if isinstance(x, float):
        if not math.isfinite(x) or not x.is_integer():
            raise ValueError(f"{name} must be an integer, got {_show(value)}")
        x = int(x)
    if (low is not None and x < low) or (high is not None and x > high):
        lo = "(-inf" if low is None else f"[{low}"
        hi = "inf)" if high is None else f"{high}]"
        shown = str(x) if abs(x) < 10**15 else f"{float(x):.3g}" if abs(x) < 10**300 else "a huge integer"
        raise ValueError(f"{name} must lie in {lo}, {hi}, got {shown}")
    return x


def _has_bool(value) -> bool:
    """Whether a (nested) list or tuple holds a bool anywhere."""
    if isinstance(value, (list, tuple)):
        return any(_has_bool(v) for v in value)
    return _is_bool(value)


def real_array(name: str, value, dtype=np.float64) -> np.ndarray:
    """``value`` as an array of real numbers (no finiteness or shape check): booleans, complex
    values, strings, objects and ragged nesting are refused naming ``name``."""
    if value is None or isinstance(value, (str, bytes, dict, set, frozenset)):
        raise ValueError(f"{name} must be an array of real numbers, got {_show(value)}")
    try:
        a = np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be an array of real numbers (a regular nesting of numbers), "
                         f"got {_show(value)}") from None
    kind = a.dtype.kind
    if kind == "b" or (kind in "iu" and isinstance(value, (list, tuple)) and _has_bool(value)):
        raise ValueError(f"{name} must hold real numbers, not booleans, got {_show(value)}")
    if kind == "c":
        raise ValueError(f"{name} must hold real numbers, got complex values {_show(value)}")
    if kind not in "iuf":
        raise ValueError(f"{name} must be an array of real numbers, got {_show(value)} (dtype {a.dtype})")
    return a.astype(dtype, copy=False) if dtype is not None else a


def _limit(name: str, a: np.ndarray, limit: float | None, unit: str = "m") -> None:
    if limit is not None and a.size and float(np.max(np.abs(a))) > limit:
        raise ValueError(f"{name} must have every component in [-{limit:g}, {limit:g}] {unit}, got a component of "
                         f"magnitude {float(np.max(np.abs(a))):g}")


def finite_array(name: str, value, shape_tail: tuple[int, ...], dtype=np.float64, *,
                 limit: float | None = None, unit: str = "m") -> np.ndarray:
    """Return ``value`` as a finite real array whose trailing dimensions are ``shape_tail``.

    A 1-D input of length ``shape_tail[0]`` is promoted to one row. ``limit``: the largest magnitude
    of a component.
    """
    a = real_array(name, value, dtype)
    if shape_tail and a.ndim == len(shape_tail):
        a = a[None, ...]
    if a.ndim != len(shape_tail) + 1 or tuple(a.shape[1:]) != tuple(shape_tail):
        want = "(N, " + ", ".join(str(s) for s in shape_tail) + ")" if shape_tail else "(N,)"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    _limit(name, a, limit, unit)
    return a


def vector(name: str, value, n: int = 3, *, limit: float | None = None, unit: str = "m") -> np.ndarray:
    """Return ``value`` as a finite float64 array of shape exactly (n,) (a (2, 3) array is refused,
    not cut to its first row)."""
    a = real_array(name, value)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite (no NaN or inf), got {_show(value)}")
    _limit(name, a, limit, unit)
    return a


def sequence(name: str, value, what: str = "a sequence") -> list:
    """``value`` (a list, tuple, range, 1-D array or other iterable, but not a string, mapping or scalar)
    as a list."""
    if isinstance(value, (str, bytes, dict)) or (isinstance(value, np.ndarray) and value.ndim != 1):
        raise ValueError(f"{name} must be {what}, got {_show(value)}")
    try:
        return list(value)
    except TypeError:
        raise ValueError(f"{name} must be {what}, got {_show(value)}") from None


def name_string(name: str, value) -> str:
    """A non-empty string (a material name, a parameter name)."""
    if not isinstance(value, str) or not value:
        raise ValueError(f"{name} must be a non-empty string, got {_show(value)}")
    return value


def output_path(name: str, value, *, allow_spawn: bool = False):
    """A path to write (str or os.PathLike): not empty, not a folder, in a folder that exists and takes a
    new file (tried); with ``allow_spawn`` the string "spawn" is accepted as it is. Returns ``value``
    unchanged."""
    if allow_spawn and isinstance(value, str) and value == "spawn":
        return value
    if isinstance(value, bytes) or not isinstance(value, (str, os.PathLike)):
        alternative = ' or "spawn"' if allow_spawn else ""
        raise ValueError(f"{name} must be a file path{alternative}, got {_show(value)}")
    path = os.fspath(value)
    if not path.strip():
        raise ValueError(f"{name} needs a file path, got {path!r}")
    path = os.path.expanduser(path)
    if os.path.isdir(path):
        raise ValueError(f"{name} {value} is a folder, not a file")
    folder = os.path.dirname(os.path.realpath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"{name} {value}: the folder {folder} does not exist")
    _try(lambda: tempfile.NamedTemporaryFile(dir=folder, prefix=".warpdem-check-").close(),
         f"{name} {value}: cannot write in {folder}")
    return value


def _try(make, refusal: str) -> None:
    """Make (and drop) a file or folder with ``make``; ValueError ``refusal`` with the reason if the system
    refuses: tried, not asked (os.access says yes to root, and to /proc)."""
    try:
        make()
    except OSError as e:
        raise ValueError(f"{refusal} ({e.strerror})") from None


def output_folder(name: str, value):
    """A folder to write in (str or os.PathLike): one that exists and is writable, or one that can be
    created (its nearest existing ancestor is a writable folder). Returns ``value`` unchanged."""
    if isinstance(value, bytes) or not isinstance(value, (str, os.PathLike)) or not os.fspath(value):
        raise ValueError(f"{name} must be a folder path, got {_show(value)}")
    path = os.path.abspath(os.fspath(value))
    existing = path
    while not os.path.exists(existing):
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        raise ValueError(f"{name}: {existing!r} is a file, not a folder")
    _try(lambda: tempfile.TemporaryDirectory(dir=existing, prefix=".warpdem-check-").cleanup(),
         f"{name}: cannot create a folder in {existing!r}")
    return value


def warp_device(name: str, value):
    """``value`` (None, a Warp device name such as "cpu", "cuda" or "cuda:0", or a ``warp`` Device) as a
    Warp device; None gives None. ValueError naming ``name`` if Warp has no such device here."""
    if value is None:
        return None
    import warp as wp

    if isinstance(value, wp.Device):
        return value
    if not isinstance(value, str):
        raise ValueError(f"{name} must be a Warp device name such as 'cpu' or 'cuda:0', got {_show(value)}")
    wp.init()
    try:
        return wp.get_device(value)
    except Exception as e:  # warp raises ValueError or RuntimeError for an unknown or absent device
        known = ", ".join(repr(d.alias) for d in wp.get_devices())
        raise ValueError(f"{name} {value!r} is not a Warp device here (available: {known}): {e}") from None
