"""Designs, screening ANOVA and response surfaces against closed forms and the study's tables."""


import numpy as np
import pandas as pd
import pytest

from calibration import designs, study_tables
from calibration.analysis import main_effects_anova, response_surface
from calibration.reanalysis import reanalyse, report_markdown
from warpdem.study import MEASURED_ANGLE, SIMULATED_OPTIMUM_ANGLE, STUDY_OPTIMUM, STUDY_SPACE, ParameterSpace

RANGES = STUDY_SPACE.ranges


def test_study_space_is_table_2_with_one_coding_and_checks():
    assert STUDY_SPACE.names[0] == "stem_poisson" and STUDY_SPACE.names[-1] == "stem_steel_rolling_friction"
    assert RANGES["stem_poisson"] == (0.2, 0.5) and RANGES["stem_shear_modulus"] == (50e6, 90e6)
    assert STUDY_SPACE.middle[0] == pytest.approx(0.35) and STUDY_SPACE.half_width[1] == 20e6
    coded = np.array([[-1.0] * 8, [0.0] * 8, [1.0] * 8])
    nat = STUDY_SPACE.to_natural(coded)
    np.testing.assert_array_equal(nat[0], STUDY_SPACE.low)  # exact at -1, 0 and +1
    np.testing.assert_array_equal(nat[2], STUDY_SPACE.high)
    np.testing.assert_allclose(nat[1], STUDY_SPACE.middle, rtol=1e-15)
    np.testing.assert_allclose(STUDY_SPACE.to_coded(nat), coded, atol=1e-12)
    full = STUDY_SPACE.resolve({"stem_poisson": 0.5})
    assert list(full) == list(STUDY_SPACE.names) and full["stem_poisson"] == 0.5
    assert full["stem_stem_static_friction"] == pytest.approx(0.4)
    with pytest.raises(ValueError, match=r"stem_poisson must lie in \[0.2, 0.5\], got 0.6"):
        STUDY_SPACE.resolve({"stem_poisson": 0.6})
    with pytest.raises(ValueError, match=r"fixed\['stem_poisson'\] must be finite"):
        STUDY_SPACE.resolve({"stem_poisson": float("nan")}, where="fixed")
    with pytest.raises(ValueError, match="unknown parameter 'poisson' in params; known: stem_poisson, "):
        STUDY_SPACE.subset(["poisson"], where="params")
    sub = STUDY_SPACE.subset(["stem_steel_rolling_friction", "stem_stem_static_friction"])
    assert sub.names == ("stem_stem_static_friction", "stem_steel_rolling_friction")  # Table 2's order
    with pytest.raises(ValueError, match="at most once"):
        STUDY_SPACE.subset(["stem_poisson", "stem_poisson"])
    with pytest.raises(ValueError, match="values along the last axis"):
        sub.to_coded([0.3, 0.3, 0.3])
    with pytest.raises(ValueError, match=r"the range of 'a' must have high > low, got \(1, 1\)"):
        ParameterSpace({"a": (1.0, 1.0)})
    with pytest.raises(AttributeError):
        STUDY_SPACE.low = None
    with pytest.raises(ValueError):
        STUDY_SPACE.low[0] = 0.0
    with pytest.raises(TypeError):
        RANGES["stem_poisson"] = (0.2, 0.49)


def test_study_constants_agree_with_the_published_tables():
    assert MEASURED_ANGLE == 30.82 and SIMULATED_OPTIMUM_ANGLE == 30.66  # as printed
    assert np.mean(study_tables.VERIFICATION_ANGLES) == pytest.approx(SIMULATED_OPTIMUM_ANGLE, abs=5e-3)
    assert study_tables.CLAIMED_OPTIMUM == {"A": 0.27, "B": 0.07, "C": 0.26}
    for letter, name in study_tables.BBD_NAMES.items():
        assert STUDY_OPTIMUM[name] == study_tables.CLAIMED_OPTIMUM[letter]


