"""Materials, interactions and the effective pair properties of the Hertz-Mindlin law.

All quantities are SI: Pa for moduli, kg/m^3 for density; restitution and friction
coefficients are dimensionless.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ._checks import real_in

#: allowed shear modulus, Pa: far inside float32 (the device stores E* and G*), from foams to diamond
MODULUS_RANGE = (1e-3, 1e15)
#: allowed density, kg/m^3 (with the sizes of ``_checks.LENGTH_RANGE`` every mass and Rayleigh step is finite)
DENSITY_RANGE = (1e-3, 1e6)
#: largest static or rolling friction coefficient (the device stores them in float32)
FRICTION_MAX = 1e6
#: the rolling torque's lever-arm conventions (Interaction.rolling_arm), by their device code 0, 1
ROLLING_ARMS = ("body", "sphere")

__all__ = ["DENSITY_RANGE", "FRICTION_MAX", "ROLLING_ARMS", "Interaction", "MODULUS_RANGE", "Material", "damping_ratio",
           "effective_shear_modulus", "effective_youngs_modulus"]


@dataclass(frozen=True)
class Material:
    """An isotropic elastic material (immutable).

    Args:
        poisson: Poisson's ratio v, in (-1, 0.5]: 0.5 (incompressible) is accepted, as in EDEM, since no
            formula here or in the contact law is singular there; at -1 Young's modulus E = 2 G (1 + v)
            would be 0.
        shear_modulus: shear modulus G in Pa, in [1e-3, 1e15] (:data:`MODULUS_RANGE`).
        density: density in kg/m^3, in [1e-3, 1e6] (:data:`DENSITY_RANGE`).

    Each is a real number (not a bool, string or complex); ValueError names the field otherwise.
    """

    poisson: float
    shear_modulus: float
    density: float

    def __post_init__(self):
        object.__setattr__(self, "poisson", real_in("poisson", self.poisson, -1.0, 0.5, low_open=True, high_open=False))
        object.__setattr__(self, "shear_modulus", real_in("shear_modulus", self.shear_modulus, *MODULUS_RANGE,
                                                          low_open=False, high_open=False, unit="Pa"))
        object.__setattr__(self, "density", real_in("density", self.density, *DENSITY_RANGE, low_open=False,
                                                    high_open=False, unit="kg/m^3"))

    @property
    def youngs_modulus(self) -> float:
        """Young's modulus E = 2 G (1 + v), Pa."""
        return 2.0 * self.shear_modulus * (1.0 + self.poisson)


@dataclass(frozen=True)
class Interaction:
    """Contact coefficients of one pair of materials (immutable, symmetric).

    Args:
        restitution: coefficient of restitution e, in (0, 1].
        static_friction: Coulomb coefficient mu_s, in [0, 1e6].
        rolling_friction: EDEM's dimensionless rolling-friction coefficient mu_r, in [0, 1e6].
        rolling_arm: the lever arm R_i of the rolling torque mu_r F_n R_i: "body" (the distance from the
            contact point to the body's centre of mass, EDEM's wording, the default) or "sphere" (to the
            centre of the contacting sphere, what the formula gives for a single sphere and how
            element-wise implementations apply it to a multi-sphere body). See docs/physics.md.
    """

    restitution: float
    static_friction: float
    rolling_friction: float
    rolling_arm: str = "body"

    def __post_init__(self):
        object.__setattr__(self, "restitution", real_in("restitution", self.restitution, 0.0, 1.0, low_open=True, high_open=False))
        object.__setattr__(
            self,
            "static_friction",
            real_in("static_friction", self.static_friction, 0.0, FRICTION_MAX, low_open=False, high_open=False),
        )
        object.__setattr__(
            self,
            "rolling_friction",
            real_in("rolling_friction", self.rolling_friction, 0.0, FRICTION_MAX, low_open=False, high_open=False),
        )
        if not isinstance(self.rolling_arm, str) or self.rolling_arm not in ROLLING_ARMS:
            raise ValueError(f"rolling_arm must be one of {', '.join(map(repr, ROLLING_ARMS))}, got {self.rolling_arm!r}")


def effective_youngs_modulus(a: Material, b: Material) -> float:
    """E* from 1/E* = (1 - v1^2)/E1 + (1 - v2^2)/E2, Pa."""
    return 1.0 / ((1.0 - a.poisson**2) / a.youngs_modulus + (1.0 - b.poisson**2) / b.youngs_modulus)


def effective_shear_modulus(a: Material, b: Material) -> float:
    """G* from 1/G* = (2 - v1)/G1 + (2 - v2)/G2, Pa."""
    return 1.0 / ((2.0 - a.poisson) / a.shear_modulus + (2.0 - b.poisson) / b.shear_modulus)


def damping_ratio(restitution: float) -> float:
    """beta = ln e / sqrt(ln^2 e + pi^2); 0 for e = 1, negative below."""
    ln_e = math.log(restitution)
    return ln_e / math.sqrt(ln_e * ln_e + math.pi * math.pi)
