"""The rolling torque's lever arm of a multi-sphere body, against theory.

A rigid pair of equal spheres (radius r, centres d either side of the centre of mass along its
axis), axis horizontal across the slope, on an incline of angle a with static friction high enough
not to slip. The rolling torque mu_r Fn R_arm of its two contacts resists the gravity torque
m g sin(a) r about the contact line, so it holds while tan(a) <= mu_r R_arm / r and above that rolls
with a = g (sin a - mu_r cos a R_arm / r) / (1 + I / (m r^2)) = 5/7 g (...) (I about the axis is
the two spheres' own, 2/5 m r^2). R_arm = sqrt(r^2 + d^2) with rolling_arm="body" (the contact
point's distance from the centre of mass) and r with rolling_arm="sphere".
"""

import math

import numpy as np
import pytest

import warpdem as wd
from warpdem.materials import effective_youngs_modulus
from helpers import DEVICE, GLASS, STEEL, sphere_mass, static_overlap, tilted_gravity

R = 2e-3
D = 1.5 * R  # each sphere's offset from the centre of mass along the axis
G = 9.81
MU_R = 0.05
ARM = {"body": math.hypot(R, D), "sphere": R}


def _pair():
    m_s = sphere_mass(R, GLASS.density)
    axial = 2 * 0.4 * m_s * R**2
    across = 2 * (0.4 * m_s * R**2 + m_s * D**2)
    shape = wd.MultiSphere([[0, -D, 0], [0, D, 0]], [R, R])  # axis along y: across a slope going down +x
    return shape.with_mass_properties(2 * m_s, [0, 0, 0], np.diag([across, axial, across])), m_s


def _scene(angle_deg, arm):
    shape, m_s = _pair()
    scene = wd.Scene(gravity=tilted_gravity(angle_deg))
    scene.add_material("glass", GLASS)
    scene.add_material("steel", STEEL)
    scene.set_interaction("glass", "steel", wd.Interaction(0.2, 0.9, MU_R, rolling_arm=arm))
    scene.set_interaction("glass", "glass", wd.Interaction(0.2, 0.9, MU_R, rolling_arm=arm))
    scene.add_wall(wd.Plane(point=(0, 0, 0), normal=(0, 0, 1)), material="steel")
    d0 = static_overlap(m_s * G * math.cos(math.radians(angle_deg)), effective_youngs_modulus(GLASS, STEEL), R)
    scene.add_particles(shape, "glass", positions=[[0, 0, R - d0]])
    return scene


def _run(angle_deg, arm, t_settle=0.01, t_measure=0.05):
    sim = wd.Simulation(_scene(angle_deg, arm), device=DEVICE)
    sim.step(int(round(t_settle / sim.dt)))
    s0 = sim.state(0)
    n = int(round(t_measure / sim.dt))
    sim.step(n)
    return s0, sim.state(0), n * sim.dt


@pytest.mark.parametrize("arm", ["body", "sphere"])
def test_the_pair_holds_below_tan_a_equal_mu_r_arm_over_r(arm):
    angle = math.degrees(math.atan(0.85 * MU_R * ARM[arm] / R))
    s0, s1, _ = _run(angle, arm)
    assert abs(s1.centers_of_mass[0, 0] - s0.centers_of_mass[0, 0]) < 1e-7
    assert np.linalg.norm(s1.angular_velocities[0]) < 1e-2


@pytest.mark.parametrize("arm", ["body", "sphere"])
def test_the_pair_rolls_above_it_with_the_reduced_acceleration(arm):
    angle = math.atan(1.5 * MU_R * ARM[arm] / R)
    s0, s1, t = _run(math.degrees(angle), arm)
    accel = (s1.velocities[0, 0] - s0.velocities[0, 0]) / t
    theory = 5.0 / 7.0 * G * (math.sin(angle) - MU_R * math.cos(angle) * ARM[arm] / R)
    assert accel == pytest.approx(theory, rel=0.03)
    assert s1.velocities[0, 0] == pytest.approx(s1.angular_velocities[0, 1] * R, rel=0.01)  # no slip


