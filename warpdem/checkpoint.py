"""Checkpoints: a run's full state in one ``.npz`` file, so that a run continues exactly.

Saved: every changing device array (bodies, activity and grid groups, wall timing, step counter),
the contact history (each listed pair with its tangential displacement, and the wall
displacements), the step count, the time step, the factory
reports and each factory's random-generator state, and a fingerprint of the model (worlds, bodies,
spheres, walls) that a resuming simulation must match. A resumed run gives the same result, bit
for bit on the same device, as one that never stopped.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import warp as wp

from .state import NeighborList

__all__ = ["load_checkpoint", "save_checkpoint"]

_BODY = ("body_x", "body_q", "body_v", "body_w", "body_active", "sphere_group", "wall_start", "wall_stop", "step")


def _fingerprint(sim) -> dict:
    m = sim.model
    return {"worlds": m.num_worlds, "bodies": m.num_bodies, "spheres": m.num_spheres, "walls": m.num_walls,
            "materials": m.num_materials}


def save_checkpoint(sim, path, extra: dict | None = None, extra_arrays: dict | None = None) -> Path:
    """Write ``sim``'s state to ``path`` (.npz), atomically (a temporary file is renamed).

    ``extra`` (JSON-able) and ``extra_arrays`` (numpy) are stored beside it for the caller (a scenario's
    own progress) and come back from :func:`load_checkpoint`.
    """
    s = sim.state_arrays
    nl = s.neighbors
    arrays = {name: getattr(s, name).numpy() for name in _BODY}
    pair_i, pair_j, spring = nl.pairs()
    arrays.update({"pair_i": pair_i, "pair_j": pair_j, "pair_spring": spring, "wall_spring": nl.wall_spring.numpy(),
                   "capacity": np.array(nl.capacity), "spawner_active": sim.spawner.active})
    runs = [{"placed": r.report.placed, "times": r.report.times, "failed_attempts": r.report.failed_attempts,
             "behind_since": r.report.behind_since, "next_try": r.next_try,
             "rng": r.rng.bit_generator.state} for r in sim.spawner.runs]
    meta = {"fingerprint": _fingerprint(sim), "steps": sim._steps, "dt": sim.dt, "runs": runs, "extra": extra or {}}
    for k, v in (extra_arrays or {}).items():
        arrays[f"extra_{k}"] = np.asarray(v)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)
    return path


def load_checkpoint(sim, path) -> tuple[dict, dict]:
    """Restore ``sim`` (built from the same scenes) to the state saved in ``path``; returns the caller's
    ``extra`` and ``extra_arrays``."""
    with np.load(Path(path)) as data:
        meta = json.loads(bytes(data["meta"]).decode())
        if "pair_i" not in data.files:
            raise ValueError(f"checkpoint {path} was written by an older warpdem (per-sphere contact slots, before the "
                             f"neighbour list); this version cannot resume it: rerun from the start")
        if meta["fingerprint"] != _fingerprint(sim):
            raise ValueError(f"checkpoint {path} is of another model: {meta['fingerprint']} != {_fingerprint(sim)}")
        if meta["dt"] != sim.dt:
            raise ValueError(f"checkpoint {path} was run with dt {meta['dt']!r} s, this simulation has {sim.dt!r} s")
        s = sim.state_arrays
        for name in _BODY:
            getattr(s, name).assign(data[name])
        capacity = int(data["capacity"])
        if capacity != s.neighbors.capacity:
            s.neighbors = NeighborList(sim.model.num_spheres, capacity, sim.model.max_walls_per_world, sim.device)
        sim._graphs.clear()
        s.neighbors.assign_pairs(data["pair_i"], data["pair_j"], data["pair_spring"])
        s.neighbors.wall_spring.assign(data["wall_spring"])
        s.status.zero_()
        s.needed.zero_()
        sim._steps = int(meta["steps"])
        sim.spawner.active[:] = data["spawner_active"]
        for r, saved in zip(sim.spawner.runs, meta["runs"]):
            r.report.placed, r.report.times = saved["placed"], list(saved["times"])
            r.report.failed_attempts, r.report.behind_since = saved["failed_attempts"], saved["behind_since"]
            r.next_try = saved["next_try"] if saved["next_try"] is not None else np.inf
            r.rng.bit_generator.state = saved["rng"]
        extra_arrays = {k[len("extra_"):]: data[k] for k in data.files if k.startswith("extra_")}
    wp.synchronize_device(sim.device)
    return meta["extra"], extra_arrays
