"""Run designs through the vector env in batches, every finished run committed to one SQLite store.

A :class:`Campaign` owns one SQLite file. ``run(design, name)`` runs every (row, replicate) of a
design that the store does not hold yet, in batches of ``batch_size`` worlds (one vector-env step
each), each run on its own seed, and returns exactly the design's rows x replicates.

**What a stored run is.** A run is found by its key, :func:`run_key`: the SHA-256 of the canonical
description (:func:`warpdem.identity.describe`) of what determines it: all eight coefficients (the
campaign's fixed ones plus the design row, resolved by ``STUDY_SPACE``, exactly what the env runs
and gives back in ``info``), the preset's full settings (``PRESETS[name].to_dict()``, or a label
such as "stand-in" for an env that runs no preset), the seed, the conventions (a dict: what else
determines a run; an env factory's ``settings`` join it) and :data:`RUN_FORMAT`. The device does
not enter the key (it is recorded with each run, for information). The same run asked for by two
designs is computed once. A table links (design name, row, replicate) to run keys for
:meth:`Campaign.results` and :meth:`Campaign.export_csv`; running a design name again with other
rows (or replicates, or seed) *replaces* that link, with a warning: ``results(name)`` then returns
the new design's runs, and the old ones stay in the store, found again by key.

**The store's settings.** A new store records its preset, preset settings, fixed coefficients (all
eight, resolved), conventions and (for information) device in its ``settings`` table; opening it
with another preset, preset settings, fixed coefficients or conventions raises
:class:`StoreSettingsError` (a ``ValueError``) naming the difference. A store of the old schema
(runs keyed by design, row and replicate) is refused: start a new store.

**Concurrency and resume.** Several runners (processes of one host: WAL mode needs a local file
system, not a network share) may run the same or different designs on one store. A runner claims
the missing runs of its next batch in one ``BEGIN IMMEDIATE`` transaction (a ``claims`` row per run
key, owner ``host:pid:uuid``), skipping runs another live runner has claimed, computes them, and
writes the results and removes its claims in one transaction; on any exception it releases its
claims. A claim whose owner is dead (same host, its pid gone) or older than ``claim_timeout``
(default 6 h) is taken over. When every missing run of a design is claimed by other live runners,
``run`` polls until they are stored (``wait_timeout``, default no limit, bounds a wait without
progress) and returns the complete results. A killed runner loses at most its batch in flight, and
a rerun computes only what is missing. SQLite waits for locks (``timeout``) and runs in WAL mode,
so concurrent writers wait rather than fail; a run is inserted once (its key is the primary key).

**In pieces.** With ``wall_limit`` (s from the campaign's construction) a campaign stops when its
time is up and raises :class:`CampaignPaused`: between batches it starts no batch once the time is
spent (but its first batch, so that every call makes progress); inside a batch (given at least half
the limit), with ``checkpoint_dir`` and an env that checkpoints (the real env's
``checkpoint_dir`` and ``wall_limit``), the batch saves its state there and stops. Its claims are
released, every finished run stays in the store, and the same command run again continues: it
claims the same batch (the first missing runs, in the design's order), whose env resumes from the
saved state. A store (a few kB per run) can travel with results; checkpoints (whole simulations)
stay on the machine that wrote them.
"""

from __future__ import annotations

import json
import math
import os
import socket
import sqlite3
import time
import uuid
import warnings
from collections.abc import Callable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from warpdem.identity import describe, digest, json_safe
from warpdem.materials import ROLLING_ARMS
from warpdem.study import STUDY_SPACE

from .designs import to_natural

__all__ = ["RUN_FORMAT", "SCHEMA_VERSION", "Campaign", "CampaignPaused", "StoreSettingsError", "WallClock",
           "preset_settings", "run_batch", "run_description", "run_key", "vector_env_factory"]

#: version of what a stored run means; part of every run key (bump it when that meaning changes)
RUN_FORMAT = 1
#: version of the store's tables, recorded in its settings
SCHEMA_VERSION = 2
#: seconds a connection waits for another writer's lock before SQLite gives up
BUSY_TIMEOUT = 120.0
_CHUNK = 500  # keys per "IN (...)" query



def _is_lock_error(e: BaseException) -> bool:
    return isinstance(e, sqlite3.OperationalError) and ("locked" in str(e) or "busy" in str(e))


def _when_unlocked(action: Callable, timeout: float, path) -> object:
    """``action()``, retried while SQLite answers "database is locked" at once, for up to ``timeout`` s.

    SQLite skips its busy handler where waiting could deadlock: a connection switching a new file to
    WAL holds a read lock while it asks for the write lock, so two runners opening one new store
    together can get SQLITE_BUSY immediately instead of after ``BUSY_TIMEOUT``. Retried here.
    """
    deadline, pause = time.monotonic() + timeout, 0.005
    while True:
        try:
            return action()
        except sqlite3.OperationalError as e:
            if not _is_lock_error(e):
                raise
            if time.monotonic() > deadline:
                raise sqlite3.OperationalError(f"store {path} stayed locked for {timeout:g} s: {e}") from None
        time.sleep(pause)
        pause = min(2 * pause, 0.25)


