"""The study pipeline's logic (screening -> path -> Box-Behnken -> models -> solve -> verification ->
report) on a stand-in vector env with a known response, so that every decision can be checked.

The real env is exercised by tests/test_campaign.py and tests/test_envs.py; a whole campaign on the
tiny preset takes about 16 minutes on the CPU, too long for the suite.
"""

import json

import numpy as np
import pytest

from calibration import pipeline
from calibration.campaign import Campaign
from warpdem.study import PARAMETER_RANGES


def true_angle(p):
    """A response like the study's: static and both rolling frictions matter, with curvature."""
    return (12.0 + 30.0 * p["stem_stem_static_friction"] + 90.0 * p["stem_stem_rolling_friction"]
            + 20.0 * p["stem_steel_rolling_friction"] - 300.0 * (p["stem_stem_rolling_friction"] - 0.1) ** 2)


class StandInVectorEnv:
    """The vector env's interface with ``true_angle`` plus seeded noise of 0.1 deg."""

    def __init__(self, names, n, fixed):
        self.param_names, self.num_envs, self.fixed = tuple(names), n, fixed
        self.steps = 0

    def reset(self, seed):
        self.seeds = list(seed)
        return np.zeros((self.num_envs, 1), np.float32), {}

    def step(self, actions):
        self.steps += 1
        info = {n: np.zeros(self.num_envs) for n in PARAMETER_RANGES}
        angles = []
        for i, row in enumerate(np.asarray(actions)):
            p = {n: 0.5 * sum(r) for n, r in PARAMETER_RANGES.items()}
            p.update(self.fixed)
            p.update(dict(zip(self.param_names, row)))
            for n in PARAMETER_RANGES:
                info[n][i] = p[n]
            angles.append(true_angle(p) + np.random.default_rng(self.seeds[i]).normal(0, 0.1))
        a = np.array(angles)
        info.update({"spread": np.zeros(self.num_envs), "sector_angles": np.zeros((self.num_envs, 4)),
                     "pile_height": np.ones(self.num_envs), "pile_radius": np.ones(self.num_envs),
                     "simulated_time": np.ones(self.num_envs), "wall_time": 0.0})
        return a.astype(np.float32).reshape(-1, 1), -np.abs(a - 30.82), np.ones(self.num_envs, bool), \
            np.zeros(self.num_envs, bool), info


@pytest.fixture
def stand_in(monkeypatch):
    made = []

    def env(self, names, n):
        e = StandInVectorEnv(names, n, {k: v for k, v in self.fixed.items() if k not in names})
        made.append(e)
        return e

    monkeypatch.setattr(Campaign, "_env", env)
    return made


def test_study_pipeline_finds_the_factors_and_the_setting(tmp_path, stand_in):
    opts = pipeline.StudyOptions(preset="tiny", device="cpu", batch_size=8)
    summary = pipeline.reproduce_study(tmp_path, opts)
    assert summary["chosen_factors"] == ["stem_stem_static_friction", "stem_stem_rolling_friction",
                                         "stem_steel_rolling_friction"]
    p = {n: 0.5 * sum(r) for n, r in PARAMETER_RANGES.items()}
    p.update(summary["solution"])
    assert true_angle(p) == pytest.approx(30.82, abs=0.3)  # the model's setting really gives the target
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