def test_between_the_two_thresholds_the_sphere_arm_rolls_and_the_body_arm_holds():
    angle = math.degrees(math.atan(MU_R * 0.5 * (ARM["body"] + ARM["sphere"]) / R))  # 4.0 deg
    held = _run(angle, "body")
    rolled = _run(angle, "sphere")
    assert abs(held[1].centers_of_mass[0, 0] - held[0].centers_of_mass[0, 0]) < 1e-7
    assert rolled[1].velocities[0, 0] > 1e-3  # 5/7 g (sin a - mu_r cos a) t = 8 mm/s after the 0.05 s


def test_the_convention_is_checked_and_recorded():
    with pytest.raises(ValueError, match="rolling_arm must be one of 'body', 'sphere', got 'arm'"):
        wd.Interaction(0.5, 0.5, 0.1, rolling_arm="arm")
    assert wd.Interaction(0.5, 0.5, 0.1).rolling_arm == "body"


def test_the_env_the_campaign_and_the_presets_take_the_convention(tmp_path):
    from calibration.campaign import Campaign, StoreSettingsError
    from warpdem.identity import describe
    from envs import CylinderLiftVectorEnv
    assert all(p.rolling_arm == "body" for p in wd.scenarios.PRESETS.values())
    with pytest.raises(ValueError, match="rolling_arm must be one of body, sphere"):
        CylinderLiftVectorEnv(1, preset="tiny", device=DEVICE, rolling_arm="arm")
    store = tmp_path / "c.sqlite"
    c = Campaign(store, preset="tiny", device=DEVICE, rolling_arm="sphere", progress=False)
    assert c.preset == "tiny[rolling_arm=sphere]" and c.conventions == describe({})
    c.close()
    with pytest.raises(StoreSettingsError, match="rolling_arm"):
        Campaign(store, preset="tiny", device=DEVICE, progress=False)
    # the arm given as a setting and the arm given as a preset variant are one and the same run
    variant = wd.scenarios.preset_variant("tiny", ["rolling_arm=sphere"])
    v = Campaign(store, preset=variant, device=DEVICE, progress=False)
    assert v.preset == c.preset and v.preset_settings == c.preset_settings and v.conventions == c.conventions
    v.close()
    same = Campaign(tmp_path / "b.sqlite", preset="tiny", device=DEVICE, rolling_arm="body", progress=False)
    assert same.preset == "tiny"  # the preset's own arm: no variant
    same.close()
    with pytest.raises(ValueError, match="rolling_arm must be one of body, sphere"):
        Campaign(tmp_path / "d.sqlite", preset="tiny", device=DEVICE, rolling_arm="arm", progress=False)
    # on a variant the arm joins its bracket, the name both overrides at once give
    stacked = wd.scenarios.preset_variant(wd.scenarios.preset_variant("tiny", ["stems=10"]), ["rolling_arm=sphere"])
    assert stacked == wd.scenarios.preset_variant("tiny", ["stems=10", "rolling_arm=sphere"])
    assert stacked.name == "tiny[stems=10,rolling_arm=sphere]"
    from warpdem import cli
    with pytest.raises(SystemExit, match="the rolling arm is given twice"):
        cli.main(["pile", "--preset", "tiny", "--rolling-arm", "body", "--override", "rolling_arm=sphere"])
    # the convention changes the scene the env simulates (and so the run's identity)
    a = wd.scenarios.build_scene(wd.scenarios.PRESETS["tiny"], {}, 0)
    import dataclasses
    b = wd.scenarios.build_scene(dataclasses.replace(wd.scenarios.PRESETS["tiny"], rolling_arm="sphere"), {}, 0)
    assert {i.rolling_arm for i in a.interactions.values()} == {"body"}
    assert {i.rolling_arm for i in b.interactions.values()} == {"sphere"}
