"""The study's path as a benchmark (calibration.fidelity): the published points and the comparison's
arithmetic against hand-computed values."""

import json
import math

import numpy as np
import pytest

from calibration import designs
from calibration.fidelity import STUDY_PATH, compare_path, path_design, select_points
from calibration.study_tables import TABLE5


def test_the_path_is_the_studys_published_points():
    assert [p.label for p in STUDY_PATH] == ["centre", "1", "2", "3", "4", "5", "6"]
    assert STUDY_PATH[0].study_angle == 38.29 and STUDY_PATH[0].step is None
    assert [p.study_angle for p in STUDY_PATH[1:]] == list(TABLE5[:, 3])
    natural = designs.to_natural(path_design())
    np.testing.assert_allclose(natural.iloc[1:].to_numpy(), TABLE5[:, :3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(natural.iloc[0].to_numpy(), [0.4, 0.1, 0.3], rtol=0, atol=1e-12)  # Table 3, run 13
    assert path_design().iloc[1].tolist() == [-1.0, -1.0, -1.0]  # exactly the range's end, not past it
    assert [p.label for p in select_points(["3", "centre"])] == ["centre", "3"]
    for bad in (["7"], [], ["1", "1"]):
        with pytest.raises(ValueError, match="points must be distinct labels among centre, 1"):
            select_points(bad)


def test_the_comparison_is_its_formulas():
    """Angles offset by +2 deg everywhere with replicates +-1 deg: offset 2, RMS 2, our slope the
    study's; the SEs from the replicate SDs (each point's SE 1 deg)."""
    angles = [[p.study_angle + 1.0, p.study_angle + 3.0] for p in STUDY_PATH]
    c = compare_path(STUDY_PATH, angles)
    assert c.mean_offset == pytest.approx(2.0) and c.rms_difference == pytest.approx(2.0)
    study_slope = np.polyfit(np.arange(1, 7), TABLE5[:, 3], 1)[0]
    assert c.study_slope == pytest.approx(study_slope) and c.slope == pytest.approx(study_slope)
    assert c.mean_offset_se == pytest.approx(math.sqrt(7) / 7)
    x = np.arange(1, 7) - 3.5
    assert c.slope_se == pytest.approx(math.sqrt(np.sum((x / np.sum(x ** 2)) ** 2)))
    assert list(c.table["sd"]) == pytest.approx([math.sqrt(2)] * 7)
    flat = compare_path(STUDY_PATH, [[35.0, 35.0]] * 7)  # a flat response: slope 0, RMS of the study's scatter
    assert flat.slope == pytest.approx(0.0) and flat.rms_difference == pytest.approx(
        math.sqrt(np.mean((35.0 - np.array([p.study_angle for p in STUDY_PATH])) ** 2)))
    one = compare_path(STUDY_PATH[:1], [[40.0]])  # one point, one replicate: no slope, no SE
    assert one.to_dict()["slope"] is None and one.to_dict()["mean_offset_se"] is None and one.points == 1
    record = one.to_dict()["table"][0]
    assert record["sd"] is None and record["ci95_low"] is None  # one replicate: undefined, and strict JSON
    json.dumps(one.to_dict(), allow_nan=False)
    assert "| centre | 0.4 | 0.1 | 0.3 | 38.29 | 40.00 +- - | 1 | - | +1.71 |" in one.markdown()
    with pytest.raises(ValueError, match="one list of replicate angles per point"):
        compare_path(STUDY_PATH, [[30.0]])
