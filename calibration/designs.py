"""Experimental designs as pandas DataFrames in coded units, with a natural-unit view.

A design's factor columns hold coded levels x = (X - X0) / dX (X0 the middle, dX the half-range);
``std_order`` is the textbook order, ``run_order`` a seeded random order (the standard order when
no seed is given), ``point_type`` says "factorial", "center", "axial", "edge" or "path". The factor
ranges travel in ``design.attrs["factors"]`` so :func:`to_natural` needs nothing else. The arrays
come from pyDOE's successor ``pydoe``; the centre points, dummies, run order and steepest-ascent
paths are written here.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd
from pydoe import bbdesign, ccdesign, pbdesign

from warpdem.study import STUDY_SPACE, ParameterSpace

__all__ = ["box_behnken", "central_composite", "decode", "encode", "natural_design", "plackett_burman",
           "steepest_ascent", "to_natural"]


def _factors(factors, k: int, prefix: str = "X") -> dict[str, tuple[float, float]]:
    """Factor names and (low, high) natural ranges; default X1..Xk on (-1, 1)."""
    if factors is None:
        return {f"{prefix}{i + 1}": (-1.0, 1.0) for i in range(k)}
    space = ParameterSpace(factors if isinstance(factors, Mapping) else {n: (-1.0, 1.0) for n in factors})
    if len(space.names) != k:
        raise ValueError(f"factors must name {k} factors, got {len(space.names)}")
    return dict(space.ranges)


def _frame(coded: np.ndarray, factors: dict, point_type, seed) -> pd.DataFrame:
    df = pd.DataFrame(coded, columns=list(factors))
    df.insert(0, "std_order", np.arange(1, len(df) + 1))
    order = np.arange(1, len(df) + 1) if seed is None else np.random.default_rng(seed).permutation(len(df)) + 1
    df.insert(1, "run_order", order)
    df["point_type"] = point_type
    df.attrs["factors"] = dict(factors)
    return df


def _recode(values: pd.DataFrame | dict, factors: Mapping, to: str) -> pd.DataFrame:
    """A copy of ``values`` with the columns named in ``factors`` (name -> (low, high)) converted by
    :class:`~warpdem.study.ParameterSpace`'s ``to_coded`` or ``to_natural`` (``to``)."""
    space = ParameterSpace(factors)
    df = pd.DataFrame(values).copy()
    df[list(space.names)] = getattr(space, to)(df[list(space.names)].to_numpy(dtype=np.float64))
    return df


def encode(natural: pd.DataFrame | dict, factors: Mapping) -> pd.DataFrame:
    """Natural values -> coded levels for the factor columns named in ``factors`` (name -> (low, high))."""
    return _recode(natural, factors, "to_coded")


def natural_design(natural, names) -> pd.DataFrame:
    """Settings in natural units (rows of the coefficients ``names``, in the study's ranges) as a
    campaign design: coded levels rounded to 12 decimals (so the range's ends are exactly -1 and +1,
    not a rounding past them) with the ranges in ``attrs["factors"]``."""
    names = list(names)
    space = STUDY_SPACE.subset(names)
    coded = np.round(space.to_coded(np.atleast_2d(np.asarray(natural, dtype=np.float64))), 12)
    design = pd.DataFrame(np.atleast_2d(coded), columns=names)
    design.attrs["factors"] = {n: STUDY_SPACE.ranges[n] for n in names}
    return design


def decode(coded: pd.DataFrame | dict, factors: Mapping) -> pd.DataFrame:
    """Coded levels -> natural values for the factor columns named in ``factors``, exact at -1, 0, +1."""
    return _recode(coded, factors, "to_natural")


def to_natural(design: pd.DataFrame) -> pd.DataFrame:
    """The design in natural units (the factor ranges are in ``design.attrs["factors"]``)."""
    out = decode(design, design.attrs["factors"])
    out.attrs = dict(design.attrs)
    return out


