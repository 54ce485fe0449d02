"""A run saved and resumed continues exactly, factories and contact history included."""

import json

import numpy as np
import pytest

import warpdem as wd
from helpers import DEVICE, ball_scene, rod, rod_stack_scene


def _scenes():
    with_factory = rod_stack_scene(2, seed=4)
    with_factory.add_factory(wd.Factory(rod(), material="glass", region=wd.Box((-0.006, -0.006, 0.02),
                                                                               (0.006, 0.006, 0.03)),
                                        rate=400.0, count=6, seed=9))
    return [with_factory, rod_stack_scene(3, seed=5)]


def test_resumed_run_matches_an_uninterrupted_one(tmp_path):
    straight = wd.Simulation(_scenes(), device=DEVICE, contact_capacity=2)
    straight.step(1201)
    first = wd.Simulation(_scenes(), device=DEVICE, contact_capacity=2)
    first.step(601)  # mid-segment: the resumed run rebuilds its neighbour list at another step
    path = first.save_checkpoint(tmp_path / "run.npz")
    resumed = wd.Simulation(_scenes(), device=DEVICE)
    resumed.load_checkpoint(path)
    assert resumed.step_count == 601 and resumed.contact_capacity == first.contact_capacity
    resumed.step(600)
    for w in range(2):
        a, b = straight.state(w), resumed.state(w)
        np.testing.assert_array_equal(a.centers_of_mass, b.centers_of_mass)
        np.testing.assert_array_equal(a.angular_velocities, b.angular_velocities)
        np.testing.assert_array_equal(a.active, b.active)
    assert straight.factory_reports(0)[0].times == resumed.factory_reports(0)[0].times
    assert straight.factory_reports(0)[0].placed == 6
    assert first.factory_reports(0)[0].placed < 6  # bodies were created after the resume too


def test_checkpoint_of_another_model_is_refused(tmp_path):
    sim = wd.Simulation(_scenes(), device=DEVICE)
    path = sim.save_checkpoint(tmp_path / "run.npz")
    other = ball_scene()
    other.add_particles(rod(), "glass", positions=[[0, 0, 0.01]])
    with pytest.raises(ValueError, match="checkpoint .* is of another run"):
        wd.Simulation(other, device=DEVICE).load_checkpoint(path)


def test_checkpoint_of_an_older_version_is_refused_clearly(tmp_path):
    sim = wd.Simulation(_scenes(), device=DEVICE)
    path = sim.save_checkpoint(tmp_path / "run.npz")
    with np.load(path) as data:
        old = {k: data[k] for k in data.files if k not in ("pair_i", "pair_j", "pair_spring", "capacity")}
    old["h_partner"] = np.full((sim.model.num_spheres, 12), -1, dtype=np.int32)  # the old per-sphere slots
    meta = json.loads(bytes(old["meta"]).decode())
    del meta["format"], meta["identity"], meta["checksum"]  # format 1 had none of these
    old["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(tmp_path / "old.npz", **old)
    with pytest.raises(ValueError, match="written by an older warpdem"):
        wd.Simulation(_scenes(), device=DEVICE).load_checkpoint(tmp_path / "old.npz")
