"""The campaign store: runs found by what determines them, the store's settings, claims shared by
concurrent runners, and campaigns killed mid-batch (by an exception and by SIGKILL) resumed.

All but the first test run on calibration.standin's known-response stand-in through ``env_factory``;
the subprocess tests use a stand-in env that sleeps in its step and logs every run it computes.
"""

import json
import re
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from calibration import designs, standin
from calibration.campaign import RUN_FORMAT, SCHEMA_VERSION, Campaign, StoreSettingsError, run_key, vector_env_factory
from helpers import DEVICE
from warpdem.scenarios import PRESETS
from warpdem.study import STUDY_SPACE

ROOT = Path(__file__).resolve().parent.parent
FACTORS = {"stem_stem_static_friction": (0.2, 0.6), "stem_stem_rolling_friction": (0.05, 0.15)}


def _design(steps=2, **kw):
    return designs.steepest_ascent({"stem_stem_static_friction": 1.0, "stem_stem_rolling_friction": 1.0}, FACTORS,
                                   steps=steps, method="equal", **kw)


def _expected(res: pd.DataFrame, noise_sd=standin.NOISE_SD) -> np.ndarray:
    """The stand-in's angle for each stored run's parameters and seed."""
    return np.array([standin.known_response({n: r[n] for n in STUDY_SPACE.names})
                     + np.random.default_rng(int(r["seed"])).normal(0.0, noise_sd) for _, r in res.iterrows()])


def _count(store, table) -> int:
    db = sqlite3.connect(store)
    try:
        return db.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0]
    finally:
        db.close()


def _stand_in(store, **kw):
    factory = standin.env_factory()
    return Campaign(store, env_factory=factory, progress=False, **kw), factory


def test_campaign_commits_each_run_and_resumes_a_campaign_killed_by_an_exception(tmp_path):
    """The real env (tiny preset): the batch in flight when the campaign dies is released, the rest kept."""
    store = tmp_path / "c.sqlite"
    calls = {"n": 0}
    real = vector_env_factory("tiny", DEVICE)

    def env_that_dies_on_the_second_batch(names, n, fixed):
        env = real(names, n, fixed)
        step = env.step

        def dying_step(actions):
            calls["n"] += 1
            if calls["n"] == 2:
                raise KeyboardInterrupt("killed")
            return step(actions)

        env.step = dying_step
        return env

    camp = Campaign(store, preset="tiny", device=DEVICE, batch_size=1, progress=False,
                    env_factory=env_that_dies_on_the_second_batch)
    with pytest.raises(KeyboardInterrupt):
        camp.run(_design(2, start=-0.5, stop=0.5), "path", seed=5)
    camp.close()
    db = sqlite3.connect(store)
    rows = db.execute("SELECT key, seed, preset, params, versions, result, description FROM runs").fetchall()
    assert db.execute("SELECT COUNT(*) FROM claims").fetchone()[0] == 0  # the dead batch's claim was released
    db.close()
    assert len(rows) == 1  # the first run was committed before the second batch died
    key, seed, preset, params, versions, result, description = rows[0]
    params = json.loads(params)
    assert (seed, preset) == (5, "tiny") and set(params) == set(STUDY_SPACE.names)
    assert params["stem_stem_static_friction"] == pytest.approx(0.3)
    assert key == run_key(params, PRESETS["tiny"].to_dict(), 5)
    assert json.loads(description)["preset"] == PRESETS["tiny"].to_dict()
    assert json.loads(description)["format"] == RUN_FORMAT
    assert {"warpdem", "sources", "warp", "gymnasium", "statsmodels"} <= set(json.loads(versions))
    assert json.loads(result)["wall_time"] > 0  # the vector env's info["wall_time"], s

    again = Campaign(store, preset="tiny", device=DEVICE, batch_size=1, progress=False)
    done_before = again.done("path")
    res = again.run(_design(2, start=-0.5, stop=0.5), "path", seed=5)
    assert done_before == {(0, 0)} and again.done("path") == {(0, 0), (1, 0)}
    assert list(res["seed"]) == [5, 6] and np.all((res["angle"] > 0) & (res["angle"] < 90))
    np.testing.assert_allclose(res["stem_stem_rolling_friction"], [0.075, 0.125])
    assert res["key"].iloc[0] == key
    csv = pd.read_csv(again.export_csv(tmp_path / "runs.csv"))
    assert len(csv) == 2 and {"design", "row", "replicate", "key", "seed", "angle", "params", "result"} <= set(csv.columns)
    again.close()


