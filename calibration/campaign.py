"""Run designs through the vector env in batches, committing every finished run to SQLite.

A :class:`Campaign` owns one SQLite file. ``run(design, name)`` runs every (row, replicate) of a
design not yet in the store, in batches of ``batch_size`` worlds (one vector-env step each), each
run on its own seed; each finished run is committed at once with its parameters, seed, preset,
device, result and library versions, so a killed campaign rerun skips what is done. ``results``
reads a design's runs back as a DataFrame; ``export_csv`` writes them out.
"""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path

import numpy as np
import pandas as pd

from warpdem.study import STUDY_SPACE

from .designs import to_natural

__all__ = ["Campaign"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS designs (name TEXT PRIMARY KEY, factors TEXT, coded TEXT, created REAL);
CREATE TABLE IF NOT EXISTS runs (
    design TEXT, row INTEGER, replicate INTEGER, seed INTEGER, preset TEXT, device TEXT,
    params TEXT, coded TEXT, angle REAL, result TEXT, versions TEXT, created REAL,
    PRIMARY KEY (design, row, replicate));
"""


def _versions() -> dict:
    import gymnasium
    import statsmodels
    import warp

    import warpdem
    return {"warpdem": warpdem.__version__, "warp": warp.config.version, "numpy": np.__version__,
            "gymnasium": gymnasium.__version__, "statsmodels": statsmodels.__version__}


class Campaign:
    """A store of runs of the cylinder-lifting env.

    Args:
        store: SQLite file (created if missing).
        preset, device: passed to the env ("quick", "paper", "tiny"; "cpu" or "cuda").
        batch_size: worlds per vector-env step.
        fixed: values for coefficients that no design varies (default: the middle of their range).
        progress: print a line per batch.
    """

    def __init__(self, store, preset: str = "quick", device=None, batch_size: int = 16, fixed: dict | None = None,
                 progress: bool = True):
        self.path = Path(store)
        self.preset, self.device, self.batch_size = preset, device, int(batch_size)
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.fixed = dict(fixed or {})
        self.progress = progress
        self.db = sqlite3.connect(self.path)
        self.db.executescript(_SCHEMA)
        self.db.commit()
        self._envs: dict = {}

    def close(self) -> None:
        self.db.close()

    def _env(self, names: tuple, n: int):
        import gymnasium as gym

        import envs
        key = (names, n)
        if key not in self._envs:
            fixed = {k: v for k, v in self.fixed.items() if k not in names}
            self._envs[key] = gym.make_vec(envs.ENV_ID, num_envs=n, preset=self.preset, device=self.device,
                                           params=list(names), fixed=fixed)
        return self._envs[key]

    def done(self, name: str) -> set[tuple[int, int]]:
        """(row, replicate) pairs of ``name`` already in the store."""
        return {(r, k) for r, k in self.db.execute("SELECT row, replicate FROM runs WHERE design = ?", (name,))}

    def run(self, design: pd.DataFrame, name: str, replicates: int = 1, seed: int = 0) -> pd.DataFrame:
        """Run every row of ``design`` ``replicates`` times (row i, replicate r on seed
        ``seed + r * len(design) + i``), skipping runs already stored; returns :meth:`results`."""
        factors = design.attrs.get("factors")
        if not factors:
            raise ValueError("design must carry its factor ranges in design.attrs['factors']")
        names = tuple(factors)
        natural = to_natural(design)
        self.db.execute("INSERT OR IGNORE INTO designs VALUES (?, ?, ?, ?)",
                        (name, json.dumps(factors), design[list(names)].to_json(orient="values"), time.time()))
        self.db.commit()
        have = self.done(name)
        todo = [(i, r) for r in range(int(replicates)) for i in range(len(design)) if (i, r) not in have]
        versions = json.dumps(_versions())
        for start in range(0, len(todo), self.batch_size):
            batch = todo[start:start + self.batch_size]
            env = self._env(STUDY_SPACE.subset(names, where="the design's factors").names, len(batch))
            cols = list(env.param_names)
            actions = np.array([[natural.iloc[i][c] for c in cols] for i, _ in batch], dtype=np.float64)
            seeds = [int(seed) + r * len(design) + i for i, r in batch]
            env.reset(seed=seeds)
            t0 = time.perf_counter()
            obs, _, _, _, info = env.step(actions)
            for k, (i, r) in enumerate(batch):
                params = {p: float(info[p][k]) for p in STUDY_SPACE.names}
                result = {"angle": float(obs[k, 0]), "spread": float(info["spread"][k]),
                          "sector_angles": [None if not np.isfinite(a) else float(a) for a in info["sector_angles"][k]],
                          "pile_height": float(info["pile_height"][k]), "pile_radius": float(info["pile_radius"][k]),
                          "simulated_time": float(info["simulated_time"][k]), "wall_time": float(info["wall_time"])}
                self.db.execute("INSERT INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                                (name, i, r, seeds[k], self.preset, str(self.device), json.dumps(params),
                                 json.dumps({c: float(design.iloc[i][c]) for c in names}), float(obs[k, 0]),
                                 json.dumps(result), versions, time.time()))
                self.db.commit()
            if self.progress:
                print(f"  {name}: {min(start + len(batch), len(todo))}/{len(todo)} runs "
                      f"(batch of {len(batch)} worlds in {time.perf_counter() - t0:.1f} s)", flush=True)
        return self.results(name)

    def results(self, name: str) -> pd.DataFrame:
        """The stored runs of ``name``: natural factor columns, angle, seed, replicate, row."""
        rows = self.db.execute("SELECT row, replicate, seed, params, angle, preset, device FROM runs WHERE design = ? "
                               "ORDER BY replicate, row", (name,)).fetchall()
        out = []
        for row, rep, seed, params, angle, preset, device in rows:
            d = json.loads(params)
            d.update({"row": row, "replicate": rep, "seed": seed, "angle": angle, "preset": preset, "device": device})
            out.append(d)
        return pd.DataFrame(out)

    def export_csv(self, path, name: str | None = None) -> Path:
        """Write the runs (of one design, or all) to CSV with every column of the store."""
        query = "SELECT * FROM runs" + (" WHERE design = ?" if name else "") + " ORDER BY design, replicate, row"
        df = pd.read_sql_query(query, self.db, params=(name,) if name else ())
        df.to_csv(path, index=False)
        return Path(path)