def test_plackett_burman_is_orthogonal_with_dummies_centre_and_seeded_order():
    d = designs.plackett_burman(8, n_runs=12, center_points=1, seed=3, factors=RANGES)
    x = d[list(RANGES) + d.attrs["dummies"]].to_numpy()
    assert x.shape == (13, 11) and d.attrs["dummies"] == ["dummy_1", "dummy_2", "dummy_3"]
    np.testing.assert_array_equal(x[:12].T @ x[:12], 12 * np.eye(11))  # orthogonal +-1 columns
    np.testing.assert_array_equal(x[12], 0)
    assert sorted(d["run_order"]) == list(range(1, 14))
    assert list(d["run_order"]) == list(designs.plackett_burman(8, seed=3, factors=RANGES)["run_order"])
    nat = designs.to_natural(d)
    assert nat["stem_shear_modulus"].max() == 90e6 and nat["stem_shear_modulus"].min() == 50e6
    assert nat.loc[12, "stem_poisson"] == pytest.approx(0.35)
    with pytest.raises(ValueError, match="cannot hold"):
        designs.plackett_burman(12, n_runs=12)


def test_box_behnken_and_central_composite():
    d = designs.box_behnken(3, center_points=4, factors=study_tables.BBD_FACTORS)
    assert len(d) == 16 and (d["point_type"] == "center").sum() == 4
    np.testing.assert_allclose(designs.to_natural(d)["A"].unique().tolist(), [0.2, 0.36, 0.28])
    c = designs.central_composite(3, center_points=(2, 2), alpha="rotatable", face="ccc")
    assert (c["point_type"] == "axial").sum() == 6 and (c["point_type"] == "factorial").sum() == 8
    assert np.abs(c[["X1", "X2", "X3"]].to_numpy()).max() == pytest.approx(8 ** 0.25)
    back = designs.encode(designs.decode(d, d.attrs["factors"]), d.attrs["factors"])
    np.testing.assert_allclose(back[["A", "B", "C"]], d[["A", "B", "C"]])


def test_steepest_ascent_paths():
    effects = {"stem_stem_static_friction": 4.23, "stem_stem_rolling_friction": 2.86, "stem_steel_rolling_friction": 2.23}
    equal = designs.to_natural(designs.steepest_ascent(effects, RANGES, steps=6, method="equal"))
    np.testing.assert_allclose(equal["stem_stem_static_friction"], [0.2, 0.28, 0.36, 0.44, 0.52, 0.6])  # Table 5
    np.testing.assert_allclose(equal["stem_steel_rolling_friction"], [0.2, 0.24, 0.28, 0.32, 0.36, 0.4])
    text = designs.steepest_ascent(effects, RANGES, steps=4, step=0.5, method="textbook")
    coded = text[list(effects)].to_numpy()
    np.testing.assert_allclose(coded[1], 0.5 * np.array(list(effects.values())) / 4.23)  # along b, largest moves 0.5
    assert np.allclose(np.cross(coded[3], list(effects.values())), 0)


def test_main_effects_anova_reproduces_table_4():
    t3 = study_tables.table3()
    res = main_effects_anova(t3, t3["angle"])
    for k, name in enumerate(RANGES):
        ss, p = study_tables.TABLE4[f"X{k + 1}"]
        assert res.loc[name, "sum_sq"] == pytest.approx(ss, abs=0.006)
        assert res.loc[name, "p"] == pytest.approx(p, abs=6e-4)
        # closed form for an orthogonal two-level design: SS = N / 4 * effect^2 over the 12 factorial runs
        assert res.loc[name, "sum_sq"] == pytest.approx(12 / 4 * res.loc[name, "effect"] ** 2)
    assert res.attrs["model"]["p"] == pytest.approx(0.0246, abs=1e-4)
    assert res.loc["residual", "df"] == 3 and "curvature" in res.index


def _table6():
    return study_tables.table6()


def test_response_surface_matches_closed_forms_on_the_box_behnken_data():
    t6 = _table6()
    r = response_surface(t6, study_tables.BBD_FACTORS, "angle")
    coded = r.coded
    y = t6["angle"].to_numpy()
    for k, name in enumerate("ABC"):  # linear and interaction terms of a BBD are orthogonal
        x = coded[:, k]
        assert r.anova.loc[name, "sum_sq"] == pytest.approx((x @ y) ** 2 / (x @ x))
    xab = coded[:, 0] * coded[:, 1]
    assert r.anova.loc["A:B", "sum_sq"] == pytest.approx((xab @ y) ** 2 / (xab @ xab))
    centre = y[12:]
    assert r.lack_of_fit["pure_error_sum_sq"] == pytest.approx(np.sum((centre - centre.mean()) ** 2))
    assert r.lack_of_fit["pure_error_df"] == 3 and r.lack_of_fit["df"] == 3
    assert r.rsquared == pytest.approx(1 - r.fit.ssr / np.sum((y - y.mean()) ** 2))
    # natural-unit coefficients predict what coded ones do; the interactions match the study's Eq. (8)
    grid = pd.DataFrame({"A": [0.21, 0.3, 0.35], "B": [0.06, 0.07, 0.088], "C": [0.2, 0.25, 0.27]})
    nat = r.coefficients["natural"]
    manual = (nat["intercept"] + nat["A"] * grid.A + nat["B"] * grid.B + nat["C"] * grid.C + nat["A:B"] * grid.A * grid.B
              + nat["A:C"] * grid.A * grid.C + nat["B:C"] * grid.B * grid.C + nat["A^2"] * grid.A ** 2
              + nat["B^2"] * grid.B ** 2 + nat["C^2"] * grid.C ** 2)
    np.testing.assert_allclose(r.predict(grid), manual, rtol=1e-10)
    for term in ("A:B", "A:C", "B:C"):
        assert nat[term] == pytest.approx(study_tables.EQ8[term], abs=0.06)
    assert 0 < r.predicted_rsquared < r.rsquared