def plackett_burman(n_factors: int, n_runs: int = 12, center_points: int = 1, dummies: int | None = None,
                    seed: int | None = None, factors=None) -> pd.DataFrame:
    """A two-level Plackett-Burman screening design with dummy columns and centre points.

    ``n_factors`` real factors plus ``dummies`` dummy columns (default: the columns left free in
    ``n_runs`` runs, n_runs - 1 - n_factors; they estimate error, as in the study's X9..X11), then
    ``center_points`` rows at 0. Dummy columns are named ``dummy_1``... and listed in
    ``design.attrs["dummies"]``.
    """
    if n_factors < 1:
        raise ValueError(f"n_factors must be >= 1, got {n_factors}")
    if dummies is None:
        dummies = n_runs - 1 - n_factors
    if dummies < 0:
        raise ValueError(f"n_runs={n_runs} cannot hold {n_factors} factors (at most n_runs - 1)")
    cols = n_factors + dummies
    base = pbdesign(cols)
    if len(base) != n_runs:
        raise ValueError(f"a Plackett-Burman design of {cols} columns has {len(base)} runs, not n_runs={n_runs}")
    f = _factors(factors, n_factors)
    dummy_names = [f"dummy_{i + 1}" for i in range(dummies)]
    allf = dict(f)
    allf.update({d: (-1.0, 1.0) for d in dummy_names})
    coded = np.vstack([base, np.zeros((center_points, cols))])
    df = _frame(coded, allf, ["factorial"] * len(base) + ["center"] * center_points, seed)
    df.attrs["factors"] = f
    df.attrs["dummies"] = dummy_names
    df.attrs["design"] = "plackett_burman"
    return df


def box_behnken(k: int, center_points: int = 4, seed: int | None = None, factors=None) -> pd.DataFrame:
    """A Box-Behnken design of ``k`` >= 3 factors with ``center_points`` centre runs (the study: 4)."""
    if k < 3:
        raise ValueError(f"a Box-Behnken design needs k >= 3 factors, got {k}")
    coded = bbdesign(k, center=center_points)
    f = _factors(factors, k)
    kind = ["center" if np.all(r == 0) else "edge" for r in coded]
    df = _frame(coded, f, kind, seed)
    df.attrs["design"] = "box_behnken"
    return df


def central_composite(k: int, center_points=(4, 4), alpha: str = "orthogonal", face: str = "circumscribed",
                      seed: int | None = None, factors=None) -> pd.DataFrame:
    """A central composite design (pydoe's ``ccdesign``): factorial, axial and centre points.

    ``center_points`` = (in the factorial block, in the axial block); ``alpha`` "orthogonal" or
    "rotatable"; ``face`` "circumscribed", "inscribed" or "faced".
    """
    coded = ccdesign(k, center=tuple(center_points), alpha=alpha, face=face)
    f = _factors(factors, k)
    kind = ["center" if np.all(r == 0) else ("axial" if np.count_nonzero(r) == 1 else "factorial") for r in coded]
    df = _frame(coded, f, kind, seed)
    df.attrs["design"] = "central_composite"
    return df


def steepest_ascent(effects: dict[str, float], factors: dict, steps: int = 6, step: float | None = None,
                    method: str = "equal", start: float = -1.0, stop: float = 1.0,
                    descend: bool = False) -> pd.DataFrame:
    """A path of steepest ascent (or descent) over the factors in ``effects``.

    - ``method="textbook"``: from the centre along the fitted effects' direction, the factor with the
      largest |effect| moving ``step`` coded units per step (default 0.5), the others in proportion
      (Box-Wilson; ``rsm::steepest`` does the same along b / |b|).
    - ``method="equal"``: what the study did: every factor moves by the same coded increment, from
      ``start`` to ``stop`` in ``steps`` levels, in the direction of its effect's sign.

    ``factors`` gives the (low, high) natural ranges of the path's factors; other factors are left out
    (held at their middle by whoever runs the path). Returns coded levels with ``point_type="path"``
    and a ``step`` column; :func:`to_natural` converts.
    """
    names = list(effects)
    f = {n: factors[n] for n in names}
    b = np.array([effects[n] for n in names], dtype=np.float64)
    sign = -1.0 if descend else 1.0
    if method == "textbook":
        s = 0.5 if step is None else float(step)
        unit = b / np.max(np.abs(b))
        coded = np.array([sign * unit * s * i for i in range(steps)])
    elif method == "equal":
        levels = np.linspace(start, stop, steps)
        coded = np.outer(levels, np.sign(b) * sign)
    else:
        raise ValueError(f"method must be 'textbook' or 'equal', got {method!r}")
    df = _frame(coded, f, "path", None)
    df.insert(2, "step", np.arange(len(df)))
    df.attrs["design"] = f"steepest_ascent_{method}"
    return df