# the runner of the subprocess tests: a stand-in campaign whose env sleeps in its step (argv[3]: the
# sleep of each step, the last repeated) and logs "<pid> <seed>" for every run it computes
_RUNNER = r"""
import json, os, sys, time
from pathlib import Path
from calibration import designs, standin
from calibration.campaign import Campaign

store, log, delays, steps, batch = sys.argv[1], sys.argv[2], [float(d) for d in sys.argv[3].split(",")], \
    int(sys.argv[4]), int(sys.argv[5])
go = Path(store).with_suffix(".go")

class Slow(standin.StandInVectorEnv):
    calls = 0
    def _run(self, params, seeds):
        with open(log + ".start", "a") as fh:
            fh.write(f"{os.getpid()} {' '.join(map(str, seeds))}\n")
        time.sleep(delays[min(Slow.calls, len(delays) - 1)])
        Slow.calls += 1
        out = super()._run(params, seeds)
        with open(log, "a") as fh:
            fh.write("".join(f"{os.getpid()} {s}\n" for s in seeds))
        return out

class Factory(standin.StandInFactory):
    def make(self, names, n, fixed):
        return Slow(n, params=list(names), fixed=fixed, noise_sd=self.noise_sd)

if len(sys.argv) > 6:  # wait for the parent's go, so that two runners start together
    Path(sys.argv[6]).write_text("ready")
    while not go.exists():
        time.sleep(0.01)
design = designs.steepest_ascent({"stem_stem_static_friction": 1.0, "stem_stem_rolling_friction": 1.0},
                                 {"stem_stem_static_friction": (0.2, 0.6), "stem_stem_rolling_friction": (0.05, 0.15)},
                                 steps=steps, method="equal")
camp = Campaign(store, env_factory=Factory(), batch_size=batch, progress=False, poll_interval=0.05, wait_timeout=60)
res = camp.run(design, "path", seed=3)
print(json.dumps(res.to_dict("records")))
"""


