"""The study's own path as a benchmark of fidelity: our angle beside the study's at the points it published.

:data:`STUDY_PATH` holds the Plackett-Burman centre run (Table 3, run 13: every coefficient at the
middle of its range) and the six equal steps of the steepest-ascent path (Table 5: stem-stem static
friction A, stem-stem rolling friction B and stem-steel rolling friction C raised together, the
other five at their middle). :func:`path_design` makes them a campaign design; :func:`compare_path`
sets replicate angles beside the study's: per point the offset (ours - study), and over the path
the mean offset, the RMS difference and the slope along the path (deg per step, least squares over
the six steps), each with its standard error from the replicate SDs. All angles in degrees.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from warpdem.identity import json_safe
from warpdem.replicates import summarize
from warpdem.study import STUDY_SPACE

from .designs import natural_design
from .study_tables import BBD_NAMES, TABLE3, TABLE5

__all__ = ["STUDY_PATH", "PathComparison", "PathPoint", "compare_path", "path_design", "select_points"]


@dataclass(frozen=True)
class PathPoint:
    """One published point: ``label``, the coefficients it sets (the others at their middle), the
    study's angle (deg) and its steepest-ascent step (None for the Plackett-Burman centre)."""

    label: str
    params: dict
    study_angle: float
    step: int | None


def _path() -> tuple[PathPoint, ...]:
    names = [BBD_NAMES[k] for k in "ABC"]
    centre = PathPoint("centre", {n: STUDY_SPACE.resolve({})[n] for n in names}, float(TABLE3[12, 11]),
                       None)
    steps = tuple(PathPoint(str(i + 1), dict(zip(names, map(float, row[:3]))), float(row[3]), i + 1)
                  for i, row in enumerate(TABLE5))
    return (centre, *steps)


#: Table 3's centre run and Table 5's six steps, in that order
STUDY_PATH = _path()


def select_points(labels: Sequence[str] | None) -> tuple[PathPoint, ...]:
    """The points of :data:`STUDY_PATH` named by ``labels`` ("centre", "1" .. "6"; None: all)."""
    if labels is None:
        return STUDY_PATH
    by_label = {p.label: p for p in STUDY_PATH}
    bad = [x for x in labels if x not in by_label]
    if bad or not labels or len(set(labels)) != len(labels):
        raise ValueError(f"points must be distinct labels among {', '.join(by_label)}, got {list(labels)!r}")
    return tuple(p for p in STUDY_PATH if p.label in labels)


def path_design(points: Sequence[PathPoint] = STUDY_PATH) -> pd.DataFrame:
    """The points as a campaign design: coded levels of A, B, C in the study's ranges (the other
    coefficients are the campaign's fixed ones, by default their middle), one row per point."""
    names = [BBD_NAMES[k] for k in "ABC"]
    return natural_design([[p.params[n] for n in names] for p in points], names)


@dataclass(frozen=True)
class PathComparison:
    """Our replicate angles beside the study's. ``table``: per point the study's angle, our mean, SD,
    replicates, 95 % CI of the mean and the offset (ours - study). Over the path: ``mean_offset`` and
    its SE, ``rms_difference`` (of the means, over every point), ``slope`` / ``slope_se`` (ours, deg
    per step, least squares over the steps present) beside ``study_slope``, and ``points``."""

    table: pd.DataFrame
    mean_offset: float
    mean_offset_se: float
    rms_difference: float
    slope: float
    slope_se: float
    study_slope: float
    points: int

    def to_dict(self) -> dict:
        """Plain JSON-ready values: an undefined number (a point's SD from one replicate, a slope from one
        point) is None, in the table's records too."""
        d = {k: v for k, v in asdict(self).items() if k != "table"}
        d["table"] = self.table.to_dict("records")
        return json_safe(d)

    def markdown(self) -> str:
        lines = ["| point | A | B | C | study (deg) | ours: mean +- SD (deg) | n | 95 % CI of the mean | offset (deg) |",
                 "|---|---|---|---|---|---|---|---|---|"]
        for r in self.table.itertuples(index=False):
            ci = "-" if not math.isfinite(r.ci95_low) else f"{r.ci95_low:.2f} - {r.ci95_high:.2f}"
            sd = "-" if not math.isfinite(r.sd) else f"{r.sd:.2f}"
            lines.append(f"| {r.point} | {r.A:g} | {r.B:g} | {r.C:g} | {r.study:.2f} | {r.mean:.2f} +- {sd} | {r.n} | "
                         f"{ci} | {r.offset:+.2f} |")
        lines += ["", f"Mean offset {self.mean_offset:+.2f} deg (SE {self.mean_offset_se:.2f}), RMS difference "
                      f"{self.rms_difference:.2f} deg over {self.points} points; slope along the path "
                      f"{self.slope:.2f} deg per step (SE {self.slope_se:.2f}) against the study's "
                      f"{self.study_slope:.2f}."]
        return "\n".join(lines)


def compare_path(points: Sequence[PathPoint], angles: Sequence[Sequence[float]]) -> PathComparison:
    """Set ``angles`` (per point, its replicates' angles, deg) beside the study's at ``points``."""
    if len(points) != len(angles) or not points:
        raise ValueError(f"angles must hold one list of replicate angles per point ({len(points)}), got {len(angles)}")
    names = [BBD_NAMES[k] for k in "ABC"]
    rows, se = [], []
    for p, a in zip(points, angles):
        s = summarize(a)
        rows.append({"point": p.label, "step": p.step, "A": p.params[names[0]], "B": p.params[names[1]],
                     "C": p.params[names[2]], "study": p.study_angle, "mean": s.mean, "sd": s.sd, "n": s.n,
                     "ci95_low": s.ci95[0], "ci95_high": s.ci95[1], "offset": s.mean - p.study_angle})
        se.append(s.sd / math.sqrt(s.n) if s.n > 1 else math.nan)
    table = pd.DataFrame(rows)
    offsets, se = table["offset"].to_numpy(), np.array(se)
    mean_offset = float(offsets.mean())
    mean_offset_se = float(math.sqrt(np.sum(se ** 2)) / len(se))
    on_path = table["step"].notna().to_numpy()
    slope = slope_se = study_slope = math.nan
    if on_path.sum() >= 2:
        x = table.loc[on_path, "step"].to_numpy(dtype=np.float64)
        w = (x - x.mean()) / np.sum((x - x.mean()) ** 2)  # slope = sum w_i y_i
        slope = float(w @ table.loc[on_path, "mean"].to_numpy())
        study_slope = float(w @ table.loc[on_path, "study"].to_numpy())
        slope_se = float(math.sqrt(np.sum((w * se[on_path]) ** 2)))
    return PathComparison(table, mean_offset, mean_offset_se, float(math.sqrt(np.mean(offsets ** 2))), slope,
                          slope_se, study_slope, len(points))
