"""Campaign batches as Ray tasks: every core of a CPU machine, every GPU of a cluster.

``Campaign(store, ..., executor=RayRunner())`` runs up to ``capacity`` batches at once, each a Ray
task that builds its env from the campaign's env factory and takes one vector-env step
(:func:`calibration.campaign.run_batch`); the campaign stores each batch as it finishes. The store
stays the campaign process's alone (tasks return their runs; they never write), so claims, keys and
resume work as without Ray. A task whose worker dies (killed, out of memory, a lost node) is retried
by Ray (``max_retries``, default 3); a task that fails in the env itself is not retried: its claims
are released and the campaign raises, and a rerun computes only what is missing.

``RayRunner()`` starts (or joins) a local Ray with one task per CPU (``num_cpus=1`` a task);
``RayRunner(address="ray://host:10001")`` or ``address="auto"`` joins a cluster; ``num_gpus=1``
gives each task one GPU (one batch of worlds per GPU; ``capacity`` defaults to the cluster's GPUs).
Needs Ray (``pip install warpdem[ray]``).
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = ["RayRunner"]


def _task(factory, names, n, fixed, params, seeds, checkpoint_dir, wall_limit):
    """One batch inside a Ray worker: its env, one step, the runs (or a pause record)."""
    from .campaign import run_or_pause

    env = factory(names, n, fixed)
    try:
        return run_or_pause(env, params, seeds, checkpoint_dir, wall_limit)
    finally:
        close = getattr(env, "close", None)
        if close is not None:
            close()


class RayRunner:
    """Runs a campaign's batches as Ray tasks (see the module's docstring).

    Args:
        address: None (a local Ray, started if none runs), "auto" or a cluster address.
        num_cpus: CPUs a task takes (> 0).
        num_gpus: GPUs a task takes (>= 0; 1: one batch per GPU).
        max_retries: retries of a task whose worker died (>= 0).
        capacity: batches in flight at once (default: the cluster's CPUs / num_cpus, or its GPUs /
            num_gpus where num_gpus > 0).
        init: extra keyword arguments for ``ray.init`` (e.g. ``num_cpus`` of a local Ray).
    """

    def __init__(self, address: str | None = None, num_cpus: float = 1.0, num_gpus: float = 0.0,
                 max_retries: int = 3, capacity: int | None = None, init: dict | None = None):
        if not (isinstance(num_cpus, (int, float)) and math.isfinite(num_cpus) and num_cpus > 0):
            raise ValueError(f"num_cpus must be a number > 0, got {num_cpus!r}")
        if not (isinstance(num_gpus, (int, float)) and math.isfinite(num_gpus) and num_gpus >= 0):
            raise ValueError(f"num_gpus must be a number >= 0, got {num_gpus!r}")
        if not isinstance(max_retries, int) or isinstance(max_retries, bool) or max_retries < 0:
            raise ValueError(f"max_retries must be an integer >= 0, got {max_retries!r}")
        if capacity is not None and (not isinstance(capacity, int) or isinstance(capacity, bool) or capacity < 1):
            raise ValueError(f"capacity must be an integer >= 1 or None, got {capacity!r}")
        if address is not None and (not isinstance(address, str) or not address):
            raise ValueError(f"address must be None, 'auto' or a Ray address, got {address!r}")
        import ray

        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, **dict(init or {}))
        self.num_cpus, self.num_gpus, self.max_retries = float(num_cpus), float(num_gpus), max_retries
        resources = ray.cluster_resources()
        if capacity is None:  # as many tasks as the cluster runs at once (by its CPUs and, for GPU tasks, GPUs)
            per = resources.get("CPU", 1.0) / num_cpus
            if num_gpus > 0:
                per = min(per, resources.get("GPU", 0.0) / num_gpus)
            capacity = max(1, int(per))
        if num_gpus > 0 and resources.get("GPU", 0.0) < num_gpus:
            if self._started:
                ray.shutdown()
            raise ValueError(f"num_gpus={num_gpus:g} a task, but the Ray cluster has {resources.get('GPU', 0.0):g} GPUs")
        self.capacity = int(capacity)
        self._remote = ray.remote(_task).options(num_cpus=self.num_cpus, num_gpus=self.num_gpus,
                                                 max_retries=self.max_retries)
        self._factory_ref = None
        self._factory = None

    def _factory_for(self, factory):
        if factory is not self._factory:
            self._factory, self._factory_ref = factory, self._ray.put(factory)
        return self._factory_ref

    def submit(self, factory, names, n, fixed, params, seeds, checkpoint_dir, wall_limit):
        """Start one batch: ``factory(names, n, fixed)`` makes its env in the worker."""
        return self._remote.remote(self._factory_for(factory), names, n, fixed, params, seeds,
                                   None if checkpoint_dir is None else str(Path(checkpoint_dir).resolve()), wall_limit)

    def wait(self, tickets):
        done, _ = self._ray.wait(tickets, num_returns=1)
        return done[0]

    def ready(self, tickets):
        """The tickets whose tasks have finished, without waiting."""
        done, _ = self._ray.wait(list(tickets), num_returns=len(tickets), timeout=0)
        return done

    def get(self, ticket):
        return self._ray.get(ticket)

    def cancel(self, tickets) -> None:
        for t in tickets:
            try:
                self._ray.cancel(t, force=True)
            except Exception:  # already finished or gone
                pass

    def shutdown(self) -> None:
        """Disconnect from Ray if this runner connected (stopping a local Ray it started); a Ray the
        caller had started stays up."""
        if self._started:
            self._ray.shutdown()
            self._started = False