def _runner(store, log, delays, steps, batch, ready=None):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    args = [sys.executable, "-c", _RUNNER, str(store), str(log), delays, str(steps), str(batch)]
    return subprocess.Popen(args + ([str(ready)] if ready else []), cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _logged(log) -> list[tuple[int, int]]:
    """(pid, seed) of every run the runners computed."""
    return [tuple(map(int, line.split())) for line in Path(log).read_text().splitlines()] if Path(log).exists() else []


def test_a_campaign_killed_mid_batch_loses_and_duplicates_nothing(tmp_path):
    """SIGKILL inside the second batch: the first stays stored, the dead runner's claims are taken
    over, and the rerun computes exactly the four runs that were missing."""
    store, log = tmp_path / "c.sqlite", tmp_path / "computed.log"
    proc = _runner(store, log, "0,120", steps=6, batch=2)  # the first batch at once, the second sleeps
    try:
        deadline = time.monotonic() + 120
        while not (Path(f"{log}.start").exists() and len(Path(f"{log}.start").read_text().splitlines()) == 2):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the runner never reached its second batch"
            time.sleep(0.02)
        assert _count(store, "runs") == 2 and _count(store, "claims") == 2  # inside the second batch
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    first = _logged(log)
    assert [s for _, s in first] == [3, 4]  # the first batch: rows 0 and 1 on seeds 3 and 4
    db = sqlite3.connect(store)
    (owner,) = {o for (o,) in db.execute("SELECT owner FROM claims")}
    kept = db.execute("SELECT key, angle FROM runs ORDER BY seed").fetchall()
    db.close()
    assert owner.startswith(f"{socket.gethostname()}:{proc.pid}:")  # the dead runner's claims

    camp, factory = _stand_in(store, batch_size=2, wait_timeout=20)  # a claim not taken over: TimeoutError
    res = camp.run(_design(6), "path", seed=3)
    assert sum(e.runs for e in factory.made) == 4  # only the missing runs
    assert list(res["seed"]) == list(range(3, 9)) and list(res["row"]) == list(range(6))
    np.testing.assert_allclose(res["angle"], _expected(res), atol=1e-9)
    assert [tuple(r) for r in res[["key", "angle"]].iloc[:2].itertuples(index=False)] == kept
    camp.close()
    assert _count(store, "runs") == 6 and _count(store, "claims") == 0


def test_two_runners_on_one_store_compute_every_run_once(tmp_path):
    """Two processes start the same design on one new store at once: both finish with the full,
    identical results, every run computed exactly once, and both took a share of the work."""
    store, log = tmp_path / "c.sqlite", tmp_path / "computed.log"
    ready = [tmp_path / "ready0", tmp_path / "ready1"]
    procs = [_runner(store, log, "0.3", steps=8, batch=1, ready=r) for r in ready]
    try:
        deadline = time.monotonic() + 120
        while not all(r.exists() for r in ready):
            for p in procs:
                assert p.poll() is None, p.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.02)
        store.with_suffix(".go").write_text("go")
        outs = [p.communicate(timeout=120) for p in procs]
    finally:
        for p in procs:
            p.kill()
            p.wait()
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
    results = [pd.DataFrame(json.loads(out)) for out, _ in outs]
    computed = _logged(log)
    assert sorted(s for _, s in computed) == list(range(3, 11))  # each of the 8 runs once
    assert {pid for pid, _ in computed} == {p.pid for p in procs}  # both runners computed some
    for res in results:
        assert list(res["seed"]) == list(range(3, 11)) and list(res["row"]) == list(range(8))
        np.testing.assert_allclose(res["angle"], _expected(res), atol=1e-9)
    pd.testing.assert_frame_equal(results[0], results[1])
    assert _count(store, "runs") == 8 and _count(store, "claims") == 0


def test_a_runner_waits_for_live_claims_and_takes_over_stale_ones(tmp_path):
    store = tmp_path / "c.sqlite"
    camp, factory = _stand_in(store, batch_size=4, wait_timeout=0.3, poll_interval=0.05)
    natural = designs.to_natural(_design(3))
    keys = [run_key({n: natural[n].iloc[i] for n in FACTORS}, standin.LABEL, i, {"stand_in_noise_sd": standin.NOISE_SD})
            for i in range(3)]
    other = f"{socket.gethostname()}:{os.getpid()}:another-runner"  # alive: this very process
    db = sqlite3.connect(store)
    db.executemany("INSERT INTO claims VALUES (?, ?, ?)", [(k, other, time.time()) for k in keys[1:]])
    db.commit()
    with pytest.raises(TimeoutError, match=r"2 run\(s\) of design 'path' .* claimed by runners still running "
                                           rf"\({other}\) and none finished in wait_timeout = 0.3 s"):
        camp.run(_design(3), "path")
    assert sum(e.runs for e in factory.made) == 1  # the unclaimed run was computed, the claimed ones not
    # the claims grow older than claim_timeout (6 h): taken over
    db.execute("UPDATE claims SET claimed_at = ?", (time.time() - 6 * 3600 - 60,))
    db.commit()
    db.close()
    res = camp.run(_design(3), "path")
    assert sum(e.runs for e in factory.made) == 3 and list(res["row"]) == [0, 1, 2]
    np.testing.assert_allclose(res["angle"], _expected(res), atol=1e-9)
    camp.close()
    assert _count(store, "claims") == 0


