"""What a run is: a canonical, JSON-able description of everything that determines it.

:func:`describe` turns scenes (materials, interactions, gravity, walls and their motion, particles,
factories with their seeds) and plain values into nested dicts and lists of numbers and strings;
arrays become their shape, dtype and SHA-256 digest. Two runs are the same run exactly when their
descriptions are equal; :func:`first_difference` names where two descriptions part, so a
checkpoint or a stored result is used only for the run it was made for.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["describe", "digest", "first_difference", "json_safe", "scene_identity", "source_digest"]


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """The first 16 hex digits of SHA-256 over this package's sources as installed: ``warpdem/*.py`` then
    ``warpdem/scenarios/*.py``, each set in byte order of the names. The same as
    ``LC_ALL=C bash -c 'cat warpdem/*.py warpdem/scenarios/*.py' | sha256sum`` in a checkout (the figure
    ``scripts/gpu_queue.sh`` prints for the tree a device ran), so a result names the code that made it."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for folder in (root, root / "scenarios"):
        for path in sorted(folder.glob("*.py"), key=lambda p: p.name.encode()):
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _number(v: float):
    v = float(v)
    return v if math.isfinite(v) else repr(v)  # JSON has no inf or NaN


def describe(obj):
    """A JSON-able description of ``obj`` (dataclasses by their fields, arrays by their digest)."""
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        return {"shape": list(a.shape), "dtype": str(a.dtype), "sha256": hashlib.sha256(a.tobytes()).hexdigest()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        d = {"type": type(obj).__name__}
        for f in dataclasses.fields(obj):
            if f.init:  # what the caller gave (explicit mass properties included), not caches
                d[f.name] = describe(getattr(obj, f.name))
        return d
    if isinstance(obj, dict):
        return {str("|".join(k) if isinstance(k, tuple) else k): describe(v) for k, v in sorted(obj.items())}
    if isinstance(obj, (list, tuple)):
        return [describe(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _number(obj)
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"cannot describe a {type(obj).__name__}")


def json_safe(v):
    """``v`` (nested dicts, lists and tuples of numbers and strings) for JSON: every non-finite float
    becomes None (JSON has no NaN), numpy scalars plain Python numbers, tuples lists."""
    if isinstance(v, dict):
        return {k: json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_safe(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


def scene_identity(scene) -> dict:
    """Everything of a :class:`~warpdem.Scene` that determines its run."""
    return {"gravity": describe(np.asarray(scene.gravity, dtype=np.float64)), "materials": describe(scene.materials),
            "interactions": describe(scene.interactions), "walls": describe(scene.walls),
            "particles": describe(scene.particles), "factories": describe(scene.factories)}


def digest(description) -> str:
    """SHA-256 of a description's canonical JSON."""
    return hashlib.sha256(json.dumps(description, sort_keys=True).encode()).hexdigest()


def first_difference(saved, here, path: str = "") -> str | None:
    """Where two descriptions first differ, as "path: saved value != value here", or None if equal."""
    if isinstance(saved, dict) and isinstance(here, dict):
        for k in sorted(set(saved) | set(here)):
            if k not in saved or k not in here:
                return f"{path}{k}: {'missing' if k not in saved else 'present'} in the saved run, " \
                       f"{'missing' if k not in here else 'present'} here"
            d = first_difference(saved[k], here[k], f"{path}{k}.")
            if d:
                return d
        return None
    if isinstance(saved, list) and isinstance(here, list):
        if len(saved) != len(here):
            return f"{path.rstrip('.')}: {len(saved)} entries in the saved run, {len(here)} here"
        for i, (a, b) in enumerate(zip(saved, here)):
            d = first_difference(a, b, f"{path}{i}.")
            if d:
                return d
        return None
    if saved != here:
        return f"{path.rstrip('.')}: {saved!r} in the saved run, {here!r} here"
    return None
