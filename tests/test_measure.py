"""The repose-angle measurement on synthetic piles of known angle."""

import math

import numpy as np
import pytest

from warpdem import hollow_stem
from warpdem.measure import METHODS, repose_angle, repose_angles
from warpdem.measure_base import t_interval
from warpdem.measure_silhouette import outline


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
    res = repose_angle(pts, radii, method="flank")
    assert res.angle == pytest.approx(angle, abs=0.5)
    np.testing.assert_allclose(res.center, [0.013, -0.008], atol=4e-3)
    assert res.valid_sectors == 8
    assert res.spread < 1.5
    assert res.radius == pytest.approx(0.08, rel=0.15)


def test_strays_beyond_the_toe_do_not_move_the_answer():
    with_strays = repose_angle(*synthetic_cone(30.0, strays=True), center=(0.013, -0.008), method="flank")
    without = repose_angle(*synthetic_cone(30.0, strays=False), center=(0.013, -0.008), method="flank")
    assert with_strays.angle == pytest.approx(without.angle, abs=1e-9)


def test_sector_with_too_few_points_is_reported_and_left_out():
    pts, radii = synthetic_cone(30.0, strays=False)
    rel = pts[:, :2] - [0.013, -0.008]
    wedge = (np.arctan2(rel[:, 1], rel[:, 0]) > 0.05) & (np.arctan2(rel[:, 1], rel[:, 0]) < np.pi / 4 - 0.05) & (
        np.linalg.norm(rel, axis=1) > 0.01)
    res = repose_angle(pts[~wedge], radii[~wedge], center=(0.013, -0.008), method="flank")
    assert 0 in res.excluded and "fewer than min_points" in res.excluded[0]
    assert np.isnan(res.sector_angles[0])
    assert res.valid_sectors == 7
    assert res.angle == pytest.approx(30.0, abs=0.5)


def test_measurement_input_is_checked():
    with pytest.raises(ValueError, match="sphere_positions must be finite"):
        repose_angle([[0, 0, np.nan]], [1e-3])
    with pytest.raises(ValueError, match=r"sectors must lie in \[1, inf\)"):
        repose_angle([[0, 0, 0]], [1e-3], sectors=0)


# --- the three methods, on piles of the study's 0.5 mm spheres -------------------------------------

APEX = (0.013, -0.008)


def _boundary(phi, base_radius, aspect, tilt):
    """Radius (m) at azimuth phi of an elliptical base of semi-axes R sqrt(aspect), R / sqrt(aspect),
    the long one at azimuth ``tilt``."""
    a, b = base_radius * math.sqrt(aspect), base_radius / math.sqrt(aspect)
    return a * b / np.sqrt((b * np.cos(phi - tilt)) ** 2 + (a * np.sin(phi - tilt)) ** 2)