def test_a_store_finds_runs_by_what_determines_them_not_by_design_name(tmp_path):
    """design6 then design8 under one name, and under two names: only the right rows, with the
    right parameters; a run is shared only where its parameters and seed are the same."""
    camp, factory = _stand_in(tmp_path / "c.sqlite", batch_size=16)
    six, eight = _design(6), _design(8)
    camp.run(six, "path")
    with pytest.warns(UserWarning, match="design 'path' .* registered with other rows"):
        res = camp.run(eight, "path")
    natural = designs.to_natural(eight)
    assert len(res) == 8 and list(res["row"]) == list(range(8)) and list(res["seed"]) == list(range(8))
    for n in FACTORS:
        np.testing.assert_array_equal(res[n], natural[n])
    np.testing.assert_allclose(res["angle"], _expected(res), atol=1e-9)
    pd.testing.assert_frame_equal(camp.results("path"), res)
    # row 0 (both ends at -1, seed 0) is the one run the two designs share
    assert sum(e.runs for e in factory.made) == 6 + 7
    # the same designs under their own names: nothing new to compute, each its own rows
    r6, r8 = camp.run(six, "path6"), camp.run(eight, "path8")
    assert sum(e.runs for e in factory.made) == 13
    pd.testing.assert_frame_equal(r8, res)
    for n in FACTORS:
        np.testing.assert_array_equal(r6[n], designs.to_natural(six)[n])
    assert len(camp.results("path6")) == 6 and len(camp.results("path8")) == 8
    # a replicate is another seed: new runs; the fixed coefficients enter the key
    with pytest.warns(UserWarning, match="design 'path6' .* registered with other rows, replicates or seed"):
        rep = camp.run(six, "path6", replicates=2)
    assert len(rep) == 12 and list(rep["seed"]) == list(range(12)) and sum(e.runs for e in factory.made) == 19
    assert np.all(rep["stem_poisson"] == 0.35)
    csv = pd.read_csv(camp.export_csv(tmp_path / "runs.csv"))
    assert sorted(csv.groupby("design").size().items()) == [("path", 8), ("path6", 12), ("path8", 8)]
    camp.close()
    fixed, f2 = _stand_in(tmp_path / "fixed.sqlite", fixed={"stem_poisson": 0.4})
    res = fixed.run(six, "path6")
    assert np.all(res["stem_poisson"] == 0.4) and not set(res["key"]) & set(r6["key"])
    assert sum(e.runs for e in f2.made) == 6
    fixed.close()


def test_results_never_return_rows_beyond_the_design(tmp_path):
    camp, factory = _stand_in(tmp_path / "c.sqlite")
    camp.run(_design(8), "path", replicates=2)
    with pytest.warns(UserWarning, match="registered with other rows"):
        res = camp.run(_design(6), "path")
    assert sum(e.runs for e in factory.made) == 16 + 5  # design6 row 0 on seed 0 is design8's
    for got in (res, camp.results("path")):
        assert len(got) == 6 and list(got["row"]) == list(range(6)) and set(got["replicate"]) == {0}
        np.testing.assert_array_equal(got["stem_stem_static_friction"],
                                      designs.to_natural(_design(6))["stem_stem_static_friction"])
    assert camp.done("path") == {(i, 0) for i in range(6)}
    assert len(pd.read_csv(camp.export_csv(tmp_path / "path.csv", "path"))) == 6
    assert _count(tmp_path / "c.sqlite", "runs") == 21  # the runs of design8 stay, found by key if asked again
    with pytest.raises(ValueError, match="no design named 'nope' in store .*; known: path"):
        camp.results("nope")
    camp.close()


