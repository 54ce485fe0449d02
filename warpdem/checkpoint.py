"""Checkpoints: a run's full state in one ``.npz`` file, so that a run continues exactly.

Saved: :meth:`Simulation.state_dict` (every changing device array, the contact history, the step
count, the time step, the factories' reports and random-generator states), the run's identity
(:func:`warpdem.identity.scene_identity` of every world: materials, interactions, gravity, walls,
particles, factories with their seeds), the format version and a SHA-256 checksum of the arrays, in a
compressed file that keeps of the contact history only its displacements that are not zero. A
checkpoint is resumed only by a simulation of the same run: anything else is refused with a
:class:`~warpdem.CheckpointError` that names the first difference, as is a file that is not a
checkpoint, is truncated or altered, or holds an array of the wrong shape, type or range. A resumed
run gives the same result, bit for bit on the same device, as one that never stopped.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np

from .errors import CheckpointError
from .identity import first_difference
from .kernels_bodies import sum_lanes
from .state import MAX_CAPACITY, MAX_STEPS, RUN_ARRAYS

__all__ = ["FORMAT_VERSION", "READABLE_FORMATS", "load_checkpoint", "read_checkpoint", "save_checkpoint"]

#: version of the checkpoint format (1: before the run identity, the checksum and the validation; 2: every
#: listed pair and every (sphere, wall) displacement, uncompressed; 3: only the displacements that are not
#: zero, compressed; 4: format 3 with the digest of the bodies' frames, :attr:`Model.body_digest`)
FORMAT_VERSION = 4
#: formats this version resumes: a format 2 or 3 file was written before the host computed the bodies' frames
#: the same on every CPU (warpdem._exact), so its saved poses may belong to other frames than this version's
READABLE_FORMATS = (4,)
_HISTORY = ("pair_i", "pair_j", "pair_spring", "capacity")


def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _device_kind(sim) -> str:
    """"cuda" or "cpu": the kind of device ``sim`` runs on, as checkpoints record it."""
    return "cuda" if sim.device.is_cuda else "cpu"


def save_checkpoint(sim, path, extra: dict | None = None, extra_arrays: dict | None = None) -> Path:
    """Write ``sim``'s state (:meth:`Simulation.state_dict`) to ``path`` (.npz), atomically (a temporary
    file is renamed).

    ``extra`` (JSON-able) and ``extra_arrays`` (numpy) are stored beside it for the caller (a scenario's
    own progress) and come back from :func:`load_checkpoint`.
    """
    d = sim.state_dict()
    arrays = _sparse_history(d["state"])
    arrays["spawner_active"] = d["spawner"]["active"]
    for k, v in (d["energy"] or {}).items():
        arrays[f"energy_{k}"] = v
    for k, v in (extra_arrays or {}).items():
        arrays[f"extra_{k}"] = np.asarray(v)
    meta = {"format": FORMAT_VERSION, "identity": sim.model.identity, "bodies": sim.model.body_digest,
            "steps": d["steps"], "dt": d["dt"],
            "check_interval": sim.check_interval, "device_kind": _device_kind(sim),
            "body_block": sim.body_block, "sum_lanes": sum_lanes(sim.device, sim.body_block),
            "runs": d["spawner"]["runs"], "retired": d["spawner"]["retired"], "extra": extra or {},
            "checksum": _checksum(arrays)}
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(path)
    return path


def _sparse_history(state: dict) -> dict:
    """The state's arrays with the contact history reduced to its displacements that are not zero (bit
    for bit: a -0.0 is kept). A listed pair whose displacement is zero is found again by the rebuild that
    follows every load, with a zero displacement, so the resumed run is the same; most listed pairs of a
    pile touch nothing, and most (sphere, wall) entries are zero, so a paper world's file shrinks from
    about 30 MB to tens of kB while it runs."""
    arrays = dict(state)
    keep = np.any(arrays["pair_spring"].view(np.uint32) != 0, axis=1)
    for k in ("pair_i", "pair_j", "pair_spring"):
        arrays[k] = arrays[k][keep]
    walls = arrays.pop("wall_spring")
    flat = walls.reshape(-1, 3)
    index = np.flatnonzero(np.any(flat.view(np.uint32) != 0, axis=1))
    arrays["wall_spring_index"], arrays["wall_spring_value"] = index.astype(np.int64), flat[index]
    return arrays


def _dense_wall_springs(arrays: dict, shape: tuple, bad) -> np.ndarray:
    """The (sphere, wall) displacements of a checkpoint (kept as index and value) as the full array of
    ``shape``, checked."""
    index, value = arrays.get("wall_spring_index"), arrays.get("wall_spring_value")
    if index is None or value is None:
        raise bad("arrays ['wall_spring_index', 'wall_spring_value'] are missing")
    size = int(np.prod(shape[:-1]))
    if index.ndim != 1 or index.dtype.kind not in "iu" or value.shape != (len(index), 3) or value.dtype != np.float32:
        raise bad("the wall displacements (wall_spring_index, wall_spring_value) have inconsistent shapes or types")
    if len(index) and (index.min() < 0 or index.max() >= size or np.any(np.diff(index) <= 0)):
        raise bad(f"wall_spring_index must hold increasing indices in [0, {size - 1}]")
    dense = np.zeros((size, 3), dtype=np.float32)
    dense[index] = value
    return dense.reshape(shape)


def read_checkpoint(path) -> tuple[dict, dict]:
    """The ``meta`` dict and the arrays of a checkpoint file, its checksum verified; CheckpointError for a
    file that is not a warpdem checkpoint of this format, or is truncated or altered."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as e:  # a damaged zip raises many types (BadZipFile, zlib.error, NotImplementedError, ...)
        raise CheckpointError(f"checkpoint {path} cannot be read as a warpdem checkpoint "
                              f"(not an .npz file, truncated or damaged: {type(e).__name__}: {e})") from None
    if "meta" not in arrays:
        raise CheckpointError(f"checkpoint {path} is not a warpdem checkpoint (an .npz without its meta record)")
    try:
        meta = json.loads(bytes(arrays.pop("meta")).decode())
    except (UnicodeDecodeError, json.JSONDecodeError, ValueError, TypeError) as e:
        raise CheckpointError(f"checkpoint {path}: its meta record is damaged ({e})") from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"checkpoint {path}: its meta record is not a mapping")
    version = meta.get("format", 1)
    if version not in READABLE_FORMATS:
        why = (f"checkpoint format {version}), before the bodies' frames were computed the same on every CPU: its "
               f"saved poses may belong to other frames than this version's, so it" if version in (2, 3) else
               f"checkpoint format {version!r}, this version reads formats "
               f"{', '.join(map(str, READABLE_FORMATS))}); it")
        raise CheckpointError(f"checkpoint {path} was written by an older warpdem ({why} cannot be resumed: rerun "
                              f"from the start")
    if meta.get("checksum") != _checksum(arrays):
        raise CheckpointError(f"checkpoint {path} is damaged: its arrays do not match the checksum it was saved with")
    return meta, arrays


