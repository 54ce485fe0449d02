"""Normal contact against theory: Hertz impact and the coefficient of restitution."""

import math

import numpy as np
import pytest

import warpdem as wd
from warpdem.materials import effective_youngs_modulus
from helpers import DEVICE, GLASS, STEEL, ball_scene, hertz_theory, sphere_mass

R = 5e-3
V0 = 0.5


def _impact_history(sim, radius, steps):
    """Overlap with the floor (world 0) sampled every step."""
    out = []
    for _ in range(steps):
        sim.step(1)
        out.append(radius - sim.state(0).centers_of_mass[0, 2])
    return np.array(out)


def _contact_interval(overlap, dt):
    """Start and end of the (first) contact, by linear interpolation of the overlap's zero crossings."""
    idx = np.nonzero(overlap > 0)[0]
    i0, i1 = idx[0], idx[-1]
    t0 = (i0 - overlap[i0] / (overlap[i0] - overlap[i0 - 1])) * dt
    t1 = (i1 + overlap[i1] / (overlap[i1] - overlap[i1 + 1])) * dt
    return t0, t1


def test_hertz_wall_impact_time_and_peak_overlap():
    e_star = effective_youngs_modulus(GLASS, STEEL)
    m = sphere_mass(R, GLASS.density)
    t_c, d_max = hertz_theory(m, R, e_star, V0)
    scene = ball_scene(restitution=1.0)
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [R]), "glass", positions=[[0, 0, R + 0.02 * d_max]],
                        velocities=[[0, 0, -V0]])
    dt = t_c / 400
    sim = wd.Simulation(scene, device=DEVICE, dt=dt)
    overlap = _impact_history(sim, R, 460)
    t0, t1 = _contact_interval(overlap, dt)
    assert t1 - t0 == pytest.approx(t_c, rel=0.02)
    assert overlap.max() == pytest.approx(d_max, rel=0.02)


def test_hertz_sphere_sphere_impact_time_and_peak_overlap():
    """Two equal spheres head on: R* = R/2, m* = m/2, E* of glass on glass."""
    e_star = effective_youngs_modulus(GLASS, GLASS)
    m = sphere_mass(R, GLASS.density)
    t_c, d_max = hertz_theory(m / 2, R / 2, e_star, 2 * V0)
    scene = ball_scene(restitution=1.0)
    ball = wd.MultiSphere([[0, 0, 0]], [R])
    gap = 0.01 * d_max
    scene.add_particles(ball, "glass", positions=[[-R - gap, 0, 0.1], [R + gap, 0, 0.1]],
                        velocities=[[V0, 0, 0], [-V0, 0, 0]])
    dt = t_c / 400
    sim = wd.Simulation(scene, device=DEVICE, dt=dt)
    overlap = []
    for _ in range(460):
        sim.step(1)
        x = sim.state(0).centers_of_mass
        overlap.append(2 * R - (x[1, 0] - x[0, 0]))
    overlap = np.array(overlap)
    t0, t1 = _contact_interval(overlap, dt)
    assert t1 - t0 == pytest.approx(t_c, rel=0.02)
    assert overlap.max() == pytest.approx(d_max, rel=0.02)


RESTITUTIONS = [0.1, 0.3, 0.5, 0.7, 0.9, 1.0]


def test_restitution_wall_matches_input_for_several_e_in_one_batch():
    """One world per coefficient; the rebound speed over the impact speed equals e within 2 %."""
    scenes = []
    for e in RESTITUTIONS:
        s = ball_scene(restitution=e)
        s.add_particles(wd.MultiSphere([[0, 0, 0]], [R]), "glass", positions=[[0, 0, R + 1e-6]], velocities=[[0, 0, -V0]])
        scenes.append(s)
    e_star = effective_youngs_modulus(GLASS, STEEL)
    t_c, _ = hertz_theory(sphere_mass(R, GLASS.density), R, e_star, V0)
    sim = wd.Simulation(scenes, device=DEVICE, dt=t_c / 200)
    sim.step(600)
    for w, e in enumerate(RESTITUTIONS):
        v = sim.state(w).velocities[0]
        assert v[2] / V0 == pytest.approx(e, rel=0.02), f"world {w}, e={e}"


@pytest.mark.parametrize("e", [0.2, 0.6])
def test_restitution_sphere_sphere(e):
    scene = ball_scene(restitution=e)
    ball = wd.MultiSphere([[0, 0, 0]], [R])
    scene.add_particles(ball, "glass", positions=[[-R - 1e-6, 0, 0.1], [R + 1e-6, 0, 0.1]],
                        velocities=[[V0, 0, 0], [-V0, 0, 0]])
    e_star = effective_youngs_modulus(GLASS, GLASS)
    t_c, _ = hertz_theory(sphere_mass(R, GLASS.density) / 2, R / 2, e_star, 2 * V0)
    sim = wd.Simulation(scene, device=DEVICE, dt=t_c / 200)
    sim.step(600)
    v = sim.state(0).velocities
    assert (v[1, 0] - v[0, 0]) / (2 * V0) == pytest.approx(e, rel=0.02)


def test_default_time_step_is_a_fraction_of_rayleigh():
    scene = ball_scene()
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [R]), "glass", positions=[[0, 0, 0.1]])
    sim = wd.Simulation(scene, device=DEVICE, rayleigh_fraction=0.2)
    t_r = math.pi * R * math.sqrt(GLASS.density / GLASS.shear_modulus) / (0.1631 * GLASS.poisson + 0.8766)
    assert sim.rayleigh_time_step == pytest.approx(t_r, rel=1e-12)
    assert sim.dt == pytest.approx(0.2 * t_r, rel=1e-12)
