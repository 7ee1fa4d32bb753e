"""Summary statistics and the paired Wilcoxon test."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import stats as sps

from fusionlab.analysis.stats import Summary, WilcoxonResult, paired_wilcoxon, summarize
from fusionlab.errors import InputDataError


def test_summarize_by_hand():
    s = summarize([1.0, 2.0, 3.0, 4.0, 10.0])
    assert s.n == 5 and s.n_nan == 0
    assert s.mean == pytest.approx(4.0)
    # squared deviations 9+4+1+0+36 = 50, / (5-1)
    assert s.sd == pytest.approx(math.sqrt(12.5))
    assert s.median == 3.0
    assert s.q1 == 2.0 and s.q3 == 4.0


def test_summarize_ignores_and_counts_nan():
    s = summarize([np.nan, 1.0, 3.0, np.nan, 2.0, 6.0])
    assert s.n == 4 and s.n_nan == 2
    assert s.mean == pytest.approx(3.0)
    assert s.median == pytest.approx(2.5)
    assert s.q1 == pytest.approx(1.75) and s.q3 == pytest.approx(3.75)  # linear interpolation
    assert s.sd == pytest.approx(np.std([1.0, 3.0, 2.0, 6.0], ddof=1))


def test_summarize_degenerate():
    one = summarize([2.5])
    assert one.n == 1 and one.mean == 2.5 and one.median == 2.5 and math.isnan(one.sd)
    empty = summarize([np.nan, np.nan])
    assert empty.n == 0 and empty.n_nan == 2
    assert all(math.isnan(getattr(empty, f)) for f in ("mean", "sd", "median", "q1", "q3"))
    assert summarize([]).n == 0
    with pytest.raises(InputDataError):
        summarize(np.zeros((2, 2)))


def test_wilcoxon_by_hand():
    # differences -1, -1, 2, -2, -2, -3: |d| ranks 1.5, 1.5, 4, 4, 4, 6;
    # positive-rank sum 4, negative 17 -> statistic min = 4
    a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    b = [2.0, 3.0, 1.0, 6.0, 7.0, 9.0]
    r = paired_wilcoxon(a, b)
    assert isinstance(r, WilcoxonResult)
    assert r.n == 6
    assert r.statistic == pytest.approx(4.0)
    assert 0.05 < r.p_value < 1.0


def test_wilcoxon_matches_scipy():
    rng = np.random.default_rng(11)
    a = rng.normal(size=30)
    b = a + rng.normal(0.4, 1.0, size=30)
    r = paired_wilcoxon(a, b)
    ref = sps.wilcoxon(a, b)
    assert r.statistic == ref.statistic
    assert r.p_value == pytest.approx(ref.pvalue, rel=1e-12)
    assert r.n == 30
    # a clear shift is detected
    r2 = paired_wilcoxon(a, a + 1.0 + 0.1 * rng.normal(size=30))
    assert r2.p_value < 1e-4


@pytest.mark.parametrize("n", [51, 52, 200, 1500, 4000])
def test_wilcoxon_normal_approximation_equals_scipy_with_ties_and_zeros(n):
    # above 50 pairs paired_wilcoxon computes scipy's asymptotic branch itself
    rng = np.random.default_rng(n)
    for decimals in (2, 3, 6):
        d = np.round(rng.normal(rng.normal(0.0, 0.003), 0.01, n), decimals)  # rounding: ties
        d[rng.random(n) < 0.05] = 0.0  # zeros, dropped by the test
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = sps.wilcoxon(d)
        r = paired_wilcoxon(d, np.zeros(n))
        assert r.n == n
        assert r.statistic == pytest.approx(ref.statistic, rel=1e-12)
        assert r.p_value == pytest.approx(ref.pvalue, rel=1e-9, abs=1e-300)
    assert paired_wilcoxon(np.arange(1.0, 61.0), np.zeros(60)).p_value < 1e-10


def test_wilcoxon_drops_pairs_with_nan():
    rng = np.random.default_rng(12)
    a = rng.normal(size=20)
    b = rng.normal(size=20)
    a_nan, b_nan = a.copy(), b.copy()
    a_nan[3] = np.nan
    b_nan[7] = np.nan
    keep = np.ones(20, dtype=bool)
    keep[[3, 7]] = False
    r = paired_wilcoxon(a_nan, b_nan)
    ref = sps.wilcoxon(a[keep], b[keep])
    assert r.n == 18
    assert r.statistic == ref.statistic
    assert r.p_value == pytest.approx(ref.pvalue, rel=1e-12)


def test_wilcoxon_all_zero_differences_and_tiny_samples_do_not_raise():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning leaks out either
        same = paired_wilcoxon([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
        assert same == WilcoxonResult(0.0, 1.0, 3)
        empty = paired_wilcoxon([], [])
        assert empty.n == 0 and math.isnan(empty.statistic) and math.isnan(empty.p_value)
        all_nan = paired_wilcoxon([np.nan, 1.0], [2.0, np.nan])
        assert all_nan.n == 0 and math.isnan(all_nan.p_value)
        single = paired_wilcoxon([1.0], [2.0])
        assert single.n == 1 and single.p_value == pytest.approx(1.0)
        # zeros among non-zero differences are discarded by the test but counted in n
        mixed = paired_wilcoxon([1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 5.0])
        assert mixed.n == 4 and 0.0 <= mixed.p_value <= 1.0


def test_wilcoxon_length_mismatch_raises():
    with pytest.raises(InputDataError, match="same length"):
        paired_wilcoxon([1.0, 2.0], [1.0])


def test_summary_is_a_frozen_record():
    s = summarize([1.0, 2.0])
    assert isinstance(s, Summary)
    with pytest.raises(AttributeError):
        s.n = 3  # type: ignore[misc]
