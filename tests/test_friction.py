"""Tangential (Mindlin + Coulomb) and rolling friction against theory on an incline.

The floor stays horizontal and gravity is tilted by the incline angle, the downhill direction
being +x; that is the same mechanics as a tilted floor.
"""

import math

import numpy as np
import pytest

import warpdem as wd
from warpdem.materials import effective_youngs_modulus
from helpers import DEVICE, GLASS, STEEL, ball_scene, static_overlap, sphere_mass, tilted_gravity

R = 2e-3
G = 9.81


def _block_scene(angle_deg, mu_s):
    """A flat body of three spheres (equilateral triangle) resting on the floor at its static overlap."""
    scene = ball_scene(restitution=0.2, friction=mu_s, rolling=0.0, gravity=tilted_gravity(angle_deg), radius=R)
    ring = 1.5 * R
    ang = 2 * np.pi * np.arange(3) / 3
    block = wd.MultiSphere(np.stack([ring * np.cos(ang), ring * np.sin(ang), np.zeros(3)], axis=1), np.full(3, R))
    m = block.mass_properties(GLASS.density).mass
    e_star = effective_youngs_modulus(GLASS, STEEL)
    d0 = static_overlap(m * G * math.cos(math.radians(angle_deg)) / 3, e_star, R)
    scene.add_particles(block, "glass", positions=[[0, 0, R - d0]])
    return scene


def _downhill(sim, t_settle, t_measure):
    """Velocity along +x at the end of settling and after the measuring window."""
    steps_settle = int(round(t_settle / sim.dt))
    steps_measure = int(round(t_measure / sim.dt))
    sim.step(steps_settle)
    s0 = sim.state(0)
    sim.step(steps_measure)
    s1 = sim.state(0)
    return s0, s1, steps_measure * sim.dt


MU = 0.4


def test_block_holds_just_below_the_friction_angle():
    angle = math.degrees(math.atan(0.95 * MU))
    sim = wd.Simulation(_block_scene(angle, MU), device=DEVICE)
    s0, s1, _ = _downhill(sim, 0.01, 0.05)
    assert abs(s1.centers_of_mass[0, 0] - s0.centers_of_mass[0, 0]) < 1e-7
    assert abs(s1.velocities[0, 0]) < 1e-4


@pytest.mark.parametrize("ratio", [1.05, 1.5])
def test_block_slides_above_the_friction_angle_with_g_sin_minus_mu_cos(ratio):
    angle = math.atan(ratio * MU)
    sim = wd.Simulation(_block_scene(math.degrees(angle), MU), device=DEVICE)
    s0, s1, t = _downhill(sim, 0.01, 0.05)
    accel = (s1.velocities[0, 0] - s0.velocities[0, 0]) / t
    theory = G * (math.sin(angle) - MU * math.cos(angle))
    assert accel == pytest.approx(theory, rel=0.02)


MU_R = 0.05


def _ball_on_incline(angle_deg):
    e_star = effective_youngs_modulus(GLASS, STEEL)
    d0 = static_overlap(sphere_mass(R, GLASS.density) * G * math.cos(math.radians(angle_deg)), e_star, R)
    scene = ball_scene(restitution=0.2, friction=0.9, rolling=MU_R, gravity=tilted_gravity(angle_deg), radius=R)
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [R]), "glass", positions=[[0, 0, R - d0]])
    return scene


def test_rolling_resistance_holds_a_ball_below_tan_a_equal_mu_r():
    angle = math.degrees(math.atan(0.8 * MU_R))
    sim = wd.Simulation(_ball_on_incline(angle), device=DEVICE)
    s0, s1, _ = _downhill(sim, 0.01, 0.05)
    assert abs(s1.centers_of_mass[0, 0] - s0.centers_of_mass[0, 0]) < 1e-7
    assert np.linalg.norm(s1.angular_velocities[0]) < 1e-2


@pytest.mark.parametrize("ratio", [1.5, 3.0])
def test_ball_rolls_above_tan_a_equal_mu_r_with_five_sevenths_law(ratio):
    """Rolling without slip against a constant rolling torque mu_r Fn R: a = 5/7 g (sin a - mu_r cos a)."""
    angle = math.atan(ratio * MU_R)
    sim = wd.Simulation(_ball_on_incline(math.degrees(angle)), device=DEVICE)
    s0, s1, t = _downhill(sim, 0.01, 0.05)
    accel = (s1.velocities[0, 0] - s0.velocities[0, 0]) / t
    theory = 5.0 / 7.0 * G * (math.sin(angle) - MU_R * math.cos(angle))
    assert accel == pytest.approx(theory, rel=0.02)
    # rolls without slipping: v = w R
    assert s1.velocities[0, 0] == pytest.approx(s1.angular_velocities[0, 1] * R, rel=0.01)


def test_rolling_torque_never_reverses_the_spin():
    """A ball spinning in place on a frictionless floor with strong rolling resistance stops and stays stopped."""
    scene = ball_scene(restitution=0.2, friction=0.0, rolling=0.5, gravity=(0, 0, -G), radius=R)
    e_star = effective_youngs_modulus(GLASS, STEEL)
    d0 = static_overlap(sphere_mass(R, GLASS.density) * G, e_star, R)
    w0 = np.array([0.0, 0.0, 30.0])
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [R]), "glass", positions=[[0, 0, R - d0]], angular_velocities=[w0])
    sim = wd.Simulation(scene, device=DEVICE)
    # theory: w decays linearly at mu_r m g R / I = 2.5 mu_r g / R
    t_stop = w0[2] / (2.5 * 0.5 * G / R)
    chunk = int(t_stop / sim.dt / 20)
    spins = []
    for _ in range(40):
        sim.step(chunk)
        spins.append(sim.state(0).angular_velocities[0, 2])
    spins = np.array(spins)
    # a reversal carries the spin past zero by up to one step's loss; a stopped ball's spin is rounding of its
    # rotation, of either sign (an H100 left -2.99e-49 rad/s among others of +1e-35 on 2026-12-22)
    step_loss = 2.5 * 0.5 * G / R * sim.dt
    assert np.all(spins > -1e-9 * step_loss), spins.min()
    assert abs(spins[-1]) < 1e-12
    assert spins[9] == pytest.approx(w0[2] * (1 - 10 * chunk * sim.dt / t_stop), rel=0.02)
