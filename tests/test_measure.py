"""The repose-angle measurement on synthetic piles of known angle."""

import math

import numpy as np
import pytest

from warpdem.measure import repose_angle


def synthetic_cone(angle_deg, apex=(0.013, -0.008), base_radius=0.08, r=1e-3, n=40000, rough=0.4e-3, seed=0,
                   strays=True):
    """Spheres forming a cone of the given angle over the floor z = 0: a rough surface layer (centres
    one radius under the surface, scattered normally by ``rough``) over a random fill, plus strays."""
    rng = np.random.default_rng(seed)
    t = math.tan(math.radians(angle_deg))
    height = base_radius * t

    def disc(m):
        rho = base_radius * np.sqrt(rng.random(m))
        phi = rng.uniform(0, 2 * np.pi, m)
        return rho, np.stack([apex[0] + rho * np.cos(phi), apex[1] + rho * np.sin(phi)], axis=1)

    rho_s, xy_s = disc(n)
    z_s = np.maximum(height - t * rho_s - r / math.cos(math.atan(t)) + rng.normal(0, rough, n), 0.0)
    rho_f, xy_f = disc(n // 2)
    z_f = rng.random(n // 2) * np.maximum(height - t * rho_f - 3 * r, 0.0)
    pts = np.concatenate([np.column_stack([xy_s, z_s]), np.column_stack([xy_f, z_f])])
    pts[:, 2] = np.maximum(pts[:, 2], r)
    if strays:  # bodies that rolled away: lying on the floor beyond the toe, and a short standing column
        far = np.stack([apex[0] + np.linspace(0.10, 0.13, 20), np.full(20, apex[1]), np.full(20, r)], axis=1)
        column = np.stack([np.full(8, apex[0]), np.full(8, apex[1] - 0.12), r + 2 * r * np.arange(8)], axis=1)
        pts = np.concatenate([pts, far, column])
    return pts, np.full(len(pts), r)


@pytest.mark.parametrize("angle", [20.0, 30.82, 40.0])
def test_synthetic_cone_with_off_centre_apex_and_rough_surface(angle):
    pts, radii = synthetic_cone(angle)
    res = repose_angle(pts, radii)
    assert res.angle == pytest.approx(angle, abs=0.5)
    np.testing.assert_allclose(res.center, [0.013, -0.008], atol=4e-3)
    assert res.valid_sectors == 8
    assert res.spread < 1.5
    assert res.radius == pytest.approx(0.08, rel=0.15)


def test_strays_beyond_the_toe_do_not_move_the_answer():
    with_strays = repose_angle(*synthetic_cone(30.0, strays=True), center=(0.013, -0.008))
    without = repose_angle(*synthetic_cone(30.0, strays=False), center=(0.013, -0.008))
    assert with_strays.angle == pytest.approx(without.angle, abs=1e-9)


def test_sector_with_too_few_points_is_reported_and_left_out():
    pts, radii = synthetic_cone(30.0, strays=False)
    rel = pts[:, :2] - [0.013, -0.008]
    wedge = (np.arctan2(rel[:, 1], rel[:, 0]) > 0.05) & (np.arctan2(rel[:, 1], rel[:, 0]) < np.pi / 4 - 0.05) & (
        np.linalg.norm(rel, axis=1) > 0.01)
    res = repose_angle(pts[~wedge], radii[~wedge], center=(0.013, -0.008))
    assert 0 in res.excluded and "fewer than min_points" in res.excluded[0]
    assert np.isnan(res.sector_angles[0])
    assert res.valid_sectors == 7
    assert res.angle == pytest.approx(30.0, abs=0.5)


def test_measurement_input_is_checked():
    with pytest.raises(ValueError, match="sphere_positions must be finite"):
        repose_angle([[0, 0, np.nan]], [1e-3])
    with pytest.raises(ValueError, match=r"sectors must lie in \[1, inf\)"):
        repose_angle([[0, 0, 0]], [1e-3], sectors=0)
