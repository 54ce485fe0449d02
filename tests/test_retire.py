"""Retiring a world (Simulation.retire_world): a batch whose worlds end at different times steps on at the
cost of the worlds still running; the others' results keep their bits, the retired world's bodies stop
existing (no steps, no contacts, no energy, out of the list and the broadphase), a checkpoint keeps them
retired, and a world whose factory has bodies left to place is refused."""

import numpy as np
import pytest
import warpdem as wd
from helpers import DEVICE, ball_scene, rod, rod_stack_scene


def _scenes():
    return [rod_stack_scene(3, seed=1, restitution=0.3, friction=0.5, rolling=0.05),
            rod_stack_scene(5, seed=2, restitution=0.6, friction=0.2, rolling=0.10),
            rod_stack_scene(4, seed=3, restitution=0.5, friction=0.8, rolling=0.00)]


def _batch():
    dt = wd.Simulation(_scenes()[0], device=DEVICE).dt
    return wd.Simulation(_scenes(), device=DEVICE, dt=dt)


def _same(a, b):
    np.testing.assert_array_equal(a.centers_of_mass, b.centers_of_mass)
    np.testing.assert_array_equal(a.orientations, b.orientations)
    np.testing.assert_array_equal(a.velocities, b.velocities)


def _listed_worlds(sim) -> set:
    nl = sim.state_arrays.neighbors
    p = int(nl.current.numpy()[0])
    active = nl.active.numpy()[p, :int(nl.active_count.numpy()[p])]
    return set(sim.model.sphere_world.numpy()[active].tolist())


def test_a_retired_world_leaves_the_others_bits_and_drops_out_of_the_run():
    ref, sim = _batch(), _batch()
    ref.step(1500)
    sim.step(700)
    assert _listed_worlds(sim) == {0, 1, 2}
    frozen = sim.state_arrays.body_x.numpy()[sim.model.world_body_start[1]:sim.model.world_body_start[2]].copy()
    sim.retire_world(1)
    sim.step(800)
    for w in (0, 2):  # the same bits: the list was rebuilt at the retirement, and the others do not see world 1
        _same(sim.state(w), ref.state(w))
    assert len(sim.state(1).existing().masses) == 0 and len(ref.state(1).existing().masses) == 5
    assert sim.kinetic_energy()[1] == 0.0 and ref.kinetic_energy()[1] > 0.0
    b0, b1 = sim.model.world_body_start[1], sim.model.world_body_start[2]
    np.testing.assert_array_equal(sim.state_arrays.body_x.numpy()[b0:b1], frozen)  # no kernel moved them
    assert _listed_worlds(sim) == {0, 2}  # the contact kernel computes none of its spheres
    groups = sim.state_arrays.sphere_group.numpy()[sim.model.sphere_world.numpy() == 1]
    assert np.all(groups == sim.model.parking_group)  # and no world's broadphase finds them


def test_a_checkpoint_keeps_a_retired_world_retired(tmp_path):
    sim = _batch()
    sim.step(600)
    sim.retire_world(2)
    sim.step(100)
    path = tmp_path / "retired.npz"
    sim.save_checkpoint(path)
    resumed = _batch()
    resumed.load_checkpoint(path)
    sim.step(400)
    resumed.step(400)
    for w in (0, 1):
        _same(resumed.state(w), sim.state(w))
    assert len(resumed.state(2).existing().masses) == 0 and resumed.kinetic_energy()[2] == 0.0


def test_retiring_refuses_a_bad_world_and_one_with_bodies_left_to_place():
    scene = ball_scene(gravity=(0, 0, -9.81))
    scene.add_factory(wd.Factory(rod(), material="glass", region=wd.Box(lower=(-0.01, -0.01, 0.004),
                                                                        upper=(0.01, 0.01, 0.012)),
                                 rate=1000.0, count=6, seed=5))
    sim = wd.Simulation([scene, rod_stack_scene(2, seed=4)], device=DEVICE, dt=1e-5, check_interval=10)
    sim.step(10)
    with pytest.raises(ValueError, match=r"world 0: its factories have \d+ bodies left to place"):
        sim.retire_world(0)
    with pytest.raises(ValueError, match="world"):
        sim.retire_world(2)
    with pytest.raises(ValueError, match="world"):
        sim.retire_world(-1)
    sim.retire_world(1)  # a world without factories may go at once
    assert len(sim.state(1).existing().masses) == 0
    sim.step(600)  # the factory goes on placing in world 0 (1000 bodies/s: all 6 within 6 ms)
    assert all(r.done for r in sim.factory_reports(0))
    sim.retire_world(0)
    assert sim.kinetic_energy().tolist() == [0.0, 0.0]
