"""The study's laboratory formulas against forward models of the experiments."""

import math

import pytest

from calibration import lab


def test_static_and_rolling_friction_from_angles():
    assert lab.static_friction_from_angle(math.degrees(math.atan(0.27))) == pytest.approx(0.27)
    assert lab.rolling_friction_from_angle(math.degrees(math.atan(0.07))) == pytest.approx(0.07)
    assert lab.rolling_friction_length_from_angle(10.0, 2.6e-3) == pytest.approx(2.6e-3 * math.tan(math.radians(10)))
    with pytest.raises(ValueError, match=r"alpha_deg must lie in \[0, 90\)"):
        lab.static_friction_from_angle(95.0)


@pytest.mark.parametrize("e, k", [(0.35, 0.8), (0.6, 0.9), (0.15, 0.5)])
def test_restitution_from_two_throws_recovers_the_normal_coefficient(e, k):
    """Forward model: a stem dropped from H hits a 45 deg plate, keeps k of its tangential and e of its
    normal velocity, and flies to receiving plates H1 and H2 below the impact point."""
    g, drop = 9.81, 0.3
    v0 = math.sqrt(2 * g * drop)
    vx, vy = v0 * (e + k) / 2, v0 * (k - e) / 2  # vy counted downwards

    def throw(h):  # horizontal distance to fall h: h = vy t + g t^2 / 2
        t = (-vy + math.sqrt(vy * vy + 2 * g * h)) / g
        return vx * t

    h1, h2 = 0.2, 0.1
    s1, s2 = throw(h1), throw(h2)
    assert lab.rebound_velocity(s1, h1, s2, h2) == pytest.approx((vx, vy))
    assert lab.restitution_from_drop(drop, s1, h1, s2, h2) == pytest.approx(e)


def test_inconsistent_throws_are_refused():
    with pytest.raises(ValueError, match="inconsistent with a throw"):
        lab.rebound_velocity(0.1, 0.1, 0.1, 0.1)
