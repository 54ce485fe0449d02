"""The cylinder-lifting scenario end to end (tiny preset), its rerun recording, and the CLI."""

import json
import math
import os
import subprocess
import time

from pathlib import Path

import numpy as np
import pytest

import warpdem as wd
from warpdem import cli
from helpers import DEVICE


try:
    import rerun  # noqa: F401  (a dependency; absent only on a bare GPU machine)
    HAVE_RERUN = True
except ImportError:
    HAVE_RERUN = False


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "tiny.rrd"
    result = wd.scenarios.cylinder_lift({"stem_stem_static_friction": 0.5}, preset="tiny", seed=1, device=DEVICE,
                                        log=str(path) if HAVE_RERUN else None, progress=False)
    return result, path


def test_tiny_run_gives_a_plausible_pile(tiny_run):
    r, _ = tiny_run
    assert 5.0 < r.angle < 45.0
    valid = [a for a in r.sector_angles if math.isfinite(a)]
    assert len(r.sector_angles) == 4 and len(valid) >= 3
    assert len(r.excluded_sectors) == 4 - len(valid)  # a left-out sector is reported
    assert [ph["name"] for ph in r.phases] == ["fill", "lift", "settle"]
    assert r.phases[1]["reason"] == "tube clear"
    assert 0.0 < r.pile_height < 0.04 and r.pile_radius > r.pile_height
    assert r.params["stem_stem_static_friction"] == 0.5
    assert r.params["stem_poisson"] == pytest.approx(0.35)  # the middle of 0.2-0.5
    assert r.preset == "tiny" and r.seed == 1 and r.device.split(":")[0] == DEVICE.split(":")[0]
    assert "test scale" in r.scaled and "placed 40 of 40" in r.factory
    assert r.simulated_time > 0.2 and r.wall_time > 0.0
    assert {"warpdem", "sources", "warp", "numpy"} <= set(r.versions)
    # the sources' digest is the one the GPU queue prints for a tree: cat warpdem/*.py warpdem/scenarios/*.py
    package = Path(wd.__file__).resolve().parent
    done = subprocess.run(["bash", "-c", "cat warpdem/*.py warpdem/scenarios/*.py | sha256sum"], cwd=package.parent,
                          env=dict(os.environ, LC_ALL="C"), capture_output=True, text=True, check=True)
    assert r.versions["sources"] == done.stdout[:16]
    d = json.loads(r.to_json())
    assert d["angle"] == pytest.approx(r.angle) and d["params"] == r.params
    # the final pile is at rest on the floor, clear of the lifted tube: at rest as the phases define it, the mean
    # kinetic energy per stem below a stem's at the preset's rest speed (one stem may still roll at the toe: at
    # most sqrt(40) times that speed; seed 1 left one at 0.11 m/s on 2026-12-22), and most stems still
    s = r.final_state
    assert np.all(s.sphere_positions[:, 2] - s.sphere_radii > -0.25 * s.sphere_radii)  # soft scaled stems
    pr = wd.scenarios.resolve_preset("tiny")
    rest_energy = 0.5 * float(s.masses[0]) * pr.rest_speed ** 2
    assert 0.0 < r.energy_per_stem < rest_energy
    speeds = np.linalg.norm(s.velocities, axis=1)
    assert np.median(speeds) < pr.rest_speed and np.all(speeds < math.sqrt(40) * pr.rest_speed)


def test_rerun_recording_holds_the_run(tiny_run):
    rr = pytest.importorskip("rerun")
    result, path = tiny_run
    store = rr.chunk.RrdReader(str(path)).stream().collect()
    rows = {}
    for chunk in store.stream().to_chunks():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    for entity in ("/world/floor", "/world/tube", "/world/stems", "/metrics/kinetic_energy", "/metrics/tube_height",
                   "/params", "/result"):
        assert entity in rows, entity
    assert rows["/world/stems"] >= 10 and rows["/world/tube"] >= 10  # frames on the sim_time timeline
    assert rows["/metrics/kinetic_energy"] > 100
    for k, angle in enumerate(result.sector_angles):
        assert f"/world/profile/sector_{k}" in rows
        assert (f"/world/fit/sector_{k}" in rows) == math.isfinite(angle)  # a fitted line per measured sector


