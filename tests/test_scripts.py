"""Every script's tiny mode, run on the CPU, with checks on what it prints and writes.

Each script has ``main(argv) -> int``; the tests import it from scripts/ (which holds bench.py, that
profile_step.py and scaling.py import) and call it. Each script's docstring documents its tiny mode;
``test_every_script_runs_as_a_script`` runs each one's ``__main__`` with ``--help``.
"""

import csv
import importlib
import json
import math
import re
import runpy
import sqlite3
import sys
from pathlib import Path

import numpy as np
import pytest
import warp as wp

import warpdem as wd

from calibration import study_tables
from calibration.standin import LABEL, NOISE_SD, SIGNIFICANT, known_response
from helpers import DEVICE
from warpdem.scenarios import PRESETS
from warpdem.shapes import hollow_stem
from warpdem.study import MEASURED_ANGLE

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"
NAMES = ["batch_identity", "bench", "bench_checks", "compare_calibration", "fingerprint", "host_profile", "noise_budget", "optimize_angle", "profile_step", "reanalyse_study_tables", "reliability",
         "reproduce_study", "scaling", "study_path"]
SPHERES_PER_STEM = hollow_stem().sphere_count  # the bench's bed: study stems of 308 spheres


@pytest.fixture
def script(monkeypatch):
    """``script(name)``: the module scripts/<name>.py, importable the way ``python scripts/<name>.py`` runs it."""
    monkeypatch.syspath_prepend(str(SCRIPTS))
    return importlib.import_module


def _number(text):
    return float(text.replace(",", ""))


def test_every_script_is_tested_and_documents_a_tiny_mode(script):
    assert sorted(p.stem for p in SCRIPTS.glob("*.py")) == NAMES
    for name in NAMES:
        assert "tiny mode" in script(name).__doc__.lower(), name


@pytest.mark.parametrize("name", NAMES)
def test_every_script_runs_as_a_script(name, script, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", [str(SCRIPTS / f"{name}.py"), "--help"])
    with pytest.raises(SystemExit) as done:
        runpy.run_path(str(SCRIPTS / f"{name}.py"), run_name="__main__")
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: ") and "--help" in text
    if name in ("optimize_angle", "reproduce_study"):  # the preset list is warpdem.scenarios.PRESETS
        assert "--preset {" + ",".join(PRESETS) + "}" in text and "--stand-in" in text


def test_the_cli_takes_its_presets_from_the_scenarios(capsys):
    from warpdem import cli

    with pytest.raises(SystemExit) as done:
        cli.main(["pile", "--preset", "no-such-preset"])
    assert done.value.code == 2
    assert "choose from " + ", ".join(repr(p) for p in PRESETS) in capsys.readouterr().err


def test_bench_tiny(script, capsys):
    code = script("bench").main(["--device", DEVICE, "--stems", "3", "--steps", "3", "--warmup", "1",
                                 "--baseline-frames", "1"])
    assert code == 0
    out = capsys.readouterr().out
    m = re.search(r"warpdem: 1 world\(s\) x 3 stems = 3 bodies, (\d+) spheres; dt (\S+) s; 3 steps in \S+ s "
                  r"\(([\d.]+) ms/step", out)
    assert m, out
    spheres, dt, ms = int(m[1]), float(m[2]), float(m[3])
    assert spheres == 3 * SPHERES_PER_STEM and 0 < dt < 1e-4 and ms > 0
    assert f"baseline: warp.examples.core.example_dem kernels, {spheres} spheres, 1 frame(s) x 64 substeps" in out
    listed, touching = map(float, re.search(r"contacts: ([\d.]+) listed neighbours and ([\d.]+) touching", out).groups())
    assert 0 <= touching <= listed
    assert "bed: 0/3 stems touch another stem, 0 a wall, 3 (100%) nothing" in out  # one step: still in the air
    on_demand = "cuda" not in str(DEVICE)  # the Simulation's default: on for the CPU, off on CUDA
    bodies, contacts, registers = (1, 1, "-") if on_demand else (64, 256, 128)  # one thread a body (a sphere) on the CPU
    assert (f"segments of 40 steps, 0 steps redone; grid {'on demand' if on_demand else 'every segment'}; "
            f"body blocks of {bodies}, contact blocks of {contacts}, {registers} registers)") in out
    assert "warning: 100% of the stems touch nothing: the bed is still falling" in out
    last = out.strip().splitlines()[-1]
    m = re.fullmatch(r"sphere-steps/s: (\S+)  baseline: (\S+)  ratio: (\S+)", last)
    assert m, last
    ours, base, ratio = map(float, m.groups())
    assert all(math.isfinite(v) and v > 0 for v in (ours, base, ratio))
    assert ratio == pytest.approx(ours / base, rel=6e-3)  # printed to 4, 4 and 3 digits
    # the throughput is spheres x steps / time: the printed ms/step (3 decimals) brackets it
    assert spheres / ((ms + 5e-4) * 1e-3) * (1 - 6e-4) <= ours <= spheres / ((ms - 5e-4) * 1e-3) * (1 + 6e-4)


def test_the_bench_tells_a_falling_bed_from_a_settled_one(script):
    """bed_contacts against the bed's own geometry: laid 20 um above the floor, three stems touch
    nothing; 4 ms later (free fall over 20 um takes 2.0 ms, the first bounce is over by 3 ms) each
    touches the floor."""
    bench = script("bench")
    sim, *_ = bench.run_warpdem(DEVICE, 1, 3, 1, 0, 0)
    assert bench.bed_contacts(sim) == {"stems": 3, "touching_a_stem": 0, "touching_a_wall": 0, "touching_nothing": 3,
                                       "stem_contacts_per_stem": 0.0}
    sim.step(int(4e-3 / sim.dt))
    bed = bench.bed_contacts(sim)
    assert bed["touching_a_wall"] == 3 and bed["touching_nothing"] == 0


def test_scaling_tiny(script, tmp_path, capsys):
    out = tmp_path / "rows.json"
    code = script("scaling").main(["--device", DEVICE, "--worlds", "1,2", "--world-stems", "2", "--stems", "3",
                                   "--steps", "3", "--warmup", "1", "--json", str(out)])
    assert code == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["worlds"], r["stems"]) for r in rows] == [(1, 2), (2, 2), (1, 3)]
    for r in rows:
        assert r["spheres"] == r["worlds"] * r["stems"] * SPHERES_PER_STEM and r["steps"] == 3
        assert math.isfinite(r["seconds"]) and r["seconds"] > 0
        assert r["sphere_steps_per_s"] == pytest.approx(r["spheres"] * 3 / r["seconds"])
        assert r["ms_per_step"] == pytest.approx(r["seconds"] / 3 * 1e3) and r["wall_per_sim_s"] > 0
        assert isinstance(r["builds"], int) and r["builds"] >= 0
        if DEVICE == "cpu":
            assert r["bytes_per_sphere"] is None
    table = [line.split("|")[1:-1] for line in capsys.readouterr().out.splitlines()
             if re.match(r"\| \d", line)]
    assert len(table) == len(rows)
    for cells, r in zip(table, rows):
        assert [int(_number(c)) for c in cells[:3]] == [r["worlds"], r["stems"], r["spheres"]]
        assert _number(cells[3]) == pytest.approx(r["sphere_steps_per_s"], rel=5e-3)


