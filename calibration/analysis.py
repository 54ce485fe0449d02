"""Screening ANOVA and second-order response-surface analysis on top of statsmodels.

- :func:`main_effects_anova`: the main effects of a two-level screening design; dummy columns and
  replicated points give the error; centre points enter through a curvature term, so they test
  curvature without biasing the effects.
- :func:`response_surface`: an OLS fit of a first- or second-order model in coded units, with
  coefficients in coded and natural units, an ANOVA table, the pure-error lack-of-fit test,
  R^2 / adjusted / predicted R^2, reduction keeping hierarchy, canonical and ridge analysis, and the
  factor setting that predicts a target closest to the design centre.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pandas as pd
import statsmodels.formula.api as smf
from scipy import optimize
from scipy import stats
from statsmodels.stats.anova import anova_lm
from statsmodels.stats.outliers_influence import OLSInfluence

from warpdem.study import ParameterSpace

__all__ = ["RSMResult", "main_effects_anova", "pure_error_warning", "response_surface"]


def _factor_names(design: pd.DataFrame) -> list[str]:
    return list(design.attrs.get("factors", {})) or [c for c in design.columns
                                                     if c not in ("std_order", "run_order", "point_type", "step")]


def main_effects_anova(design: pd.DataFrame, response, factors: list[str] | None = None) -> pd.DataFrame:
    """ANOVA of the main effects of a two-level design (coded levels +-1, centre points at 0).

    Returns a DataFrame indexed by factor with ``sum_sq``, ``df``, ``F``, ``p`` and ``effect``
    (mean at +1 minus mean at -1), plus a ``curvature`` row when centre points are present (the
    factorial mean against the centre mean) and a ``residual`` row. The error is what the factors
    leave: dummy columns and replicates. ``attrs`` holds the whole model's F and p.
    """
    names = factors or _factor_names(design)
    y = np.asarray(response, dtype=np.float64)
    if len(y) != len(design):
        raise ValueError(f"response must have one value per design row ({len(design)}), got {len(y)}")
    coded = design[names].to_numpy(dtype=np.float64)
    center = np.all(coded == 0.0, axis=1)
    data = pd.DataFrame(coded, columns=[f"x{i}" for i in range(len(names))])
    data["y"] = y
    terms = list(data.columns[:-1])
    if center.any():
        data["curvature"] = center.astype(float)
        terms.append("curvature")
    fit = smf.ols("y ~ " + " + ".join(terms), data=data).fit()
    if fit.df_resid < 1:
        raise ValueError("no degrees of freedom left for error: add dummy columns, replicates or runs")
    table = anova_lm(fit, typ=2)
    out = pd.DataFrame({"sum_sq": table["sum_sq"].to_numpy(), "df": table["df"].to_numpy(),
                        "F": table["F"].to_numpy(), "p": table["PR(>F)"].to_numpy()},
                       index=names + (["curvature"] if center.any() else []) + ["residual"])
    factorial = ~center
    effects = [y[factorial][coded[factorial, k] > 0].mean() - y[factorial][coded[factorial, k] < 0].mean()
               for k in range(len(names))]
    out["effect"] = effects + ([y[factorial].mean() - y[center].mean()] if center.any() else []) + [np.nan]
    ss_model = out.loc[names, "sum_sq"].sum()
    ms_error = out.loc["residual", "sum_sq"] / out.loc["residual", "df"]
    f_model = ss_model / len(names) / ms_error
    out.attrs["model"] = {"sum_sq": ss_model, "df": len(names), "F": f_model,
                          "p": float(stats.f.sf(f_model, len(names), out.loc["residual", "df"]))}
    return out


def pure_error_warning(coded: np.ndarray, y: np.ndarray) -> str | None:
    """A message if replicated design points have (near) zero pure error, else None."""
    keys = [tuple(np.round(r, 8)) for r in coded]
    groups: dict = {}
    for k, v in zip(keys, y):
        groups.setdefault(k, []).append(v)
    reps = [np.asarray(v) for v in groups.values() if len(v) > 1]
    if not reps:
        return None
    pure = sum(float(np.sum((v - v.mean()) ** 2)) for v in reps)
    total = float(np.sum((y - y.mean()) ** 2))
    if pure <= 1e-10 * max(total, 1e-300):
        return ("replicated design points have (near) zero pure error: they were probably run with the same "
                "seed; the lack-of-fit test is then meaningless (replicate on distinct seeds)")
    return None


@dataclass
class _Terms:
    """Model terms as tuples of factor indices: (i,) linear, (i, j) interaction, (i, i) quadratic."""

    terms: list[tuple[int, ...]]

    @staticmethod
    def full(k: int, order: int) -> "_Terms":
        t = [(i,) for i in range(k)]
        if order >= 2:
            t += [(i, j) for i, j in itertools.combinations(range(k), 2)] + [(i, i) for i in range(k)]
        return _Terms(t)

    def formula(self) -> str:
        return "y ~ " + (" + ".join(self.patsy(t) for t in self.terms) if self.terms else "1")

    @staticmethod
    def patsy(t) -> str:
        if len(t) == 1:
            return f"x{t[0]}"
        if t[0] == t[1]:
            return f"I(x{t[0]} ** 2)"
        return f"x{t[0]}:x{t[1]}"

    @staticmethod
    def label(t, names) -> str:
        if len(t) == 1:
            return names[t[0]]
        if t[0] == t[1]:
            return f"{names[t[0]]}^2"
        return f"{names[t[0]]}:{names[t[1]]}"


class RSMResult:
    """A fitted response surface. Build it with :func:`response_surface`.

    Statistics are computed lazily: ``coefficients`` (coded and natural), ``anova``, ``lack_of_fit``,
    ``rsquared``, ``rsquared_adj``, ``predicted_rsquared``, ``residual_se``; methods ``predict``,
    ``reduce``, ``canonical``, ``ridge``, ``solve`` and ``summary``. ``fit`` is the statsmodels result
    in coded units; ``space`` the factors' :class:`~warpdem.study.ParameterSpace`, which codes them.
    """

    def __init__(self, data: pd.DataFrame, factors: Mapping, response: str, terms: _Terms):
        self.space = ParameterSpace(factors)
        self.factors = dict(self.space.ranges)
        self.names = list(self.space.names)
        self.response = response
        self.terms = terms
        self.data = data.reset_index(drop=True)
        self.coded = self.space.to_coded(self.data[self.names].to_numpy(dtype=np.float64))
        self.y = self.data[response].to_numpy(dtype=np.float64)
        frame = pd.DataFrame(self.coded, columns=[f"x{i}" for i in range(len(self.names))])
        frame["y"] = self.y
        self._frame = frame
        self.fit = smf.ols(terms.formula(), data=frame).fit()
        message = pure_error_warning(self.coded, self.y)
        if message:
            warnings.warn(message, stacklevel=3)

    # -- statistics --------------------------------------------------------------------------------
    @cached_property
    def coefficients(self) -> pd.DataFrame:
        """Coefficients in coded units (with standard errors, t and p) and in natural units."""
        labels = ["intercept"] + [_Terms.label(t, self.names) for t in self.terms.terms]
        natural_frame = self._frame.copy()
        for i in range(len(self.names)):
            natural_frame[f"x{i}"] = self.data[self.names[i]].to_numpy(dtype=np.float64)
        natural = smf.ols(self.terms.formula(), data=natural_frame).fit()
        return pd.DataFrame({"coded": self.fit.params.to_numpy(), "std_err": self.fit.bse.to_numpy(),
                             "t": self.fit.tvalues.to_numpy(), "p": self.fit.pvalues.to_numpy(),
                             "natural": natural.params.to_numpy()}, index=labels)

    @cached_property
    def lack_of_fit(self) -> dict:
        """Pure-error lack-of-fit test: SS, df, F and p of lack of fit against pure error."""
        keys = [",".join(f"{v:.8f}" for v in r) for r in self.coded]
        pe_frame = self._frame.assign(point=pd.Categorical(keys))
        pure = smf.ols("y ~ C(point)", data=pe_frame).fit()
        df_pe = pure.df_resid
        ss_pe = pure.ssr
        df_lof = self.fit.df_resid - df_pe
        ss_lof = self.fit.ssr - ss_pe
        if df_pe < 1 or df_lof < 1:
            return {"sum_sq": ss_lof, "df": df_lof, "pure_error_sum_sq": ss_pe, "pure_error_df": df_pe,
                    "F": float("nan"), "p": float("nan")}
        f = (ss_lof / df_lof) / (ss_pe / df_pe) if ss_pe > 0 else float("inf")
        return {"sum_sq": ss_lof, "df": df_lof, "pure_error_sum_sq": ss_pe, "pure_error_df": df_pe,
                "F": f, "p": float(stats.f.sf(f, df_lof, df_pe)) if np.isfinite(f) else 0.0}

    @cached_property
    def anova(self) -> pd.DataFrame:
        """Per-term partial (type III) sums of squares, the model, residual, lack of fit, pure error, total."""
        table = anova_lm(self.fit, typ=3).drop(index="Intercept", errors="ignore")
        rows = {}
        for t in self.terms.terms:
            r = table.loc[_Terms.patsy(t)]
            rows[_Terms.label(t, self.names)] = (r["sum_sq"], r["df"], r["F"], r["PR(>F)"])
        ms_e = self.fit.mse_resid
        rows["model"] = (self.fit.ess, self.fit.df_model, self.fit.fvalue, self.fit.f_pvalue)
        rows["residual"] = (self.fit.ssr, self.fit.df_resid, np.nan, np.nan)
        lof = self.lack_of_fit
        rows["lack of fit"] = (lof["sum_sq"], lof["df"], lof["F"], lof["p"])
        rows["pure error"] = (lof["pure_error_sum_sq"], lof["pure_error_df"], np.nan, np.nan)
        rows["total"] = (self.fit.centered_tss, self.fit.nobs - 1, np.nan, np.nan)
        out = pd.DataFrame.from_dict(rows, orient="index", columns=["sum_sq", "df", "F", "p"])
        out.insert(2, "mean_sq", out["sum_sq"] / out["df"])
        out.attrs["residual_mean_sq"] = ms_e
        return out

    @property
    def rsquared(self) -> float:
        return float(self.fit.rsquared)

    @property
    def rsquared_adj(self) -> float:
        return float(self.fit.rsquared_adj)

    @cached_property
    def predicted_rsquared(self) -> float:
        """1 - PRESS / SS_total, PRESS from the leave-one-out residuals."""
        press = float(OLSInfluence(self.fit).ess_press)
        return 1.0 - press / float(self.fit.centered_tss)

    @property
    def residual_se(self) -> float:
        return float(np.sqrt(self.fit.mse_resid))

    # -- use -------------------------------------------------------------------------------------
    def _coded_frame(self, natural) -> pd.DataFrame:
        x = self.space.to_coded(pd.DataFrame(natural)[self.names].to_numpy(dtype=np.float64))
        return pd.DataFrame(x, columns=[f"x{i}" for i in range(len(self.names))])

    def predict(self, natural) -> np.ndarray:
        """Predicted response at factor settings in natural units (a DataFrame or dict of columns)."""
        return np.asarray(self.fit.predict(self._coded_frame(natural)))

    def to_natural(self, coded) -> np.ndarray:
        """Coded levels (factors along the last axis) -> natural values."""
        return self.space.to_natural(coded)

    def reduce(self, alpha: float = 0.05) -> "RSMResult":
        """Drop terms with p > alpha one at a time (largest p first), keeping hierarchy: a linear term
        stays while an interaction or square containing it does."""
        terms = list(self.terms.terms)
        current = self
        while True:
            p = current.fit.pvalues
            needed = {i for t in terms if len(t) == 2 for i in t}
            candidates = [(p[_Terms.patsy(t)], t) for t in terms
                          if not (len(t) == 1 and t[0] in needed) and p[_Terms.patsy(t)] > alpha]
            if not candidates:
                return current
            _, worst = max(candidates)
            terms.remove(worst)
            current = RSMResult(self.data, self.factors, self.response, _Terms(terms))

    def _quadratic_form(self):
        k = len(self.names)
        b = np.zeros(k)
        B = np.zeros((k, k))
        params = self.fit.params
        for t in self.terms.terms:
            c = params[_Terms.patsy(t)]
            if len(t) == 1:
                b[t[0]] = c
            elif t[0] == t[1]:
                B[t[0], t[0]] = c
            else:
                B[t[0], t[1]] = B[t[1], t[0]] = c / 2.0
        return float(params["Intercept"]), b, B

    def canonical(self) -> dict:
        """Stationary point x_s = -B^-1 b / 2 (coded and natural), its prediction, B's eigenvalues and
        eigenvectors, and the kind of point (maximum, minimum, saddle)."""
        b0, b, B = self._quadratic_form()
        lam, vec = np.linalg.eigh(B)
        if np.any(np.abs(lam) < 1e-12 * max(1.0, np.abs(lam).max())):
            xs = np.linalg.lstsq(B, -0.5 * b, rcond=None)[0]
        else:
            xs = np.linalg.solve(B, -0.5 * b)
        kind = "maximum" if np.all(lam < 0) else "minimum" if np.all(lam > 0) else "saddle point"
        return {"stationary_coded": xs, "stationary_natural": self.to_natural(xs),
                "predicted": float(b0 + b @ xs + xs @ B @ xs), "eigenvalues": lam, "eigenvectors": vec, "kind": kind}

    def ridge(self, radii=None, descent: bool = False) -> pd.DataFrame:
        """Ridge analysis: on each sphere of coded radius r, the point of highest (or lowest) prediction.

        x(g) = -(B - g I)^-1 b / 2 with g above B's largest eigenvalue (below the smallest for descent),
        g found so that |x(g)| = r (Draper 1963; ``rsm::steepest`` on a second-order model).
        """
        radii = np.linspace(0.0, 1.0, 11) if radii is None else np.asarray(radii, dtype=np.float64)
        b0, b, B = self._quadratic_form()
        lam = np.linalg.eigvalsh(B)
        k = len(b)

        def point(g):
            return np.linalg.solve(B - g * np.eye(k), -0.5 * b)

        rows = []
        for r in radii:
            if r == 0.0 or not np.any(b):
                x = np.zeros(k)
            else:
                edge = lam.min() if descent else lam.max()
                sign = -1.0 if descent else 1.0
                lo_g = edge + sign * 1e-9 * max(1.0, abs(edge))
                hi_g = edge + sign * max(1.0, abs(edge))
                while np.linalg.norm(point(hi_g)) > r:
                    hi_g = edge + 2.0 * (hi_g - edge)
                g = optimize.brentq(lambda g: np.linalg.norm(point(g)) - r, lo_g, hi_g, xtol=1e-14)
                x = point(g)
            row = {"radius": r, **{f"{n}_coded": v for n, v in zip(self.names, x)},
                   **{n: v for n, v in zip(self.names, self.to_natural(x))}, "predicted": b0 + b @ x + x @ B @ x}
            rows.append(row)
        return pd.DataFrame(rows)

    def solve(self, target: float, bounds: float = 1.0, starts: int = 20, seed: int = 0, alpha: float = 0.05) -> dict:
        """The factor setting predicting ``target`` that is closest to the design centre.

        Minimises |x|^2 (coded) subject to prediction(x) = target and |x_i| <= ``bounds``, by SLSQP from
        ``starts`` random starts. Returns the coded and natural setting, the prediction with its
        (1 - alpha) prediction interval for a new run, and the coded distance. Raises ValueError if no
        setting in the bounds reaches the target.
        """
        k = len(self.names)
        rng = np.random.default_rng(seed)
        b0, b, B = self._quadratic_form()

        def pred(x):
            return b0 + b @ x + x @ B @ x

        constraint = {"type": "eq", "fun": lambda x: pred(x) - target, "jac": lambda x: b + 2.0 * B @ x}
        best = None
        for x0 in np.vstack([np.zeros(k), rng.uniform(-bounds, bounds, (starts - 1, k))]):
            res = optimize.minimize(lambda x: float(x @ x), x0, jac=lambda x: 2.0 * x, method="SLSQP",
                                    bounds=[(-bounds, bounds)] * k, constraints=[constraint],
                                    options={"ftol": 1e-12, "maxiter": 200})
            if res.success and abs(pred(res.x) - target) < 1e-6 and (best is None or res.fun < best.fun):
                best = res
        if best is None:
            raise ValueError(f"no setting within coded bounds +-{bounds:g} predicts {target:g}")
        x = best.x
        frame = pd.DataFrame([x], columns=[f"x{i}" for i in range(k)])
        sf = self.fit.get_prediction(frame).summary_frame(alpha=alpha)
        return {"coded": x, "natural": dict(zip(self.names, self.to_natural(x))), "predicted": float(sf["mean"].iloc[0]),
                "prediction_interval": (float(sf["obs_ci_lower"].iloc[0]), float(sf["obs_ci_upper"].iloc[0])),
                "distance": float(np.sqrt(best.fun))}

    def summary(self) -> str:
        lof = self.lack_of_fit
        lines = [f"response surface for {self.response}: {self.fit.nobs:.0f} runs, {len(self.terms.terms)} terms",
                 self.coefficients.to_string(float_format=lambda v: f"{v:.5g}"), "",
                 self.anova.to_string(float_format=lambda v: f"{v:.5g}"), "",
                 f"R^2 {self.rsquared:.4f}  adjusted {self.rsquared_adj:.4f}  predicted {self.predicted_rsquared:.4f}  "
                 f"residual SE {self.residual_se:.4f}  lack of fit F {lof['F']:.4g} p {lof['p']:.4g}"]
        return "\n".join(lines)


def response_surface(data: pd.DataFrame, factors, response: str, order: int = 2) -> RSMResult:
    """Fit a first- or second-order response surface.

    ``data`` holds the factor columns in natural units and the ``response`` column; ``factors`` maps
    each factor name to its (low, high) natural range, which defines the coding x = (X - X0) / dX
    (a design's ``attrs["factors"]`` does). A list of names means the data are already coded.
    """
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order}")
    if not isinstance(factors, Mapping):
        factors = {n: (-1.0, 1.0) for n in factors}
    missing = [n for n in list(factors) + [response] if n not in data.columns]
    if missing:
        raise ValueError(f"data lacks the columns {missing}")
    return RSMResult(data, factors, response, _Terms.full(len(factors), order))