def test_cli_runs_the_pile_through_its_entry_point(tmp_path, capsys):
    out = tmp_path / "result.json"
    code = cli.main(["pile", "--preset", "tiny", "--set", "stem_stem_rolling_friction=0.12", "--seed", "2",
                     "--device", DEVICE, "--out", str(out), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "angle of repose:" in text and "result written to" in text
    d = json.loads(out.read_text())
    assert d["params"]["stem_stem_rolling_friction"] == 0.12 and d["seed"] == 2
    assert 5.0 < d["angle"] < 50.0
    # the default measurement, every method with its interval, and the preset's measured repeatability
    assert d["method"] == "flank" and d["angle"] == d["methods"]["flank"]["angle"]  # tiny's measure_method
    assert set(d["methods"]) == {"flank", "silhouette", "cone"}
    for m in d["methods"].values():
        assert m["interval"][0] <= m["angle"] <= m["interval"][1] and m["points"] > 0
    assert "by the flank fit" in text and "every method: flank" in text
    assert f"tiny: {wd.scenarios.REPEATABILITY['tiny']}" in text and "docs/precision.md" in text
    assert d["energy_per_stem"] > 0 and d["drift_time"] > 0


@pytest.mark.parametrize("args, message", [
    (["--set", "stem_friction=0.3"], "unknown parameter 'stem_friction'"),
    (["--set", "stem_stem_static_friction=0.9"], r"stem_stem_static_friction must lie in \[0.2, 0.6\]"),
    (["--set", "stem_poisson"], "--set takes NAME=VALUE"),
    (["--set", "stem_poisson=abc"], "is not a number"),
])
def test_cli_refuses_bad_parameters(args, message):
    with pytest.raises(SystemExit, match=message):
        cli.main(["pile", "--preset", "tiny"] + args)


def test_cli_checks_its_outputs_and_limits_before_the_run(tmp_path, monkeypatch):
    """Each of these would have lost a whole run (or hung, or traced back): refused before any work."""
    started = []
    monkeypatch.setattr(wd.scenarios, "cylinder_lift", lambda *a, **k: started.append(1))
    not_a_folder = tmp_path / "file"
    not_a_folder.write_text("")
    cases = [
        (["--out", str(not_a_folder / "r.json")], "--out .*: the folder .* does not exist"),
        (["--checkpoint", str(tmp_path / "missing" / "c.npz")], "--checkpoint .*: the folder .* does not exist"),
        (["--rerun", str(not_a_folder / "r.rrd")], "--rerun .*: the folder .* does not exist"),
        (["--wall-limit", "5"], "--wall-limit needs --checkpoint"),
        (["--wall-limit", "nan", "--checkpoint", str(tmp_path / "c.npz")], "--wall-limit must be a finite number"),
        (["--wall-limit", "-1", "--checkpoint", str(tmp_path / "c.npz")], "--wall-limit must be a finite number"),
    ]
    for args, message in cases:
        with pytest.raises(SystemExit, match=message):
            cli.main(["pile", "--preset", "tiny", "--device", DEVICE, "--quiet"] + args)
    assert not started


def test_scenario_refuses_bad_parameters():
    with pytest.raises(ValueError, match="unknown parameter 'poisson'"):
        wd.scenarios.cylinder_lift({"poisson": 0.3}, preset="tiny")
    with pytest.raises(ValueError, match=r"stem_shear_modulus must lie in \[5e\+07, 9e\+07\]"):
        wd.scenarios.cylinder_lift({"stem_shear_modulus": 1e9}, preset="tiny")
    with pytest.raises(ValueError, match="stem_stem_restitution must be finite"):
        wd.scenarios.cylinder_lift({"stem_stem_restitution": float("nan")}, preset="tiny")
    with pytest.raises(ValueError, match="preset must be one of paper, quick, tiny"):
        wd.scenarios.cylinder_lift(preset="huge")


def test_the_batch_refuses_bad_observers_and_simulation_options_before_building():
    run = wd.scenarios.cylinder_lift_batch
    with pytest.raises(ValueError, match="observer must be None or a callable"):
        run([{}], preset="tiny", device=DEVICE, observer=3)
    with pytest.raises(ValueError, match="simulation_options must be a dict"):
        run([{}], preset="tiny", device=DEVICE, simulation_options=[("skin", 0.5)])
    with pytest.raises(ValueError, match=r"simulation_options: 'dt' is not one of the options that leave the "
                                         r"results as they are \(segment_steps, skin"):
        run([{}], preset="tiny", device=DEVICE, simulation_options={"dt": 1e-6})
    with pytest.raises(ValueError, match="simulation_options: 'check_interval' is not one of"):  # a factory's retry
        run([{}], preset="tiny", device=DEVICE, simulation_options={"check_interval": 64})
    for lanes_of_32 in (32, 32.0):  # its own order (an integral float is the integer, as everywhere)
        with pytest.raises(ValueError, match=r"simulation_options: body_block must be >= 64 here, got 32"):
            run([{}], preset="tiny", device=DEVICE, simulation_options={"body_block": lanes_of_32})
    with pytest.raises(ValueError, match=r"simulation_options: body_block must be an integer, got 64.5"):
        run([{}], preset="tiny", device=DEVICE, simulation_options={"body_block": 64.5})
    with pytest.raises(ValueError, match=r"segment_steps must lie in \[1, 1000\]"):
        run([{}], preset=wd.scenarios.preset_variant("tiny", ["stems=2"]), device=DEVICE,
            simulation_options={"segment_steps": 0})


def test_the_observer_sees_every_check_and_a_checkpoint_belongs_to_its_options(tmp_path):
    """The observer is called once a check with each world's phase; a checkpoint of one segment length is
    refused by a run of another (it is another run), and resumes under its own."""
    pr = wd.scenarios.preset_variant("tiny", ["stems=6"])
    seen = []
    res = wd.scenarios.cylinder_lift_batch([{}, {}], preset=pr, seeds=[1, 2], device=DEVICE, progress=False,
                                           observer=lambda sim, phases: seen.append((sim.time, tuple(phases))),
                                           simulation_options={"segment_steps": 9})
    end = max(r.phases[-1]["end"] for r in res)
    assert len(seen) == round(end / pr.check_period) and seen[-1][1] == ("done", "done")
    assert seen[0][1] == ("fill", "fill")
    assert all(b > a for (a, _), (b, _) in zip(seen, seen[1:]))
    path = tmp_path / "run.npz"
    with pytest.raises(wd.scenarios.RunPaused):
        wd.scenarios.cylinder_lift_batch([{}], preset=pr, seeds=[1], device=DEVICE, progress=False, checkpoint=path,
                                         wall_limit=1e-9, simulation_options={"segment_steps": 9})
    with pytest.raises(wd.CheckpointError, match="simulation_options"):
        wd.scenarios.cylinder_lift_batch([{}], preset=pr, seeds=[1], device=DEVICE, progress=False, checkpoint=path,
                                         simulation_options={"segment_steps": 11})
    resumed = wd.scenarios.cylinder_lift_batch([{}], preset=pr, seeds=[1], device=DEVICE, progress=False,
                                               checkpoint=path, simulation_options={"segment_steps": 9})[0]
    if DEVICE == "cpu":
        assert resumed.angle == res[0].angle and resumed.phases == res[0].phases


def test_a_paused_run_resumes_from_its_checkpoint_to_the_same_pile(tiny_run, tmp_path):
    ref, _ = tiny_run
    path = tmp_path / "tiny.npz"
    limit = min(1.0, 0.3 * ref.wall_time)
    with pytest.raises(wd.scenarios.RunPaused) as paused:
        wd.scenarios.cylinder_lift({"stem_stem_static_friction": 0.5}, preset="tiny", seed=1, device=DEVICE,
                                   progress=False, checkpoint=path, wall_limit=limit)
    assert path.exists() and 0 < paused.value.simulated_time < ref.simulated_time
    t0 = time.perf_counter()
    resumed = wd.scenarios.cylinder_lift({"stem_stem_static_friction": 0.5}, preset="tiny", seed=1, device=DEVICE,
                                         progress=False, checkpoint=path)
    # the result's wall time is the whole run's: the paused leg's (>= the limit) and the resumed one's
    assert resumed.wall_time >= time.perf_counter() - t0 + 0.5 * limit
    if DEVICE == "cpu":  # the CPU is deterministic: the same pile to the last bit
        assert resumed.angle == ref.angle and resumed.phases == ref.phases
    else:
        assert resumed.angle == pytest.approx(ref.angle, abs=5.0)


def test_a_run_paused_many_times_reports_the_drift_of_an_uninterrupted_one(tiny_run, tmp_path):
    """Paused every tenth of its run, so that pauses fall inside the settle: the drift snapshots travel in
    the checkpoint, and the result (pile, phases, drift and its time span) is the uninterrupted run's."""
    ref, _ = tiny_run
    path = tmp_path / "tiny.npz"
    legs, settle_pauses = 0, 0
    while True:
        legs += 1
        assert legs < 60
        try:
            resumed = wd.scenarios.cylinder_lift({"stem_stem_static_friction": 0.5}, preset="tiny", seed=1,
                                                 device=DEVICE, progress=False, checkpoint=path,
                                                 wall_limit=max(0.3, 0.1 * ref.wall_time))
            break
        except wd.scenarios.RunPaused as paused:
            settle_pauses += paused.simulated_time > ref.phases[-1]["start"]
    assert settle_pauses >= 1
    assert math.isfinite(ref.drift) and ref.drift_time > 0
    if DEVICE == "cpu":
        assert resumed.angle == ref.angle and resumed.phases == ref.phases
        assert (resumed.drift, resumed.drift_time) == (ref.drift, ref.drift_time)
    else:
        assert resumed.drift_time == pytest.approx(ref.drift_time)


def test_a_worlds_pile_does_not_depend_on_the_parameter_sets_batched_with_it():
    """The step is the preset's (the stiffest stem the study's ranges allow), not the batch's smallest."""
    stiff = {"stem_shear_modulus": 9e7, "stem_poisson": 0.5}
    alone = wd.scenarios.cylinder_lift(preset="tiny", seed=3, device=DEVICE, progress=False)
    seen = []  # (phases, bodies that exist in each world) after every check

    def watch(sim, phases):
        exists, starts = sim.state_arrays.body_active.numpy(), sim.model.world_body_start
        seen.append((tuple(phases), [int(exists[starts[w]:starts[w + 1]].sum()) for w in range(2)]))

    batch = wd.scenarios.cylinder_lift_batch([stiff, {}], preset="tiny", seeds=[7, 3], device=DEVICE, progress=False,
                                             observer=watch)
    # the stiff world is measured first and retired: the batch steps on with world 1's 40 stems alone
    assert batch[0].simulated_time < batch[1].simulated_time
    after = [bodies for phases, bodies in seen if phases[0] == "done"]
    assert after and all(b[0] == 0 for b in after) and after[0][1] == 40
    if DEVICE == "cpu":
        assert batch[1].angle == alone.angle and batch[1].phases == alone.phases
    else:
        assert batch[1].angle == pytest.approx(alone.angle, abs=5.0)


def test_settle_until_ends_the_settle_at_the_studys_total_time():
    """``settle_until`` ends the settle at that simulated time, at rest or not, past its time limit."""
    pr = wd.scenarios.preset_variant("tiny", ["stems=12", "settle_until=1.25"])
    r = wd.scenarios.cylinder_lift(preset=pr, seed=2, device=DEVICE, progress=False)
    settle = r.phases[-1]
    assert [p["name"] for p in r.phases] == ["fill", "lift", "settle"] and settle["reason"] == "total time"
    assert 1.25 <= settle["end"] < 1.25 + pr.check_period + 1e-9 and r.simulated_time == pytest.approx(settle["end"])
    assert settle["end"] - settle["start"] > pr.settle_time_limit  # the rest/limit rule is off
    assert np.isfinite(r.angle) and r.limits_reached == []
    with pytest.raises(ValueError, match=r"settle_until must lie in \(0, 10000\] s"):
        wd.scenarios.preset_variant("tiny", ["settle_until=-1"])


def test_a_finite_floor_drops_the_stems_that_leave_it_from_the_pile(tmp_path):
    """``floor_radius``: the floor is a round plate with a catch floor below. A plate barely wider than the
    tiny pile loses a stem over its rim; the stem comes to rest on the catch floor, the phases end at rest,
    and the measured pile (``final_state``, the angle) holds only the stems on the plate, the fallen counted."""
    pr = wd.scenarios.preset_variant("tiny", ["floor_radius=0.022"])
    assert "floor_radius" not in wd.scenarios.PRESETS["tiny"].to_dict()  # the run keys of the default stand
    assert pr.to_dict()["floor_radius"] == 0.022
    scene = wd.scenarios.build_scene(pr, {}, 0)
    assert [type(w.geometry).__name__ for w in scene.walls] == ["Plate", "Cylinder", "Plane"]
    path = tmp_path / "run.npz"
    r = wd.scenarios.cylinder_lift(preset=pr, seed=0, device=DEVICE, progress=False, checkpoint=path)
    assert r.fallen_stems >= 1 and r.limits_reached == []
    assert len(r.final_state.masses) + r.fallen_stems == pr.stems
    assert np.all(r.final_state.centers_of_mass[:, 2] >= 0.0) and np.isfinite(r.angle)
    assert json.loads(r.to_json())["fallen_stems"] == r.fallen_stems
    from warpdem.checkpoint import read_checkpoint
    assert read_checkpoint(path)[0]["extra"]["fallen"] == {"0": r.fallen_stems}
    again = wd.scenarios.cylinder_lift(preset=pr, seed=0, device=DEVICE, progress=False, checkpoint=path)
    assert again.fallen_stems == r.fallen_stems and again.angle == r.angle  # from the saved pile
    with pytest.raises(ValueError, match=r"floor_radius must lie in \[0.018, 10\] m"):
        wd.scenarios.preset_variant("tiny", ["floor_radius=0.01"])