def sphere_pile(angle_deg, base_radius=0.075, r=0.5e-3, rough=0.5e-3, n=60000, aspect=1.0, tilt=0.35,
                strays=True, seed=0):
    """A pile 150 mm wide of 0.5 mm spheres: a cone (an elliptical one with ``aspect`` != 1, of height
    R tan(angle)) over the floor z = 0 with its apex at APEX; a surface layer of spheres tangent to it,
    scattered vertically by ``rough``, over a random fill; strays: six spheres on the floor 140 mm
    from the apex and a column of ten standing 114 mm from it."""
    rng = np.random.default_rng(seed)
    height = base_radius * math.tan(math.radians(angle_deg))
    a, b = base_radius * math.sqrt(aspect), base_radius / math.sqrt(aspect)
    rot = np.array([[math.cos(tilt), -math.sin(tilt)], [math.sin(tilt), math.cos(tilt)]])

    def inside(m):  # uniform over the base; s = fraction of the way out
        s, ph = np.sqrt(rng.random(m)), rng.uniform(0, 2 * np.pi, m)
        local = np.stack([a * s * np.cos(ph), b * s * np.sin(ph)], axis=1)
        return APEX + local @ rot.T, local, s

    xy, local, s = inside(n)
    slope = height * np.hypot(local[:, 0] / a ** 2, local[:, 1] / b ** 2) / s  # |grad h|
    z = np.maximum(height * (1 - s) - r * np.sqrt(1 + slope ** 2) + rng.normal(0, rough, n), r)
    xy_f, _, s_f = inside(n // 4)
    z_f = r + rng.random(n // 4) * np.maximum(height * (1 - s_f) - 4 * r, 0.0)
    pts = np.concatenate([np.column_stack([xy, z]), np.column_stack([xy_f, z_f])])
    if strays:
        phi = rng.uniform(0, 2 * np.pi, 6)
        far = np.column_stack([APEX[0] + 0.14 * np.cos(phi), APEX[1] + 0.14 * np.sin(phi), np.full(6, r)])
        column = np.column_stack([np.full(10, APEX[0] - 0.11), np.full(10, APEX[1] + 0.03), r + 2 * r * np.arange(10)])
        pts = np.concatenate([pts, far, column])
    return pts, np.full(len(pts), r)


def stem_pile(angle_deg, base_radius=0.075, layers=2.5, depth=1.5e-3, seed=0):
    """The study's stems (hollow_stem(): 5.2 mm x 25 mm, 308 spheres of 0.5 mm) lying on a cone of the
    angle with its apex at APEX: each stem's axis tangent to the cone in a random direction, one stem
    radius under it and scattered by ``depth``, ``layers`` deep; spheres under the floor dropped. A
    surface as rough as a real pile's (bumps of a stem's size), whose straight stems stand a little
    off the curved cone near the apex."""
    rng = np.random.default_rng(seed)
    stem = hollow_stem()
    body, rad = np.asarray(stem.centers), float(np.max(stem.radii))
    t = math.tan(math.radians(angle_deg))
    fall = math.atan(t)
    count = int(layers * math.pi * base_radius ** 2 / math.cos(fall) / (5.2e-3 * 25e-3))
    rho, phi = base_radius * np.sqrt(rng.random(count)), rng.uniform(0, 2 * np.pi, count)
    out = []
    for i in range(count):
        radial = np.array([math.cos(phi[i]), math.sin(phi[i]), 0.0])
        around = np.array([-math.sin(phi[i]), math.cos(phi[i]), 0.0])
        down = radial * math.cos(fall) - np.array([0, 0, math.sin(fall)])
        normal = np.cross(around, down)
        normal *= np.sign(normal[2])
        psi = rng.uniform(0, np.pi)
        axis = math.cos(psi) * around + math.sin(psi) * down
        foot = np.array([APEX[0], APEX[1], base_radius * t]) + rho[i] * (radial - np.array([0, 0, t]))
        centre = foot - (2.6e-3 + rng.normal(0, depth)) * normal
        out.append(centre + body @ np.stack([np.cross(normal, axis), normal, axis], axis=1).T)
    pts = np.concatenate(out)
    pts = pts[pts[:, 2] >= rad]
    return pts, np.full(len(pts), rad)


def half_width(res):
    return (res.interval[1] - res.interval[0]) / 2


#: Largest error (deg) each method is held to on the rough sphere piles; measured (seed 0, 20 / 30.82 /
#: 40 deg): flank -0.20 / -0.30 / -0.30, silhouette -0.16 / -0.13 / -0.10, cone -0.04 / -0.06 / -0.07.
ROUGH_CONE_TOLERANCE = {"flank": 0.5, "silhouette": 0.4, "cone": 0.2}


@pytest.mark.parametrize("angle", [20.0, 30.82, 40.0])
def test_every_method_on_rough_cones_of_study_sized_spheres(angle):
    pts, radii = sphere_pile(angle)
    results = repose_angles(pts, radii)
    assert tuple(results) == METHODS
    for method, res in results.items():
        tol = ROUGH_CONE_TOLERANCE[method]
        assert res.method == method
        assert res.angle == pytest.approx(angle, abs=tol), method
        assert res.valid_sectors == 8 and not res.excluded, method
        assert res.interval[0] < res.angle < res.interval[1], method
        assert 0.05 < half_width(res) < 0.5, method
        np.testing.assert_allclose(res.center, APEX, atol=2e-3)
        assert res.radius == pytest.approx(0.075, rel=0.12), method
    assert results["flank"].points == sum(len(f) for f in results["flank"].flanks) > 40
    assert results["silhouette"].points == sum(len(f) for f in results["silhouette"].flanks) > 100
    assert results["cone"].points > 250


def test_a_stem_surface_of_real_roughness_reads_within_a_degree_by_every_method():
    """Stems 5.2 mm thick make bumps of their size; every method stays within 1 deg (measured, seed 0:
    flank -0.41, silhouette -0.53, cone +0.02) and says it is less sure than on the smooth pile."""
    smooth = repose_angles(*sphere_pile(30.82, strays=False))
    for method, res in repose_angles(*stem_pile(30.82)).items():
        assert res.angle == pytest.approx(30.82, abs=1.0), method
        assert half_width(res) > 2.5 * half_width(smooth[method]), method
        assert res.interval[0] < res.angle < res.interval[1]


def test_strays_far_away_move_no_method():
    kw = {"center": APEX, "bin_width": 3.75e-3}  # fixed: the default bin width grows with the strays' extent
    with_strays = repose_angles(*sphere_pile(30.82, strays=True), **kw)
    without = repose_angles(*sphere_pile(30.82, strays=False), **kw)
    assert with_strays["flank"].angle == pytest.approx(without["flank"].angle, abs=1e-9)
    # the column is in the first band by height, then out (chosen by the fitted cone): same points
    assert with_strays["cone"].points == without["cone"].points
    assert with_strays["cone"].angle == pytest.approx(without["cone"].angle, abs=1e-5)
    # the standing column shows in front of one flank of one view; the robust line leaves it out
    assert with_strays["silhouette"].angle == pytest.approx(without["silhouette"].angle, abs=0.05)


def test_lumps_resting_on_the_flank_barely_move_any_method():
    """Three lumps 20 mm wide and up to 8 mm tall of 0.5 mm spheres on the flank at mid height: every
    method moves by under 0.15 deg (measured: flank -0.02, silhouette +0.02, cone +0.08; the cone by
    plain least squares instead of soft-L1: +0.26)."""
    rng = np.random.default_rng(1)
    t = math.tan(math.radians(30.82))
    pts, radii = sphere_pile(30.82, strays=False)
    lumps = []
    for phi in rng.uniform(0, 2 * np.pi, 3):
        d = rng.normal(0, 1, (3000, 2))
        d *= 0.01 * np.sqrt(rng.random((3000, 1))) / np.linalg.norm(d, axis=1, keepdims=True)
        xy = np.asarray(APEX) + 0.04 * np.array([math.cos(phi), math.sin(phi)]) + d
        under = 0.075 * t - t * np.linalg.norm(xy - APEX, axis=1)
        lumps.append(np.column_stack([xy, under + 0.008 * (1 - np.linalg.norm(d, axis=1) / 0.01) * rng.random(3000)]))
    lumpy = np.concatenate([pts] + lumps)
    clean = repose_angles(pts, radii)
    for method, res in repose_angles(lumpy, np.full(len(lumpy), 0.5e-3)).items():
        assert res.angle == pytest.approx(clean[method].angle, abs=0.15), method


def _ellipse_truths(angle, base_radius, aspect, tilt, sectors=8, views=4):
    """Per sector (flank, cone: H x the sector's mean of 1 / boundary radius) and per half-view
    (silhouette: H / the base's support function in the view's direction) the angle, degrees; and
    the cone's: atan of H x the mean of 1 / boundary radius over all azimuths."""
    height = base_radius * math.tan(math.radians(angle))
    a, b = base_radius * math.sqrt(aspect), base_radius / math.sqrt(aspect)
    phi = (np.arange(sectors)[:, None] + (np.arange(400)[None, :] + 0.5) / 400) * 2 * np.pi / sectors
    inv = 1.0 / _boundary(phi, base_radius, aspect, tilt)
    sector = np.degrees(np.arctan(height * inv.mean(axis=1)))
    view = (np.arange(2 * views) + 0.5) * np.pi / views
    support = np.sqrt((a * np.cos(view - tilt)) ** 2 + (b * np.sin(view - tilt)) ** 2)
    return sector, np.degrees(np.arctan(height / support)), math.degrees(math.atan(height * inv.mean()))


def test_an_elliptical_base_reads_the_mean_over_views_and_widens_the_interval():
    """Base semi-axes 85.5 and 65.8 mm (aspect 1.3), height of a 30.82 deg cone of radius 75 mm: the
    flank angle runs 28-34 deg around the pile. Each method's sectors or views follow the analytic
    angle in their direction within 0.6 deg and its result is their mean within 0.3 deg (measured:
    flank 30.96 for 31.10, silhouette 30.55 for 30.66, cone 30.90 for 31.14)."""
    aspect, tilt = 1.3, 0.35
    sector_truth, view_truth, cone_truth = _ellipse_truths(30.82, 0.075, aspect, tilt)
    results = repose_angles(*sphere_pile(30.82, aspect=aspect, tilt=tilt, strays=False))
    circular = repose_angles(*sphere_pile(30.82, strays=False))
    truths = {"flank": (sector_truth, sector_truth.mean()), "silhouette": (view_truth, view_truth.mean()),
              "cone": (sector_truth, cone_truth)}
    for method, res in results.items():
        per_view, mean = truths[method]
        np.testing.assert_allclose(res.sector_angles, per_view, atol=0.6, err_msg=method)
        assert res.angle == pytest.approx(mean, abs=0.3), method
        assert res.interval[0] < mean < res.interval[1], method
        assert half_width(res) > 1.0 and half_width(res) > 8 * half_width(circular[method]), method
        assert res.spread > 1.5, method


def test_the_flank_method_is_unchanged_by_the_new_methods():
    """method="flank" gives the numbers of the method before the others were added."""
    pts, radii = synthetic_cone(30.82)
    res = repose_angle(pts, radii, method="flank")
    assert res.method == "flank"
    assert res.angle == pytest.approx(30.670598700840536, rel=1e-12)
    np.testing.assert_allclose(res.sector_angles, [30.759963527434675, 30.361573912102386, 30.865195668153774,
                                                   30.76627542848131, 30.107976330933322, 30.83693132957125,
                                                   30.57768873011411, 31.08918467993347], rtol=1e-12)
    np.testing.assert_allclose(res.center, [0.01337412635644042, -0.007598868901316246], rtol=1e-12)
    assert res.radius == pytest.approx(0.08361348930559352, rel=1e-12)
    explicit = repose_angle(pts, radii, method="flank", flank=(0.2, 0.8))
    assert explicit.angle == res.angle and np.array_equal(explicit.sector_angles, res.sector_angles)
    assert res.interval == pytest.approx(t_interval(res.sector_angles))
    assert res.points == sum(len(f) for f in res.flanks)


def test_t_interval_is_the_students_t_interval_and_nan_below_two_values():
    lo, hi = t_interval([1.0, 2.0, 3.0, np.nan])  # mean 2, sd 1, n 3: t(0.975, 2) = 4.3027
    assert (lo, hi) == pytest.approx((2 - 4.302653 / math.sqrt(3), 2 + 4.302653 / math.sqrt(3)), abs=1e-5)
    assert all(math.isnan(v) for v in t_interval([30.0, np.nan]))
    res = repose_angle(*synthetic_cone(30.0, strays=False), sectors=1, method="flank")
    assert res.valid_sectors == 1 and all(math.isnan(v) for v in res.interval)


def test_outline_is_the_upper_envelope_of_the_projected_discs():
    # one disc of radius 1 mm centred at u = 1.5 mm, z = 10 mm, in bins of 1 mm; a lower one under it
    bins, at, top = outline(np.array([1.5e-3, 1.6e-3]), np.array([10e-3, 9e-3]), np.array([1e-3, 1e-3]), 1e-3)
    side = 10e-3 + math.sqrt(1e-6 - 0.25e-6)  # the disc's top at 0.5 mm from its centre
    assert bins.tolist() == [0, 1, 2]
    np.testing.assert_allclose(at, [1e-3, 1.5e-3, 2e-3])
    np.testing.assert_allclose(top, [side, 11e-3, side])


def test_views_and_sectors_without_enough_points_are_reported_and_nan():
    pts, radii = sphere_pile(30.82, strays=False)
    sil = repose_angle(pts, radii, method="silhouette", min_points=10 ** 6)
    assert math.isnan(sil.angle) and all(math.isnan(v) for v in sil.interval) and sil.points == 0
    assert sorted(sil.excluded) == list(range(8)) and "fewer than min_points" in sil.excluded[0]
    rel = pts[:, :2] - APEX
    phi = np.arctan2(rel[:, 1], rel[:, 0])
    wedge = (phi > -0.05) & (phi < np.pi / 4 + 0.05) & (np.linalg.norm(rel, axis=1) > 0.01)  # sector 0 and more
    cone = repose_angle(pts[~wedge], radii[~wedge], method="cone", center=APEX)
    assert 0 in cone.excluded and np.isnan(cone.sector_angles[0]) and cone.valid_sectors == 7
    assert cone.angle == pytest.approx(30.82, abs=0.2)
    assert np.array_equal(cone.center, APEX)  # a given centre holds the apex


def test_method_arguments_are_checked():
    pts, radii = synthetic_cone(30.0, n=2000, strays=False)
    with pytest.raises(ValueError, match="method must be one of flank, silhouette, cone, got 'photo'"):
        repose_angle(pts, radii, method="photo")
    with pytest.raises(ValueError, match=r"views must lie in \[1, inf\)"):
        repose_angle(pts, radii, method="silhouette", views=0)
    with pytest.raises(ValueError, match="methods must be a non-empty sequence"):
        repose_angles(pts, radii, methods="cone")


def test_the_default_method_is_the_cone():
    """Chosen by replicate SD and bias (docs/precision.md); the scenario's results use it too."""
    from warpdem.measure import DEFAULT_METHOD
    from warpdem.scenarios import PileResult
    pts, radii = synthetic_cone(30.82)
    assert DEFAULT_METHOD == "cone" == PileResult.__dataclass_fields__["method"].default
    assert repose_angle(pts, radii).angle == repose_angle(pts, radii, method="cone").angle
