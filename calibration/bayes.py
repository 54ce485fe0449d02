"""Batched, noise-aware Bayesian calibration to a measured angle, through a campaign's vector env.

The response (the mean pile angle as a function of the calibrated coefficients) is emulated by a
Gaussian process (scikit-learn's ``GaussianProcessRegressor``: a constant times an anisotropic RBF
kernel plus a white-noise kernel, so that the replicate scatter of the piles is estimated, not
assumed). Each iteration

1. fits the GP to every run so far (each replicate its own observation);
2. weighs a fixed Sobol set of candidate settings by the posterior of the coefficients given the
   measurement: a uniform prior on the ranges times the likelihood
   ``N(target; mu(x), sigma_f(x)^2 + target_sd^2)``, with ``sigma_f`` the GP's uncertainty of the
   mean angle itself (its white-noise part, the pile-to-pile scatter, taken out), so the posterior
   never claims more than the runs show and narrows as they accumulate;
3. proposes a batch of ``batch`` settings: the posterior's most likely setting (the best guess) and
   ``batch - 1`` settings drawn from the posterior in proportion to weight x GP uncertainty, at least
   a minimum distance apart (where the consistent set is still uncertain);
4. runs the batch as one design of the :class:`~calibration.campaign.Campaign` (``replicates``
   worlds per setting, all worlds of one vector-env step), so every run lands in the store.

It stops when the best guess has run and both its replicate mean and the GP's mean angle there
lie within ``tolerance`` of the target, with the GP's uncertainty there at most half the tolerance
(default tolerance: the GP's estimate of one pile's replicate SD, at least ``target_sd``), so that
one lucky pile does not end it; or when ``max_runs`` runs are spent. The proposals are a deterministic function of the stored runs and the seed, so a killed or
paused calibration run again recomputes the same designs, finds their runs in the store and goes on
where it stopped: the store is its state.

The result (:class:`BayesResult`) is not only a point: ``samples`` are posterior draws of the
settings consistent with the measurement, with their predicted angle, and ``identified`` says per
coefficient how much the data narrowed it (posterior SD over prior SD; < 0.5: identified).
Angles in degrees, coefficients in natural units. Needs scikit-learn (``pip install warpdem[bayes]``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.stats import qmc

from warpdem.identity import json_safe
from warpdem.study import MEASURED_ANGLE, STUDY_SPACE

from .designs import natural_design
from .study_tables import BBD_NAMES

__all__ = ["DEFAULT_PARAMS", "BayesResult", "Iteration", "calibrate"]

#: the coefficients calibrated by default: the three the study's screening kept (A, B, C)
DEFAULT_PARAMS = tuple(BBD_NAMES[k] for k in "ABC")
#: Sobol candidate settings per calibrated coefficient (as a power of two, at least 2^12)
_CANDIDATES_LOG2 = 12
#: posterior SD over prior SD below which a coefficient counts as identified by the data
IDENTIFIED_RATIO = 0.5


@dataclass(frozen=True)
class Iteration:
    """One batch: its design name in the store, the best guess (natural units), its predicted angle
    and GP SD before it ran, its replicate mean after, and the runs spent so far."""

    design: str
    best: dict
    predicted: float
    predicted_sd: float
    best_mean: float
    runs_so_far: int


@dataclass
class BayesResult:
    """``best``: the best guess of the last iteration (natural units) and ``best_mean`` / ``best_sd``
    its replicate mean and SD; ``converged`` whether that mean lies within ``tolerance`` of the
    target; ``runs`` simulations spent; ``replicate_sd``: the GP's estimate of one pile's scatter;
    ``samples``: posterior draws (natural units, with the GP's predicted ``angle``);
    ``identified``: per coefficient the prior and posterior SD, their ratio, the 90 % credible
    interval and whether the data identify it; ``history``: the iterations."""

    target: float
    target_sd: float
    params: tuple
    best: dict
    best_mean: float
    best_sd: float
    converged: bool
    tolerance: float
    runs: int
    replicate_sd: float
    samples: pd.DataFrame
    identified: pd.DataFrame
    history: list = field(default_factory=list)

    def summary(self) -> dict:
        """The result as JSON-able data (undefined numbers as None)."""
        return json_safe({"target": self.target, "target_sd": self.target_sd, "params": list(self.params),
                          "best": self.best, "best_mean": self.best_mean, "best_sd": self.best_sd,
                          "converged": self.converged, "tolerance": self.tolerance, "runs": self.runs,
                          "replicate_sd": self.replicate_sd,
                          "identified": self.identified.rename_axis("coefficient").reset_index().to_dict("records"),
                          "history": [vars(h) for h in self.history]})


def _gp(x: np.ndarray, y: np.ndarray, seed: int):
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    d = x.shape[1]
    kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.full(d, 0.7), (0.05, 20.0))
              + WhiteKernel(0.1, (1e-6, 10.0)))
    gp = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=3, random_state=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp.fit(x, y)
    noise = float(np.sqrt(gp.kernel_.k2.noise_level) * gp._y_train_std)  # deg: one pile's scatter
    return gp, noise


def _latent(gp, x: np.ndarray, noise: float) -> tuple[np.ndarray, np.ndarray]:
    """The GP's mean angle at ``x`` and its SD without the white-noise part (the pile-to-pile
    scatter ``noise``, deg): the uncertainty of the mean angle itself."""
    mu, sd = gp.predict(x, return_std=True)
    return mu, np.sqrt(np.maximum(sd ** 2 - noise ** 2, 0.0))


def check_settings(target, target_sd, batch, replicates, max_runs, tolerance, params):
    from warpdem._checks import integer, real_in

    target = real_in("target", target, 0.0, 90.0, low_open=True, high_open=True, unit="deg")
    target_sd = real_in("target_sd", target_sd, 0.0, 90.0, low_open=False, high_open=True, unit="deg")
    batch = integer("batch", batch, 2, 4096)
    replicates = integer("replicates", replicates, 1, 1024)
    max_runs = integer("max_runs", max_runs, (batch + 1) * replicates, 10 ** 6)  # a best guess must run
    if tolerance is not None:
        tolerance = real_in("tolerance", tolerance, 0.0, 90.0, low_open=True, high_open=True, unit="deg")
    names = STUDY_SPACE.subset(list(params), where="params").names
    return target, target_sd, batch, replicates, max_runs, tolerance, names


def calibrate(campaign, target: float = MEASURED_ANGLE, target_sd: float = 0.5, params: Sequence[str] = DEFAULT_PARAMS,
              ranges: Mapping[str, tuple] | None = None, batch: int = 8, replicates: int = 1, max_runs: int = 64,
              tolerance: float | None = None, seed: int = 0, name: str = "bayes", progress: bool = True) -> BayesResult:
    """Calibrate ``params`` (within ``ranges``, default the study's) to ``target`` +- ``target_sd``
    (deg, the measurement's standard uncertainty) through ``campaign`` (see the module's docstring).

    Each iteration is the design ``f"{name}/{i}"``, ``batch`` settings x ``replicates`` runs on seeds
    ``seed + i * batch * replicates + ...``; at most ``max_runs`` runs in all (the last batch may be cut
    to fit). ``tolerance`` (deg; default the estimated replicate SD of one pile, at least
    ``target_sd``) is the stopping rule's distance of the best guess's mean from the target.
    """
    target, target_sd, batch, replicates, max_runs, tolerance_arg, names = check_settings(
        target, target_sd, batch, replicates, max_runs, tolerance, params)
    extra = sorted(set(ranges or {}) - set(names))
    if extra:
        raise ValueError(f"ranges names {', '.join(extra)}, which are not calibrated (params: {', '.join(names)})")
    ranges = {n: tuple(map(float, (ranges or {}).get(n, STUDY_SPACE.ranges[n]))) for n in names}
    for n, (lo, hi) in ranges.items():
        glo, ghi = STUDY_SPACE.ranges[n]
        if not (glo <= lo < hi <= ghi):
            raise ValueError(f"ranges[{n!r}] must be (low, high) with {glo:g} <= low < high <= {ghi:g}, got {(lo, hi)}")
    d = len(names)
    lo = np.array([ranges[n][0] for n in names])
    hi = np.array([ranges[n][1] for n in names])
    cand = qmc.Sobol(d, scramble=True, seed=seed).random_base2(_CANDIDATES_LOG2 + max(0, d - 3))  # unit cube
    rng = np.random.default_rng(seed)
    first = qmc.LatinHypercube(d, seed=seed).random(batch)

    def design(unit: np.ndarray) -> pd.DataFrame:
        return natural_design(lo + unit * (hi - lo), names)

    def point(unit: np.ndarray) -> dict:
        return dict(zip(names, map(float, lo + unit * (hi - lo))))

    xs, ys, history = [], [], []
    spent, i, proposal, best_unit = 0, 0, first, None
    predicted = predicted_sd = math.nan
    mine = np.array([math.nan])  # the best guess's runs (row 0 of the latest batch), once there is one
    while True:
        size = min(len(proposal), (max_runs - spent) // replicates)
        proposal = proposal[:size]
        runs = campaign.run(design(proposal), f"{name}/{i}", replicates=replicates, seed=seed + i * batch * replicates)
        unit_runs = (runs[list(names)].to_numpy(dtype=np.float64) - lo) / (hi - lo)
        xs.append(unit_runs)
        ys.append(runs["angle"].to_numpy(dtype=np.float64))
        spent += len(runs)
        x, y = np.concatenate(xs), np.concatenate(ys)
        gp, noise = _gp(x, y, seed)
        tol = tolerance_arg if tolerance_arg is not None else max(noise, target_sd)
        best_mean = math.nan
        if best_unit is not None:  # the best guess ran as row 0 of this batch
            mine = runs.loc[runs["row"] == 0, "angle"].to_numpy()
            best_mean = float(mine.mean())
            history.append(Iteration(f"{name}/{i}", point(best_unit), predicted, predicted_sd, best_mean, spent))
        else:
            history.append(Iteration(f"{name}/{i}", {}, math.nan, math.nan, math.nan, spent))
        if progress:
            line = (f"  {name}/{i}: {spent} runs, replicate SD {noise:.2f} deg"
                    + (f", best guess {best_mean:.2f} deg (predicted {predicted:.2f} +- {predicted_sd:.2f})"
                       if best_unit is not None else ""))
            print(line, flush=True)
        mu, sd = _latent(gp, cand, noise)
        converged = False
        if best_unit is not None:
            mu_b, sd_b = _latent(gp, best_unit[None, :], noise)
            converged = bool(abs(best_mean - target) <= tol and abs(mu_b[0] - target) <= tol and sd_b[0] <= 0.5 * tol)
        var = np.maximum(sd ** 2 + target_sd ** 2, 1e-12)
        logw = -0.5 * (mu - target) ** 2 / var - 0.5 * np.log(var)
        w = np.exp(logw - logw.max())
        w /= w.sum()
        if converged or spent + replicates > max_runs:
            break
        # the next batch: the best guess (most likely, ties to the least uncertain) and a spread of the rest
        score = w * np.exp(-0.5 * (sd / max(tol, 1e-9)) ** 2)
        b = int(np.argmax(score))
        best_unit, predicted, predicted_sd = cand[b], float(mu[b]), float(sd[b])
        chosen = [b]
        explore = w * sd
        if not explore.sum() > 0:  # the GP sure everywhere: spread by the posterior alone
            explore = w.copy()
        explore = explore / explore.sum()
        min_dist = 0.5 / batch ** (1.0 / d)
        order = rng.choice(len(cand), size=min(int(np.count_nonzero(explore)), 50 * batch), replace=False, p=explore)
        for j in order:
            if len(chosen) == batch:
                break
            if np.min(np.linalg.norm(cand[chosen] - cand[j], axis=1)) >= min_dist:
                chosen.append(int(j))
        proposal = cand[chosen]
        i += 1
    draws = rng.choice(len(cand), size=2000, replace=True, p=w)
    nat = lo + cand[draws] * (hi - lo)
    samples = pd.DataFrame(nat, columns=list(names))
    samples["angle"] = mu[draws]
    prior_sd = (hi - lo) / math.sqrt(12.0)
    post_sd = samples[list(names)].std(ddof=1).to_numpy()
    ident = pd.DataFrame({"prior_sd": prior_sd, "posterior_sd": post_sd, "ratio": post_sd / prior_sd,
                          "ci90_low": samples[list(names)].quantile(0.05).to_numpy(),
                          "ci90_high": samples[list(names)].quantile(0.95).to_numpy()}, index=list(names))
    ident["identified"] = ident["ratio"] < IDENTIFIED_RATIO
    best = point(best_unit) if best_unit is not None else {}
    return BayesResult(target, target_sd, tuple(names), best, float(np.mean(mine)),
                       float(np.std(mine, ddof=1)) if len(mine) > 1 else math.nan, bool(converged), float(tol), spent,
                       float(noise), samples, ident, history)
