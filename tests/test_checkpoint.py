"""A run saved and resumed continues exactly, factories and contact history included."""

import json
import re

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


def test_only_the_displacements_that_are_not_zero_are_saved_and_format_2_and_3_files_are_refused(tmp_path):
    """A checkpoint keeps the listed pairs and (sphere, wall) entries whose displacement is not zero,
    compressed, and resumes to the bits of a run that never stopped. A format-2 file (every listed pair and
    wall entry, uncompressed) or a format-3 file (this layout without the bodies' digest) was written before
    the host computed the bodies' frames the same on every CPU: it is refused, naming why."""
    from warpdem.checkpoint import _checksum
    straight = wd.Simulation(_scenes(), device=DEVICE)
    straight.step(1200)
    first = wd.Simulation(_scenes(), device=DEVICE)
    first.step(600)
    state = first.state_dict()["state"]
    path = first.save_checkpoint(tmp_path / "run.npz")
    with np.load(path) as data:
        saved = {k: data[k] for k in data.files}
    touching = np.any(state["pair_spring"] != 0, axis=1)
    assert 0 < touching.sum() < len(touching)  # some listed pairs touch, some do not
    np.testing.assert_array_equal(saved["pair_i"], state["pair_i"][touching])
    np.testing.assert_array_equal(saved["pair_spring"], state["pair_spring"][touching])
    walls = state["wall_spring"].reshape(-1, 3)
    np.testing.assert_array_equal(saved["wall_spring_index"], np.flatnonzero(np.any(walls != 0, axis=1)))
    assert "wall_spring" not in saved and 0 < len(saved["wall_spring_index"]) < len(walls)
    resumed = wd.Simulation(_scenes(), device=DEVICE)
    resumed.load_checkpoint(path)
    resumed.step(600)
    for w in range(2):
        np.testing.assert_array_equal(resumed.state(w).centers_of_mass, straight.state(w).centers_of_mass)
        np.testing.assert_array_equal(resumed.state(w).angular_velocities, straight.state(w).angular_velocities)
    # the same state as format 2, and as format 3 (this layout, no digest of the bodies)
    old = {k: v for k, v in saved.items() if not k.startswith("wall_spring_") and k != "meta"}
    for k in ("pair_i", "pair_j", "pair_spring", "wall_spring"):
        old[k] = state[k]
    three = {k: v for k, v in saved.items() if k != "meta"}
    for version, arrays in ((2, old), (3, three)):
        meta = json.loads(bytes(saved["meta"]).decode())
        del meta["bodies"]
        meta["format"], meta["checksum"] = version, _checksum(arrays)
        np.savez(tmp_path / f"v{version}.npz", **arrays, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
        with pytest.raises(wd.CheckpointError, match=f"checkpoint format {version}\\), before the bodies' frames"):
            wd.Simulation(_scenes(), device=DEVICE).load_checkpoint(tmp_path / f"v{version}.npz")


def test_a_checkpoint_of_other_body_frames_is_refused(tmp_path):
    """The same scenes whose bodies the host derived otherwise (another CPU's arithmetic before warpdem._exact,
    here a digest rewritten) would put the saved poses on other frames: refused, naming the digests."""
    path = _saved(tmp_path)
    other = _rewrite(path, tmp_path / "frames.npz", meta_changes={"bodies": "0" * 64})
    with pytest.raises(wd.CheckpointError, match="other body frames than this simulation's"):
        wd.Simulation(_scenes(), device=DEVICE).load_checkpoint(other)
    sim = wd.Simulation(_scenes(), device=DEVICE)
    assert sim.model.body_digest == wd.Simulation(_scenes(), device=DEVICE).model.body_digest
    sim.load_checkpoint(path)  # its own digest: resumed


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


def _saved(tmp_path, steps=150):
    sim = wd.Simulation(_scenes(), device=DEVICE)
    sim.step(steps)
    return sim.save_checkpoint(tmp_path / "run.npz")


def _rewrite(path, out, meta_changes=None, **arrays):
    """A consistent checkpoint (checksum recomputed) with some arrays or meta entries replaced: what a
    hand-edited or wrongly generated file looks like."""
    from warpdem.checkpoint import _checksum
    with np.load(path) as data:
        d = {k: data[k] for k in data.files}
    meta = json.loads(bytes(d.pop("meta")).decode())
    d.update(arrays)
    meta.update(meta_changes or {})
    meta["checksum"] = _checksum(d)
    d["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(out, **d)
    return out


def _refused(path, match):
    sim = wd.Simulation(_scenes(), device=DEVICE)
    before = sim.state_arrays.body_x.numpy().copy()
    with pytest.raises(wd.CheckpointError, match=match):
        sim.load_checkpoint(path)
    np.testing.assert_array_equal(sim.state_arrays.body_x.numpy(), before)  # nothing was changed


def test_files_that_are_not_checkpoints_are_refused_clearly(tmp_path):
    good = _saved(tmp_path)
    noise = tmp_path / "noise.npz"
    noise.write_bytes(np.random.default_rng(0).bytes(4096))
    _refused(noise, "cannot be read as a warpdem checkpoint")
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    _refused(foreign, "is not a warpdem checkpoint")
    raw = good.read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(raw[: len(raw) // 2])
    _refused(truncated, "cannot be read")
    reference = wd.Simulation(_scenes(), device=DEVICE)
    reference.load_checkpoint(good)
    refused = 0
    for k, offset in enumerate(range(0, len(raw), max(1, len(raw) // 40))):
        flipped = bytearray(raw)
        flipped[offset] ^= 0xFF
        bad = tmp_path / f"flipped{k}.npz"
        bad.write_bytes(bytes(flipped))
        sim = wd.Simulation(_scenes(), device=DEVICE)
        try:
            sim.load_checkpoint(bad)
        except wd.CheckpointError as e:
            assert re.search("cannot be read|damaged|is not a warpdem checkpoint|older warpdem", str(e)), str(e)
            refused += 1
            continue
        # a flipped byte that reaches no data (a zip header's time stamp, say) leaves the same run
        np.testing.assert_array_equal(sim.state_arrays.body_x.numpy(), reference.state_arrays.body_x.numpy())
        assert sim.step_count == reference.step_count
    assert refused >= 30


def test_checkpoints_with_wrong_arrays_are_refused_before_use(tmp_path):
    good = _saved(tmp_path, steps=600)  # rods touching each other and the walls
    with np.load(good) as data:
        body_x, wall_index, pair_j = data["body_x"], data["wall_spring_index"], data["pair_j"]
        wall_value, wall_start = data["wall_spring_value"], data["wall_start"]
    assert len(wall_index) > 0 and len(pair_j) > 0  # the cases below change real entries
    cases = {
        "short_body_x": ({}, {"body_x": body_x[:-1]}, "body_x has shape"),
        "wall_index_beyond": ({}, {"wall_spring_index": wall_index + 10**9}, "wall_spring_index must hold increasing"),
        "wall_index_twice": ({}, {"wall_spring_index": np.repeat(wall_index[:1], len(wall_index))},
                             "wall_spring_index must hold increasing"),
        "wall_value_short": ({}, {"wall_spring_value": wall_value[:-1]}, "wall displacements .* inconsistent"),
        "wall_value_nan": ({}, {"wall_spring_value": np.full_like(wall_value, np.nan)}, "wall_spring holds non-finite"),
        "pair_j": ({}, {"pair_j": pair_j + 10**6}, "names spheres outside"),
        "nan_wall_start": ({}, {"wall_start": np.where(np.arange(len(wall_start)) == 0, np.nan, wall_start)},
                           "wall_start holds non-finite"),
        "capacity": ({}, {"capacity": np.array(10**6)}, "capacity must be one integer"),
        "steps": ({"steps": 10**12}, {}, "steps .* is not a step count"),
        "runs": ({"runs": []}, {}, "factory runs"),
        # a world said to be retired whose bodies still exist, and retired worlds that are no world indices
        "retired_alive": ({"retired": [1]}, {}, "world 1 is retired but some of its bodies exist"),
        "retired_beyond": ({"retired": [7]}, {}, "retired must be a list of distinct world indices"),
        "retired_twice": ({"retired": [0, 0]}, {}, "retired must be a list of distinct world indices"),
    }
    for name, (meta, arrays, match) in cases.items():
        _refused(_rewrite(good, tmp_path / f"{name}.npz", meta, **arrays), match)


def test_a_scenario_checkpoint_with_a_damaged_phase_is_refused(tmp_path):
    path = tmp_path / "tiny.npz"
    with pytest.raises(wd.scenarios.RunPaused):
        wd.scenarios.cylinder_lift(preset="tiny", device=DEVICE, progress=False, checkpoint=path, wall_limit=0.2)
    with np.load(path) as data:
        meta = json.loads(bytes(data["meta"]).decode())
    extra = meta["extra"]
    for drift in ({"0": [["soon", 21.0]]}, {"0": [[0.5, 21.0, 3]]}, {"7": []}, {"0": [[float("inf"), 21.0]]}, []):
        bad = _rewrite(path, tmp_path / "drift.npz", {"extra": {**extra, "drift": drift}})
        with pytest.raises(wd.CheckpointError, match="its drift snapshots are damaged"):
            wd.scenarios.cylinder_lift(preset="tiny", device=DEVICE, progress=False, checkpoint=bad)
    extra["worlds"][0]["phase"] = "bogus"
    bad = _rewrite(path, tmp_path / "bogus.npz", {"extra": extra})
    with pytest.raises(wd.CheckpointError, match="phase must be one of fill, lift, settle, done, got 'bogus'"):
        wd.scenarios.cylinder_lift(preset="tiny", device=DEVICE, progress=False, checkpoint=bad)


def test_a_checkpoint_resumed_as_another_run_is_refused_naming_the_difference(tmp_path):
    path = tmp_path / "tiny.npz"
    with pytest.raises(wd.scenarios.RunPaused):
        wd.scenarios.cylinder_lift(preset="tiny", seed=1, device=DEVICE, progress=False, checkpoint=path,
                                   wall_limit=0.2)
    with pytest.raises(wd.CheckpointError, match=r"seeds.0: 1 in the saved run, 0 here"):
        wd.scenarios.cylinder_lift(preset="tiny", seed=0, device=DEVICE, progress=False, checkpoint=path)
    with pytest.raises(wd.CheckpointError, match=r"stem_stem_static_friction: 0.4 in the saved run, 0.2 here"):
        wd.scenarios.cylinder_lift({"stem_stem_static_friction": 0.2}, preset="tiny", seed=1, device=DEVICE,
                                   progress=False, checkpoint=path)
    sim_other = wd.Simulation(_scenes()[::-1], device=DEVICE)
    with pytest.raises(wd.CheckpointError, match="is of another run"):
        sim_other.load_checkpoint(_saved(tmp_path))


def test_a_run_killed_while_checkpointing_resumes_to_the_same_pile(tmp_path):
    """SIGKILL a process that saves its checkpoint every 0.2 s of wall time, at several moments: whatever
    the kill interrupts (a save included), the file left is a whole checkpoint, and the resumed run gives
    the pile of a run that was never stopped."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from warpdem.checkpoint import read_checkpoint

    code = ("import sys, warpdem as wd; wd.scenarios.cylinder_lift({'stem_stem_static_friction': 0.5}, preset='tiny', "
            f"seed=1, device={DEVICE!r}, progress=False, checkpoint=sys.argv[1], checkpoint_interval=0.2)")
    ref = wd.scenarios.cylinder_lift({"stem_stem_static_friction": 0.5}, preset="tiny", seed=1, device=DEVICE,
                                     progress=False)
    path = tmp_path / "run.npz"

    def saved_at():
        return path.stat().st_mtime_ns if path.exists() else None

    # Each kill lands at another moment after one of the process's own saves (the start-up, which on a
    # fresh GPU machine loads CUDA and the kernels for seconds, is not counted): right after it, in the
    # next save's interval, or about when the next save writes; the file grows older runs' state.
    for offset in (0.0, 0.1, 0.19):
        before = saved_at()
        proc = subprocess.Popen([sys.executable, "-c", code, str(path)], env=dict(os.environ))
        deadline = time.monotonic() + 180.0
        while saved_at() == before and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert saved_at() != before, "the process saved no checkpoint"
        time.sleep(offset)
        proc.send_signal(signal.SIGKILL)  # no-op if the run has finished on its own
        proc.wait()
        read_checkpoint(path)  # a whole, valid checkpoint (the write is a rename)
    resumed = wd.scenarios.cylinder_lift({"stem_stem_static_friction": 0.5}, preset="tiny", seed=1, device=DEVICE,
                                         progress=False, checkpoint=path)
    if DEVICE == "cpu":
        assert resumed.angle == ref.angle and resumed.phases == ref.phases


def test_a_finished_run_rerun_on_its_checkpoint_returns_each_worlds_own_final_pile(tmp_path):
    """World 0 finishes first and goes on stepping while world 1 settles; the rerun returns the pile world
    0 was measured on, not its state at the end of the batch."""
    path = tmp_path / "done.npz"
    params = [{"stem_stem_static_friction": 0.6}, {"stem_stem_static_friction": 0.2}]
    first = wd.scenarios.cylinder_lift_batch(params, preset="tiny", seeds=[2, 5], device=DEVICE, progress=False,
                                             checkpoint=path)
    assert first[0].simulated_time != first[1].simulated_time
    again = wd.scenarios.cylinder_lift_batch(params, preset="tiny", seeds=[2, 5], device=DEVICE, progress=False,
                                             checkpoint=path)
    for a, b in zip(first, again):
        assert a.angle == b.angle and a.phases == b.phases
        np.testing.assert_array_equal(a.final_state.sphere_positions, b.final_state.sphere_positions)
        np.testing.assert_array_equal(a.final_state.orientations, b.final_state.orientations)


def test_a_checkpoint_without_the_energy_check_resumes_with_it(tmp_path):
    unchecked = wd.Simulation(_scenes(), device=DEVICE, energy_tolerance=None)
    unchecked.step(300)
    path = unchecked.save_checkpoint(tmp_path / "run.npz")
    checked = wd.Simulation(_scenes(), device=DEVICE)
    checked.load_checkpoint(path)
    np.testing.assert_array_equal(checked.energy.given, unchecked.energy.given)
    checked.step(300)
    with pytest.raises(wd.CheckpointError, match="check_interval"):
        wd.Simulation(_scenes(), device=DEVICE, check_interval=50).load_checkpoint(path)


def test_a_checkpoint_continues_on_any_block_that_sums_in_the_same_lanes(tmp_path):
    """A checkpoint records the lanes that summed a body's forces (``sum_lanes``: on CUDA the block, up to 64; on
    the CPU one thread, unless Warp's CPU blocks are on, as test_bodies_and_batches checks). On CUDA it
    continues on a block of 256 (64 lanes too, the same bits) and is refused on a block of 32 (32 lanes), by name;
    an older checkpoint without the record summed in as many lanes as its block had threads, so one of 128 is
    refused even on a block of 128 (64 lanes now). On the CPU (one thread a body) every block continues them."""
    import warp as wp

    sim = wd.Simulation(rod_stack_scene(3, seed=2), device=DEVICE, body_block=64)
    sim.step(20)
    path = sim.save_checkpoint(tmp_path / "c.npz")
    meta, _ = wd.checkpoint.read_checkpoint(path)
    cuda = wp.get_device(DEVICE).is_cuda
    assert meta["sum_lanes"] == (64 if cuda else 1) and meta["body_block"] == 64  # the CPU: one thread a body
    wide = wd.Simulation(rod_stack_scene(3, seed=2), device=DEVICE, body_block=256)
    wide.load_checkpoint(path)
    sim.step(20)
    wide.step(20)
    np.testing.assert_array_equal(wide.state().centers_of_mass, sim.state().centers_of_mass)
    narrow = wd.Simulation(rod_stack_scene(3, seed=2), device=DEVICE, body_block=32)
    old = wd.Simulation(rod_stack_scene(3, seed=2), device=DEVICE, body_block=128)
    data = dict(np.load(path))  # as one written at a block of 128 before sum_lanes was recorded (128 lanes then)
    meta.pop("sum_lanes")
    meta["body_block"] = 128
    meta["checksum"] = wd.checkpoint._checksum({k: v for k, v in data.items() if k != "meta"})
    data["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    older = tmp_path / "older.npz"
    np.savez_compressed(older, **data)
    if cuda:
        with pytest.raises(wd.errors.CheckpointError, match=r"body_block 64 \(a body's forces summed in 64 lanes\), "
                                                            r"this simulation has 32"):
            narrow.load_checkpoint(path)
        with pytest.raises(wd.errors.CheckpointError, match=r"body_block 128 \(a body's forces summed in 128 lanes\), "
                                                            r"this simulation has 128 \(64 lanes"):
            old.load_checkpoint(older)
    else:
        narrow.load_checkpoint(path)
        old.load_checkpoint(older)
        assert narrow.step_count == old.step_count == 20
