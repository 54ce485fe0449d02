"""Campaigns on Ray (calibration.ray_runner): a local Ray on the CPU, stand-in envs; a worker killed
mid-task is retried, every run lands in the store once, and the results equal a run without Ray."""

import os
import sqlite3
import time

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from calibration import designs, standin  # noqa: E402
from calibration.campaign import Campaign  # noqa: E402
from calibration.ray_runner import RayRunner  # noqa: E402
from warpdem.study import STUDY_SPACE  # noqa: E402

FACTORS = {"stem_stem_static_friction": (0.2, 0.6), "stem_stem_rolling_friction": (0.05, 0.15)}


@pytest.fixture(scope="module")
def runner():
    r = RayRunner(init={"num_cpus": 2})

    @ray.remote(num_cpus=1)
    def warm():
        time.sleep(1.0)
        return os.getpid()

    assert len(set(ray.get([warm.remote(), warm.remote()]))) == 2  # two workers up before the campaigns
    yield r
    r.shutdown()


def _design(steps):
    return designs.steepest_ascent({"stem_stem_static_friction": 1.0, "stem_stem_rolling_friction": 1.0}, FACTORS,
                                   steps=steps, method="equal")


def test_a_campaign_on_ray_survives_a_killed_worker_and_runs_nothing_twice(runner, tmp_path):
    log, marker = tmp_path / "log", tmp_path / "killed"

    class Killing(standin.StandInVectorEnv):  # pickled by value into the workers
        def _run(self, params, seeds):
            with open(log, "a") as fh:
                fh.write(f"start {os.getpid()} {' '.join(map(str, seeds))}\n")
            if 9 in seeds and not os.path.exists(marker):  # the batch of seed 9: its worker dies, once
                open(marker, "w").write("x")
                os._exit(1)
            time.sleep(0.3)  # long enough that the two workers run batches side by side
            out = super()._run(params, seeds)
            with open(log, "a") as fh:
                fh.write(f"done {os.getpid()} {' '.join(map(str, seeds))}\n")
            return out

    class Factory(standin.StandInFactory):
        def make(self, names, n, fixed):
            return Killing(n, params=list(names), fixed=fixed, noise_sd=self.noise_sd)

    assert runner.capacity == 2
    camp = Campaign(tmp_path / "ray.sqlite", env_factory=Factory(), batch_size=2, progress=False, executor=runner)
    res = camp.run(_design(8), "path", seed=3)
    camp.close()
    plain = Campaign(tmp_path / "plain.sqlite", env_factory=standin.env_factory(), batch_size=2, progress=False)
    ref = plain.run(_design(8), "path", seed=3)
    plain.close()
    assert list(res["key"]) == list(ref["key"]) and list(res["angle"]) == list(ref["angle"])
    lines = [ln.split() for ln in log.read_text().splitlines()]
    starts = [tuple(map(int, ln[2:])) for ln in lines if ln[0] == "start"]
    done = sorted(int(s) for ln in lines if ln[0] == "done" for s in ln[2:])
    assert done == list(range(3, 11))  # every run computed to the end exactly once
    assert starts.count((9, 10)) == 2 and marker.exists()  # the killed batch, retried
    assert len({ln[1] for ln in lines if ln[0] == "done"}) >= 2  # in more than one worker process
    db = sqlite3.connect(tmp_path / "ray.sqlite")
    assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 8
    assert db.execute("SELECT COUNT(*) FROM claims").fetchone()[0] == 0
    db.close()
    for _, r in res.iterrows():
        p = {n: r[n] for n in STUDY_SPACE.names}
        assert r["angle"] == pytest.approx(standin.known_response(p) + np.random.default_rng(int(r["seed"])).normal(
            0.0, standin.NOISE_SD), abs=1e-5)


def test_a_failing_task_releases_its_claims_and_a_rerun_computes_only_the_rest(runner, tmp_path):
    class Failing(standin.StandInVectorEnv):
        def _run(self, params, seeds):
            if 4 in seeds:
                raise ValueError("the env failed")
            return super()._run(params, seeds)

    class Factory(standin.StandInFactory):
        def make(self, names, n, fixed):
            return Failing(n, params=list(names), fixed=fixed, noise_sd=self.noise_sd)

    store = tmp_path / "c.sqlite"
    camp = Campaign(store, env_factory=Factory(), batch_size=1, progress=False, executor=runner)
    with pytest.raises(ValueError, match="the env failed"):
        camp.run(_design(4), "path", seed=3)
    camp.close()
    db = sqlite3.connect(store)
    assert db.execute("SELECT COUNT(*) FROM claims").fetchone()[0] == 0
    db.close()
    again = Campaign(store, env_factory=standin.env_factory(), batch_size=1, progress=False, executor=runner)
    res = again.run(_design(4), "path", seed=3)
    again.close()
    assert list(res["seed"]) == [3, 4, 5, 6]


def test_the_runner_refuses_bad_settings():
    for kw, msg in [({"num_cpus": 0}, "num_cpus must be a number > 0"), ({"num_gpus": -1}, "num_gpus must be"),
                    ({"max_retries": -1}, "max_retries must be an integer >= 0"),
                    ({"capacity": 0}, "capacity must be an integer >= 1 or None"), ({"address": 3}, "address must be")]:
        with pytest.raises(ValueError, match=msg):
            RayRunner(**kw)
    with pytest.raises(ValueError, match="executor must be None or a runner"):
        Campaign("unused.sqlite", env_factory=standin.env_factory(), executor=object())


def test_the_command_line_runs_a_calibration_on_ray(runner, tmp_path, capsys):
    """``warpdem calibrate bayes --stand-in --ray``: the same answer as without Ray, batches split
    over the Ray tasks; the Ray the caller started stays up."""
    import json

    from warpdem import cli
    args = ["calibrate", "bayes", "--stand-in", "--max-runs", "40"]
    assert cli.main(args + ["--out", str(tmp_path / "plain")]) == 0
    assert cli.main(args + ["--out", str(tmp_path / "ray"), "--ray"]) == 0
    assert "Ray: 2 batch(es) at once" in capsys.readouterr().out
    plain, on_ray = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("plain", "ray"))
    assert on_ray["best"] == plain["best"] and on_ray["runs"] == plain["runs"]
    assert ray.is_initialized()
