"""Input validation shared by the public value objects.

Every check raises :class:`ValueError` naming the field and the allowed range, so that bad
input never reaches the device and nothing is clamped silently.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["finite_array", "real", "real_in"]


def real(name: str, value) -> float:
    """Return ``value`` as a finite float or raise naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return x


def real_in(name: str, value, low: float, high: float, *, low_open: bool, high_open: bool) -> float:
    """Return ``value`` as a float inside the interval, else raise with the interval written out."""
    x = real(name, value)
    below = x <= low if low_open else x < low
    above = x >= high if high_open else x > high
    if below or above:
        lb = "(" if low_open else "["
        rb = ")" if high_open else "]"
        raise ValueError(f"{name} must lie in {lb}{low:g}, {high:g}{rb}, got {x:g}")
    return x


def finite_array(name: str, value, shape_tail: tuple[int, ...], dtype=np.float64) -> np.ndarray:
    """Return ``value`` as a finite array whose trailing dimensions are ``shape_tail``.

    A 1-D input of length ``shape_tail[0]`` is promoted to one row.
    """
    try:
        a = np.array(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if shape_tail and a.ndim == len(shape_tail):
        a = a[None, ...]
    if a.ndim != len(shape_tail) + 1 or tuple(a.shape[1:]) != tuple(shape_tail):
        want = "(N, " + ", ".join(str(s) for s in shape_tail) + ")" if shape_tail else "(N,)"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return a
