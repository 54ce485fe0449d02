"""Replicate statistics: the t-interval of the mean and the seed / sector variance components."""

import math

import numpy as np
import pytest
from scipy import stats

from warpdem.replicates import summarize, t_interval


def test_t_interval_is_scipys():
    x = np.array([30.1, 31.4, 29.8, 30.9, 32.2])
    lo, hi = t_interval(x)
    ref = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert (lo, hi) == pytest.approx(ref)
    assert all(math.isnan(v) for v in t_interval([30.0]))


def test_variance_components_match_a_one_way_anova_with_unequal_groups():
    rng = np.random.default_rng(1)
    piles = [31 + 2.0 * rng.standard_normal() + 4.0 * rng.standard_normal(k) for k in (8, 8, 7, 8, 6, 8, 8, 5)]
    sectors = [np.concatenate([p, np.full(8 - len(p), np.nan)]) for p in piles]  # sectors left out are NaN
    s = summarize([p.mean() for p in piles], sectors)
    f, _ = stats.f_oneway(*piles)
    sizes = np.array([len(p) for p in piles])
    k0 = (sizes.sum() - (sizes ** 2).sum() / sizes.sum()) / (len(piles) - 1)
    # F = MS_between / MS_within = (k0 var_seeds + var_sectors) / var_sectors
    assert f == pytest.approx((k0 * s.var_between_seeds + s.var_between_sectors) / s.var_between_sectors)
    assert s.var_between_sectors == pytest.approx(np.mean([np.var(p, ddof=1) for p in piles]), rel=0.15)
    assert s.n == 8 and s.sd == pytest.approx(np.std([p.mean() for p in piles], ddof=1))
    assert 0 <= s.seed_share <= 1


def test_identical_piles_have_no_seed_variance_and_bad_angles_are_refused():
    s = summarize([30.0, 30.0, 30.0], [[29, 31], [29, 31], [29, 31]])
    assert s.sd == 0 and s.var_between_seeds == 0 and s.var_between_sectors == pytest.approx(2.0)
    with pytest.raises(ValueError, match="angles must be a non-empty list of finite angles"):
        summarize([30.0, float("nan")])