def test_a_store_refuses_other_settings_naming_the_difference(tmp_path, monkeypatch):
    store = tmp_path / "c.sqlite"
    Campaign(store, preset="tiny", device=DEVICE, progress=False).close()  # records its settings
    with pytest.raises(StoreSettingsError, match=r"store .*c.sqlite was filled with preset 'tiny', this campaign "
                                                 r"has preset 'paper'"):
        Campaign(store, preset="paper", progress=False)
    with pytest.raises(ValueError, match=r"other fixed coefficients: fixed\['stem_poisson'\] = 0.35 in the store, "
                                         r"0.4 here"):
        Campaign(store, preset="tiny", fixed={"stem_poisson": 0.4}, progress=False)
    with pytest.raises(ValueError, match="filled with preset 'tiny', this campaign has preset 'stand-in'"):
        Campaign(store, env_factory=standin.env_factory(), progress=False)
    # the same settings (the middle given explicitly is the default) and another device open it
    again = Campaign(store, preset="tiny", device="cuda", fixed={"stem_poisson": 0.35}, progress=False)
    assert again.settings()["device"] == DEVICE and again.settings()["preset_settings"] == PRESETS["tiny"].to_dict()
    again.close()
    # a preset whose definition changed since the store was filled
    import dataclasses

    monkeypatch.setitem(PRESETS, "tiny", dataclasses.replace(PRESETS["tiny"], stems=30))
    with pytest.raises(ValueError, match="preset 'tiny' as it was defined then, which differs from its definition "
                                         "now: stems = 40 in the store, 30 here"):
        Campaign(store, preset="tiny", progress=False)
    # the stand-in's noise is one of its settings
    Campaign(tmp_path / "s.sqlite", env_factory=standin.env_factory(0.1), progress=False).close()
    with pytest.raises(ValueError, match="filled with other conventions: stand_in_noise_sd = 0.1 in the store, "
                                         "0.2 here"):
        Campaign(tmp_path / "s.sqlite", env_factory=standin.env_factory(0.2), progress=False)


def test_a_store_of_the_old_schema_is_refused(tmp_path):
    store = tmp_path / "old.sqlite"
    db = sqlite3.connect(store)
    db.execute("CREATE TABLE runs (design TEXT, row INTEGER, replicate INTEGER, seed INTEGER, preset TEXT, "
               "PRIMARY KEY (design, row, replicate))")
    db.commit()
    db.close()
    with pytest.raises(StoreSettingsError, match="older format .* start a new store"):
        Campaign(store, preset="tiny", progress=False)
    (tmp_path / "junk.sqlite").write_text("not a database, not at all" * 10)
    with pytest.raises(StoreSettingsError, match="is not a campaign store"):
        Campaign(tmp_path / "junk.sqlite", preset="tiny", progress=False)
    db = sqlite3.connect(tmp_path / "other.sqlite")
    db.execute("CREATE TABLE things (x)")
    db.commit()
    db.close()
    with pytest.raises(StoreSettingsError, match="other.sqlite is not a campaign store .*tables things"):
        Campaign(tmp_path / "other.sqlite", preset="tiny", progress=False)


def test_campaign_bad_input_names_the_argument(tmp_path):
    store = tmp_path / "c.sqlite"
    for kw, msg in [({"batch_size": 0}, "batch_size must be an integer >= 1, got 0"),
                    ({"wait_timeout": -1}, r"wait_timeout must be a finite number > 0 or None, got -1"),
                    ({"claim_timeout": 0}, "claim_timeout must be a finite number > 0, got 0"),
                    ({"poll_interval": "x"}, "poll_interval must be a finite number > 0, got 'x'"),
                    ({"preset": "huge"}, r"preset must be one of paper, quick, tiny or a Preset \(or give an env_factory\), got 'huge'"),
                    ({"preset": "tiny", "env_factory": standin.env_factory()},
                     "preset 'tiny' differs from the env_factory's preset 'stand-in'"),
                    ({"fixed": {"stem_poisson": 0.9}}, r"fixed\['stem_poisson'\] must lie in \[0.2, 0.5\], got 0.9"),
                    ({"env_factory": 3}, "env_factory must be a callable"),
                    ({"preset": ["tiny"]}, r"preset must be a preset name \(a non-empty string\), a Preset or None, got \['tiny'\]"),
                    ({"wall_limit": 0}, "wall_limit must be a finite number > 0 or None, got 0"),
                    ({"checkpoint_dir": 3}, "checkpoint_dir must be a folder path or None, got 3"),
                    ({"fixed": [0.3]}, r"fixed must be a dict of coefficient values by name or None, got \[0.3\]")]:
        with pytest.raises(ValueError, match=msg):
            Campaign(store, progress=False, **kw)
    assert not store.exists()  # refused before the store was created
    camp, _ = _stand_in(store)
    for kw, msg in [({"replicates": 0}, "replicates must be an integer >= 1, got 0"),
                    ({"seed": -1}, "seed must be an integer >= 0, got -1"),
                    ({"name": ""}, "name must be a non-empty string, got ''")]:
        with pytest.raises(ValueError, match=msg):
            camp.run(_design(), **{"name": "path", **kw})
    with pytest.raises(ValueError, match=r"design row 0\['stem_poisson'\] must lie in \[0.2, 0.5\], got 0.1"):
        camp.run(designs.steepest_ascent({"stem_poisson": 1.0}, {"stem_poisson": (0.1, 0.5)}, steps=2), "bad")
    with pytest.raises(ValueError, match="design must carry its factor ranges"):
        camp.run(pd.DataFrame({"stem_poisson": [0.0]}), "bare")
    camp.close()


