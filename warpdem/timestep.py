"""The Rayleigh time step that EDEM's "percentage of Rayleigh" setting refers to."""

from __future__ import annotations

import math

from ._checks import LENGTH_RANGE, real_in
from .materials import Material

__all__ = ["rayleigh_time_step"]


def rayleigh_time_step(material: Material, radius: float) -> float:
    """T_R = pi R sqrt(rho / G) / (0.1631 v + 0.8766), s, for the smallest sphere radius R (m).

    The denominator is positive for every Poisson's ratio a :class:`Material` takes, (-1, 0.5]; with
    R in [1e-9, 1e6] m and the ranges a :class:`Material` takes, T_R is finite and positive.
    """
    if not isinstance(material, Material):
        raise ValueError(f"material must be a warpdem.Material, got {type(material).__name__}")
    radius = real_in("radius", radius, *LENGTH_RANGE, low_open=False, high_open=False, unit="m")
    return math.pi * radius * math.sqrt(material.density / material.shear_modulus) / (0.1631 * material.poisson + 0.8766)
