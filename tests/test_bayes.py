"""calibration.bayes on the stand-in (a known response plus seeded noise): it reaches the target,
its consistent set is consistent, it names what the data do not identify, and a killed calibration
resumes from the store to the same answer without running anything twice."""

import numpy as np
import pytest

from calibration import bayes, standin
from calibration.campaign import Campaign
from calibration.standin import known_response
from warpdem.study import MEASURED_ANGLE


def _camp(path, factory=None):
    return Campaign(path, env_factory=factory or standin.env_factory(), progress=False)


def test_bayes_reaches_the_target_and_reports_the_consistent_set(tmp_path):
    camp = _camp(tmp_path / "c.sqlite")
    r = bayes.calibrate(camp, target_sd=0.5, batch=8, max_runs=64, seed=0, progress=False)
    assert r.converged and r.runs <= 64 and abs(r.best_mean - MEASURED_ANGLE) <= r.tolerance == 0.5
    assert abs(known_response(r.best) - MEASURED_ANGLE) < 0.5  # the best guess really gives the target
    assert r.replicate_sd == pytest.approx(standin.NOISE_SD, rel=0.5)  # the GP found the noise it was not told
    truth = np.array([known_response(dict(zip(r.params, row))) for row in r.samples[list(r.params)].to_numpy()])
    assert abs(truth.mean() - MEASURED_ANGLE) < 0.3 and 0.2 < truth.std() < 1.0  # consistent within +- 0.5 deg
    assert np.mean(np.abs(truth - MEASURED_ANGLE) < 1.5) > 0.95
    ident = r.identified
    assert bool(ident.loc["stem_stem_static_friction", "identified"])  # 12 deg over its range
    assert not bool(ident.loc["stem_steel_rolling_friction", "identified"])  # 4 deg over its range: not pinned
    assert [h.design for h in r.history] == [f"bayes/{i}" for i in range(len(r.history))]
    assert sum(len(camp.results(h.design)) for h in r.history) == r.runs
    camp.close()


class _Dies(Exception):
    pass


class _DyingFactory(standin.StandInFactory):
    """Stand-in envs whose ``die_at``-th step (counted over all envs) raises."""

    def __init__(self, die_at=None):
        super().__init__()
        self.die_at, self.steps = die_at, 0

    def make(self, names, n, fixed):
        env = super().make(names, n, fixed)
        step, owner = env.step, self

        def counted(actions):
            owner.steps += 1
            if owner.steps == owner.die_at:
                raise _Dies()
            return step(actions)

        env.step = counted
        return env


def test_a_killed_calibration_resumes_from_the_store_to_the_same_answer(tmp_path):
    one = bayes.calibrate(_camp(tmp_path / "one.sqlite"), batch=6, max_runs=60, seed=3, progress=False)
    dying = _DyingFactory(die_at=3)
    with pytest.raises(_Dies):
        bayes.calibrate(_camp(tmp_path / "two.sqlite", dying), batch=6, max_runs=60, seed=3, progress=False)
    again = _DyingFactory()
    two = bayes.calibrate(_camp(tmp_path / "two.sqlite", again), batch=6, max_runs=60, seed=3, progress=False)
    assert two.best == one.best and two.runs == one.runs and two.best_mean == one.best_mean
    assert sum(e.runs for e in dying.made) + sum(e.runs for e in again.made) == one.runs  # nothing twice
    assert sum(e.runs for e in again.made) < one.runs  # the stored batches were not rerun


def test_bayes_refuses_bad_input(tmp_path):
    camp = _camp(tmp_path / "c.sqlite")
    for kw, msg in [({"target": 95}, r"target must lie in \(0, 90\) deg, got 95"),
                    ({"batch": 1}, r"batch must lie in \[2, 4096\]"),
                    ({"max_runs": 8, "batch": 8}, r"max_runs must lie in \[9, 1000000\]"),  # a best guess must run
                    ({"ranges": {"stem_poisson": (0.2, 0.3)}}, "ranges names stem_poisson, which are not calibrated"),
                    ({"params": ["colour"]}, "unknown parameter 'colour'"),
                    ({"ranges": {"stem_stem_static_friction": (0.1, 0.3)}},
                     r"ranges\['stem_stem_static_friction'\] must be \(low, high\) with 0.2 <= low < high <= 0.6"),
                    ({"tolerance": 0}, r"tolerance must lie in \(0, 90\) deg")]:
        with pytest.raises(ValueError, match=msg):
            bayes.calibrate(camp, progress=False, **kw)
    camp.close()


def test_the_command_line_calibrates_by_either_path(tmp_path, capsys):
    """``warpdem calibrate bayes|doe --stand-in``: a report, figures and summary; run again, it resumes
    from the store (the same answer, nothing simulated: the stored runs are found)."""
    import json

    from warpdem import cli
    out = tmp_path / "bayes"
    assert cli.main(["calibrate", "bayes", "--stand-in", "--out", str(out), "--max-runs", "40"]) == 0
    text = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] and summary["runs"] <= 40 and "Bayesian calibration: converged" in text
    for f in ("report.md", "consistent_set.png", "posterior_samples.csv", "campaign.sqlite"):
        assert (out / f).stat().st_size > 0, f
    report = (out / "report.md").read_text()
    assert "DRY RUN" in report and "## What the data identify" in report
    assert cli.main(["calibrate", "bayes", "--stand-in", "--out", str(out), "--max-runs", "40"]) == 0
    assert json.loads((out / "summary.json").read_text())["best"] == summary["best"]
    assert "batch of" not in capsys.readouterr().out  # every batch found in the store
    doe = tmp_path / "doe"
    assert cli.main(["calibrate", "doe", "--stand-in", "--out", str(doe)]) == 0
    assert "DOE path: setting" in capsys.readouterr().out and (doe / "report.md").exists()
    for argv, msg in [(["--target", "95"], r"--target must lie in \(0, 90\) deg"),
                      (["--replicates", "0"], "--replicates must be >= 1"),
                      (["--override", "stems=x"], "stems takes an integer")]:
        with pytest.raises(SystemExit, match=msg):
            cli.main(["calibrate", "bayes", "--out", str(tmp_path / "x")] + argv)



def test_a_sharp_posterior_and_a_noiseless_response_do_not_break_the_proposals(tmp_path):
    """No noise and no measurement uncertainty: the posterior weights underflow to zero almost
    everywhere; the proposals still come, the answer is the target, and undefined numbers are None
    in the summary (valid JSON)."""
    import json

    camp = Campaign(tmp_path / "c.sqlite", env_factory=standin.env_factory(0.0), progress=False)
    r = bayes.calibrate(camp, target_sd=0.0, batch=6, max_runs=30, seed=1, progress=False)
    assert abs(known_response(r.best) - MEASURED_ANGLE) < 0.05
    text = json.dumps(r.summary(), allow_nan=False)
    assert json.loads(text)["history"][0]["predicted"] is None
    assert [d["coefficient"] for d in r.summary()["identified"]] == list(r.params)
    camp.close()