def test_opening_a_new_store_waits_for_another_runner_creating_it(tmp_path):
    """SQLite answers "database is locked" at once (no busy wait) to a connection that switches a new
    file to WAL while another holds the write lock: the campaign retries until the lock is gone."""
    store = tmp_path / "c.sqlite"
    other = sqlite3.connect(store, isolation_level=None, check_same_thread=False)
    other.execute("BEGIN IMMEDIATE")  # another runner creating the store
    with pytest.raises(sqlite3.OperationalError, match="locked"):
        sqlite3.connect(store, isolation_level=None, timeout=30).execute("PRAGMA journal_mode=WAL")
    timer = threading.Timer(0.5, lambda: other.execute("COMMIT"))
    timer.start()
    try:
        t0 = time.monotonic()
        camp, _ = _stand_in(store)
        assert time.monotonic() - t0 >= 0.4
        assert camp.settings()["schema"] == SCHEMA_VERSION
        camp.close()
    finally:
        timer.join()
        other.close()


def test_a_campaign_in_pieces_resumes_its_cut_off_batch_and_matches_one_run(tmp_path):
    """A preset variant (8 stems), two runs in one batch: a campaign whose wall limit cuts the batch
    off stores nothing and saves the batch; the same campaign run again resumes it (the same piles,
    bit for bit on the CPU, as a campaign run at once)."""
    from calibration.campaign import CampaignPaused
    from warpdem.scenarios import preset_variant

    pr = preset_variant("tiny", ["stems=8"])
    design = _design(2, start=-0.5, stop=0.5)
    whole = Campaign(tmp_path / "whole.sqlite", preset=pr, device=DEVICE, batch_size=2, progress=False)
    t0 = time.monotonic()
    ref = whole.run(design, "path", seed=5)
    took = time.monotonic() - t0
    whole.close()

    store, ck = tmp_path / "pieces.sqlite", tmp_path / "ck"
    first = Campaign(store, preset=pr, device=DEVICE, batch_size=2, progress=False, wall_limit=0.3 * took,
                     checkpoint_dir=ck)
    with pytest.raises(CampaignPaused, match=r"design 'path' \(0/2 runs stored\); the batch in flight was saved"):
        first.run(design, "path", seed=5)
    first.close()
    assert _count(store, "runs") == 0 and _count(store, "claims") == 0 and len(list(ck.glob("batch-*.npz"))) == 1
    second = Campaign(store, preset=pr, device=DEVICE, batch_size=2, progress=False, checkpoint_dir=ck)
    res = second.run(design, "path", seed=5)
    assert second.settings()["preset"] == "tiny[stems=8]" and second.settings()["preset_settings"]["stems"] == 8
    second.close()
    assert list(ck.glob("batch-*.npz")) == []  # removed once the batch completed
    assert list(res["key"]) == list(ref["key"])
    if DEVICE == "cpu":
        assert list(res["angle"]) == list(ref["angle"])
    with pytest.raises(StoreSettingsError, match="preset 'tiny\\[stems=8\\]', this campaign has preset 'tiny'"):
        Campaign(store, preset="tiny", device=DEVICE, progress=False)


