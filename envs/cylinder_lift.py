"""Gymnasium environments around the cylinder-lifting angle-of-repose test.

One step is a whole test: the action is a vector of contact coefficients, the observation the
pile angle it produces. :class:`CylinderLiftVectorEnv` runs N parameter sets as N worlds of one
warpdem simulation (one set of kernel launches); :class:`CylinderLiftEnv` is the same with N = 1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pathlib import Path

from warpdem._checks import integer, output_folder, output_path, real_array, real_in, sequence, time_or_never, warp_device
from warpdem.identity import digest, json_safe
from warpdem.scenarios import Preset, cylinder_lift_batch, preset_variant, resolve_preset
from warpdem.materials import ROLLING_ARMS
from warpdem.replicates import summarize
from warpdem.study import MEASURED_ANGLE, STUDY_SPACE

__all__ = ["MAX_ENVS", "PARAMETER_NAMES", "CylinderLiftEnv", "CylinderLiftVectorEnv", "replicate_seeds"]

#: most envs (worlds) of one vector env
MAX_ENVS = 1 << 20

#: Table 2's order, X1..X8 (the names of :data:`warpdem.study.STUDY_SPACE`)
PARAMETER_NAMES = STUDY_SPACE.names


def replicate_seeds(seed: int, replicates: int) -> list[int]:
    """The seeds of an env's ``replicates`` worlds: seed k .. seed k + k - 1 (distinct across envs with
    distinct seeds; ``replicates=1`` runs ``seed`` itself)."""
    return [int(seed) * replicates + r for r in range(replicates)]


def _angle(v) -> float:
    return math.nan if v is None else float(v)


class CylinderLiftVectorEnv(VectorEnv):
    """N cylinder-lifting tests per step, as N worlds of one simulation.

    Same arguments as :class:`CylinderLiftEnv` plus ``num_envs``. ``reset(seed=s)`` seeds env i with
    s + i (a list gives one seed per env). Autoreset is disabled: every step needs a reset before it.
    With ``replicates=k`` each env's parameter set runs as k worlds on the seeds
    :func:`replicate_seeds` gives (env seed s: s k .. s k + k - 1; k = 1 runs seed s itself), N k
    worlds in all. Observations (N, 1) float32: each env's mean angle over its replicates, degrees;
    rewards -|mean angle - target_angle|; all terminated. ``info`` holds arrays: ``angle`` (the mean),
    ``replicate_angles`` and ``replicate_seeds`` (N, k), ``angle_sd`` (replicate SD, NaN for k = 1),
    ``angle_interval`` (N, 2: the 95 % t-interval of the mean, NaN for k = 1), ``method_angles`` (a
    dict: each measurement method's mean angle, (N,)), ``spread``, ``pile_height``, ``pile_radius``,
    ``simulated_time`` (replicate means), ``sector_angles`` (N, k sectors: every replicate's sectors,
    replicate-major; NaN where a sector was left out), ``excluded_sectors`` (N dicts {sector: reason},
    sectors numbered the same way), ``seed``, one array per coefficient, and ``wall_time`` (s, of the
    whole batch, a float). ``last_wall_time`` holds that time too (None before the first step).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.DISABLED}

    def __init__(self, num_envs: int = 1, preset: str | Preset = "quick", device=None, params=None, fixed=None,
                 target_angle: float = MEASURED_ANGLE, log=None, render_mode=None, replicates: int = 1,
                 rolling_arm: str | None = None, checkpoint_dir=None, wall_limit: float | None = None):
        num_envs = integer("num_envs", num_envs, 1, MAX_ENVS)
        if rolling_arm is not None and (not isinstance(rolling_arm, str) or rolling_arm not in ROLLING_ARMS):
            raise ValueError(f"rolling_arm must be one of {', '.join(ROLLING_ARMS)} or None (the preset's), "
                             f"got {rolling_arm!r}")
        self.rolling_arm = rolling_arm
        self.replicates = integer("replicates", replicates, 1, max(1, MAX_ENVS // num_envs))
        target_angle = real_in("target_angle", target_angle, 0.0, 90.0, low_open=False, high_open=False,
                               unit="degrees")
        self.preset_config = self._check_preset(preset)
        # the preset the runs simulate: with another rolling arm, its variant (built once: it builds the template)
        self._run_preset = self.preset_config
        if rolling_arm is not None and self.preset_config is not None and rolling_arm != self.preset_config.rolling_arm:
            self._run_preset = preset_variant(self.preset_config, [f"rolling_arm={rolling_arm}"])
        warp_device("device", device)
        if checkpoint_dir is not None:
            output_folder("checkpoint_dir", checkpoint_dir)
        if wall_limit is not None:
            wall_limit = time_or_never("wall_limit", wall_limit, low_open=True)
        self.checkpoint_dir, self.wall_limit = checkpoint_dir, wall_limit
        if log is not None:
            output_path("log", log, allow_spawn=True)
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (this env does not render), got {render_mode!r}")
        if params is not None:
            params = sequence("params", params, "a list of coefficient names (strings)")
            if not all(isinstance(n, str) for n in params):
                raise ValueError(f"params must be a list of coefficient names (strings), got {params!r}")
        if fixed is not None and not isinstance(fixed, Mapping):
            raise ValueError(f"fixed must be a dict of coefficient values by name, got {fixed!r}")
        self.num_envs = int(num_envs)
        self.preset = preset if self.preset_config is None else self.preset_config.name  # None: an env of no preset
        self.device, self.log, self.render_mode = device, log, render_mode
        self.target_angle = float(target_angle)
        self.space = STUDY_SPACE if params is None else STUDY_SPACE.subset(params, where="params")
        for n in fixed or {}:
            if n in self.space.names:
                raise ValueError(f"fixed[{n!r}]: {n} is an action coefficient (in params), it cannot also be fixed")
        self._defaults = STUDY_SPACE.resolve(fixed, where="fixed")  # all eight; a step sets the action's
        self.param_names = self.space.names
        self.single_action_space = spaces.Box(self.space.low, self.space.high, dtype=np.float64)
        # a flank fit of a bed that is no pile (a handful of stems) can slope the other way: negative
        self.single_observation_space = spaces.Box(-90.0, 90.0, (1,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._seeds: list[int] | None = None
        self.last_wall_time: float | None = None

    # coded <-> physical
    def to_coded(self, physical) -> np.ndarray:
        return self.space.to_coded(physical)

    def to_physical(self, coded) -> np.ndarray:
        return self.space.to_natural(coded)

    def _check(self, actions) -> np.ndarray:
        """Actions as a (num_envs, k) float64 array; ValueError naming the coefficient and its range
        (a complex, boolean or string action is refused, never cast)."""
        a = real_array("action", actions)
        k, rows = len(self.param_names), self.num_envs
        if a.shape == (k,) and rows == 1:
            a = a[None, :]
        if a.shape != (rows, k):
            raise ValueError(f"action must have shape {(k,) if rows == 1 else (rows, k)} for coefficients "
                             f"{', '.join(self.param_names)}, got {a.shape}")
        for i, row in enumerate(a):
            for n, v in zip(self.param_names, row):
                self.space.check(n, v, label=f"action[{i}] {n}")
        return a

    def reset(self, *, seed=None, options=None):
        super().reset(seed=None if isinstance(seed, (list, tuple, np.ndarray)) else seed)
        if seed is None:
            self._seeds = [int(s) for s in self.np_random.integers(0, 2**31 - 1, self.num_envs)]
        elif isinstance(seed, (list, tuple, np.ndarray)):
            if len(seed) != self.num_envs:
                raise ValueError(f"seed must be an int or one per env ({self.num_envs}), got {len(seed)}")
            self._seeds = [int(s) for s in seed]
        else:
            self._seeds = [int(seed) + i for i in range(self.num_envs)]
        return np.zeros((self.num_envs, 1), dtype=np.float32), {"seed": np.array(self._seeds)}

    def step(self, actions):
        if self._seeds is None:
            raise RuntimeError("call reset() before step(): autoreset is disabled and each step is a whole test")
        a = self._check(actions)
        params = [{**self._defaults, **dict(zip(self.param_names, row.tolist()))} for row in a]
        seeds, self._seeds = self._seeds, None
        k = self.replicates
        world_seeds = np.array([replicate_seeds(s, k) for s in seeds])  # (N, k)
        flat = self._run([p for p in params for _ in range(k)], [int(s) for s in world_seeds.ravel()])
        results = [flat[i * k:(i + 1) * k] for i in range(self.num_envs)]
        rep = np.array([[r.angle for r in rs] for rs in results], dtype=np.float64)
        if not np.all(np.isfinite(rep)):
            bad = [(i, r) for i in range(self.num_envs) for r in range(k) if not math.isfinite(rep[i, r])]
            i, r = bad[0]
            raise RuntimeError(f"no pile angle could be measured for env(s) {sorted({b[0] for b in bad})} "
                               f"(seed {world_seeds[i, r]}): {results[i][r].excluded_sectors}")
        angles = rep.mean(axis=1)
        summaries = [summarize(row) for row in rep]
        obs = angles.astype(np.float32).reshape(-1, 1)
        self.last_wall_time = flat[0].wall_time
        reward = -np.abs(angles - self.target_angle)

        def mean_of(field):
            return np.array([np.mean([getattr(r, field) for r in rs]) for rs in results])

        sectors = len(flat[0].sector_angles)
        methods = sorted({m for r in flat for m in getattr(r, "methods", {})})
        info: dict[str, Any] = {
            "angle": angles.copy(),
            "replicate_angles": rep,
            "replicate_seeds": world_seeds,
            "angle_sd": np.array([sm.sd for sm in summaries]),
            "angle_interval": np.array([sm.ci95 for sm in summaries]),
            "method_angles": {m: np.array([np.mean([_angle(r.methods.get(m, {}).get("angle")) for r in rs])
                                           for rs in results]) for m in methods},
            "spread": mean_of("spread"),
            "sector_angles": np.array([[a for r in rs for a in r.sector_angles] for rs in results]),
            "pile_height": mean_of("pile_height"),
            "pile_radius": mean_of("pile_radius"),
            "simulated_time": mean_of("simulated_time"),
            "wall_time": flat[0].wall_time,
            "seed": np.array(seeds),
            "excluded_sectors": np.array([{r * sectors + int(j): v for r, res in enumerate(rs)
                                           for j, v in res.excluded_sectors.items()} for rs in results], dtype=object),
        }
        for n in PARAMETER_NAMES:
            info[n] = np.array([p[n] for p in params])
        return obs, reward, np.ones(self.num_envs, dtype=bool), np.zeros(self.num_envs, dtype=bool), info

    @staticmethod
    def _check_preset(preset) -> Preset | None:
        """The preset the env runs (a stand-in of no preset returns None)."""
        return resolve_preset(preset)

    def _run(self, params: list[dict], seeds: list[int]) -> list:
        """One whole test per parameter set (all eight coefficients) and seed, as worlds of one simulation:
        the :class:`~warpdem.scenarios.cylinder_lift.PileResult` of each."""
        preset = self._run_preset
        path = None
        if self.checkpoint_dir is not None:
            Path(self.checkpoint_dir).mkdir(parents=True, exist_ok=True)
            batch = digest({"preset": preset.to_dict(), "params": params, "seeds": seeds})
            path = Path(self.checkpoint_dir) / f"batch-{batch[:20]}.npz"
        results = cylinder_lift_batch(params, preset=preset, seeds=seeds, device=self.device, log=self.log,
                                      progress=False, checkpoint=path,
                                      wall_limit=self.wall_limit if path is not None else None)
        if path is not None:
            path.unlink(missing_ok=True)
        return results


class CylinderLiftEnv(gym.Env):
    """The cylinder-lifting angle-of-repose test as a one-step Gymnasium environment.

    ## Action
    A ``Box`` in physical units with the bounds of the study's Table 1/2 (:data:`warpdem.study.STUDY_SPACE`),
    in Table 2's order X1..X8 (or only the coefficients named in ``params``, in that order):

    | index | name | unit | low | high |
    |---|---|---|---|---|
    | X1 | stem_poisson | - | 0.2 | 0.5 |
    | X2 | stem_shear_modulus | Pa | 50e6 | 90e6 |
    | X3 | stem_stem_restitution | - | 0.1 | 0.6 |
    | X4 | stem_stem_static_friction | - | 0.2 | 0.6 |
    | X5 | stem_stem_rolling_friction | - | 0.05 | 0.15 |
    | X6 | stem_steel_restitution | - | 0.4 | 0.8 |
    | X7 | stem_steel_static_friction | - | 0.3 | 0.6 |
    | X8 | stem_steel_rolling_friction | - | 0.2 | 0.4 |

    Out-of-range or non-finite actions raise ``ValueError`` (nothing is clipped). ``to_coded`` and
    ``to_physical`` convert to and from coded levels -1..+1; ``param_names`` lists the action's names.

    ## Observation
    The pile angle in degrees (the mean over the replicates), ``Box(-90, 90, (1,), float32)``: a
    negative angle is a free surface that rises outwards, a bed of too few stems to form a pile (the
    measurement reports it as it is, unclipped); ``reset``
    returns 0 (a placeholder).

    ## Reward and episode end
    ``-|angle - target_angle|``. One step is a whole test (``replicates`` piles on distinct seeds):
    ``terminated=True``; the next step needs a ``reset``. ``info``: ``angle`` (the mean),
    ``replicate_angles`` and ``replicate_seeds`` (one per replicate), ``angle_sd`` (replicate SD, None
    for one), ``angle_interval`` (95 % t-interval of the mean, None for one), ``method_angles`` ({method: mean angle}
    for every measurement method), ``sector_angles`` ({sector: degrees} for the measured sectors of
    every replicate, replicate-major), ``excluded_sectors`` ({sector: reason}), ``spread``,
    ``pile_height``, ``pile_radius``, ``simulated_time`` (replicate means), ``params`` (all eight,
    physical), ``seed``, ``preset``. The elapsed wall time of
    the last step (s) is ``last_wall_time`` (``env.unwrapped.last_wall_time`` through wrappers), not in
    ``info``: it is no part of the result, and two steps with the same seed and action have equal
    ``info`` dicts, as Gymnasium's determinism check asserts.

    ## Arguments
    ``preset`` ("paper", "quick", "tiny"), ``device`` (default CUDA if present), ``params`` (names of
    the action's coefficients), ``fixed`` (values of the others; default the middle of their range),
    ``target_angle`` (degrees, default the study's measured angle :data:`warpdem.study.MEASURED_ANGLE`),
    ``log`` (a rerun .rrd path or "spawn"), ``replicates`` (piles per step, each a world, default 1),
    ``rolling_arm`` ("body" or "sphere": the rolling torque's lever arm, :class:`warpdem.Interaction`;
    default None, the preset's, "body"). ``preset`` may also be a :class:`~warpdem.scenarios.Preset`
    (a variant: :func:`~warpdem.scenarios.preset_variant`). ``checkpoint_dir`` and ``wall_limit`` (s)
    let a long step stop and resume: with both, a step that runs ``wall_limit`` s saves its batch to
    ``checkpoint_dir`` and raises :class:`~warpdem.scenarios.RunPaused`; ``reset`` with the same seeds
    and the same action then resume it (the file is named by the batch's identity and removed when the
    step completes). Both are attributes a caller may change between steps.

    ## Seeding
    ``reset(seed=s)`` makes the particle generation use seed s (with ``replicates=k``, seeds s k .. s k +
    k - 1: :func:`replicate_seeds`); without a seed one is drawn from ``np_random``. On the CPU the same
    seed and action give the same angle.

    ## Version history
    v0: initial version (``replicates`` added without changing what k = 1 does; the observation's
    lower bound widened from 0 to -90 deg, since the flank fit of a handful of stems can be negative).
    """

    metadata = {"render_modes": []}

    def __init__(self, preset: str | Preset = "quick", device=None, params=None, fixed=None,
                 target_angle: float = MEASURED_ANGLE, log=None, render_mode=None, replicates: int = 1,
                 rolling_arm: str | None = None, checkpoint_dir=None, wall_limit: float | None = None):
        self._vec = CylinderLiftVectorEnv(1, preset=preset, device=device, params=params, fixed=fixed,
                                          target_angle=target_angle, log=log, render_mode=render_mode,
                                          replicates=replicates, rolling_arm=rolling_arm,
                                          checkpoint_dir=checkpoint_dir, wall_limit=wall_limit)
        self.render_mode = render_mode
        self.param_names = self._vec.param_names
        self.action_space = self._vec.single_action_space
        self.observation_space = self._vec.single_observation_space

    @property
    def target_angle(self) -> float:
        return self._vec.target_angle

    @property
    def last_wall_time(self) -> float | None:
        """Elapsed wall time of the last step, s (None before the first)."""
        return self._vec.last_wall_time

    def to_coded(self, physical) -> np.ndarray:
        return self._vec.to_coded(physical)

    def to_physical(self, coded) -> np.ndarray:
        return self._vec.to_physical(coded)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        s = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        obs, _ = self._vec.reset(seed=[s])
        return obs[0], {"seed": s}

    def step(self, action):
        a = real_array("action", action)
        obs, reward, terminated, truncated, info = self._vec.step(a[None, :] if a.ndim == 1 else a)
        single = {
            "angle": float(info["angle"][0]),
            "sector_angles": {k: float(a) for k, a in enumerate(info["sector_angles"][0]) if math.isfinite(a)},
            "excluded_sectors": dict(info["excluded_sectors"][0]),
            "spread": float(info["spread"][0]), "pile_height": float(info["pile_height"][0]),
            "pile_radius": float(info["pile_radius"][0]), "seed": int(info["seed"][0]),
            "simulated_time": float(info["simulated_time"][0]),
            "params": {n: float(info[n][0]) for n in PARAMETER_NAMES}, "preset": self._vec.preset,
            "replicate_angles": [float(v) for v in info["replicate_angles"][0]],
            "replicate_seeds": [int(v) for v in info["replicate_seeds"][0]],
            # undefined numbers as None: Gymnasium's determinism check compares info exactly, and NaN != NaN
            "angle_sd": json_safe(float(info["angle_sd"][0])),
            "angle_interval": json_safe([float(v) for v in info["angle_interval"][0]]),
            "method_angles": {m: json_safe(float(v[0])) for m, v in info["method_angles"].items()},
        }
        return obs[0].copy(), float(reward[0]), True, False, single