def load_checkpoint(sim, path, read=None) -> tuple[dict, dict]:
    """Restore ``sim`` (built from the same scenes) to the state saved in ``path``; returns the caller's
    ``extra`` and ``extra_arrays``. Raises :class:`~warpdem.CheckpointError` for another run's
    checkpoint (naming the difference) or a damaged one, before anything is changed. ``read``: the
    (meta, arrays) :func:`read_checkpoint` already returned for ``path``, so the file is read once."""
    meta, arrays = read_checkpoint(path) if read is None else read
    diff = first_difference(meta.get("identity"), sim.model.identity, "")
    if diff:
        raise CheckpointError(f"checkpoint {path} is of another run: {diff}")
    if meta.get("bodies") != sim.model.body_digest:  # the same scenes, other host arithmetic: other frames
        raise CheckpointError(f"checkpoint {path} was saved with other body frames than this simulation's (digest "
                              f"{str(meta.get('bodies'))[:16]} against {sim.model.body_digest[:16]}: the bodies' mass "
                              f"properties, principal frames or sphere positions in them differ), so its poses do not "
                              f"fit these bodies: rerun from the start")
    if meta.get("dt") != sim.dt:
        raise CheckpointError(f"checkpoint {path} was run with dt {meta.get('dt')!r} s, this simulation has {sim.dt!r} s")
    if meta.get("check_interval") != sim.check_interval:  # it sets when a factory that fell behind tries again
        raise CheckpointError(f"checkpoint {path} was run with check_interval {meta.get('check_interval')!r}, this "
                              f"simulation has {sim.check_interval!r}")
    # the lanes that sum a body's forces set their order, so the bits: on CUDA (and on the CPU with Warp's CPU
    # blocks) the block up to SUM_LANES, else one thread; a checkpoint from before they were recorded (sum_lanes)
    # summed on CUDA in as many lanes as its block had threads, on the CPU in one
    saved = meta.get("body_block", sim.body_block)
    kind = meta.get("device_kind")
    lanes = meta.get("sum_lanes", saved if kind == "cuda" else 1)
    here = sum_lanes(sim.device, sim.body_block)
    if kind == _device_kind(sim) and (not isinstance(lanes, int) or lanes != here):
        raise CheckpointError(f"checkpoint {path} was run on {kind.upper()} with body_block {saved!r} (a body's forces "
                              f"summed in {lanes!r} lanes), this simulation has {sim.body_block!r} ({here} lanes: its "
                              f"sums would follow another order)")
    state = _validated(sim, path, meta, arrays)
    sim.load_state_dict(state)
    extra_arrays = {k[len("extra_"):]: v for k, v in arrays.items() if k.startswith("extra_")}
    return meta["extra"], extra_arrays