def test_profile_step_tiny(script, capsys):
    mod = script("profile_step")
    launch = wp.launch
    code = mod.main(["--device", DEVICE, "--stems", "2", "--steps", "3", "--warmup", "1"])
    assert code == 0 and wp.launch is launch  # the CPU timer put Warp's launch back
    lines = capsys.readouterr().out.strip().splitlines()
    if DEVICE == "cpu":
        assert "timing: perf_counter around each launch" in lines[0]
    head = next(i for i, line in enumerate(lines) if line.startswith("activity"))
    rows = {}
    for line in lines[head + 1:-1]:
        m = re.fullmatch(r"(.{58}) +(\d+) +([\d.]+) +([\d.]+) +([\d.]+)%", line)
        assert m, line
        rows[m[1].strip()] = (int(m[2]), float(m[3]), float(m[4]), float(m[5]))

    def row(kernel):
        return next(v for k, v in rows.items() if k.endswith(kernel))

    for kernel in ("sphere_contacts", "integrate_bodies"):
        assert row(kernel)[0] == 3, kernel  # once per step
    segments = row("advance_clock")[0]  # once per segment, as is the step's placement of spheres and walls
    assert 1 <= row("build_neighbors")[0] == row("finish_build")[0] == row("spheres_from_bodies")[0] == segments <= 3
    for count, ms, us, share in rows.values():
        assert ms >= 0 and us == pytest.approx(ms / 3 * 1e3, abs=0.2) and 0 <= share <= 100
    assert sum(r[3] for r in rows.values()) == pytest.approx(100.0, abs=0.05 * len(rows) + 0.01)
    per_step = float(re.match(r"device time per step ([\d.]+) us", lines[-1])[1])
    assert per_step > 0 and per_step == pytest.approx(sum(r[1] for r in rows.values()) / 3 * 1e3,
                                                      abs=0.5e-3 * len(rows) / 3 * 1e3 + 0.01)


