"""Everything a run would refuse is refused before the run starts, named by the argument, field or
option that carries it (project issue 11, points 6 and 8, as a second audit found them): preset
fields, the command lines' outputs and options, the env's checkpoint folder, wall speeds."""

import dataclasses
import json
import math
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

import warpdem as wd
from helpers import ball_scene
from warpdem import cli
from warpdem.atomic import write_atomically
from warpdem.scenarios import PRESETS, preset_variant


def _never(*args, **kwargs):
    raise AssertionError("the work started although an input was bad")


@pytest.mark.parametrize("override, field", [
    ("measure_sectors=1000000000", "measure_sectors"),
    ("measure_min_points=1", "measure_min_points"),
    ("measure_bin_width=1e-12", "measure_bin_width"),
    ("rayleigh_fraction=0.9", "rayleigh_fraction"),
    ("check_period=1e11", "check_period"),
    ("stems=1000000000", "stems"),
    ("stiffness_scale=1e11", "stiffness_scale"),
    ("stiffness_scale=1e7", "stiffness_scale"),  # a step so short that the time limits take 2.7e9 steps
    ("fill_time_limit=1e6", "fill_time_limit"),
    ("stem_rings=10000000", "stem_rings"),
    ("stem_spheres_per_ring=2", "stem_spheres_per_ring"),
    ("stem_wall_thickness=0.1", "stem_wall_thickness"),
    ("tube_radius=1e9", "tube_radius"),
    ("lift_speed=1e7", "lift_speed"),
    ("stem_stagger=maybe", "stem_stagger"),
])
def test_a_preset_variant_refuses_what_its_run_would_refuse_naming_the_field(override, field):
    with pytest.raises(ValueError, match=field):
        preset_variant("tiny", [override])


@pytest.mark.parametrize("overrides", [None, 5, "stems=3", [5], {"stems=3": 1}])
def test_preset_variant_takes_only_a_list_of_strings(overrides):
    with pytest.raises(ValueError, match="override"):
        preset_variant("tiny", overrides)


@pytest.mark.parametrize("change, field", [(dict(name=5), "name"), (dict(name=""), "name"),
                                           (dict(demonstration=5), "demonstration"),
                                           (dict(stem_stagger="no"), "stem_stagger"),
                                           (dict(stem_stagger=2.5), "stem_stagger"),
                                           (dict(rolling_arm=np.array([1, 2])), "rolling_arm")])
def test_a_preset_refuses_values_of_the_wrong_kind(change, field):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(PRESETS["tiny"], **change)


def test_a_valid_variant_is_still_made():
    pr = preset_variant("tiny", ["stems=8", "fill_velocity=0", "settle_until=1e4"])
    assert pr.name == "tiny[stems=8,fill_velocity=0.0,settle_until=10000.0]" and pr.stems == 8


@pytest.mark.parametrize("flag", ["False", "no", math.nan, 1, None])
def test_allow_large_dt_must_be_a_bool(flag):
    with pytest.raises(ValueError, match="allow_large_dt"):
        wd.Simulation(_ball(), device="cpu", allow_large_dt=flag)


def test_a_wall_or_factory_speed_beyond_a_million_m_per_s_is_refused():
    scene = ball_scene()
    with pytest.raises(ValueError, match=r"velocity must have every component in \[-1e\+06, 1e\+06\] m/s"):
        scene.add_wall(wd.Plane(), material="glass", velocity=(0, 0, 1e200))
    with pytest.raises(ValueError, match=r"velocity must have every component in \[-1e\+06, 1e\+06\] m/s"):
        wd.Factory(wd.MultiSphere([[0, 0, 0]], [1e-3]), "glass", wd.Disc((0, 0, 0.1), 0.01), rate=10.0, count=1,
                   velocity=(0, 0, -2e6))
    with pytest.raises(ValueError, match="angular_velocities"):
        scene.add_particles(wd.MultiSphere([[0, 0, 0]], [1e-3]), "glass", positions=[[0, 0, 0.1]],
                            angular_velocities=[[0, 0, 1e12]])