def _validated(sim, path, meta: dict, arrays: dict) -> dict:
    """The state dict of a checkpoint, every array checked against this simulation's shapes, types and ranges."""
    def bad(msg):
        return CheckpointError(f"checkpoint {path}: {msg}")

    here = sim.state_dict()
    m = sim.model
    missing = [k for k in (*RUN_ARRAYS, *_HISTORY, "spawner_active") if k not in arrays]
    if missing:
        raise bad(f"arrays {missing} are missing")
    arrays = {**arrays, "wall_spring": _dense_wall_springs(arrays, here["state"]["wall_spring"].shape, bad)}
    for name in (*RUN_ARRAYS, "wall_spring"):
        want, got = here["state"][name], arrays[name]
        if got.shape != want.shape or got.dtype != want.dtype:
            raise bad(f"{name} has shape {got.shape} and type {got.dtype}, this run needs {want.shape} {want.dtype}")
        if got.dtype.kind == "f" and not np.all(np.isfinite(got)):
            raise bad(f"{name} holds non-finite values")
    if not np.all(np.isin(arrays["body_active"], (0, 1))):
        raise bad("body_active holds values other than 0 and 1")
    if np.any(arrays["sphere_group"] < 0) or np.any(arrays["sphere_group"] > m.parking_group):
        raise bad(f"sphere_group holds values outside [0, {m.parking_group}]")
    if np.any(arrays["wall_start"] < 0) or np.any(arrays["wall_stop"] < arrays["wall_start"]):
        raise bad("wall_start / wall_stop hold negative or reversed times")
    steps = meta.get("steps")
    if not isinstance(steps, int) or isinstance(steps, bool) or not 0 <= steps <= MAX_STEPS \
            or int(arrays["step"][0]) != steps:
        raise bad(f"steps {steps!r} is not a step count in [0, {MAX_STEPS}] matching the step array")
    i, j, spring = arrays["pair_i"], arrays["pair_j"], arrays["pair_spring"]
    n = len(i)
    if i.shape != (n,) or j.shape != (n,) or spring.shape != (n, 3) or i.dtype.kind != "i" or j.dtype.kind != "i" \
            or spring.dtype != np.float32:
        raise bad("the contact history (pair_i, pair_j, pair_spring) has inconsistent shapes or types")
    if n and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= m.num_spheres):
        raise bad(f"the contact history names spheres outside [0, {m.num_spheres - 1}]")
    if not np.all(np.isfinite(spring)):
        raise bad("the contact history holds non-finite displacements")
    capacity = arrays["capacity"]
    if capacity.shape != () or capacity.dtype.kind != "i" or not 1 <= int(capacity) <= MAX_CAPACITY:
        raise bad(f"capacity must be one integer in [1, {MAX_CAPACITY}], got {capacity!r}")
    if n and np.bincount(i, minlength=m.num_spheres).max() > int(capacity):
        raise bad("the contact history has more entries in a row than its capacity")
    active = arrays["spawner_active"]
    if active.shape != (m.num_bodies,) or active.dtype != np.bool_ or not np.array_equal(active, arrays["body_active"] == 1):
        raise bad("spawner_active does not match body_active")
    retired = meta.get("retired", [])  # absent from checkpoints written before worlds could retire
    if not isinstance(retired, list) or not all(isinstance(w, int) and not isinstance(w, bool) and 0 <= w < m.num_worlds
                                                for w in retired) or len(set(retired)) != len(retired):
        raise bad(f"retired must be a list of distinct world indices in [0, {m.num_worlds - 1}], got {retired!r}")
    for w in retired:
        b0, b1 = int(m.world_body_start[w]), int(m.world_body_start[w + 1])
        if np.any(arrays["body_active"][b0:b1] != 0):
            raise bad(f"world {w} is retired but some of its bodies exist")
    runs = meta.get("runs")
    if not isinstance(runs, list) or len(runs) != len(sim.spawner.runs):
        raise bad(f"it holds {len(runs) if isinstance(runs, list) else runs!r} factory runs, this run has "
                  f"{len(sim.spawner.runs)}")
    for k, (saved, r) in enumerate(zip(runs, sim.spawner.runs)):
        try:
            placed, times, next_try = saved["placed"], saved["times"], saved["next_try"]
            ok = (isinstance(placed, int) and 0 <= placed <= r.factory.count and len(times) == placed
                  and all(isinstance(t, (int, float)) and math.isfinite(t) for t in times)
                  and (next_try is None or (isinstance(next_try, (int, float)) and math.isfinite(next_try)))
                  and isinstance(saved["failed_attempts"], int) and saved["failed_attempts"] >= 0
                  and int(active[r.bodies].sum()) == (0 if r.world in retired else placed))
            if ok:
                np.random.default_rng().bit_generator.state = saved["rng"]  # a valid generator state
        except (KeyError, TypeError, ValueError) as e:
            raise bad(f"factory run {k}'s record is damaged ({type(e).__name__}: {e})") from None
        if not ok:
            raise bad(f"factory run {k}'s record is inconsistent (placed, times, next try or its bodies)")
    energy = None
    if here["energy"] is not None:
        energy = {}
        for k, want in here["energy"].items():
            got = arrays.get(f"energy_{k}")
            if got is None or got.shape != want.shape or got.dtype != want.dtype or not np.all(np.isfinite(got)):
                raise bad(f"the energy record energy_{k} is missing or damaged")
            energy[k] = got
    state = {name: arrays[name] for name in (*RUN_ARRAYS, *_HISTORY, "wall_spring")}
    return {"state": state, "spawner": {"active": active, "runs": runs, "retired": retired}, "energy": energy, "steps": steps,
            "dt": meta["dt"]}
