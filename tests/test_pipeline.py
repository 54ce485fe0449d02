"""The study pipeline's logic (screening -> path -> Box-Behnken -> models -> solve -> verification ->
report) on calibration.standin's stand-in vector env with a known response, so that every decision
can be checked.

The real env is exercised by tests/test_campaign.py and tests/test_envs.py; a whole campaign on the
tiny preset takes about 16 minutes on the CPU, too long for the suite.
"""

import json

import numpy as np
import pytest

from calibration import pipeline, standin
from calibration.campaign import Campaign, CampaignPaused
from calibration.standin import LABEL, SIGNIFICANT, known_response
from helpers import slow_stand_in_factory


def test_study_pipeline_finds_the_factors_and_the_setting(tmp_path):
    factory = standin.env_factory()  # calibration.standin's known response, noise SD 0.1 deg
    opts = pipeline.StudyOptions(preset=LABEL, batch_size=8, env_factory=factory)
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
    assert sum(e.steps for e in factory.made) == 2 + 1 + 2 + 1
    assert sum(e.runs for e in factory.made) == 13 + 6 + 16 + 3
    # a second call finds every run in the store and simulates nothing
    before = len(factory.made)
    assert pipeline.reproduce_study(tmp_path, opts)["verification_angles"] == summary["verification_angles"]
    assert len(factory.made) == before


def test_replicates_feed_every_fit_and_the_verification_reports_its_spread(tmp_path):
    """Two replicates of every design point: the Box-Behnken fit sees every run (a real pure error
    with one degree of freedom per repeated point), the path reports SDs, the verification its SD."""
    factory = standin.env_factory()
    opts = pipeline.StudyOptions(preset=LABEL, batch_size=16, env_factory=factory, replicates=2)
    summary = pipeline.reproduce_study(tmp_path, opts)
    assert summary["replicates"] == 2 and summary["chosen_factors"] == list(SIGNIFICANT)
    assert sum(e.runs for e in factory.made) == 2 * (13 + 6 + 16) + 3
    import pandas as pd
    runs = pd.read_csv(tmp_path / "runs.csv")
    bbd = runs[runs["design"] == "box_behnken"]
    assert len(bbd) == 32 and bbd["seed"].nunique() == 32
    # the response-surface fit used all 32 runs: 13 distinct points (12 edges + the centre), 19 pure-error df
    from calibration.analysis import response_surface
    data = pd.DataFrame([json.loads(p) for p in bbd["params"]])[list(SIGNIFICANT)]
    data["angle"] = bbd["angle"].to_numpy()
    fit = response_surface(data, summary["bbd_ranges"], "angle")
    assert fit.fit.nobs == 32 and fit.lack_of_fit["pure_error_df"] == 32 - 13
    sd = summary["verification_sd"]
    assert 0 < sd < 4 * standin.NOISE_SD
    lo, hi = summary["verification_ci95"]
    assert lo < summary["verification_mean"] < hi
    report = (tmp_path / "report.md").read_text()
    assert "2 replicate(s) of every design point" in report and "95 % CI of the mean" in report


def test_the_stand_in_is_its_stated_response_and_noise():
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
    assert env.steps == 1 and env.runs == 400
    with pytest.raises(ValueError, match="noise_sd must be finite and >= 0, got -0.1"):
        standin.env_factory(-0.1)
    factory = standin.env_factory(0.2)
    made = factory(("stem_stem_rolling_friction",), 3, {"stem_poisson": 0.3})
    assert (factory.preset, factory.settings, factory.made) == (LABEL, {"stand_in_noise_sd": 0.2}, [made])
    assert made.num_envs == 3 and made.noise_sd == 0.2 and made.param_names == ("stem_stem_rolling_friction",)


def test_a_store_never_mixes_stand_in_and_simulated_runs(tmp_path):
    """The store's settings refuse a stand-in store for a real campaign and the reverse, before anything runs."""
    dry, real = tmp_path / "dry.sqlite", tmp_path / "real.sqlite"
    Campaign(dry, env_factory=standin.env_factory(), progress=False).close()
    Campaign(real, preset="tiny", device="cpu", progress=False).close()
    with pytest.raises(ValueError, match=rf"dry.sqlite was filled with preset '{LABEL}', this campaign has preset "
                                         "'tiny'"):
        Campaign(dry, preset="tiny", device="cpu", progress=False)
    with pytest.raises(ValueError, match=rf"real.sqlite was filled with preset 'tiny', this campaign has preset "
                                         f"'{LABEL}'"):
        Campaign(real, env_factory=standin.env_factory(), progress=False)
    with pytest.raises(ValueError, match=rf"preset 'tiny' differs from the env_factory's preset '{LABEL}'"):
        pipeline.reproduce_study(tmp_path / "out", pipeline.StudyOptions(preset="tiny", env_factory=standin.env_factory()))



def test_a_campaign_run_in_pieces_ends_as_one_run_and_runs_nothing_twice(tmp_path):
    """Each call stops at its wall limit (CampaignPaused); calls repeated until the campaign ends give
    the summary of one uninterrupted campaign, every run computed once; the transfer check runs the
    study's own optimum."""
    one = pipeline.reproduce_study(tmp_path / "one", pipeline.StudyOptions(
        preset=LABEL, batch_size=8, env_factory=standin.env_factory(), transfer_runs=2))
    factory = slow_stand_in_factory(0.3)
    opts = dict(preset=LABEL, batch_size=8, env_factory=factory, transfer_runs=2, wall_limit=0.4)
    pauses = 0
    while True:
        try:
            pieces = pipeline.reproduce_study(tmp_path / "pieces", pipeline.StudyOptions(**opts))
            break
        except CampaignPaused as paused:
            assert paused.stored < paused.total
            pauses += 1
            assert pauses < 20
    assert pauses >= 2
    assert sum(e.runs for e in factory.made) == 13 + 6 + 16 + 3 + 2  # nothing run twice
    assert {k: v for k, v in pieces.items() if k != "notes"} == {k: v for k, v in one.items() if k != "notes"}
    t = one["study_optimum"]
    from warpdem.study import STUDY_OPTIMUM
    assert len(t["angles"]) == 2 and t["mean"] == pytest.approx(known_response(dict(STUDY_OPTIMUM)), abs=0.5)
    assert "## 6. Transfer check: the study's own optimum" in (tmp_path / "one" / "report.md").read_text()
    with pytest.raises(ValueError, match="verify_preset needs the real env"):
        pipeline.reproduce_study(tmp_path / "x", pipeline.StudyOptions(preset=LABEL, env_factory=factory,
                                                                       verify_preset="paper"))