def _pile(argv, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with mock.patch("warpdem.scenarios.cylinder_lift", _never):
        return cli.main(["pile", "--preset", "tiny", "--device", "cpu", "--quiet"] + argv)


@pytest.mark.parametrize("argv, match", [
    (["--out", "."], "--out . is a folder"),
    (["--out", ""], "--out needs a file path"),
    (["--out", "r.json", "--checkpoint", "r.json"], "--out and --checkpoint name the same file"),
    (["--override", "measure_sectors=1000000000"], "measure_sectors"),
    (["--override", "rayleigh_fraction=0.9"], "rayleigh_fraction"),
    (["--wall-limit", "nan", "--checkpoint", "c.npz"], "--wall-limit must be a finite"),
])
def test_warpdem_pile_refuses_bad_outputs_and_overrides_before_the_run(argv, match, tmp_path, monkeypatch):
    with pytest.raises(SystemExit, match=match):
        _pile(argv, tmp_path, monkeypatch)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written, no temporary file left


def test_warpdem_pile_reports_a_checkpoint_error_without_a_traceback(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    refused = wd.CheckpointError("checkpoint c.npz is of another cylinder-lifting run: seeds.0: 1 in the saved run, 0 here")
    with mock.patch("warpdem.scenarios.cylinder_lift", side_effect=refused), \
            pytest.raises(SystemExit, match="warpdem pile: CheckpointError: checkpoint c.npz is of another"):
        cli.main(["pile", "--preset", "tiny", "--device", "cpu", "--quiet", "--checkpoint", "c.npz"])


@pytest.mark.parametrize("argv, match", [
    (["--time", "nan"], r"--time must be a finite number of s in \(0, 1e\+200\]"),
    (["--time", "-1"], r"--time must be a finite number of s in \(0, 1e\+200\]"),
    (["--report", "nan"], "--report must be"),
    (["--stems", "0"], r"--stems must be an integer in \[1, 100000\]"),
    (["--stems", "1000000"], r"--stems must be an integer in \[1, 100000\]"),
    (["--min-time", "nan"], "--min-time must be"),
    (["--out", "nodir/s.json"], "--out nodir/s.json: the folder"),
    (["--out", "."], "--out . is a folder"),
])
def test_warpdem_settle_checks_its_options_before_the_bed_is_built(argv, match, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with mock.patch("warpdem.study.settling_bed_scene", _never), pytest.raises(SystemExit, match=match):
        cli.main(["settle", "--device", "cpu"] + argv)


def test_warpdem_settle_refuses_more_steps_than_the_clock_counts(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit, match=r"--time 1e\+10 s is .* steps .* more than 2147483647"):
        cli.main(["settle", "--device", "cpu", "--stems", "1", "--time", "1e10"])


@pytest.mark.parametrize("argv, match", [
    (["--ray-gpus", "1"], "--ray-gpus applies to Ray tasks"),
    (["--target-sd", "-1"], r"target_sd must lie in \[0, 90\) deg, got -1 \(--target-sd\)"),
    (["--max-runs", "3"], r"max_runs .* \(--max-runs\)"),
    (["--wall-limit", "nan"], "--wall-limit must be a finite"),
    (["--override", "measure_min_points=1"], "measure_min_points"),
])
def test_warpdem_calibrate_checks_its_options_before_the_output_folder_is_made(argv, match, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with mock.patch("calibration.cli._bayes", _never), pytest.raises(SystemExit, match=match):
        cli.main(["calibrate", "bayes", "--preset", "tiny", "--device", "cpu", "--out", "cal"] + argv)
    assert not (tmp_path / "cal").exists()


def test_noise_budget_checks_its_outputs_before_the_batch(script_module, tmp_path, monkeypatch):
    nb = script_module("noise_budget")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(nb, "cylinder_lift_batch", _never)
    for argv, match in ((["--out", "nodir/b.json"], "--out nodir/b.json: the folder"),
                        (["--piles", "nodir/p.npz"], "--piles nodir/p.npz: the folder"),
                        (["--out", "b.json", "--piles", "b.json"], "--out and --piles name the same file"),
                        (["--wall-limit", "5"], "--wall-limit needs --checkpoint"),
                        (["--set", "stem_poisson=0.9"], r"--set: stem_poisson must lie in \[0.2, 0.5\]")):
        with pytest.raises(SystemExit, match=match):
            nb.main(["--preset", "tiny", "--replicates", "1", "--device", "cpu", "--quiet"] + argv)


def test_the_env_checks_its_checkpoint_folder_at_construction(tmp_path):
    from envs import CylinderLiftVectorEnv

    (tmp_path / "afile").write_text("x")
    for folder, match in ((tmp_path / "afile" / "ck", "is a file, not a folder"), ("/proc/ck", "cannot create a folder"),
                          ("", "checkpoint_dir must be a folder path")):
        with pytest.raises(ValueError, match=match):
            CylinderLiftVectorEnv(2, preset="tiny", device="cpu", checkpoint_dir=folder)
    CylinderLiftVectorEnv(2, preset="tiny", device="cpu", checkpoint_dir=tmp_path / "a" / "b", wall_limit=math.inf)


def test_an_atomic_write_leaves_no_temporary_file_when_it_fails(tmp_path):
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "inside").write_text("x")  # a folder that is not empty cannot be replaced by a file
    with pytest.raises(OSError):
        write_atomically(tmp_path / "taken", "text")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]
    write_atomically(tmp_path / "x" / ".." / "r.json", json.dumps({"a": 1}))
    assert json.loads((tmp_path / "r.json").read_text()) == {"a": 1}


def _ball():
    scene = ball_scene(gravity=(0.0, 0.0, -9.81))
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [5e-3]), "glass", positions=[[0, 0, 0.02]])
    return scene


def test_a_checkpoint_records_the_device_kind_and_the_body_block(tmp_path):
    sim = wd.Simulation(_ball(), device="cpu")
    sim.step(3)
    path = wd.checkpoint.save_checkpoint(sim, tmp_path / "c.npz")
    meta, _ = wd.checkpoint.read_checkpoint(path)
    assert meta["device_kind"] == "cpu" and meta["body_block"] == sim.body_block
    again = wd.Simulation(_ball(), device="cpu", body_block=256)  # the CPU sums one way whatever the block
    wd.checkpoint.load_checkpoint(again, path)
    assert again.step_count == 3


@pytest.fixture
def script_module(monkeypatch):
    import importlib
    import sys

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "scripts"))
    return lambda name: importlib.import_module(name) if name not in sys.modules else sys.modules[name]