def test_bench_checks_tiny(script, capsys):
    mod = script("bench_checks")
    assert mod.main(["--device", DEVICE, "--stems", "3", "--repeats", "3"]) == 0
    out = capsys.readouterr().out
    assert "1 world(s) x 3 stems, 3 bodies" in out
    assert re.search(r"^energy check: \d+\.\d{3} ms$", out, re.M) and re.search(r"^status read .*: \d+\.\d{3} ms$", out, re.M)
    hashes = []
    for worlds in ("1", "1", "2"):  # the fill's factories: the same stems again, and world 0 is one of two
        assert mod.main(["--device", DEVICE, "--fill", "0.02", "--preset", "tiny", "--worlds", worlds]) == 0
        out = capsys.readouterr().out
        m = re.search(r"factories: \d+\.\d\d s \(\d+\.\d % of the wall time\), \S+ s a world; placed (\d+), (\d+) poses rejected", out)
        assert m and int(m[1]) > 0, out
        hashes.append(re.search(r"^stem poses sha256 ([0-9a-f]{16})$", out, re.M)[1])
    assert mod.main(["--device", DEVICE, "--fill", "0.02", "--preset", "tiny", "--max-lookahead", "16"]) == 0
    out = capsys.readouterr().out  # drawing ahead (as on CUDA) places the same stems
    assert "poses drawn up to 16 batch(es) ahead" in out and f"stem poses sha256 {hashes[0]}" in out
    assert hashes[0] == hashes[1] != hashes[2]
    with pytest.raises(SystemExit):
        mod.main(["--fill", "0.02", "--max-lookahead", "0", "--device", DEVICE])
    assert "--max-lookahead must lie in [1, 16], got 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        mod.main(["--fill", "0", "--device", DEVICE])
    assert "--fill must be a simulated time in (0, 10] s, got 0.0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        mod.main(["--device", DEVICE, "--repeats", "0"])
    assert "--repeats must be >= 1, got 0" in capsys.readouterr().err