_SCHEMA = """
CREATE TABLE IF NOT EXISTS settings (name TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY, description TEXT NOT NULL, seed INTEGER NOT NULL, preset TEXT NOT NULL, device TEXT,
    params TEXT NOT NULL, angle REAL NOT NULL, result TEXT NOT NULL, versions TEXT NOT NULL, owner TEXT NOT NULL,
    created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS designs (
    name TEXT PRIMARY KEY, factors TEXT NOT NULL, coded TEXT NOT NULL, replicates INTEGER NOT NULL,
    seed INTEGER NOT NULL, fingerprint TEXT NOT NULL, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS design_runs (
    design TEXT NOT NULL, row INTEGER NOT NULL, replicate INTEGER NOT NULL, key TEXT NOT NULL, coded TEXT NOT NULL,
    PRIMARY KEY (design, row, replicate));
CREATE INDEX IF NOT EXISTS design_runs_by_key ON design_runs (key);
CREATE TABLE IF NOT EXISTS claims (key TEXT PRIMARY KEY, owner TEXT NOT NULL, claimed_at REAL NOT NULL);
"""
_COLUMNS = [*STUDY_SPACE.names, "row", "replicate", "seed", "angle", "preset", "device", "key"]


class StoreSettingsError(ValueError):
    """A campaign store opened with settings other than those it was filled with (or of an old schema)."""


class WallClock:
    """The wall-time budget of one call: ``limit`` s (None: none) from its creation, and how many
    batches have started under it (the first may start whatever the time, so every call progresses)."""

    def __init__(self, limit: float | None):
        self.start, self.limit, self.batches = time.monotonic(), limit, 0

    def elapsed(self) -> float:
        return time.monotonic() - self.start

    def left(self) -> float | None:
        return None if self.limit is None else self.limit - self.elapsed()

    def spent(self) -> bool:
        """Whether the limit (if any) has been reached."""
        return self.limit is not None and self.elapsed() >= self.limit


class CampaignPaused(Exception):
    """The campaign's ``wall_limit`` was reached: its finished runs are stored and the batch in flight
    (if any) saved to ``checkpoint_dir``; run the same campaign again to continue."""

    def __init__(self, design: str, stored: int, total: int, elapsed: float, checkpoint=None):
        self.design, self.stored, self.total, self.elapsed, self.checkpoint = design, stored, total, elapsed, checkpoint
        where = f"; the batch in flight was saved to {checkpoint}" if checkpoint is not None else ""
        super().__init__(f"wall-time limit reached after {elapsed:.0f} s in design {design!r} ({stored}/{total} runs "
                         f"stored){where}: run the same campaign again to continue")


def preset_settings(preset):
    """What a preset contributes to a run's key: ``PRESETS[preset].to_dict()`` (or a
    :class:`~warpdem.scenarios.Preset`'s own ``to_dict()``), or the label itself for a name that is no
    preset (an env that runs none, such as the stand-in's "stand-in")."""
    from warpdem.scenarios import PRESETS, Preset
    if isinstance(preset, Preset):
        return preset.to_dict()
    return PRESETS[preset].to_dict() if preset in PRESETS else str(preset)


def run_description(params: Mapping[str, float], preset, seed: int, conventions: Mapping | None = None) -> dict:
    """The canonical description of one run: all eight coefficients (``params`` resolved by
    ``STUDY_SPACE``: the others at their middle, each checked against its range), the preset's
    settings (:func:`preset_settings`), the seed, the conventions and :data:`RUN_FORMAT`."""
    return {"format": RUN_FORMAT, "params": describe(STUDY_SPACE.resolve(params, where="params")),
            "preset": describe(preset), "seed": int(seed), "conventions": describe(dict(conventions or {}))}


def run_key(params: Mapping[str, float], preset, seed: int, conventions: Mapping | None = None) -> str:
    """SHA-256 of :func:`run_description`: the key a run is stored and found by."""
    return digest(run_description(params, preset, seed, conventions))


def vector_env_factory(preset, device=None, rolling_arm: str | None = None) -> Callable:
    """The default env factory: ``(param_names, num_envs, fixed) -> gym.make_vec`` of
    ``warpdem/CylinderLift-v0`` at ``preset`` (a name or a :class:`~warpdem.scenarios.Preset`) on
    ``device``. A ``rolling_arm`` other than None and other than the preset's makes the preset's variant
    with that arm (``preset_variant(preset, ["rolling_arm=..."])``, named ``<preset>[rolling_arm=...]``),
    so a run is keyed, labelled and recorded alike whether its arm came from here or from an override."""
    from warpdem.scenarios import PRESETS, Preset, preset_variant
    if rolling_arm is not None:
        if not isinstance(rolling_arm, str) or rolling_arm not in ROLLING_ARMS:
            raise ValueError(f"rolling_arm must be one of {', '.join(ROLLING_ARMS)} or None (the preset's), "
                             f"got {rolling_arm!r}")
        base = preset if isinstance(preset, Preset) else PRESETS.get(preset)
        if base is None:
            raise ValueError(f"rolling_arm needs a preset of warpdem's (one of {', '.join(PRESETS)} or a Preset), "
                             f"got {preset!r}")
        if rolling_arm != base.rolling_arm:
            preset = preset_variant(base, [f"rolling_arm={rolling_arm}"])

    def make(param_names, num_envs: int, fixed: dict):
        import gymnasium as gym

        import envs
        return gym.make_vec(envs.ENV_ID, num_envs=num_envs, preset=preset, device=device,
                            params=list(param_names), fixed=fixed)

    make.preset = getattr(preset, "name", preset)
    make.preset_config = preset
    return make


