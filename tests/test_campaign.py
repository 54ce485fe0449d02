"""The campaign store: batches through the vector env, every run committed, a killed run resumed."""

import json
import sqlite3

import numpy as np
import pandas as pd
import pytest

from calibration import designs
from calibration.campaign import Campaign
from helpers import DEVICE


def _design():
    d = designs.steepest_ascent({"stem_stem_static_friction": 1.0, "stem_stem_rolling_friction": 1.0},
                                {"stem_stem_static_friction": (0.2, 0.6), "stem_stem_rolling_friction": (0.05, 0.15)},
                                steps=2, method="equal", start=-0.5, stop=0.5)
    return d


def test_campaign_commits_each_run_and_resumes_a_killed_campaign(tmp_path, monkeypatch):
    store = tmp_path / "c.sqlite"
    camp = Campaign(store, preset="tiny", device=DEVICE, batch_size=1, progress=False)
    calls = {"n": 0}
    real = camp._env

    def env_that_dies_on_the_second_batch(names, n):
        env = real(names, n)
        step = env.step

        def dying_step(actions):
            calls["n"] += 1
            if calls["n"] == 2:
                raise KeyboardInterrupt("killed")
            return step(actions)

        env.step = dying_step
        return env

    monkeypatch.setattr(camp, "_env", env_that_dies_on_the_second_batch)
    with pytest.raises(KeyboardInterrupt):
        camp.run(_design(), "path", seed=5)
    camp.close()
    rows = sqlite3.connect(store).execute("SELECT row, replicate, seed, preset, params, versions, result "
                                          "FROM runs").fetchall()
    assert len(rows) == 1  # the first run was committed before the second batch died
    row, rep, seed, preset, params, versions, result = rows[0]
    assert (row, rep, seed, preset) == (0, 0, 5, "tiny")
    assert json.loads(params)["stem_stem_static_friction"] == pytest.approx(0.3)
    assert {"warpdem", "warp", "gymnasium", "statsmodels"} <= set(json.loads(versions))
    assert json.loads(result)["wall_time"] > 0  # the vector env's info["wall_time"], s

    again = Campaign(store, preset="tiny", device=DEVICE, batch_size=1, progress=False)
    done_before = again.done("path")
    res = again.run(_design(), "path", seed=5)
    assert done_before == {(0, 0)} and again.done("path") == {(0, 0), (1, 0)}
    assert list(res["seed"]) == [5, 6] and np.all((res["angle"] > 0) & (res["angle"] < 90))
    np.testing.assert_allclose(res["stem_stem_rolling_friction"], [0.075, 0.125])
    csv = pd.read_csv(again.export_csv(tmp_path / "runs.csv"))
    assert len(csv) == 2 and {"design", "seed", "angle", "params", "result"} <= set(csv.columns)
    again.close()