def test_host_profile_tiny(script, tmp_path, capsys):
    """The breakdown of a profiled tiny pile: each row within its parent, two legs added up."""
    import cProfile

    pr = wd.scenarios.preset_variant("tiny", ["stems=6"])
    prof = cProfile.Profile()
    prof.runcall(wd.scenarios.cylinder_lift, preset=pr, seed=0, device=DEVICE, progress=False,
                 checkpoint=tmp_path / "ck.npz")
    prof.dump_stats(tmp_path / "a.pstats")
    mod = script("host_profile")
    assert mod.main([str(tmp_path / "a.pstats"), str(tmp_path / "a.pstats"), "--top", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = {}
    for line in lines[2:]:
        m = re.fullmatch(r"( *)(\S.{0,50}?) +([\d.]+) +([\d.]+)% +(\d+)", line)
        if m:
            rows[m[2]] = (len(m[1]) // 2, float(m[3]), float(m[4]), int(m[5]))
    run = rows["the run (cylinder_lift_batch)"]
    step = rows["Simulation.step"]
    settle = rows["waiting for a chunk and checking it (_settle)"]
    assert run[3] == 2 and run[2] == 100.0  # one call in each of the two files
    assert 0 < settle[1] <= step[1] <= run[1] and rows["checkpoint saves"][3] >= 2
    assert rows["factories (_run_factories)"][3] >= 12  # placement rounds: at least one a stem, in each file
    assert all(0 <= share <= 100.0 for _, _, share, _ in rows.values())
    assert lines[-4] == "the 3 functions of most own time:" and all("s own" in line for line in lines[-3:])
    (tmp_path / "bad.pstats").write_text("not a profile")
    with pytest.raises(SystemExit, match="bad.pstats is not a readable cProfile file"):
        mod.main([str(tmp_path / "bad.pstats")])


def test_reanalyse_study_tables_reproduces_table4(script, tmp_path, capsys):
    out = tmp_path / "report.md"
    assert script("reanalyse_study_tables").main(["--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert out.read_text() == text
    table4 = {m[1]: m.groups()[1:] for m in re.finditer(
        r"^\| (X\d) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ([+-][\d.]+) \| (\w+) \|$", text, re.MULTILINE)}
    assert sorted(table4) == [f"X{k}" for k in range(1, 9)]
    for k, (ss, ss_pub, p, p_pub, effect, verdict) in table4.items():
        assert float(ss) == pytest.approx(study_tables.TABLE4[k][0], abs=0.006), k
        assert float(p) == pytest.approx(study_tables.TABLE4[k][1], abs=6e-4), k
        assert (float(ss_pub), float(p_pub), verdict) == (study_tables.TABLE4[k][0], study_tables.TABLE4[k][1],
                                                          "agrees"), k
    assert float(table4["X4"][2]) == pytest.approx(0.005, abs=1e-4)  # the static friction: the strongest effect
    assert max(table4, key=lambda k: abs(float(table4[k][4]))) == "X4"
    model = re.search(r"Model: SS ([\d.]+) \(published ([\d.]+)\), F [\d.]+, p ([\d.]+)", text)
    assert float(model[1]) == pytest.approx(study_tables.TABLE4["model"][0], abs=0.006)
    assert float(model[3]) == pytest.approx(study_tables.TABLE4["model"][1], abs=6e-4)
    reduced = [k for k in study_tables.EQ9 if k != "intercept"]
    assert f"leaves {', '.join(reduced)}, the same terms as Eq. (9)" in text


def test_optimize_angle_tiny(script, tmp_path, capsys):
    """The real env: one generation of scipy's smallest population (5 worlds) on the tiny preset with 24 stems."""
    out = tmp_path / "ev.csv"
    code = script("optimize_angle").main(["--preset", "tiny", "--override", "stems=24", "--params", "stem_stem_static_friction",
                                          "--popsize", "1", "--generations", "0", "--device", DEVICE,
                                          "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "on the tiny[stems=24] preset" in text
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 5  # one vector-env step of 5 worlds
    for r in rows:
        assert 0.2 <= float(r["stem_stem_static_friction"]) <= 0.6 and 0 < float(r["angle"]) < 90
        assert float(r["error"]) == pytest.approx(float(r["angle"]) - MEASURED_ANGLE)
    best = min(rows, key=lambda r: abs(float(r["error"])))
    m = re.search(r"best: stem_stem_static_friction=(\S+) -> angle error ([\d.]+) deg after 5 simulated tests", text)
    assert m, text
    assert float(m[1]) == pytest.approx(float(best["stem_stem_static_friction"]), rel=1e-3)
    assert float(m[2]) == pytest.approx(abs(float(best["error"])), abs=6e-4)


def test_optimize_angle_stand_in(script, tmp_path, capsys):
    """A dry run on the known response converges, and every evaluation is that response plus seed 0's noise."""
    out = tmp_path / "ev.csv"
    code = script("optimize_angle").main(["--stand-in", "--popsize", "4", "--generations", "10", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "DRY RUN" in text
    best_so_far = [float(v) for v in re.findall(r"best \|error\| so far ([\d.]+) deg", text)]
    assert len(best_so_far) == 11 and best_so_far == sorted(best_so_far, reverse=True)
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 12 * 11  # popsize 4 x 3 coefficients, initial generation + 10
    noise = np.random.default_rng(0).normal(0.0, NOISE_SD)  # every candidate runs on seed 0
    for r in rows:
        p = {n: float(r[n]) for n in SIGNIFICANT}
        assert float(r["angle"]) == pytest.approx(known_response(p) + noise, abs=1e-5)
    assert best_so_far[-1] < 0.2 < best_so_far[0]
    m = re.search(r"-> angle error ([\d.]+) deg after 132 stand-in evaluations \(dry run\)", text)
    assert m and float(m[1]) == pytest.approx(best_so_far[-1], abs=1e-3)


def test_optimize_angle_optimises_replicate_means(script, tmp_path, capsys):
    out = tmp_path / "ev.csv"
    code = script("optimize_angle").main(["--stand-in", "--popsize", "2", "--generations", "2", "--replicates", "3",
                                          "--out", str(out)])
    assert code == 0
    capsys.readouterr()
    mean_noise = np.mean([np.random.default_rng(s).normal(0.0, NOISE_SD) for s in (0, 1, 2)])  # seeds 0 x 3 + r
    for r in csv.DictReader(out.open()):
        p = {n: float(r[n]) for n in SIGNIFICANT}
        assert float(r["angle"]) == pytest.approx(known_response(p) + mean_noise, abs=1e-5)
        assert r["replicates"] == "3" and float(r["angle_sd"]) > 0


def test_reproduce_study_stand_in(script, tmp_path, capsys):
    """The whole pipeline on the stand-in: the right factors, a setting that gives the target, a labelled store."""
    main = script("reproduce_study").main
    assert main(["--stand-in", "--batch-size", "8", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["preset"] == LABEL and summary["target"] == MEASURED_ANGLE
    assert summary["chosen_factors"] == list(SIGNIFICANT)
    truth = known_response(summary["solution"])
    assert truth == pytest.approx(MEASURED_ANGLE, abs=0.3)  # the model's setting really gives the target
    for a in summary["verification_angles"]:  # runs at the setting: the response plus noise of SD 0.1 deg
        assert abs(a - truth) < 4 * NOISE_SD
    assert abs(summary["verification_mean"] - MEASURED_ANGLE) < 0.5
    assert any("DRY RUN" in n for n in summary["notes"])
    report = (tmp_path / "report.md").read_text().splitlines()
    assert report[0].startswith("# Calibration campaign") and report[2].startswith("> **DRY RUN")
    assert f"Chosen for the next stages: {', '.join(SIGNIFICANT)}." in "\n".join(report)
    with (tmp_path / "runs.csv").open() as fh:
        runs = list(csv.DictReader(fh))
    assert len(runs) == 13 + 6 + 16 + 3 and {r["preset"] for r in runs} == {LABEL}
    for r in runs:  # every stored angle is the stand-in's response to the stored parameters and seed
        expected = known_response(json.loads(r["params"])) + np.random.default_rng(int(r["seed"])).normal(0, NOISE_SD)
        assert float(r["angle"]) == pytest.approx(expected, abs=1e-5)
    capsys.readouterr()
    # a real campaign refuses the folder of a dry run, before it simulates anything, naming the difference
    assert main(["--preset", "tiny", "--device", DEVICE, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"campaign.sqlite was filled with preset '{LABEL}', this campaign has preset 'tiny'" in err
    db = sqlite3.connect(tmp_path / "campaign.sqlite")
    assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == len(runs)
    assert db.execute("SELECT COUNT(*) FROM claims").fetchone()[0] == 0
    db.close()
    # and a dry run refuses the folder of a real campaign
    from calibration.campaign import Campaign

    real = tmp_path / "real"
    real.mkdir()
    Campaign(real / "campaign.sqlite", preset="tiny", device=DEVICE, progress=False).close()
    assert main(["--stand-in", "--out", str(real)]) == 2
    assert f"was filled with preset 'tiny', this campaign has preset '{LABEL}'" in capsys.readouterr().err
    assert not (real / "summary.json").exists()


@pytest.mark.skipif(DEVICE != "cpu", reason="the fingerprint is of CPU results")
def test_fingerprint_repeats_to_the_bit_and_changes_with_the_physics(script, capsys, monkeypatch):
    fp = script("fingerprint")
    assert fp.main(["--only", "ball"]) == 0 and fp.main(["--only", "ball"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("ball")]
    assert re.fullmatch(r"ball [0-9a-f]{16}", lines[0]) and lines[0] == lines[1]  # deterministic on the CPU
    import helpers
    original = helpers.ball_scene
    monkeypatch.setattr(helpers, "ball_scene", lambda **kw: original(**{**kw, "restitution": 0.51}))
    assert fp.fingerprint("ball") != lines[0]  # a coefficient 2 % off: another fingerprint
    with pytest.raises(SystemExit, match="--only takes scenes of ball, rodstem, batch, tiny, tiny2"):
        fp.main(["--only", "ball,pile"])


def test_batch_identity_tiny(script, tmp_path, capsys):
    """A world's run equals itself in a batch, with other segments and another skin (the CPU's bits), and the
    comparison sees a run that differs."""
    mod = script("batch_identity")
    out = tmp_path / "identity.json"
    code = mod.main(["--preset", "tiny", "--seed", "3", "--batch", "2", "--segment-steps", "13", "--skin", "0.5",
                     "--body-block", "128", "--again", "--saves", "--override", "stems=12", "--device", DEVICE, "--out", str(out)])
    text = capsys.readouterr().out
    report = json.loads(out.read_text())
    assert set(report["ways"]) == {"alone", "batch", "segment", "skin", "block", "saves", "again"}
    assert report["ways"]["saves"]["checkpoint_saves"] and not report["ways"]["alone"]["checkpoint_saves"]
    assert report["ways"]["again"]["seeds"] == [3, 4] and len(report["ways"]["again"]["angles"]) == 2
    assert report["ways"]["block"]["options"] == {"body_block": 128}
    assert report["ways"]["batch"]["seeds"] == [3, 4] and report["ways"]["segment"]["options"] == {"segment_steps": 13}
    if DEVICE == "cpu":
        assert code == 0 and text.count("same bits at every check") == 6
        assert report["ways"]["again"]["worlds_with_other_angles"] == [] and "0 of 2 differ" in text
        assert report["ways"]["again"]["angles"] == report["ways"]["batch"]["angles"]
        angles = {w["angle"] for w in report["ways"].values()}
        assert len(angles) == 1
    checks = report["ways"]["alone"]["checks"]
    assert checks > 10 and report["ways"]["alone"]["phases"][-1]["name"] == "settle"

    ref, other = mod._Trace(), mod._Trace()
    for trace, shift in ((ref, 0.0), (other, 1e-12)):
        for k in range(3):
            trace.times.append(0.002 * (k + 1))
            trace.phases.append("fill")
            trace.bodies.append(np.full((3, 13), 1.0) + (shift if k == 2 else 0.0))
            trace.active.append(np.array([True, True, k == 2 and shift > 0]))  # a body only one run has created
    other.bodies[2][2, :3] = 1e3  # where it waits parked: not a difference of a body both runs hold
    assert mod.compare(ref, ref) is None
    diff = mod.compare(ref, other)
    assert diff["check"] == 2 and diff["time"] == pytest.approx(0.006)
    assert 0 < diff["max_centre_difference_m"] < 1e-11 and diff["bodies_created"] == [2, 3]
    for bad, message in ((["--batch", "1"], "--batch"), (["--seed", "-1"], "--seed"), (["--skin", "-1"], "--skin"),
                         (["--segment-steps", "2000"], "--segment-steps"), (["--body-block", "32"], "--body-block"),
                         (["--body-block", "96"], "--body-block")):
        with pytest.raises(SystemExit, match=message):
            mod.main(["--preset", "tiny", *bad])


def test_noise_budget_tiny(script, tmp_path, capsys):
    """Two seeds as two worlds: the summary is the statistics of the worlds' angles, and each world is the
    run of its seed alone (bit for bit on the CPU)."""
    out, piles = tmp_path / "budget.json", tmp_path / "piles.npz"
    code = script("noise_budget").main(["--preset", "tiny", "--replicates", "2", "--override", "stems=12", "--seed", "3",
                                        "--set", "stem_stem_static_friction=0.5", "--device", DEVICE, "--quiet",
                                        "--out", str(out), "--piles", str(piles)])
    assert code == 0
    text = capsys.readouterr().out
    d = json.loads(out.read_text())
    angles = [r["angle"] for r in d["runs"]]
    assert d["seeds"] == [3, 4] and d["preset"] == "tiny[stems=12]" and d["preset_settings"]["stems"] == 12
    assert d["params"]["stem_stem_static_friction"] == 0.5 and d["params"]["stem_poisson"] == 0.35
    assert d["summary"]["mean"] == pytest.approx(np.mean(angles)) and d["summary"]["sd"] == pytest.approx(np.std(angles, ddof=1))
    assert f"replicate SD {np.std(angles, ddof=1):.2f} deg" in text
    energies = [r["energy_per_stem"] for r in d["runs"]]  # how still the piles were: printed from the runs
    assert all(e > 0 for e in energies)
    assert (f"at measurement: kinetic energy per stem {np.mean(energies):.3g} J on average "
            f"(at most {max(energies):.3g} J)") in text
    import dataclasses

    from warpdem.scenarios import cylinder_lift
    alone = cylinder_lift({"stem_stem_static_friction": 0.5}, preset=dataclasses.replace(PRESETS["tiny"], stems=12),
                          seed=4, device=DEVICE, progress=False)
    if DEVICE == "cpu":
        assert alone.angle == angles[1]
    from warpdem.piles import load_piles
    x, r = load_piles(piles)[1]
    np.testing.assert_allclose(x, alone.final_state.sphere_positions, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(r, alone.final_state.sphere_radii)
    with pytest.raises(SystemExit, match="override is FIELD=VALUE"):
        script("noise_budget").main(["--preset", "tiny", "--override", "colour=3"])


def test_noise_budget_compares_two_budgets_unpaired_and_by_seed(script, tmp_path, capsys):
    mod = script("noise_budget")
    params = {"stem_stem_static_friction": 0.27}

    def budget(name, angles, settings):
        runs = [{"seed": k, "angle": v, "params": params, "preset_settings": settings,
                 "methods": {"cone": {"angle": v}, "flank": {"angle": v - 1.0}}} for k, v in angles.items()]
        path = tmp_path / name
        path.write_text(json.dumps({"preset": settings["name"], "preset_settings": settings, "params": params, "runs": runs}))
        return str(path)

    a = budget("a.json", {0: 10.0, 1: 12.0, 2: 14.0}, {"name": "paper[x]", "stiffness_scale": 0.1})
    b = budget("b.json", {0: 9.0, 1: 10.0, 2: 13.0, 3: 20.0}, {"name": "paper", "stiffness_scale": 1.0})
    out = tmp_path / "d.json"
    assert mod.main(["--compare", a, b, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "they differ in: stiffness_scale (0.1 / 1.0)" in text
    rec = json.loads(out.read_text())
    cone = rec["methods"]["cone"]
    assert cone["unpaired"]["mean"] == pytest.approx(12.0 - 13.0) and cone["paired_seeds"] == [0, 1, 2]
    assert cone["paired"]["mean"] == pytest.approx(4.0 / 3.0) and cone["paired"]["n"] == 3
    va, vb = np.var([10, 12, 14], ddof=1) / 3, np.var([9, 10, 13, 20], ddof=1) / 4
    assert cone["unpaired"]["se"] == pytest.approx(math.sqrt(va + vb))
    lo, hi = cone["unpaired"]["ci95"]
    assert lo < -1.0 < hi and hi - lo > 2 * 1.96 * math.sqrt(va + vb)  # a t quantile, wider than the normal one
    assert rec["methods"]["flank"]["paired"]["mean"] == pytest.approx(4.0 / 3.0)
    two = tmp_path / "two.json"
    two.write_text(json.dumps({"preset": "paper", "preset_settings": {}, "points": {
        "middle": {"params": params, "runs": []}, "optimum": {"params": params, "runs": []}}}))
    with pytest.raises(SystemExit, match="a budget of 2 points; compare single-point budgets"):
        mod.main(["--compare", str(two), b])


def test_noise_budget_two_points_in_one_batch(script, tmp_path, capsys):
    """--point middle --point optimum: both sets as worlds of one batch, the same seeds at each, each point
    summarised as alone, and the paired difference optimum - middle from the seed-by-seed differences."""
    out, piles = tmp_path / "budget.json", tmp_path / "piles.npz"
    code = script("noise_budget").main(["--preset", "tiny", "--replicates", "2", "--override", "stems=12", "--seed", "3",
                                        "--point", "middle", "--point", "optimum", "--device", DEVICE, "--quiet",
                                        "--out", str(out), "--piles", str(piles)])
    assert code == 0
    text = capsys.readouterr().out
    d = json.loads(out.read_text())
    mid, opt = d["points"]["middle"], d["points"]["optimum"]
    assert [r["seed"] for r in mid["runs"]] == [r["seed"] for r in opt["runs"]] == d["seeds"] == [3, 4]
    assert mid["params"]["stem_stem_static_friction"] == 0.4 and opt["params"]["stem_stem_static_friction"] == 0.27
    assert [r["params"] for r in opt["runs"]] == [opt["params"]] * 2
    diffs = [o["angle"] - m["angle"] for o, m in zip(opt["runs"], mid["runs"])]
    assert d["difference"]["of"] == "optimum - middle" and d["difference"]["n"] == 2
    assert d["difference"]["mean"] == pytest.approx(np.mean(diffs))
    assert d["difference"]["sd"] == pytest.approx(np.std(diffs, ddof=1))
    lo, hi = d["difference"]["ci95"]
    assert lo < np.mean(diffs) < hi
    assert opt["summary"]["mean"] == pytest.approx(np.mean([r["angle"] for r in opt["runs"]]))
    assert "optimum - middle:" in text and d["wall_time_per_world"] == pytest.approx(d["wall_time"] / 4)
    assert (tmp_path / "piles_middle.npz").exists() and (tmp_path / "piles_optimum.npz").exists()
    one = tmp_path / "one.json"  # one seed: the difference has no SD or interval, and says so
    assert script("noise_budget").main(["--preset", "tiny", "--replicates", "1", "--override", "stems=12",
                                        "--point", "middle", "--point", "optimum", "--device", DEVICE, "--quiet",
                                        "--out", str(one)]) == 0
    assert "(one seed: no SD or interval)" in capsys.readouterr().out
    assert json.loads(one.read_text())["difference"]["sd"] is None
    # --merge: the seed-0 batch and the seeds-3-4 batch joined are one budget of seeds 0, 3, 4 at each point
    joined = tmp_path / "joined.json"
    assert script("noise_budget").main(["--merge", str(one), str(out), "--out", str(joined)]) == 0
    j, o = json.loads(joined.read_text()), json.loads(one.read_text())
    assert j["seeds"] == [0, 3, 4] and [m["file"] for m in j["merged_from"]] == ["one.json", "budget.json"]
    for name in ("middle", "optimum"):
        angles = [o["points"][name]["runs"][0]["angle"]] + [r["angle"] for r in d["points"][name]["runs"]]
        assert [r["seed"] for r in j["points"][name]["runs"]] == [0, 3, 4]
        assert j["points"][name]["summary"]["mean"] == pytest.approx(np.mean(angles))
        assert j["points"][name]["summary"]["sd"] == pytest.approx(np.std(angles, ddof=1))
    assert j["difference"]["n"] == 3 and j["wall_time"] == pytest.approx(d["wall_time"] + o["wall_time"])
    with pytest.raises(SystemExit, match="seed 3 at point 'middle' is already in another budget"):
        script("noise_budget").main(["--merge", str(out), str(out), "--out", str(joined)])
    other = tmp_path / "other.json"
    other.write_text(json.dumps({**o, "preset_settings": {**o["preset_settings"], "stems": 13}}))
    with pytest.raises(SystemExit, match="preset settings differ from .* in stems"):
        script("noise_budget").main(["--merge", str(out), str(other), "--out", str(joined)])
    moved = {**o, "points": {**o["points"], "optimum": {**o["points"]["optimum"], "params": {
        **o["points"]["optimum"]["params"], "stem_stem_static_friction": 0.3}}}}
    other.write_text(json.dumps(moved))
    with pytest.raises(SystemExit, match="point 'optimum' has other parameters .*stem_stem_static_friction"):
        script("noise_budget").main(["--merge", str(out), str(other), "--out", str(joined)])
    with pytest.raises(SystemExit, match="--merge needs --out"):
        script("noise_budget").main(["--merge", str(out)])
    with pytest.raises(SystemExit, match="give --optimum or --point, not both"):
        script("noise_budget").main(["--preset", "tiny", "--optimum", "--point", "middle"])


def test_reliability_tiny(script, tmp_path, capsys):
    """The input-fuzzing harness's tiny mode: every entry point tried, every bad class empty, the table written."""
    table = tmp_path / "table.md"
    code = script("reliability").main(["--examples", "5", "--markdown", str(table)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "every class closed" in out
    rows = [line.split("|")[1:-1] for line in table.read_text().splitlines()[2:]]
    names = [r[0].strip() for r in rows[:-1]]
    for entry in ("Material", "Plane", "Factory", "Scene.add_wall", "Simulation.step", "measure.repose_angle",
                  "scenarios.cylinder_lift", "env.step (single)", "cli: warpdem pile"):
        assert entry in names
    for r in rows[:-1]:
        tried, good, refused, *bad = (int(c.strip()) for c in r[1:])
        assert tried == 5 and good + refused == tried and not any(bad), r



def test_study_path_tiny(script, tmp_path, capsys):
    """Two points of the study's path, two replicates each, through a campaign store; a second call
    finds every run stored; a variant of the preset is refused by the store of another."""
    out = tmp_path / "path"
    args = ["--preset", "tiny", "--override", "stems=12", "--replicates", "2", "--points", "centre,1", "--device",
            DEVICE, "--out", str(out), "--quiet"]
    assert script("study_path").main(args) == 0
    text = capsys.readouterr().out
    d = json.loads((out / "path.json").read_text())
    cmp = d["comparison"]
    assert d["preset"] == "tiny[stems=12]" and [r["point"] for r in cmp["table"]] == ["centre", "1"]
    assert [r["study"] for r in cmp["table"]] == [38.29, 29.16]
    runs = d["runs"]
    assert sorted(r["seed"] for r in runs) == [0, 1, 2, 3]  # seed + replicate * points + point
    for row in cmp["table"]:
        mine = [r["angle"] for r in runs if r["row"] == ["centre", "1"].index(row["point"])]
        assert row["mean"] == pytest.approx(np.mean(mine)) and row["offset"] == pytest.approx(np.mean(mine) - row["study"])
    assert "| centre | 0.4 | 0.1 | 0.3 | 38.29 |" in text and "RMS difference" in (out / "path.md").read_text()
    assert script("study_path").main(args) == 0  # all stored: nothing simulated again
    assert json.loads((out / "path.json").read_text())["runs"] == runs
    capsys.readouterr()
    assert script("study_path").main(args[:3] + ["stems=16"] + args[4:]) == 2
    assert "was filled with preset 'tiny[stems=12]', this campaign has preset 'tiny[stems=16]'" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="points must be distinct labels among centre, 1, 2"):
        script("study_path").main(["--points", "centre,9"])


def test_compare_calibration_tiny(script, tmp_path, capsys):
    """One seed of the DOE path and of the Bayesian calibration on the stand-in: the counts and errors
    the table shows are those of the runs in each method's store."""
    out = tmp_path / "cmp"
    assert script("compare_calibration").main(["--stand-in", "--seeds", "1", "--methods", "doe,bayes",
                                               "--out", str(out)]) == 0
    text = capsys.readouterr().out
    d = json.loads((out / "compare.json").read_text())
    doe, bay = d["runs"]
    assert doe["method"] == "doe" and doe["runs"] == 38 and d["tolerance"] == 0.1
    assert doe["reached"] == (doe["error"] <= 0.1)
    stored = sqlite3.connect(out / "bayes_0" / "campaign.sqlite").execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    assert bay["runs"] == stored and bay["reached"] == (bay["error"] <= 0.1)
    assert bay["reached"] and bay["runs"] < doe["runs"]  # seed 0: 24 runs against the DOE path's 38
    assert "| bayes | " in text and "| doe | " in text
    with pytest.raises(SystemExit, match="--methods takes some of doe, bayes, optuna"):
        script("compare_calibration").main(["--stand-in", "--methods", "grid"])
    with pytest.raises(SystemExit, match="give --tolerance"):
        script("compare_calibration").main(["--preset", "tiny"])


def test_compare_calibration_names_a_missing_library_before_any_trial(script, tmp_path, monkeypatch):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "optuna" else real(name, *a))
    with pytest.raises(SystemExit, match=r"--methods optuna needs optuna: pip install '\.\[compare\]'"):
        script("compare_calibration").main(["--stand-in", "--seeds", "1", "--out", str(tmp_path / "c")])
    assert not (tmp_path / "c").exists()  # nothing was run


def test_compare_calibration_grainlearning_needs_its_own_environment(script, tmp_path, monkeypatch):
    """GrainLearning is no extra (it pins numpy < 2): its absence is named with where to install it."""
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "grainlearning" else real(name, *a))
    with pytest.raises(SystemExit, match="--methods grainlearning needs grainlearning: pip install grainlearning in an "
                                         "environment of its own"):
        script("compare_calibration").main(["--stand-in", "--methods", "grainlearning", "--out", str(tmp_path / "g")])
    assert not (tmp_path / "g").exists()


def test_compare_calibration_grainlearning_counts_its_runs(script, tmp_path):
    """Where GrainLearning is installed (its own environment): one trial on the stand-in; every run it counts,
    ensembles and checks alike, is in its store, and its recommendation is a setting inside the study's ranges."""
    pytest.importorskip("grainlearning")
    out = tmp_path / "gl"
    assert script("compare_calibration").main(["--stand-in", "--seeds", "1", "--methods", "grainlearning",
                                               "--out", str(out)]) == 0
    r = json.loads((out / "compare.json").read_text())["runs"][0]
    stored = sqlite3.connect(out / "grainlearning_0" / "campaign.sqlite").execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    assert r["runs"] == stored and r["runs"] % 9 == 0  # ensembles of 8 and one check an iteration
    assert r["reached"] == (r["error"] <= 0.1)
    from warpdem.study import STUDY_SPACE
    for name, value in r["setting"].items():
        lo, hi = STUDY_SPACE.ranges[name]
        assert lo <= value <= hi, name
