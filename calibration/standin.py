"""A known-response stand-in for the cylinder-lifting vector env: for dry runs and tests ONLY.

:class:`StandInVectorEnv` has the interface of :class:`envs.CylinderLiftVectorEnv` (the same
constructor arguments, ``param_names``, action and observation spaces, ``reset(seed=...)``,
``step(actions)``, the same ``info`` keys and ``last_wall_time``) but simulates nothing. The
"angle of repose" of a run is :func:`known_response` of its eight coefficients plus Gaussian noise
of standard deviation :data:`NOISE_SD` (0.1 deg) drawn from the run's seed alone, so that a run
is reproducible, runs on one seed share their noise (as common random numbers share a packing),
and a whole campaign on it has a known right answer: the factors that matter are
:data:`SIGNIFICANT`, and the setting a calibration finds can be checked against
:func:`known_response`.

The response is made up. It is shaped like the study's (static and both rolling frictions
matter, with curvature in the stem-stem rolling friction) but it is no model of stems, and
nothing it returns is a result. Use it only to dry-run the pipeline and in tests
(``scripts/reproduce_study.py --stand-in``, ``scripts/optimize_angle.py --stand-in``,
tests/test_pipeline.py, tests/test_scripts.py); nothing in the package uses it to make a result.
A campaign runs on it through :func:`env_factory` (``Campaign(store, env_factory=env_factory())``):
its runs are labelled with the preset :data:`LABEL` ("stand-in") and its noise SD joins every run
key and the store's settings, so a store filled on the stand-in is refused for a real campaign
(another preset) and the reverse, naming the difference.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from envs import CylinderLiftVectorEnv
from warpdem.study import BBD_COEFFICIENTS, MEASURED_ANGLE, STUDY_SPACE

__all__ = ["LABEL", "NOISE_SD", "SECTORS", "SIGNIFICANT", "StandInFactory", "StandInVectorEnv", "env_factory",
           "known_response"]

#: standard deviation (deg) of the seeded Gaussian noise added to :func:`known_response`
NOISE_SD = 0.1
#: the coefficients :func:`known_response` depends on; the other five do not matter at all
SIGNIFICANT = BBD_COEFFICIENTS
#: the preset name recorded for stand-in runs (in a campaign store, summary and report)
LABEL = "stand-in"
#: sectors of ``info["sector_angles"]`` (all equal to the angle: the stand-in has no pile)
SECTORS = 4


def known_response(params) -> float:
    """The stand-in's noise-free angle (deg) for ``params`` (name -> value; any coefficient left
    out takes the middle of its range, any given must lie in it):

        12 + 30 mu_s + 90 mu_r + 20 mu_r,steel - 300 (mu_r - 0.1)^2

    with mu_s, mu_r the stem-stem static and rolling frictions and mu_r,steel the stem-steel
    rolling friction. Made up, for dry runs and tests only (see the module's docstring).
    """
    p = STUDY_SPACE.resolve(params)
    return (12.0 + 30.0 * p["stem_stem_static_friction"] + 90.0 * p["stem_stem_rolling_friction"]
            + 20.0 * p["stem_steel_rolling_friction"] - 300.0 * (p["stem_stem_rolling_friction"] - 0.1) ** 2)


@dataclass(frozen=True)
class _StandInResult:
    """What the env reads of a run; the stand-in has no pile, so its shape is NaN and nothing is simulated."""

    angle: float
    wall_time: float
    spread: float = 0.0
    pile_height: float = math.nan
    pile_radius: float = math.nan
    simulated_time: float = 0.0
    excluded_sectors: dict = field(default_factory=dict)

    @property
    def sector_angles(self) -> list:
        return [self.angle] * SECTORS


class StandInVectorEnv(CylinderLiftVectorEnv):
    """The real vector env with its simulation replaced by :func:`known_response` plus seeded noise.

    Same arguments as :class:`envs.CylinderLiftVectorEnv` (``preset``, ``device`` and ``log`` are
    accepted and ignored; ``preset`` defaults to :data:`LABEL`) plus ``noise_sd`` (deg, default
    :data:`NOISE_SD`). Everything but the run itself is the real env's: seeding, action checks,
    ``info``. The noise of a run is ``np.random.default_rng(seed).normal(0, noise_sd)``;
    ``sector_angles`` all equal the angle, ``spread`` is 0, ``pile_height`` and ``pile_radius`` are
    NaN and ``simulated_time`` 0. ``steps`` counts the steps taken, ``runs`` the worlds run. For dry
    runs and tests only (see the module's docstring).
    """

    def __init__(self, num_envs: int = 1, preset: str = LABEL, device=None, params=None, fixed=None,
                 target_angle: float = MEASURED_ANGLE, log=None, render_mode=None, noise_sd: float = NOISE_SD,
                 replicates: int = 1):
        noise_sd = _noise_sd(noise_sd)
        super().__init__(num_envs, preset=preset, device=device, params=params, fixed=fixed,
                         target_angle=target_angle, log=log, render_mode=render_mode, replicates=replicates)
        self.noise_sd = noise_sd
        self.steps = 0
        self.runs = 0

    @staticmethod
    def _check_preset(preset) -> None:
        """The stand-in runs no preset: it accepts any name (its runs are labelled :data:`LABEL`), and
        has no preset configuration (``preset_config`` None)."""

    def _run(self, params: list[dict], seeds: list[int]) -> list:
        t0 = time.perf_counter()
        angles = [known_response(p) + np.random.default_rng(s).normal(0.0, self.noise_sd) for p, s in zip(params, seeds)]
        self.steps += 1
        self.runs += len(params)
        wall = time.perf_counter() - t0
        return [_StandInResult(float(a), wall) for a in angles]


def _noise_sd(noise_sd) -> float:
    if isinstance(noise_sd, bool) or not (isinstance(noise_sd, (int, float)) and math.isfinite(noise_sd)
                                          and noise_sd >= 0.0):
        raise ValueError(f"noise_sd must be finite and >= 0, got {noise_sd!r}")
    return float(noise_sd)


class StandInFactory:
    """A campaign's env factory (``(param_names, num_envs, fixed) -> vector env``) of stand-in envs.

    ``preset`` is :data:`LABEL` (a campaign given this factory takes it as its preset);
    ``settings`` ({"stand_in_noise_sd": noise_sd}) joins every run key and the store's settings;
    ``made`` lists the envs made, in order. :meth:`make` builds one env: override it for a stand-in
    env with extra behaviour (a test's slow env, say). For dry runs and tests only (see the
    module's docstring).
    """

    preset = LABEL

    def __init__(self, noise_sd: float = NOISE_SD):
        self.noise_sd = _noise_sd(noise_sd)
        self.made: list[StandInVectorEnv] = []

    @property
    def settings(self) -> dict:
        return {"stand_in_noise_sd": self.noise_sd}

    def make(self, param_names, num_envs: int, fixed: dict) -> StandInVectorEnv:
        return StandInVectorEnv(num_envs, preset=LABEL, params=list(param_names), fixed=fixed, noise_sd=self.noise_sd)

    def __call__(self, param_names, num_envs: int, fixed: dict) -> StandInVectorEnv:
        env = self.make(param_names, num_envs, fixed)
        self.made.append(env)
        return env


def env_factory(noise_sd: float = NOISE_SD) -> StandInFactory:
    """The env factory that makes a :class:`~calibration.campaign.Campaign` run on stand-in envs of
    noise SD ``noise_sd`` (deg): ``Campaign(store, env_factory=env_factory())``."""
    return StandInFactory(noise_sd)