def test_the_progress_line_times_the_batch(tmp_path, capsys):
    from helpers import slow_stand_in_factory

    camp = Campaign(tmp_path / "c.sqlite", env_factory=slow_stand_in_factory(0.3), batch_size=2, progress=True)
    camp.run(_design(2), "path", seed=0)
    camp.close()
    took = float(re.search(r"path: 2/2 runs stored \(batch of 2 worlds in ([\d.]+) s\)", capsys.readouterr().out)[1])
    assert took >= 0.3


def test_a_batch_the_store_refuses_releases_its_claims(tmp_path):
    class Lying(standin.StandInVectorEnv):
        def step(self, actions):
            out = super().step(actions)
            out[4]["seed"] = out[4]["seed"] + 1  # the env says it ran other seeds
            return out

    class Factory(standin.StandInFactory):
        def make(self, names, n, fixed):
            return Lying(n, params=list(names), fixed=fixed, noise_sd=self.noise_sd)

    store = tmp_path / "c.sqlite"
    camp = Campaign(store, env_factory=Factory(), batch_size=2, progress=False)
    with pytest.raises(RuntimeError, match="not the run it was asked for"):
        camp.run(_design(4), "path", seed=0)
    camp.close()
    assert _count(store, "runs") == 0 and _count(store, "claims") == 0


def test_the_wall_limit_holds_while_waiting_for_other_runners(tmp_path):
    """Every missing run claimed by a live runner: a campaign with a wall limit pauses at its limit
    instead of waiting (for wait_timeout or for ever)."""
    from calibration.campaign import CampaignPaused

    store = tmp_path / "c.sqlite"
    first, _ = _stand_in(store, batch_size=4)
    keys = [p.key for p in first._plan(_design(4), 1, 0)[1]]
    first._register(_design(4), "path", *first._plan(_design(4), 1, 0), 1, 0)
    first._claim(keys)  # a live runner (this process, another owner) holds every run
    waiting, _ = _stand_in(store, batch_size=4, wall_limit=0.3, wait_timeout=30, poll_interval=0.05)
    t0 = time.monotonic()
    with pytest.raises(CampaignPaused, match=r"0/4 runs stored"):
        waiting.run(_design(4), "path", seed=0)
    assert time.monotonic() - t0 < 5
    waiting.close()
    first.close()


def test_batches_finished_beside_a_failed_one_are_stored(tmp_path):
    """A runner with two batches in flight whose first fails while the second has finished: the
    finished one is stored, the failed one's claims released, and the error raised."""
    from calibration.campaign import run_batch

    class Ticket:
        def __init__(self, fails, outcome):
            self.fails, self.outcome = fails, outcome

    class TwoAtOnce:
        capacity = 2

        def submit(self, factory, names, n, fixed, params, seeds, checkpoint_dir, wall_limit):
            return Ticket(3 in seeds, run_batch(factory(names, n, fixed), params, seeds))

        def wait(self, tickets):  # the failed batch is reported first
            return next((t for t in tickets if t.fails), tickets[0])

        def ready(self, tickets):
            return list(tickets)

        def get(self, ticket):
            if ticket.fails:
                raise ValueError("the batch failed")
            return ticket.outcome

        def cancel(self, tickets):
            pass

    store = tmp_path / "c.sqlite"
    camp = Campaign(store, env_factory=standin.env_factory(), batch_size=2, progress=False, executor=TwoAtOnce())
    with pytest.raises(ValueError, match="the batch failed"):
        camp.run(_design(4), "path", seed=3)
    camp.close()
    db = sqlite3.connect(store)
    assert sorted(s for (s,) in db.execute("SELECT seed FROM runs")) == [5, 6]  # the finished batch
    assert db.execute("SELECT COUNT(*) FROM claims").fetchone()[0] == 0
    db.close()