def test_reduce_keeps_hierarchy_and_solve_hits_the_target():
    r = response_surface(_table6(), study_tables.BBD_FACTORS, "angle")
    red = r.reduce(0.05)
    assert list(red.coefficients.index) == ["intercept", "A", "B", "C", "A:B", "A:C", "B:C", "B^2"]
    sol = red.solve(30.82)
    assert red.predict(pd.DataFrame([sol["natural"]]))[0] == pytest.approx(30.82, abs=1e-6)
    lo, hi = sol["prediction_interval"]
    assert lo < 30.82 < hi
    assert np.all(np.abs(sol["coded"]) <= 1 + 1e-9)
    # no nearer point reaches the target: points on the way from the centre predict higher
    assert red.predict(pd.DataFrame([dict(zip("ABC", red.to_natural(0.9 * sol["coded"])))]))[0] > 30.82
    with pytest.raises(ValueError, match="no setting"):
        red.solve(10.0)


def test_canonical_and_ridge():
    r = response_surface(_table6(), study_tables.BBD_FACTORS, "angle")
    can = r.canonical()
    b0, b, B = r._quadratic_form()
    np.testing.assert_allclose(2 * B @ can["stationary_coded"] + b, 0, atol=1e-10)  # the gradient vanishes
    assert can["kind"] == "saddle point"
    ridge = r.ridge([0.0, 0.5, 1.0])
    assert ridge["predicted"].is_monotonic_increasing
    radius = np.linalg.norm(ridge[["A_coded", "B_coded", "C_coded"]].to_numpy(), axis=1)
    np.testing.assert_allclose(radius, [0, 0.5, 1.0], atol=1e-9)
    # on each sphere the ridge point beats random points of the same radius
    rng = np.random.default_rng(0)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    pts = pd.DataFrame(r.to_natural(u), columns=list("ABC"))
    assert r.predict(pts).max() <= ridge["predicted"].iloc[-1] + 1e-9


def test_zero_pure_error_warns():
    t6 = _table6()
    t6.loc[12:, "angle"] = 32.25  # the same seed reused: identical centre replicates
    with pytest.warns(UserWarning, match="zero pure error"):
        response_surface(t6, study_tables.BBD_FACTORS, "angle")


def test_reanalysis_report_says_where_the_study_agrees_with_its_data():
    r = reanalyse()
    assert (r["table7"].loc["A", "sum_sq_ours"]) == pytest.approx(15.596, abs=1e-3)
    assert abs(r["table7"].loc["B", "sum_sq_ours"] - 33.252) > 0.5  # Table 7 does not follow from Table 6
    assert r["claimed_optimum"]["predicted_by_eq9"] > 31.5  # the claimed optimum does not give 30.82 by Eq. (9)
    t5 = r["table5"]  # Table 5 is the equal-step path from Table 4's effects; step 2 centres Table 6
    assert t5["path_agrees"] and t5["best_step"] == 2 and t5["bbd_spans_neighbours"]
    np.testing.assert_allclose(t5["table"]["rise"].iloc[1:], np.diff(study_tables.TABLE5[:, 3]))
    assert t5["table"]["relative_error"].iloc[1] == pytest.approx((31.66 - 30.82) / 30.82)
    text = report_markdown(r)
    assert "| X4 | 53.721 | 53.72 | 0.0050 | 0.0050 |" in text and "differs" in text and "agrees" in text
    assert "| 2 | 0.28 | 0.07 | 0.24 | 31.66 | +2.50 | 2.7% |" in text and "Step 2 is nearest" in text
