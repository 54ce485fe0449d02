"""The reference study's laboratory formulas for contact coefficients (angles in degrees, lengths in m).

- Eq. (1): static friction from the sliding angle of a stem on a tilted plate, f_s = tan(alpha).
- Eq. (5): rolling friction from the angle at which a stem just rolls, f = r tan(theta), a length
  (m); EDEM's dimensionless coefficient is that length over the rolling radius, i.e. tan(theta).
- Eq. (6)-(7): restitution from a drop onto a 45 deg plate and the horizontal throw distances S1, S2
  measured at two receiving heights H1, H2 below the impact point.
"""

from __future__ import annotations

import math

from warpdem._checks import real_in

__all__ = ["restitution_from_drop", "rebound_velocity", "rolling_friction_from_angle",
           "rolling_friction_length_from_angle", "static_friction_from_angle"]

G = 9.81


def _angle(name, value) -> float:
    return math.radians(real_in(name, value, 0.0, 90.0, low_open=False, high_open=True))


def static_friction_from_angle(alpha_deg: float) -> float:
    """Eq. (1): f_s = tan(alpha), alpha the critical sliding angle in degrees."""
    return math.tan(_angle("alpha_deg", alpha_deg))


def rolling_friction_length_from_angle(theta_deg: float, radius: float) -> float:
    """Eq. (5): f = M / F_N = r tan(theta), m, with r the stem radius (m) and theta the rolling angle."""
    r = real_in("radius", radius, 0.0, math.inf, low_open=True, high_open=True)
    return r * math.tan(_angle("theta_deg", theta_deg))


def rolling_friction_from_angle(theta_deg: float) -> float:
    """EDEM's dimensionless rolling-friction coefficient mu_r = tan(theta), Eq. (5) divided by r.

    With EDEM's standard model a body on an incline holds while tan(theta) < mu_r (the torque
    mu_r F_N r balances G r sin(theta) with F_N = G cos(theta)), as ``tests/test_friction.py`` checks.
    """
    return math.tan(_angle("theta_deg", theta_deg))


def rebound_velocity(s1: float, h1: float, s2: float, h2: float, g: float = G) -> tuple[float, float]:
    """Eq. (7): the horizontal and vertical rebound velocities (m/s) after the impact.

    v_x = sqrt(g S1 S2 (S1 - S2) / (2 (H1 S2 - H2 S1))), v_y = H1 v_x / S1 - g S1 / (2 v_x), from the
    throw distances S1, S2 (m) at drops H1, H2 (m) below the impact point. (The study prints S1 S1 in
    the numerator; the projectile equations H = v_y t + g t^2 / 2, S = v_x t give S1 S2, used here.)
    """
    s1 = real_in("s1", s1, 0.0, math.inf, low_open=True, high_open=True)
    s2 = real_in("s2", s2, 0.0, math.inf, low_open=True, high_open=True)
    h1 = real_in("h1", h1, 0.0, math.inf, low_open=True, high_open=True)
    h2 = real_in("h2", h2, 0.0, math.inf, low_open=True, high_open=True)
    den = 2.0 * (h1 * s2 - h2 * s1)
    num = g * s1 * s2 * (s1 - s2)
    if den == 0.0 or num / den <= 0.0:
        raise ValueError("s1, h1, s2, h2 are inconsistent with a throw (need (S1 - S2) / (H1 S2 - H2 S1) > 0)")
    vx = math.sqrt(num / den)
    vy = h1 * vx / s1 - g * s1 / (2.0 * vx)
    return vx, vy


def restitution_from_drop(drop_height: float, s1: float, h1: float, s2: float, h2: float, g: float = G) -> float:
    """Eq. (6): e = sqrt(v_x^2 + v_y^2) cos(45 deg + beta) / (v0 sin 45 deg), v0 = sqrt(2 g H).

    ``drop_height`` H (m) is the free fall onto the 45 deg plate; the throw distances and heights as in
    :func:`rebound_velocity` (v_y counted downwards). beta is the rebound's angle below the horizontal,
    atan(v_y / v_x): then the numerator is the rebound velocity's component along the plate normal
    and the denominator the impact's. (The study prints atan(v_x / v_y), which gives that component
    with the wrong sign.)
    """
    h = real_in("drop_height", drop_height, 0.0, math.inf, low_open=True, high_open=True)
    vx, vy = rebound_velocity(s1, h1, s2, h2, g)
    v0 = math.sqrt(2.0 * g * h)
    return math.hypot(vx, vy) * math.cos(math.radians(45.0) + math.atan2(vy, vx)) / (v0 * math.sin(math.radians(45.0)))
