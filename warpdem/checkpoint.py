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

from .state import RUN_ARRAYS

__all__ = ["load_checkpoint", "save_checkpoint"]


def _fingerprint(sim) -> dict:
    m = sim.model
    return {"worlds": m.num_worlds, "bodies": m.num_bodies, "spheres": m.num_spheres, "walls": m.num_walls,
            "materials": m.num_materials}


def save_checkpoint(sim, path, extra: dict | None = None, extra_arrays: dict | None = None) -> Path:
    """Write ``sim``'s state (:meth:`Simulation.state_dict`) to ``path`` (.npz), atomically (a temporary
    file is renamed).

    ``extra`` (JSON-able) and ``extra_arrays`` (numpy) are stored beside it for the caller (a scenario's
    own progress) and come back from :func:`load_checkpoint`.
    """
    d = sim.state_dict()
    arrays = dict(d["state"])
    arrays["spawner_active"] = d["spawner"]["active"]
    meta = {"fingerprint": _fingerprint(sim), "steps": d["steps"], "dt": d["dt"], "runs": d["spawner"]["runs"],
            "extra": extra or {}}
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
        state = {name: data[name] for name in (*RUN_ARRAYS, "pair_i", "pair_j", "pair_spring", "wall_spring",
                                               "capacity")}
        sim.load_state_dict({"state": state, "spawner": {"active": data["spawner_active"], "runs": meta["runs"]},
                             "steps": meta["steps"], "dt": meta["dt"]})
        extra_arrays = {k[len("extra_"):]: data[k] for k in data.files if k.startswith("extra_")}
    return meta["extra"], extra_arrays
