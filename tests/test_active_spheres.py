"""The neighbour list's active spheres (kernels_neighbors.list_active, read by sphere_contacts): after
every step, each sphere that touches another body's sphere or a wall is among the live copy's active
spheres, and every other sphere holds a zero force, torque, rolling moment and wall displacement, so
computing only the active ones gives what computing every sphere would. The walls include one that
jumps (a rewritten past: the host's set_wall_motion) and a tube that lifts."""

import numpy as np
import warpdem as wd
from helpers import DEVICE
from warpdem.overlaps import touching_pairs
from warpdem.study import TUBE_HEIGHT, TUBE_INNER_RADIUS, hollow_stem, layered_rods, settling_bed_scene, study_scene


PISTON_SPEED = 20.0  # m/s


def _live_active(sim) -> np.ndarray:
    nl = sim.state_arrays.neighbors
    p = int(nl.current.numpy()[0])
    n = int(nl.active_count.numpy()[p])
    active = nl.active.numpy()[p, :n]
    assert len(np.unique(active)) == n  # no sphere listed twice
    flag = np.zeros(sim.model.num_spheres, dtype=bool)
    flag[active] = True
    return flag


def _check(sim) -> tuple[int, int]:
    """Assert the invariant on the spheres and walls as stored: the active spheres where the last step
    computed their forces (a segment's last step leaves them at its start), the others where the segment's
    first step placed them (nothing moves them within a segment); returns (active, touching) sphere counts."""
    m, s = sim.model, sim.state_arrays
    x = s.sphere_x.numpy()
    r = m.sphere_radius.numpy().astype(np.float64)
    body, world = m.sphere_body.numpy(), m.sphere_world.numpy()
    exists = s.body_active.numpy()[body] != 0
    origins = s.wall_origin.numpy()
    touching = np.zeros(len(x), dtype=bool)
    for w in range(m.num_worlds):
        mine = np.nonzero((world == w) & exists)[0]
        i, j, _ = touching_pairs(x[mine], r[mine], body[mine])
        touching[mine[i]] = touching[mine[j]] = True
        first, end = m.world_wall_start_host[w], m.world_wall_start_host[w + 1]
        for k in range(first, end):
            gap = m.wall_specs[k].geometry.distance(x[mine], origins[k])
            touching[mine[gap < r[mine]]] = True
    active = _live_active(sim)
    assert np.all(active[touching]), f"{int((touching & ~active).sum())} touching spheres are not active"
    idle = ~active
    assert np.all(s.sphere_force.numpy()[idle] == 0.0)
    assert np.all(s.sphere_torque.numpy()[idle] == 0.0)
    assert np.all(s.sphere_rolling.numpy()[idle] == 0.0)
    assert np.all(s.neighbors.wall_spring.numpy()[idle] == 0.0)
    return int(active.sum()), int(touching.sum())


def _bed_with_piston(speed: float):
    """Six stems settling in the study's tube, and a plate-like plane above them that can move down."""
    scene = settling_bed_scene(6, seed=1, gap=2e-5)
    scene.add_wall(wd.Plane(point=(0, 0, 0.02), normal=(0, 0, -1)), material="steel", velocity=(0, 0, -speed),
                   start_time=float("inf"))
    return scene


def test_every_touching_sphere_is_active_and_the_idle_ones_hold_zeros():
    sim = wd.Simulation([_bed_with_piston(PISTON_SPEED), settling_bed_scene(4, seed=2, gap=2e-5)], device=DEVICE,
                        segment_steps=7)
    assert _live_active(sim).all()  # before any build, every sphere is computed
    counts = []
    for _ in range(120):  # the layers laid 20 um apart come into contact within about 2000 steps
        sim.step(25)
        counts.append(_check(sim))
    active, touching = counts[-1]
    assert 0 < touching <= active < sim.model.num_spheres  # the list leaves most spheres idle
    # the piston's past rewritten: it jumps from 20 mm down to just above the bed's top, then presses on
    st = sim.state(0)
    top = float((st.sphere_positions[:, 2] + st.sphere_radii).max())
    travel = 0.02 - top - 5e-5  # m: to 50 um above the highest sphere, then 80 um on
    start = sim.time - travel / PISTON_SPEED
    sim.set_wall_motion(0, 2, start_time=start, stop_time=start + (travel + 8e-5) / PISTON_SPEED)
    builds = sim.neighbor_builds
    pressed = 0
    for _ in range(60):
        sim.step(5)
        _, touching_now = _check(sim)
        pressed = max(pressed, touching_now)
    assert sim.neighbor_builds > builds
    f = sim.state_arrays.sphere_force.numpy()
    assert np.any(f != 0.0) and pressed > touching
    # and back: the piston's motion undone, it jumps up to 20 mm, leaving the spheres it pressed at once
    pressing = _live_active(sim)
    sim.set_wall_motion(0, 2, start_time=float("inf"), stop_time=float("inf"))
    for _ in range(10):
        sim.step(3)
        _check(sim)
    assert np.any(pressing & ~_live_active(sim))  # spheres it left, now idle, hold zeros


def test_a_lifting_tube_keeps_the_invariant():
    """The tube lifts through the bed's bottom layer (its rim passes the spheres by the floor)."""
    scene = study_scene()
    scene.add_wall(wd.Plane(point=(0, 0, 0), normal=(0, 0, 1)), material="steel")
    scene.add_wall(wd.Cylinder(center=(0, 0, 0), radius=TUBE_INNER_RADIUS, height=TUBE_HEIGHT), material="steel",
                   velocity=(0, 0, 0.2), start_time=float("inf"))
    pos, q = layered_rods(6, TUBE_INNER_RADIUS, 25e-3, 5.2e-3, gap=2e-5, z0=2e-5, seed=3)
    scene.add_particles(hollow_stem(), "stem", positions=pos, orientations=q)
    sim = wd.Simulation([scene], device=DEVICE)
    sim.step(3000)
    sim.set_wall_motion(0, 1, start_time=sim.time)
    builds = sim.neighbor_builds
    for _ in range(30):
        sim.step(20)
        _check(sim)
    assert sim.wall_origins(0)[1][2] > 1e-4  # the tube has risen past the spheres by the floor
    assert sim.neighbor_builds > builds


def test_bodies_a_factory_creates_are_active_from_their_first_step():
    """Rods poured by a factory (falling under gravity onto the floor and each other, inside a tube): each round's
    new bodies raise a rebuild, so no step computes them before the list holds them."""
    from helpers import ball_scene, rod

    scene = ball_scene(gravity=(0, 0, -9.81))
    scene.add_wall(wd.Cylinder(center=(0, 0, 0), radius=0.02, height=0.03, thickness=2e-3), material="steel")
    scene.add_factory(wd.Factory(rod(), material="glass", region=wd.Box(lower=(-0.01, -0.01, 0.004),
                                                                        upper=(0.01, 0.01, 0.012)),
                                 rate=4000.0, count=16, seed=5))
    sim = wd.Simulation([scene], device=DEVICE, dt=1e-5, check_interval=10)
    created, touching = [], 0
    for k in range(60):  # the first 10 chunks of 10 steps (creation), then 50 of 100 (the fall: 0.05 s)
        sim.step(10 if k < 10 else 100)
        created.append(int(sim.state_arrays.body_active.numpy().sum()))
        touching = max(touching, _check(sim)[1])
    assert created[0] < created[-1] == 16 and touching > 0  # made while the run went on, and they land
