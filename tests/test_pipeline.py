"""The study pipeline's logic (screening -> path -> Box-Behnken -> models -> solve -> verification ->
report) on calibration.standin's stand-in vector env with a known response, so that every decision
can be checked.

The real env is exercised by tests/test_campaign.py and tests/test_envs.py; a whole campaign on the
tiny preset takes about 16 minutes on the CPU, too long for the suite.
"""

import json

import numpy as np
import pytest

from calibration import pipeline
from calibration.standin import SIGNIFICANT, campaigns_use_stand_in, known_response


@pytest.fixture
def stand_in():
    """Every Campaign runs on calibration.standin's known response (noise SD 0.1 deg); the envs made."""
    with campaigns_use_stand_in() as made:
        yield made


def test_study_pipeline_finds_the_factors_and_the_setting(tmp_path, stand_in):
    opts = pipeline.StudyOptions(preset="tiny", device="cpu", batch_size=8)
    summary = pipeline.reproduce_study(tmp_path, opts)
    assert summary["chosen_factors"] == ["stem_stem_static_friction", "stem_stem_rolling_friction",
                                         "stem_steel_rolling_friction"] == list(SIGNIFICANT)
    # the model's setting really gives the target
    assert known_response(summary["solution"]) == pytest.approx(30.82, abs=0.3)
    # three verification runs of noise SD 0.1 deg: their mean is within 0.5 deg (8.7 SD of the mean)
    assert abs(summary["verification_mean"] - 30.82) < 0.5 and summary["relative_error"] < 0.02
    lo, hi = summary["prediction_interval"]
    assert lo < 30.82 < hi
    for f in ("report.md", "pareto.png", "contours.png", "ridge.png", "verification.png", "runs.csv",
              "campaign.sqlite", "summary.json"):
        assert (tmp_path / f).stat().st_size > 0, f
    report = (tmp_path / "report.md").read_text()
    assert "## 1. Plackett-Burman screening" in report and "## 5. Verification" in report
    assert json.loads((tmp_path / "summary.json").read_text())["chosen_factors"] == summary["chosen_factors"]
    # 13 + 6 + 16 + 3 runs in batches of at most 8 worlds
    assert sum(e.steps for e in stand_in) == 2 + 1 + 2 + 1
    # a second call finds every run in the store and simulates nothing
    before = len(stand_in)
    pipeline.reproduce_study(tmp_path, opts)
    assert len(stand_in) == before


def test_the_stand_in_is_its_stated_response_and_noise():
    from calibration.campaign import Campaign
    from calibration.standin import NOISE_SD, StandInVectorEnv

    env = StandInVectorEnv(400, params=["stem_stem_static_friction"], fixed={"stem_poisson": 0.3})
    env.reset(seed=7)
    obs, reward, terminated, _, info = env.step(np.full((400, 1), 0.4))
    noise = obs[:, 0] - known_response({"stem_stem_static_friction": 0.4})
    assert np.std(noise) == pytest.approx(NOISE_SD, rel=0.15) and abs(np.mean(noise)) < 4 * NOISE_SD / np.sqrt(400)
    assert noise[0] == pytest.approx(np.random.default_rng(7).normal(0, NOISE_SD), abs=1e-5)  # seed s + i
    assert list(info["seed"]) == list(range(7, 407)) and terminated.all()
    assert np.all(info["stem_poisson"] == 0.3) and np.all(info["stem_stem_static_friction"] == 0.4)
    assert reward == pytest.approx(-np.abs(info["angle"] - 30.82))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"stem_stem_static_friction must lie in \[0.2, 0.6\]"):
        env.step(np.full((400, 1), 0.7))  # the real env's range check
    original = Campaign._env
    with campaigns_use_stand_in():
        assert Campaign._env is not original
    assert Campaign._env is original


def test_a_store_never_mixes_stand_in_and_simulated_runs(tmp_path):
    import sqlite3

    from calibration.standin import LABEL, check_store

    check_store(tmp_path / "missing.sqlite", stand_in=True)  # a new store takes either
    for preset, ok_for_stand_in in ((LABEL, True), ("tiny", False)):
        path = tmp_path / f"{preset}.sqlite"
        db = sqlite3.connect(path)
        db.execute("CREATE TABLE runs (preset TEXT)")
        db.execute("INSERT INTO runs VALUES (?)", (preset,))
        db.commit()
        db.close()
        good, bad = (True, False) if ok_for_stand_in else (False, True)
        check_store(path, stand_in=good)
        with pytest.raises(ValueError, match="stand-in" if ok_for_stand_in else "simulated runs"):
            check_store(path, stand_in=bad)
