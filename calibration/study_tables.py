"""The reference study's published tables and equations, as data (its Tables 3-7 and Eq. 8-9).

Factor levels are coded as printed; natural ranges as the study gives them (:data:`STUDY_SPACE` for
Table 3's eight coefficients). These feed :mod:`calibration.reanalysis`
(``scripts/reanalyse_study_tables.py``) and its tests; nothing here is used to make a result.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from warpdem.study import BBD_COEFFICIENTS, STUDY_OPTIMUM, STUDY_SPACE, ParameterSpace

__all__ = ["BBD_FACTORS", "BBD_NAMES", "CLAIMED_OPTIMUM", "EQ8", "EQ9", "EQ9_STATS", "TABLE3", "TABLE4", "TABLE5",
           "TABLE6", "TABLE7", "VERIFICATION_ANGLES", "table3", "table6"]

#: Table 3, Plackett-Burman design (X1..X11, X9-X11 dummies) and angle of repose (deg); row 13 the centre
TABLE3 = np.array([
    [-1, 1, 1, -1, 1, 1, 1, -1, -1, -1, 1, 30.65],
    [-1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 28.9],
    [-1, 1, -1, 1, 1, -1, 1, 1, 1, -1, -1, 38.71],
    [1, 1, -1, -1, -1, 1, -1, 1, 1, -1, 1, 32.38],
    [-1, 1, 1, 1, -1, -1, -1, 1, -1, 1, 1, 37.54],
    [1, 1, 1, -1, -1, -1, 1, -1, 1, 1, -1, 30.96],
    [1, -1, -1, -1, 1, -1, 1, 1, -1, 1, 1, 34.15],
    [-1, -1, -1, 1, -1, 1, 1, -1, 1, 1, 1, 31.44],
    [1, -1, 1, 1, -1, 1, 1, 1, -1, -1, -1, 33.63],
    [1, 1, -1, 1, 1, 1, -1, -1, -1, 1, -1, 38.44],
    [1, -1, 1, 1, 1, -1, -1, -1, 1, -1, 1, 36.36],
    [-1, -1, 1, -1, 1, 1, -1, 1, 1, 1, -1, 33.69],
    [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 38.29],
])

#: Table 4 as printed: sum of squares, df, F, p per factor (the printed residual row is the model's)
TABLE4 = {"X1": (2.08, 0.238), "X2": (9.21, 0.0535), "X3": (0.12, 0.7491), "X4": (53.72, 0.0050),
          "X5": (24.51, 0.0150), "X6": (3.4, 0.1564), "X7": (5.03, 0.1061), "X8": (14.85, 0.0293),
          "model": (112.91, 0.0246)}

#: Table 5, the equal-step steepest-ascent path: A, B, C natural, angle (deg)
TABLE5 = np.array([[0.2, 0.05, 0.2, 29.16], [0.28, 0.07, 0.24, 31.66], [0.36, 0.09, 0.28, 34.95],
                   [0.44, 0.11, 0.32, 36.15], [0.52, 0.13, 0.36, 41.63], [0.6, 0.15, 0.4, 52.27]])

#: the coefficients the study calls A, B, C in Tables 5-7 (its X4, X5, X8)
BBD_NAMES = dict(zip("ABC", BBD_COEFFICIENTS))
#: the Box-Behnken factors A, B, C and their ranges
BBD_FACTORS = {"A": (0.2, 0.36), "B": (0.05, 0.09), "C": (0.2, 0.28)}

#: Table 6, Box-Behnken design in coded units and angle (deg)
TABLE6 = np.array([
    [-1, -1, 0, 26.79], [1, -1, 0, 31.89], [-1, 1, 0, 32.8], [1, 1, 0, 33.3],
    [-1, 0, -1, 28.02], [1, 0, -1, 33.82], [-1, 0, 1, 32.55], [1, 0, 1, 32.32],
    [0, -1, -1, 27.8], [0, 1, -1, 33.88], [0, -1, 1, 30.28], [0, 1, 1, 32.89],
    [0, 0, 0, 32.02], [0, 0, 0, 32.12], [0, 0, 0, 32.61], [0, 0, 0, 32.25],
])

#: Table 7 as printed: sum of squares and p per term, and the fit statistics the text gives
TABLE7 = {"terms": {"A": (15.596, 1e-4), "B": (33.252, 1e-4), "C": (2.785, 0.0061), "A:B": (5.29, 0.0013),
                    "A:C": (9.09, 0.0003), "B:C": (3.367, 0.0039), "A^2": (0.378, 0.1784), "B^2": (2.706, 0.0065),
                    "C^2": (0.462, 0.143)},
          "model": 71.365, "residual": 0.978, "lack_of_fit": 0.495, "pure_error": 0.483, "lack_of_fit_p": 0.4923,
          "rsquared": 0.9868, "rsquared_adj": 0.9669}

#: Eq. (8), the full quadratic model in natural units: intercept, A, B, C, AB, AC, BC, A^2, B^2, C^2
EQ8 = {"intercept": -72.145, "A": 209.92, "B": 841.31, "C": 316.43, "A:B": -718.75, "A:C": -471.1, "B:C": -1084.4,
       "A^2": -51.95, "B^2": -1993.75, "C^2": -196.88}
#: Eq. (9), the reduced model, and the fit statistics the text gives for it
EQ9 = {"intercept": -58.649, "A": 180.83, "B": 866.31, "C": 226.94, "A:B": -718.75, "A:C": -471.1, "B:C": -1146.88,
       "B^2": -2056.25}
EQ9_STATS = {"rsquared": 0.9754, "rsquared_adj": 0.9539, "residual_se": 0.4767}

#: the claimed optimum for the measured angle (:data:`warpdem.study.STUDY_OPTIMUM` as A, B, C)
CLAIMED_OPTIMUM = {k: STUDY_OPTIMUM[n] for k, n in BBD_NAMES.items()}
#: the three verification simulations at the optimum, deg (their mean is ``SIMULATED_OPTIMUM_ANGLE``)
VERIFICATION_ANGLES = [30.26, 31.04, 30.68]


def table3() -> pd.DataFrame:
    """Table 3 as a design DataFrame (coded), factors named by the study's parameters, with the angle."""
    df = pd.DataFrame(TABLE3[:, :8], columns=list(STUDY_SPACE.names))
    for k in range(3):
        df[f"dummy_{k + 1}"] = TABLE3[:, 8 + k]
    df["angle"] = TABLE3[:, 11]
    df.attrs["factors"] = dict(STUDY_SPACE.ranges)
    df.attrs["dummies"] = ["dummy_1", "dummy_2", "dummy_3"]
    return df


def table6() -> pd.DataFrame:
    """Table 6 in natural units (A, B, C) with the angle."""
    df = pd.DataFrame(ParameterSpace(BBD_FACTORS).to_natural(TABLE6[:, :3]), columns=list(BBD_FACTORS))
    df["angle"] = TABLE6[:, 3]
    return df
