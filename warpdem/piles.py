"""Final piles kept compactly for measuring again later: each body's pose, and the template once.

A pile of 500 stems of 308 spheres is 154,000 sphere positions but only 500 poses; :func:`save_piles`
writes the poses (template frame: origin (m) and orientation (x, y, z, w) of each existing body) and
the stem template's sphere centres and radii, and :func:`load_piles` rebuilds every sphere exactly
as the simulation placed it (to float64 rounding).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._quat import quat_rotate

__all__ = ["load_piles", "save_piles"]


def save_piles(path, states, shape, seeds) -> Path:
    """Write the final ``states`` (:class:`~warpdem.WorldState` of existing bodies, one per seed) of piles
    made of ``shape`` (a :class:`~warpdem.MultiSphere`) to ``path`` (.npz, compressed)."""
    arrays = {"seeds": np.asarray(seeds), "template_centers": np.asarray(shape.centers),
              "template_radii": np.asarray(shape.radii)}
    for i, s in enumerate(states):
        arrays[f"positions_{i}"], arrays[f"orientations_{i}"] = s.positions, s.orientations
    np.savez_compressed(path, **arrays)
    return Path(path)


def load_piles(path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (sphere positions (n, 3), radii (n,)) of each pile saved by :func:`save_piles`, m."""
    with np.load(path) as d:
        centers, radii = d["template_centers"], d["template_radii"]
        out = []
        for i in range(len(d["seeds"])):
            pos, q = d[f"positions_{i}"], d[f"orientations_{i}"]
            n, k = len(pos), len(radii)
            x = np.repeat(pos, k, axis=0) + quat_rotate(np.repeat(q, k, axis=0), np.tile(centers, (n, 1)))
            out.append((x, np.tile(radii, n)))
    return out
