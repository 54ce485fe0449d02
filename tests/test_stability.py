"""Unstable physics stops: a time step too large for a world's stiffness, deep initial overlaps, and a
world that gains energy it was not given (each world of a batch on its own)."""

import numpy as np
import pytest

import warpdem as wd
from helpers import DEVICE, ball_scene

BALL = wd.MultiSphere([[0.0, 0.0, 0.0]], [5e-3])


def _dropped_ball(speed=1.0, restitution=0.5, material=None):
    scene = ball_scene(restitution=restitution, friction=0.3, gravity=(0, 0, -9.81))
    if material is not None:
        scene.add_material("glass", material)
    scene.add_particles(BALL, "glass", positions=[[0, 0, 0.0052]], velocities=[[0, 0, -speed]])
    return scene


def test_a_time_step_above_forty_percent_of_any_worlds_rayleigh_step_is_refused():
    soft, stiff = _dropped_ball(), _dropped_ball(material=wd.Material(poisson=0.25, shear_modulus=2e9, density=2500.0))
    rayleigh_soft = wd.Simulation(soft, device=DEVICE).rayleigh_time_step
    # a step that is 20 % of the soft world's Rayleigh step is 200 % of the stiff one's (G x 100 -> step / 10)
    with pytest.raises(ValueError, match=r"world 1's Rayleigh step .* at most 40%.*allow_large_dt"):
        wd.Simulation([soft, stiff], device=DEVICE, dt=0.2 * rayleigh_soft)
    with pytest.raises(ValueError, match=r"rayleigh_fraction must lie in \(0, 0.4\]"):
        wd.Simulation(soft, device=DEVICE, rayleigh_fraction=0.5)
    sim = wd.Simulation(soft, device=DEVICE, dt=0.4 * rayleigh_soft)
    assert sim.dt == pytest.approx(0.4 * rayleigh_soft)


@pytest.mark.parametrize("k", [2.0, 5.0, 10.0])
def test_a_world_that_gains_energy_stops_naming_the_world_and_step(k):
    """dt = k Rayleigh steps of world 1, allowed knowingly: its impact gains energy; world 0 runs at 20 %."""
    rayleigh = wd.Simulation(_dropped_ball(), device=DEVICE).rayleigh_time_step
    stiff = wd.Material(poisson=0.25, shear_modulus=2e7 * (5 * k) ** 2, density=2500.0)  # step / (5 k)
    sim = wd.Simulation([_dropped_ball(), _dropped_ball(material=stiff)], device=DEVICE, dt=0.2 * rayleigh,
                        allow_large_dt=True, check_interval=5)
    assert sim.dt / sim.model.world_rayleigh_steps[1] == pytest.approx(k)
    with pytest.raises(wd.SimulationError, match=r"world 1, step \d+, body -1: energy gain") as err:
        sim.step(int(5e-3 / sim.dt))
    assert err.value.world == 1 and err.value.step > 0


def test_a_stable_elastic_bounce_keeps_within_its_energy():
    sim = wd.Simulation(_dropped_ball(restitution=1.0), device=DEVICE, check_interval=50)
    sim.step(int(0.05 / sim.dt))  # several bounces at e = 1: no energy gain is reported
    mech, budget = sim.energy.energies(sim.state_arrays)
    assert mech[0] == pytest.approx(budget[0], rel=0.02)
    assert mech[0] <= budget[0] * (1 + sim.energy.tolerance)


def test_moving_wall_work_counts_as_given_energy():
    """A plane pushing a ball upwards does positive work: the ball gains energy and no error is raised."""
    scene = ball_scene(restitution=0.5, friction=0.3, gravity=(0, 0, -9.81))
    scene.add_particles(BALL, "glass", positions=[[0, 0, 0.0051]])
    scene.walls.clear()
    scene.add_wall(wd.Plane(point=(0, 0, 0), normal=(0, 0, 1)), material="steel", velocity=(0, 0, 0.2))
    sim = wd.Simulation(scene, device=DEVICE, check_interval=20)
    sim.step(int(0.02 / sim.dt))
    _, budget = sim.energy.energies(sim.state_arrays)
    work = float(sim.state_arrays.wall_work.numpy()[0])
    assert work > 0 and budget[0] == pytest.approx(work, rel=1e-9)
    assert sim.state().centers_of_mass[0][2] > 0.0051 + 0.2 * 0.015  # lifted with the plane


