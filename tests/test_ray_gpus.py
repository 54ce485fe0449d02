"""One batch per GPU (issue 17's placement, for any number of GPUs): a local Ray that declares four
logical GPUs, tasks of ``num_gpus=1``; each batch runs in a worker that Ray has given one GPU of its
own (``CUDA_VISIBLE_DEVICES``), at most one batch per GPU at a time, and the results equal a run
without Ray. On a host with real GPUs the same code puts each batch on its own card."""

import os
import time

import pytest

ray = pytest.importorskip("ray")

from calibration import designs, standin  # noqa: E402
from calibration.campaign import Campaign  # noqa: E402
from calibration.ray_runner import RayRunner  # noqa: E402

FACTORS = {"stem_stem_static_friction": (0.2, 0.6), "stem_stem_rolling_friction": (0.05, 0.15)}


def test_batches_are_placed_one_per_gpu(tmp_path):
    if ray.is_initialized():
        ray.shutdown()
    runner = RayRunner(num_gpus=1, num_cpus=0.5, init={"num_cpus": 2, "num_gpus": 4})
    log = tmp_path / "log"
    try:
        assert runner.capacity == 4  # one batch per GPU

        class Placed(standin.StandInVectorEnv):
            def _run(self, params, seeds):
                t0 = time.time()
                time.sleep(0.4)
                with open(log, "a") as fh:
                    fh.write(f"{os.environ.get('CUDA_VISIBLE_DEVICES')} {t0} {time.time()} {seeds[0]}\n")
                return super()._run(params, seeds)

        class Factory(standin.StandInFactory):
            def make(self, names, n, fixed):
                return Placed(n, params=list(names), fixed=fixed, noise_sd=self.noise_sd)

        design = designs.steepest_ascent({"stem_stem_static_friction": 1.0, "stem_stem_rolling_friction": 1.0},
                                         FACTORS, steps=8, method="equal")
        camp = Campaign(tmp_path / "gpu.sqlite", env_factory=Factory(), batch_size=1, progress=False, executor=runner)
        res = camp.run(design, "path", seed=0)
        camp.close()
        ref = Campaign(tmp_path / "ref.sqlite", env_factory=standin.env_factory(), batch_size=1, progress=False)
        assert list(ref.run(design, "path", seed=0)["angle"]) == list(res["angle"])
        ref.close()
        rows = [ln.split() for ln in log.read_text().splitlines()]
        assert len(rows) == 8 and all(r[0] in {"0", "1", "2", "3"} for r in rows)  # each saw one GPU of its own
        for gpu in {r[0] for r in rows}:  # never two batches on one GPU at once
            spans = sorted((float(r[1]), float(r[2])) for r in rows if r[0] == gpu)
            assert all(a[1] <= b[0] + 1e-3 for a, b in zip(spans, spans[1:]))
        assert len({r[0] for r in rows}) >= 2  # spread over the GPUs
    finally:
        runner.shutdown()
    with pytest.raises(ValueError, match="num_gpus=1 a task, but the Ray cluster has 0 GPUs"):
        RayRunner(num_gpus=1, init={"num_cpus": 1, "num_gpus": 0})
    assert not ray.is_initialized()  # the Ray it started for nothing is stopped