def _versions() -> dict:
    import gymnasium
    import statsmodels
    import warp

    import warpdem
    from warpdem.identity import source_digest
    return {"warpdem": warpdem.__version__, "sources": source_digest(), "warp": warp.config.version,
            "numpy": np.__version__,
            "gymnasium": gymnasium.__version__, "statsmodels": statsmodels.__version__}


def _positive(name: str, value, allow_none: bool = False):
    if value is None and allow_none:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if not (math.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be a finite number > 0{' or None' if allow_none else ''}, got {value!r}")
    return x


def _differences(saved, here, label: str = "{}") -> str:
    """"name = value in the store, value here" for each entry where two settings differ."""
    if not (isinstance(saved, dict) and isinstance(here, dict)):
        return f"{saved!r} in the store, {here!r} here"
    return ", ".join(f"{label.format(k)} = {saved.get(k)!r} in the store, {here.get(k)!r} here"
                     for k in sorted(set(saved) | set(here)) if saved.get(k) != here.get(k))


def _chunks(items: list, n: int = _CHUNK):
    for i in range(0, len(items), n):
        yield items[i:i + n]


@dataclass(frozen=True)
class _Planned:
    """One (row, replicate) of a design: what the env will run, and its key."""

    row: int
    replicate: int
    seed: int
    params: dict
    coded: dict
    key: str


def run_batch(env, params: list[dict], seeds: list[int], checkpoint_dir=None, wall_limit=None) -> list[dict]:
    """One vector-env step of a batch (``env`` has ``len(params)`` envs): per run the eight
    coefficients the env ran (``params``), its ``seed``, ``angle`` and the ``result`` the store keeps.
    With ``checkpoint_dir`` and an env that checkpoints, the step saves and raises
    :class:`~warpdem.scenarios.RunPaused` after ``wall_limit`` s. Used by the campaign in-process
    and inside a :class:`~calibration.ray_runner.RayRunner` task."""
    cols = list(env.param_names)
    actions = np.array([[p[c] for c in cols] for p in params], dtype=np.float64)
    base = getattr(env, "unwrapped", env)
    if checkpoint_dir is not None and hasattr(base, "checkpoint_dir") and hasattr(base, "wall_limit"):
        base.checkpoint_dir, base.wall_limit = checkpoint_dir, wall_limit
    env.reset(seed=list(seeds))
    obs, _, _, _, info = env.step(actions)
    out = []
    for k in range(len(params)):
        result = {"angle": float(obs[k, 0]), "spread": float(info["spread"][k]),
                  "sector_angles": json_safe([float(a) for a in info["sector_angles"][k]]),
                  "pile_height": float(info["pile_height"][k]), "pile_radius": float(info["pile_radius"][k]),
                  "simulated_time": float(info["simulated_time"][k]), "wall_time": float(info["wall_time"])}
        out.append({"params": {n: float(info[n][k]) for n in STUDY_SPACE.names}, "seed": int(info["seed"][k]),
                    "angle": float(obs[k, 0]), "result": result, "preset": getattr(base, "preset", None)})
    return out


@dataclass(frozen=True)
class _Paused:
    """A batch that stopped at its wall limit, its state saved in ``checkpoint``."""

    checkpoint: object


def run_or_pause(env, params: list[dict], seeds: list[int], checkpoint_dir=None, wall_limit=None):
    """:func:`run_batch`, or a :class:`_Paused` record where the batch stopped at its wall limit (what
    a runner hands back to the campaign, in-process or from a Ray task)."""
    from warpdem.scenarios import RunPaused

    try:
        return run_batch(env, params, seeds, checkpoint_dir, wall_limit)
    except RunPaused as paused:
        return _Paused(paused.checkpoint)


class _Done:
    """A local batch's outcome (a ticket, hashable by identity)."""

    def __init__(self, outcome):
        self.outcome = outcome


class _LocalRunner:
    """Runs a campaign's batches in this process, one at a time (the campaign's own envs)."""

    capacity = 1

    def __init__(self, campaign: Campaign):
        self.campaign = campaign

    def submit(self, factory, names, n, fixed, params, seeds, checkpoint_dir, wall_limit):
        return _Done(run_or_pause(self.campaign._env(names, n), params, seeds, checkpoint_dir, wall_limit))

    def wait(self, tickets):
        return tickets[0]

    def ready(self, tickets):
        return list(tickets)  # in-process batches are done when submitted

    def get(self, ticket):
        return ticket.outcome

    def cancel(self, tickets) -> None:
        pass


class Campaign:
    """A store of runs of the cylinder-lifting env (see the module's docstring for keys, settings
    and concurrency).

    Args:
        store: SQLite file (created if missing).
        preset: the preset the runs are made at ("paper", "quick", "tiny"); with an ``env_factory``,
            a label for an env that runs no preset (default: the factory's ``preset`` attribute,
            else "quick").
        device: passed to the default env ("cpu" or "cuda"); recorded, not part of a run's key.
        batch_size: worlds per vector-env step (>= 1).
        fixed: values for coefficients that no design varies (default: the middle of their range).
        progress: print a line per batch.
        env_factory: ``(param_names, num_envs, fixed) -> vector env`` (default
            :func:`vector_env_factory` of ``preset`` and ``device``). It may carry ``preset`` (the
            label of its runs; must equal ``preset`` if both are given) and ``settings`` (a
            JSON-able dict of whatever else determines its runs; it joins every run key and the
            store's settings).
        claim_timeout: seconds after which another runner's claim is taken over even if its owner
            seems alive (default 6 h; a batch must finish within it).
        wait_timeout: seconds ``run`` waits without progress for runs other live runners have
            claimed before raising ``TimeoutError`` (default None: until they finish or their claims
            are taken over).
        poll_interval: seconds between looks at the store while waiting.
        rolling_arm: the default env's rolling-torque lever arm ("body" or "sphere"; None: the
            preset's). An arm other than the preset's runs the preset's variant with that arm
            (``<preset>[rolling_arm=sphere]``), which names and keys the runs and the store's preset
            settings exactly as ``--override rolling_arm=sphere`` does.
        wall_limit: seconds (from construction) after which the campaign stops with
            :class:`CampaignPaused` (see "In pieces" in the module's docstring); None: never.
        clock: a :class:`WallClock` to share instead (another campaign's :attr:`clock`), so that the
            campaigns of one call keep one deadline and one first batch; not with ``wall_limit``.
        checkpoint_dir: where a batch cut off by ``wall_limit`` saves its state, for an env with
            ``checkpoint_dir`` and ``wall_limit`` attributes (the real env); without it a batch in
            flight runs to its end and the campaign stops before the next.
        executor: where batches run: None (this process, one at a time) or a
            :class:`calibration.ray_runner.RayRunner` (Ray tasks, several at once, each stored as it
            finishes; the store stays this process's alone).

    ``preset`` may also be a :class:`~warpdem.scenarios.Preset` (a variant, such as a cheaper scale:
    :func:`~warpdem.scenarios.preset_variant`); its name labels the runs and its settings key them.
    """

    def __init__(self, store, preset: str | None = None, device=None, batch_size: int = 16, fixed: dict | None = None,
                 progress: bool = True, env_factory: Callable | None = None, claim_timeout: float = 6 * 3600.0,
                 wait_timeout: float | None = None, poll_interval: float = 0.5, rolling_arm: str | None = None,
                 wall_limit: float | None = None, checkpoint_dir=None, executor=None, clock: WallClock | None = None):
        from warpdem.scenarios import PRESETS, Preset

        for attr in ("capacity", "submit", "wait", "ready", "get", "cancel"):
            if executor is not None and not hasattr(executor, attr):
                raise ValueError(f"executor must be None or a runner (calibration.ray_runner.RayRunner), got {executor!r}")
        self.executor = executor
        if clock is not None and (not isinstance(clock, WallClock) or wall_limit is not None):
            raise ValueError(f"clock must be another campaign's WallClock, given without wall_limit, got {clock!r}")
        self.clock = clock if clock is not None else WallClock(_positive("wall_limit", wall_limit, allow_none=True))
        if checkpoint_dir is not None and (not isinstance(checkpoint_dir, (str, os.PathLike)) or not str(checkpoint_dir)):
            raise ValueError(f"checkpoint_dir must be a folder path or None, got {checkpoint_dir!r}")
        self.checkpoint_dir = checkpoint_dir
        config = preset if isinstance(preset, Preset) else None
        if config is not None:
            preset = config.name
        if not isinstance(batch_size, (int, np.integer)) or isinstance(batch_size, bool) or batch_size < 1:
            raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
        self.batch_size = int(batch_size)
        self.claim_timeout = _positive("claim_timeout", claim_timeout)
        self.wait_timeout = _positive("wait_timeout", wait_timeout, allow_none=True)
        self.poll_interval = _positive("poll_interval", poll_interval)
        if env_factory is not None and not callable(env_factory):
            raise ValueError(f"env_factory must be a callable (param_names, num_envs, fixed) -> vector env or None, "
                             f"got {env_factory!r}")
        if preset is not None and (not isinstance(preset, str) or not preset):
            raise ValueError(f"preset must be a preset name (a non-empty string), a Preset or None, got {preset!r}")
        if fixed is not None and not isinstance(fixed, Mapping):
            raise ValueError(f"fixed must be a dict of coefficient values by name or None, got {fixed!r}")
        own = getattr(env_factory, "preset", None)
        if preset is not None and own is not None and preset != own:
            raise ValueError(f"preset {preset!r} differs from the env_factory's preset {own!r}")
        preset = preset if preset is not None else own if own is not None else "quick"
        if config is None:
            config = getattr(env_factory, "preset_config", None)
        if config is None and env_factory is None and (not isinstance(preset, str) or preset not in PRESETS):
            raise ValueError(f"preset must be one of {', '.join(PRESETS)} or a Preset (or give an env_factory), "
                             f"got {preset!r}")
        self.preset, self.device = preset, device
        if rolling_arm is not None and env_factory is not None:
            raise ValueError("rolling_arm is a setting of the default env factory: give it to your env_factory instead")
        if env_factory is None:  # its preset (a variant, with an arm of its own) names and keys the runs
            self.env_factory = vector_env_factory(config if config is not None else self.preset, device, rolling_arm)
            self.preset, config = self.env_factory.preset, self.env_factory.preset_config
        else:
            self.env_factory = env_factory
        self.fixed = dict(fixed or {})
        self._fixed_all = STUDY_SPACE.resolve(self.fixed, where="fixed")
        settings = getattr(self.env_factory, "settings", None) or {}
        try:
            self.conventions = describe(dict(settings))
        except (TypeError, ValueError):
            raise ValueError(f"env_factory.settings must be a dict of numbers, strings and lists, got {settings!r}") \
                from None
        self.preset_settings = preset_settings(config if config is not None else self.preset)
        self.progress = progress
        self.path = Path(store)
        self.host = socket.gethostname()
        self.owner = f"{self.host}:{os.getpid()}:{uuid.uuid4().hex[:12]}"
        self._envs: dict = {}
        self._versions: str | None = None
        try:
            self.db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT, isolation_level=None)
        except sqlite3.Error as e:
            raise ValueError(f"store {self.path} cannot be opened as a SQLite file: {e}") from None
        try:
            self._open()
        except BaseException:
            self.db.close()
            raise

    # -- the store ---------------------------------------------------------------------------------

    @contextmanager
    def _write(self):
        """One write transaction, taken at once (``BEGIN IMMEDIATE``): no other writer in between."""
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    def _settings_here(self) -> dict:
        return {"schema": SCHEMA_VERSION, "preset": self.preset, "preset_settings": describe(self.preset_settings),
                "fixed": describe(self._fixed_all), "conventions": self.conventions}

    def _open(self) -> None:
        try:
            _when_unlocked(lambda: self.db.execute("PRAGMA journal_mode=WAL"), BUSY_TIMEOUT, self.path)
            tables = {n for (n,) in self.db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        except sqlite3.DatabaseError as e:
            if _is_lock_error(e):
                raise
            raise StoreSettingsError(f"store {self.path} is not a campaign store (SQLite says: {e})") from None
        if "runs" in tables and "settings" not in tables:
            raise StoreSettingsError(
                f"store {self.path} is a campaign store of an older format (runs keyed by design name, row and "
                "replicate only, which could return stale runs); it cannot be reused: start a new store "
                "(another file or output folder)")
        if tables - {"settings", "runs", "designs", "design_runs", "claims"} or (tables and "settings" not in tables):
            raise StoreSettingsError(f"store {self.path} is not a campaign store (it holds the tables "
                                     f"{', '.join(sorted(tables))}); give a new file or a campaign store")
        here = self._settings_here()
        with self._write():
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    self.db.execute(statement)
            saved = {n: json.loads(v) for n, v in self.db.execute("SELECT name, value FROM settings")}
            if not saved:
                info = {**here, "device": str(self.device), "created": time.time(), "created_by": self.owner}
                self.db.executemany("INSERT INTO settings VALUES (?, ?)",
                                    [(n, json.dumps(v, sort_keys=True)) for n, v in info.items()])
                return
        self._compare(saved, here)

    def _compare(self, saved: dict, here: dict) -> None:
        where = f"store {self.path}"
        if saved.get("schema") != here["schema"]:
            raise StoreSettingsError(f"{where} has schema version {saved.get('schema')!r}, this code reads "
                                     f"{here['schema']}; start a new store")
        if saved["preset"] != here["preset"]:
            raise StoreSettingsError(f"{where} was filled with preset {saved['preset']!r}, this campaign has preset "
                                     f"{here['preset']!r}; use another store")
        if saved["preset_settings"] != here["preset_settings"]:
            raise StoreSettingsError(f"{where} was filled with preset {saved['preset']!r} as it was defined then, "
                                     f"which differs from its definition now: "
                                     f"{_differences(saved['preset_settings'], here['preset_settings'])}; "
                                     "use another store")
        if saved["fixed"] != here["fixed"]:
            raise StoreSettingsError(f"{where} was filled with other fixed coefficients: "
                                     f"{_differences(saved['fixed'], here['fixed'], 'fixed[{!r}]')}; use another store")
        if saved["conventions"] != here["conventions"]:
            raise StoreSettingsError(f"{where} was filled with other conventions: "
                                     f"{_differences(saved['conventions'], here['conventions'])}; use another store")

    def settings(self) -> dict:
        """The store's settings, as recorded when it was created."""
        return {n: json.loads(v) for n, v in self.db.execute("SELECT name, value FROM settings")}

    def close(self) -> None:
        for env in self._envs.values():
            close = getattr(env, "close", None)
            if close is not None:
                close()
        self._envs.clear()
        self.db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _env(self, names: tuple, n: int):
        key = (names, n)
        if key not in self._envs:
            env = self.env_factory(names, n, {k: v for k, v in self.fixed.items() if k not in names})
            ran = getattr(getattr(env, "unwrapped", env), "preset", None)
            if ran is not None and ran != self.preset:
                raise ValueError(f"env_factory made an env of preset {ran!r}, this campaign has preset {self.preset!r}")
            self._envs[key] = env
        return self._envs[key]

    def _present(self, keys: list[str]) -> set[str]:
        out = set()
        for chunk in _chunks(keys):
            out.update(k for (k,) in self.db.execute(
                f"SELECT key FROM runs WHERE key IN ({','.join('?' * len(chunk))})", chunk))
        return out

    def _alive(self, owner: str, claimed_at: float, now: float) -> bool:
        """Whether the runner ``owner`` (host:pid:uuid) may still be computing a claim made at ``claimed_at``."""
        if now - claimed_at > self.claim_timeout:
            return False
        try:
            host, pid, _ = owner.rsplit(":", 2)
            pid = int(pid)
        except ValueError:
            return True  # not ours to judge: only the timeout ends it
        if host != self.host or pid == os.getpid():
            return True
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True

    # -- running -------------------------------------------------------------------------------

    def _plan(self, design: pd.DataFrame, replicates: int, seed: int) -> tuple[tuple, list[_Planned]]:
        factors = design.attrs.get("factors")
        if not factors:
            raise ValueError("design must carry its factor ranges in design.attrs['factors']")
        names = STUDY_SPACE.subset(factors, where="the design's factors").names
        natural = to_natural(design)
        fixed = {k: v for k, v in self._fixed_all.items() if k not in names}
        rows = []
        for i in range(len(design)):
            row = {n: float(natural.iloc[i][n]) for n in names}
            rows.append((STUDY_SPACE.resolve({**fixed, **row}, where=f"design row {i}"),
                         {n: float(design.iloc[i][n]) for n in names}))
        plan = []
        for r in range(replicates):
            for i, (params, coded) in enumerate(rows):
                s = seed + r * len(design) + i
                plan.append(_Planned(i, r, s, params, coded,
                                     run_key(params, self.preset_settings, s, self.conventions)))
        return names, plan

    def _register(self, design: pd.DataFrame, name: str, names: tuple, plan: list[_Planned], replicates: int,
                  seed: int) -> None:
        fingerprint = digest([[p.row, p.replicate, p.key] for p in plan])
        with self._write():
            old = self.db.execute("SELECT fingerprint FROM designs WHERE name = ?", (name,)).fetchone()
            if old is not None and old[0] == fingerprint:
                return
            self.db.execute("DELETE FROM design_runs WHERE design = ?", (name,))
            self.db.execute("INSERT OR REPLACE INTO designs VALUES (?, ?, ?, ?, ?, ?, ?)",
                            (name, json.dumps(dict(design.attrs["factors"])),
                             design[list(names)].to_json(orient="values"), replicates, seed, fingerprint, time.time()))
            self.db.executemany("INSERT INTO design_runs VALUES (?, ?, ?, ?, ?)",
                                [(name, p.row, p.replicate, p.key, json.dumps(p.coded)) for p in plan])
        if old is not None:
            warnings.warn(f"design {name!r} in store {self.path} was registered with other rows, replicates or seed; "
                          f"its link now points at this design's {len(plan)} runs (the old runs stay in the store)",
                          stacklevel=3)

    def _claim(self, keys: list[str]) -> tuple[list[str], list[str], dict]:
        """In one transaction: the missing runs among ``keys``, those claimed by other live runners
        (key -> owner), and up to ``batch_size`` of the others, now claimed by this runner."""
        now = time.time()
        with self._write():
            present = self._present(keys)
            missing = [k for k in keys if k not in present]
            claims = {}
            for chunk in _chunks(missing):
                for k, owner, at in self.db.execute(
                        f"SELECT key, owner, claimed_at FROM claims WHERE key IN ({','.join('?' * len(chunk))})", chunk):
                    claims[k] = (owner, at)
            busy, free = {}, []
            for k in missing:
                c = claims.get(k)
                if c is not None and c[0] != self.owner and self._alive(c[0], c[1], now):
                    busy[k] = c[0]
                else:
                    free.append(k)
            batch = free[:self.batch_size]
            self.db.executemany("INSERT OR REPLACE INTO claims VALUES (?, ?, ?)", [(k, self.owner, now) for k in batch])
        taken = sorted({claims[k][0] for k in batch if k in claims and claims[k][0] != self.owner})
        if taken and self.progress:
            print(f"  took over the claims of {', '.join(taken)} (no longer running, or older than "
                  f"{self.claim_timeout:g} s)", flush=True)
        return batch, missing, busy

    def _release(self, keys: list[str]) -> None:
        with self._write():
            for chunk in _chunks(keys):
                self.db.execute(f"DELETE FROM claims WHERE owner = ? AND key IN ({','.join('?' * len(chunk))})",
                                [self.owner, *chunk])

    @property
    def wall_limit(self) -> float | None:
        return self.clock.limit

    def time_left(self) -> float | None:
        """Seconds left of ``wall_limit`` (negative once spent), or None without a limit."""
        return self.clock.left()

    def _limits(self) -> tuple:
        """(checkpoint_dir, wall_limit) for the next batch's env."""
        if self.checkpoint_dir is None:
            return None, None
        left = self.time_left()
        if left is None:
            return self.checkpoint_dir, None
        # the call's first batch gets half the limit at least, so that every call makes progress
        return self.checkpoint_dir, max(left, 0.5 * self.wall_limit) if self.clock.batches == 0 else max(left, 1e-3)

    def _store(self, batch: list[_Planned], outcomes: list[dict]) -> None:
        """Store a computed batch and remove its claims, in one transaction; a batch that is not the
        runs it was asked for is refused whole."""
        if self._versions is None:
            self._versions = json.dumps(_versions())
        if len(outcomes) != len(batch):
            raise RuntimeError(f"the env returned {len(outcomes)} runs for a batch of {len(batch)}; nothing stored")
        rows = []
        for p, o in zip(batch, outcomes):
            if o.get("preset") is not None and o["preset"] != self.preset:
                raise RuntimeError(f"the env ran preset {o['preset']!r}, this campaign has preset {self.preset!r}; "
                                   "nothing of this batch was stored")
            if o["params"] != p.params or o["seed"] != p.seed:
                raise RuntimeError(f"the env ran {o['params']} on seed {o['seed']}, not the run it was asked "
                                   f"for ({p.params} on seed {p.seed}); nothing of this batch was stored")
            description = run_description(p.params, self.preset_settings, p.seed, self.conventions)
            rows.append((p.key, json.dumps(description, sort_keys=True), p.seed, self.preset, str(self.device),
                         json.dumps(p.params), o["angle"], json.dumps(o["result"]), self._versions, self.owner,
                         time.time()))
        twice = []
        with self._write():
            for row in rows:
                if self.db.execute("INSERT OR IGNORE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                                   row).rowcount == 0:
                    (angle,) = self.db.execute("SELECT angle FROM runs WHERE key = ?", (row[0],)).fetchone()
                    if angle != row[6]:
                        twice.append((row[0], angle, row[6]))
            for chunk in _chunks([p.key for p in batch]):
                self.db.execute(f"DELETE FROM claims WHERE owner = ? AND key IN ({','.join('?' * len(chunk))})",
                                [self.owner, *chunk])
        for key, kept, new in twice:
            warnings.warn(f"run {key[:12]} was computed twice (a claim taken over from a runner still running?): "
                          f"kept the first angle {kept:.4f}, this one gave {new:.4f}", stacklevel=4)

    def _keep_finished(self, runner, inflight: dict) -> None:
        """Store the in-flight batches that have already finished (before a failure ends the run);
        those that fail too are left to the caller's release."""
        for ticket in runner.ready(list(inflight)):
            planned, _ = inflight[ticket]
            try:
                outcome = runner.get(ticket)
                if not isinstance(outcome, _Paused):
                    self._store(planned, outcome)
                    del inflight[ticket]
            except Exception:  # noqa: BLE001 - this batch failed as well: its claims go with the rest
                pass

    def _release_quietly(self, keys: list[str]) -> None:
        try:
            self._release(keys)
        except sqlite3.Error as e:  # the claims stay until their owner is seen dead
            warnings.warn(f"could not release the claims of a failed batch in {self.path}: {e}", stacklevel=4)

    def run(self, design: pd.DataFrame, name: str, replicates: int = 1, seed: int = 0) -> pd.DataFrame:
        """Run every row of ``design`` ``replicates`` times (row i, replicate r on seed
        ``seed + r * len(design) + i``), computing only the runs the store lacks (found by key, never
        by name) and waiting for those other live runners are computing; returns the design's
        ``len(design) * replicates`` runs, ordered by replicate and row (the columns of :meth:`results`).
        With an ``executor`` (:class:`calibration.ray_runner.RayRunner`) up to its capacity of batches
        run at once, each stored as it finishes."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"name must be a non-empty string, got {name!r}")
        if not isinstance(replicates, (int, np.integer)) or isinstance(replicates, bool) or replicates < 1:
            raise ValueError(f"replicates must be an integer >= 1, got {replicates!r}")
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        replicates, seed = int(replicates), int(seed)
        names, plan = self._plan(design, replicates, seed)
        self._register(design, name, names, plan, replicates, seed)
        by_key = {p.key: p for p in plan}
        keys = list(by_key)
        runner = self.executor if self.executor is not None else _LocalRunner(self)
        fixed = {k: v for k, v in self.fixed.items() if k not in names}
        inflight: dict = {}  # ticket -> (batch, start time)
        paused: list = []
        waiting_since, awaited = None, None
        try:
            while True:
                out_of_time = self.clock.spent() and self.clock.batches > 0
                missing, busy = [], {}
                while len(inflight) < runner.capacity and not out_of_time and not paused:
                    flying = {p.key for b, _ in inflight.values() for p in b}
                    batch, missing, busy = self._claim([k for k in keys if k not in flying])
                    if not batch:
                        break
                    planned = [by_key[k] for k in batch]
                    t0 = time.perf_counter()
                    limits = self._limits()
                    self.clock.batches += 1
                    try:
                        ticket = runner.submit(self.env_factory, names, len(planned), fixed, [p.params for p in planned],
                                               [p.seed for p in planned], *limits)
                    except BaseException:
                        self._release_quietly(batch)
                        raise
                    inflight[ticket] = (planned, t0)
                    out_of_time = self.clock.spent()
                if inflight:
                    ticket = runner.wait(list(inflight))
                    planned, t0 = inflight.pop(ticket)
                    try:
                        outcome = runner.get(ticket)
                    except BaseException:
                        self._release_quietly([p.key for p in planned])
                        self._keep_finished(runner, inflight)  # batches already done are not lost with it
                        raise
                    if isinstance(outcome, _Paused):
                        self._release_quietly([p.key for p in planned])
                        paused.append(outcome.checkpoint)
                        continue
                    try:
                        self._store(planned, outcome)
                    except BaseException:  # a batch refused whole: its runs are free again
                        self._release_quietly([p.key for p in planned])
                        raise
                    waiting_since = None
                    if self.progress:
                        done = len(self._present(keys))
                        print(f"  {name}: {done}/{len(keys)} runs stored (batch of {len(planned)} worlds in "
                              f"{time.perf_counter() - t0:.1f} s)", flush=True)
                    continue
                present = self._present(keys)
                if len(present) == len(keys):
                    break
                if paused or self.clock.spent():  # waiting counts too
                    raise CampaignPaused(name, len(present), len(keys), self.clock.elapsed(),
                                         paused[0] if paused else None)
                if waiting_since is None or len(missing) < awaited:
                    waiting_since, awaited = time.monotonic(), len(missing)
                    if self.progress:
                        print(f"  {name}: waiting for {len(busy)} run(s) claimed by "
                              f"{', '.join(sorted(set(busy.values())))}", flush=True)
                elif self.wait_timeout is not None and time.monotonic() - waiting_since > self.wait_timeout:
                    raise TimeoutError(f"{len(busy)} run(s) of design {name!r} in {self.path} are claimed by runners "
                                       f"still running ({', '.join(sorted(set(busy.values())))}) and none finished in "
                                       f"wait_timeout = {self.wait_timeout:g} s")
                time.sleep(self.poll_interval)
        except BaseException:
            runner.cancel(list(inflight))  # first, so that no cancelled batch runs on once its runs are free
            for planned, _ in inflight.values():
                self._release_quietly([p.key for p in planned])
            raise
        return self._frame([(p.row, p.replicate, p.key) for p in plan])

    # -- reading ---------------------------------------------------------------------------------

    def _frame(self, entries: list[tuple[int, int, str]]) -> pd.DataFrame:
        """The stored runs of (row, replicate, key) entries, in their order (runs not stored are left out)."""
        stored = {}
        keys = [k for _, _, k in entries]
        for chunk in _chunks(keys):
            for key, seed, params, angle, preset, device in self.db.execute(
                    f"SELECT key, seed, params, angle, preset, device FROM runs WHERE key IN "
                    f"({','.join('?' * len(chunk))})", chunk):
                stored[key] = (seed, json.loads(params), angle, preset, device)
        out = []
        for row, rep, key in entries:
            if key in stored:
                seed, params, angle, preset, device = stored[key]
                out.append({**params, "row": row, "replicate": rep, "seed": seed, "angle": angle, "preset": preset,
                            "device": device, "key": key})
        return pd.DataFrame(out, columns=_COLUMNS)

    def _require(self, name: str) -> None:
        if self.db.execute("SELECT 1 FROM designs WHERE name = ?", (name,)).fetchone() is None:
            known = [n for (n,) in self.db.execute("SELECT name FROM designs ORDER BY name")]
            raise ValueError(f"no design named {name!r} in store {self.path}; known: {', '.join(known) or 'none'}")

    def designs(self) -> list[str]:
        """The names of the designs registered in the store."""
        return [n for (n,) in self.db.execute("SELECT name FROM designs ORDER BY name")]

    def results(self, name: str) -> pd.DataFrame:
        """The stored runs of the design registered as ``name`` (its latest registration): the eight
        coefficients, row, replicate, seed, angle, preset, device and run key, ordered by replicate and
        row; only the design's own rows x replicates, and of those only the runs already stored."""
        self._require(name)
        entries = self.db.execute("SELECT row, replicate, key FROM design_runs WHERE design = ? "
                                  "ORDER BY replicate, row", (name,)).fetchall()
        return self._frame(entries)

    def done(self, name: str) -> set[tuple[int, int]]:
        """(row, replicate) pairs of the design ``name`` whose runs are stored."""
        self._require(name)
        return {(r, k) for r, k in self.db.execute(
            "SELECT d.row, d.replicate FROM design_runs d JOIN runs r ON r.key = d.key WHERE d.design = ?", (name,))}

    def export_csv(self, path, name: str | None = None) -> Path:
        """Write the stored runs of one design (or of every design) to CSV: the link (design, row,
        replicate, coded levels) and every column of the run."""
        if name is not None:
            self._require(name)
        query = ("SELECT d.design, d.row, d.replicate, d.coded, r.* FROM design_runs d JOIN runs r ON r.key = d.key"
                 + (" WHERE d.design = ?" if name is not None else "") + " ORDER BY d.design, d.replicate, d.row")
        df = pd.read_sql_query(query, self.db, params=(name,) if name is not None else ())
        df.to_csv(path, index=False)
        return Path(path)