@pytest.mark.parametrize("depth", [0.3, 0.49])
def test_deep_initial_overlaps_of_placed_particles_are_refused(depth):
    scene = ball_scene(gravity=(0, 0, -9.81))
    r = 1e-3
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [r]), "glass", positions=[[0, 0, 0.01], [0, 0, 0.01 + 2 * r - depth * r]])
    with pytest.raises(ValueError, match=rf"world 0: bodies 0 and 1 start overlapping by {depth:g} of the smaller"):
        wd.Simulation(scene, device=DEVICE)
    into_floor = ball_scene(gravity=(0, 0, -9.81))
    into_floor.add_particles(wd.MultiSphere([[0, 0, 0]], [r]), "glass", positions=[[0, 0, r * (1 - depth)]])
    with pytest.raises(ValueError, match=r"world 0: body 0 and wall 0 start overlapping"):
        wd.Simulation(into_floor, device=DEVICE)
    assert wd.Simulation(scene, device=DEVICE, max_initial_overlap=0.5).num_worlds == 1  # allowed knowingly


def test_shallow_initial_overlaps_count_as_given_elastic_energy():
    scene = ball_scene(restitution=1.0, friction=0.0, gravity=(0, 0, 0))
    r = 1e-3
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [r]), "glass", positions=[[0, 0, 0.01], [0, 0, 0.01 + 1.95 * r]])
    sim = wd.Simulation(scene, device=DEVICE, check_interval=20)
    e_star = sim.model.pair_e_star_host[0, 0, 0]
    expected = 8 / 15 * e_star * np.sqrt(r / 2) * (0.05 * r) ** 2.5
    assert sim.energy.given[0] == pytest.approx(expected, rel=1e-9)
    sim.step(2000)  # the pair springs apart with about that energy, and no error
    ke = sim.kinetic_energy()[0]
    assert 0.5 * expected < ke <= expected * 1.05


def test_a_wall_cannot_be_stopped_before_it_starts():
    scene = ball_scene(gravity=(0, 0, -9.81))
    scene.add_particles(BALL, "glass", positions=[[0, 0, 0.01]])
    sim = wd.Simulation(scene, device=DEVICE)
    with pytest.raises(ValueError, match="stop_time must be >= start_time"):
        sim.set_wall_motion(0, 0, start_time=0.2, stop_time=0.1)
    sim.set_wall_motion(0, 0, start_time=0.1, stop_time=0.2)
    with pytest.raises(ValueError, match="stop_time must be >= start_time"):
        sim.set_wall_motion(0, 0, stop_time=0.05)  # before the start already set


def test_the_device_energy_sums_are_the_formula_of_each_world():
    """Each world's kinetic + potential energy, summed on the device, against the formula on the host: a batch
    of two worlds of spinning, falling stems (their principal frames rotated), and the lift allowance."""
    from warpdem.packing import layered_rods
    from warpdem.shapes import hollow_stem
    from warpdem.state import body_kinetic_energies
    from warpdem.study import TUBE_INNER_RADIUS, study_scene

    rng = np.random.default_rng(0)
    scenes = []
    for n, seed in ((5, 1), (3, 2)):
        scene = study_scene()
        scene.add_wall(wd.Plane(point=(0, 0, 0), normal=(0, 0, 1)), material="steel")
        pos, q = layered_rods(n, TUBE_INNER_RADIUS, 25e-3, 5.2e-3, gap=2e-3, z0=2e-3, seed=seed)
        # spins and speeds, so that both terms of the kinetic energy count
        scene.add_particles(hollow_stem(), "stem", positions=pos, orientations=q, velocities=rng.normal(size=(n, 3)) * 0.3,
                            angular_velocities=rng.normal(size=(n, 3)) * 30.0)
        scenes.append(scene)
    sim = wd.Simulation(scenes, device=DEVICE)
    s, m = sim.state_arrays, sim.model
    sim.step(300)
    energy = sim.energy
    mech, budget = energy.energies(s)
    x, q, v, w = (getattr(s, k).numpy() for k in ("body_x", "body_q", "body_v", "body_w"))
    g = m.world_gravity.numpy()[m.body_world.numpy()]
    per_body = body_kinetic_energies(m.body_mass_host, m.body_inertia_host, q, v, w) \
        - m.body_mass_host * np.sum(g * (x - energy.x_ref), axis=1)
    want = np.add.reduceat(per_body, m.world_body_start[:-1])
    np.testing.assert_allclose(mech, want, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(budget, energy.given + s.wall_work.numpy(), rtol=0, atol=0)
    lift = np.add.reduceat(energy._lift, m.world_body_start[:-1])
    np.testing.assert_allclose(energy._sums(s)[:, 1], lift, rtol=1e-12)
    assert np.all(np.abs(want) > 0)


def test_the_energies_returned_are_the_caller_s_own():
    sim = wd.Simulation(_dropped_ball(), device=DEVICE, check_interval=50)
    first, _ = sim.energy.energies(sim.state_arrays)
    kept = first.copy()
    sim.step(200)  # the chunk checks rewrite the device sums
    later, _ = sim.energy.energies(sim.state_arrays)
    np.testing.assert_array_equal(first, kept)
    assert not np.shares_memory(first, later) and later[0] != kept[0]
