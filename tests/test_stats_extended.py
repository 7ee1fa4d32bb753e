"""Bootstrap intervals, corrected pairwise tests, effect sizes and BROAD trial groups."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy import stats as sps

from fusionlab.analysis.stats import (
    Description,
    GroupMean,
    PairwiseResult,
    adjust_p_values,
    bootstrap_mean_ci,
    describe,
    describe_groups,
    group_means,
    group_means_table,
    load_group_definitions,
    load_trial_groups,
    paired_wilcoxon,
    pairwise_wilcoxon,
    rank_biserial,
    summarize,
)
from fusionlab.errors import InputDataError, ParameterError

# -- bootstrap ---------------------------------------------------------------------


@pytest.mark.parametrize("method", ["BCa", "percentile", "basic"])
def test_bootstrap_matches_scipy_with_the_same_seed(method):
    x = np.random.default_rng(5).lognormal(0.0, 0.6, size=15)
    ci = bootstrap_mean_ci(x, n_resamples=2000, method=method, rng=42, confidence=0.9)
    ref = sps.bootstrap((x,), np.mean, n_resamples=2000, method=method,
                        rng=np.random.default_rng(42), confidence_level=0.9)
    assert ci.low == ref.confidence_interval.low
    assert ci.high == ref.confidence_interval.high
    assert (ci.n, ci.method, ci.n_resamples, ci.confidence) == (15, method, 2000, 0.9)


def test_bootstrap_is_seeded_and_reproducible():
    x = np.random.default_rng(6).normal(3.0, 1.0, size=12)
    a = bootstrap_mean_ci(x, n_resamples=999)
    b = bootstrap_mean_ci(x, n_resamples=999)
    c = bootstrap_mean_ci(x, n_resamples=999, rng=1)
    assert a == b
    assert (a.low, a.high) != (c.low, c.high)
    gen = np.random.default_rng(1)
    assert bootstrap_mean_ci(x, n_resamples=999, rng=gen) == c  # a Generator works too


def test_bootstrap_interval_is_sensible_for_normal_data():
    # BCa for a mean of normal data approaches the t interval
    x = np.random.default_rng(7).normal(10.0, 2.0, size=40)
    ci = bootstrap_mean_ci(x, n_resamples=4999)
    t_low, t_high = sps.t.interval(0.95, 39, loc=x.mean(), scale=sps.sem(x))
    assert ci.low < x.mean() < ci.high
    assert abs((ci.high - ci.low) - (t_high - t_low)) < 0.2 * (t_high - t_low)
    assert abs(ci.low - t_low) < 0.2 and abs(ci.high - t_high) < 0.2
    wider = bootstrap_mean_ci(x, n_resamples=4999, confidence=0.99)
    assert wider.low < ci.low and wider.high > ci.high


def test_bootstrap_degenerate_cases_are_defined():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for few in ([], [1.0], [1.0, 2.0], [np.nan, 1.0, 2.0, np.nan]):
            ci = bootstrap_mean_ci(few)
            assert math.isnan(ci.low) and math.isnan(ci.high)
        assert bootstrap_mean_ci([1.0, 2.0, np.nan]).n == 2
        flat = bootstrap_mean_ci([2.5, 2.5, 2.5, 2.5])
        assert (flat.low, flat.high) == (2.5, 2.5)
        inf = bootstrap_mean_ci([1.0, 2.0, np.inf, 3.0])
        assert math.isnan(inf.low) and math.isnan(inf.high)


def test_bootstrap_ignores_nan_values():
    x = np.random.default_rng(8).normal(size=10)
    with_nan = np.insert(x, [2, 7], np.nan)
    assert bootstrap_mean_ci(with_nan, n_resamples=999) == bootstrap_mean_ci(x, n_resamples=999)


@pytest.mark.parametrize("kwargs", [
    {"confidence": 1.0}, {"confidence": 0.0}, {"n_resamples": 0}, {"n_resamples": 2.5},
    {"method": "bca"}, {"rng": None}, {"rng": 1.5},
])
def test_bootstrap_rejects_bad_parameters(kwargs):
    with pytest.raises(ParameterError):
        bootstrap_mean_ci([1.0, 2.0, 3.0], **kwargs)


def test_describe_combines_summary_and_interval():
    x = [1.0, 2.0, 4.0, np.nan, 8.0, 3.0]
    d = describe(x, n_resamples=999, rng=3)
    s = summarize(x)
    assert isinstance(d, Description)
    assert (d.n, d.mean, d.sd, d.median, d.q1, d.q3) == (s.n, s.mean, s.sd, s.median, s.q1, s.q3)
    assert d.n_nan == 1
    assert d.iqr == pytest.approx(s.q3 - s.q1)
    ci = bootstrap_mean_ci(x, n_resamples=999, rng=3)
    assert (d.ci_low, d.ci_high) == (ci.low, ci.high)
    groups = describe_groups({"kf": x, "strapdown": [5.0, 6.0], "ekf": [1.0, 1.5, 3.0, 2.0]},
                             n_resamples=999, rng=3)
    assert list(groups) == ["kf", "strapdown", "ekf"]
    assert groups["kf"] == d  # an int seed gives each group the same stream
    assert math.isnan(groups["strapdown"].ci_low) and groups["strapdown"].mean == 5.5


# -- multiple comparisons ----------------------------------------------------------


def test_holm_by_hand():
    # sorted 0.005, 0.01, 0.03, 0.04 -> ×4, ×3, ×2, ×1 = 0.02, 0.03, 0.06, 0.04;
    # running maximum 0.02, 0.03, 0.06, 0.06
    p = [0.01, 0.04, 0.03, 0.005]
    np.testing.assert_allclose(adjust_p_values(p), [0.03, 0.06, 0.06, 0.02], rtol=1e-12)
    np.testing.assert_allclose(adjust_p_values(p, "holm"), [0.03, 0.06, 0.06, 0.02], rtol=1e-12)
    # capped at 1
    np.testing.assert_allclose(adjust_p_values([0.5, 0.6, 0.01]), [1.0, 1.0, 0.03])


def test_bh_and_bonferroni_by_hand():
    # BH: p·m/rank = 0.02, 0.02, 0.04, 0.04 (ranks 1..4), running minimum from the top
    p = [0.01, 0.04, 0.03, 0.005]
    np.testing.assert_allclose(adjust_p_values(p, "bh"), [0.02, 0.04, 0.04, 0.02], rtol=1e-12)
    bonferroni = adjust_p_values(p, "bonferroni")
    np.testing.assert_allclose(bonferroni, [0.04, 0.16, 0.12, 0.02], rtol=1e-12)
    np.testing.assert_array_equal(adjust_p_values(p, "none"), p)
    # the step-up matters: 0.012·3/1 = 0.036 is lowered to 0.02·3/2 = 0.03
    np.testing.assert_allclose(adjust_p_values([0.012, 0.02, 0.5], "bh"), [0.03, 0.03, 0.5])


def test_adjustment_leaves_nan_out_of_the_family():
    out = adjust_p_values([0.01, np.nan, 0.04])
    assert math.isnan(out[1])
    np.testing.assert_allclose(out[[0, 2]], [0.02, 0.04])  # m = 2, not 3
    assert np.all(np.isnan(adjust_p_values([np.nan, np.nan], "bh")))
    assert adjust_p_values([]).shape == (0,)
    with pytest.raises(InputDataError):
        adjust_p_values([0.5, 1.5])
    with pytest.raises(ParameterError):
        adjust_p_values([0.5], "fdr")


def test_rank_biserial_by_hand():
    # differences -1, -1, 2, -2, -2, -3: ranks 1.5, 1.5, 4, 4, 4, 6; R+ = 4, R- = 17
    a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    b = [2.0, 3.0, 1.0, 6.0, 7.0, 9.0]
    assert rank_biserial(a, b) == pytest.approx((4 - 17) / 21)
    assert rank_biserial(b, a) == pytest.approx((17 - 4) / 21)
    assert rank_biserial([1.0, 2.0], [0.0, 0.5]) == 1.0
    assert rank_biserial([1.0, 2.0, 5.0], [1.0, 2.0, 5.0]) == 0.0
    # zeros are discarded: d = 0, +1, -2 -> ranks 1, 2 -> (1 - 2) / 3
    assert rank_biserial([3.0, 4.0, 5.0], [3.0, 3.0, 7.0]) == pytest.approx(-1 / 3)
    assert math.isnan(rank_biserial([np.nan], [1.0]))


def _table():
    rng = np.random.default_rng(21)
    trials = [f"t{i:02d}" for i in range(12)]
    base = rng.uniform(1.0, 3.0, size=12)
    return {
        "kf": dict(zip(trials, base)),
        "strapdown": dict(zip(trials, base + rng.uniform(2.0, 4.0, size=12))),
        "ekf": dict(zip(trials, base + rng.normal(0.0, 0.3, size=12))),
    }


def test_pairwise_all_pairs_with_holm():
    table = _table()
    res = pairwise_wilcoxon(table)
    assert [(r.a, r.b) for r in res] == [("kf", "strapdown"), ("kf", "ekf"), ("strapdown", "ekf")]
    for r in res:
        assert isinstance(r, PairwiseResult) and r.correction == "holm"
        trials = sorted(table[r.a])
        ref = paired_wilcoxon([table[r.a][t] for t in trials], [table[r.b][t] for t in trials])
        assert (r.n, r.statistic, r.p_value) == (ref.n, ref.statistic, ref.p_value)
        d = [table[r.a][t] - table[r.b][t] for t in trials]
        assert r.median_difference == pytest.approx(np.median(d))
        assert r.rank_biserial == pytest.approx(
            rank_biserial([table[r.a][t] for t in trials], [table[r.b][t] for t in trials]))
    np.testing.assert_allclose([r.p_adjusted for r in res],
                               adjust_p_values([r.p_value for r in res], "holm"))
    # strapdown is larger on every trial: exact p = 2/2^12, r = -1 for kf − strapdown
    assert res[0].p_value == pytest.approx(2 / 2**12)
    assert res[0].rank_biserial == -1.0 and res[0].median_difference < -2.0
    assert res[0].p_adjusted == pytest.approx(3 * 2 / 2**12)


def test_pairwise_against_baseline_with_bh():
    table = _table()
    res = pairwise_wilcoxon(table, baseline="kf", correction="bh")
    assert [(r.a, r.b) for r in res] == [("strapdown", "kf"), ("ekf", "kf")]
    assert res[0].rank_biserial == 1.0
    np.testing.assert_allclose([r.p_adjusted for r in res],
                               sps.false_discovery_control([r.p_value for r in res]))
    with pytest.raises(ParameterError, match="baseline"):
        pairwise_wilcoxon(table, baseline="madgwick")
    with pytest.raises(ParameterError):
        pairwise_wilcoxon(table, correction="fdr")


def test_pairwise_pairs_by_trial_name_and_handles_missing_values():
    table = _table()
    shuffled = dict(reversed(list(table["strapdown"].items())))
    same = pairwise_wilcoxon({"kf": table["kf"], "strapdown": shuffled})
    assert same[0].p_value == pairwise_wilcoxon(table)[0].p_value
    partial = {"kf": table["kf"], "other": {"t00": 1.0, "t01": np.nan, "t03": 9.0, "zz": 4.0}}
    r = pairwise_wilcoxon(partial)[0]
    assert r.n == 2  # t00 and t03; t01 is NaN, zz has no partner
    assert r.median_difference == pytest.approx(
        np.median([table["kf"]["t00"] - 1.0, table["kf"]["t03"] - 9.0]))
    empty = pairwise_wilcoxon({"a": {"x": 1.0}, "b": {"y": 2.0}, "c": {"x": 3.0}})
    assert empty[0].n == 0 and math.isnan(empty[0].p_adjusted)
    assert empty[1].p_adjusted == empty[1].p_value  # the family has one finite p-value
    assert pairwise_wilcoxon({"only": {"x": 1.0}}) == []


# -- trial groups ------------------------------------------------------------------


def test_load_trial_groups_from_the_shipped_list():
    groups = load_trial_groups()
    assert len(groups) == 39
    assert groups["02_undisturbed_slow_rotation_B"] == [
        "all_trials", "undisturbed", "rotation", "slow", "no_breaks"]
    assert "attached_magnet" in groups["32_disturbed_attached_magnet_1cm"]
    defs = load_group_definitions()
    assert [g.name for g in defs[:3]] == ["all_trials", "undisturbed", "rotation"]
    assert [g.level for g in defs[:3]] == [0, 1, 2] and defs[2].category == "motion"
    assert len(defs) == 16
    declared = {g.name for g in defs}
    assert all(set(gs) <= declared for gs in groups.values())
    assert all("all_trials" in gs for gs in groups.values())


def test_load_trial_groups_reports_bad_files(tmp_path):
    with pytest.raises(InputDataError, match="not found"):
        load_trial_groups(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{\n"trials": {\n"a": [}\n}')
    with pytest.raises(InputDataError, match="invalid JSON") as info:
        load_trial_groups(bad)
    assert f"{bad}:3" in str(info.value)
    undeclared = tmp_path / "u.json"
    undeclared.write_text(json.dumps({"groups": [{"name": "all", "level": 0}],
                                      "trials": {"t1": {"groups": ["all", "fast"]}}}))
    with pytest.raises(InputDataError, match=r"trials\.t1\.groups.*'fast'"):
        load_trial_groups(undeclared)
    malformed = tmp_path / "m.json"
    malformed.write_text(json.dumps({"trials": {"t1": {"groups": "all"}}}))
    with pytest.raises(InputDataError, match=r"trials\.t1\.groups"):
        load_trial_groups(malformed)
    with pytest.raises(InputDataError, match="'groups'"):
        load_group_definitions(malformed)
    ok = tmp_path / "ok.json"
    trials = {"t1": {"groups": ["all", "fast"]}, "t2": {"groups": ["all"]}}
    ok.write_text(json.dumps({"trials": trials}))
    assert load_trial_groups(ok) == {"t1": ["all", "fast"], "t2": ["all"]}


def test_group_means_follow_the_benchmark_rule():
    membership = {
        "t1": ["all", "undisturbed", "slow"],
        "t2": ["all", "undisturbed", "fast"],
        "t3": ["all", "disturbed", "fast"],
        "t4": ["all", "disturbed", "slow"],
    }
    values = {"t1": 1.0, "t2": 2.0, "t3": 6.0, "t4": np.nan}
    g = group_means(values, membership)
    assert list(g) == ["all", "undisturbed", "slow", "fast", "disturbed"]
    assert g["all"] == GroupMean("all", 3.0, 3, 1, ("t1", "t2", "t3"))
    assert g["undisturbed"].mean == 1.5 and g["fast"].mean == 4.0
    assert g["slow"].mean == 1.0 and g["slow"].n_nan == 1
    assert g["disturbed"].mean == 6.0 and g["disturbed"].n == 1
    ordered = group_means(values, membership, groups=["fast", "none", "all"])
    assert list(ordered) == ["fast", "none", "all"]
    assert ordered["none"].n == 0 and math.isnan(ordered["none"].mean)
    with pytest.raises(InputDataError, match="did you mean 't1'"):
        group_means({"t1x": 1.0}, membership)


def test_group_means_on_broad_trial_names():
    membership = load_trial_groups()
    order = [d.name for d in load_group_definitions()]
    table = {
        "a": {"02_undisturbed_slow_rotation_B": 1.0, "07_undisturbed_fast_rotation_B": 3.0,
              "32_disturbed_attached_magnet_1cm": 10.0},
        "b": {"02_undisturbed_slow_rotation_B": 2.0, "11_undisturbed_slow_translation_B": 4.0},
    }
    out = group_means_table(table, membership, groups=order)
    assert list(out["a"]) == order
    assert out["a"]["all_trials"].mean == pytest.approx(14.0 / 3)
    assert out["a"]["undisturbed"].mean == 2.0 and out["a"]["attached_magnet"].mean == 10.0
    assert out["b"]["slow"].mean == 3.0 and out["b"]["slow"].n == 2
    assert math.isnan(out["b"]["disturbed"].mean)
    auto = group_means_table(table, membership)
    assert list(auto["a"]) == list(auto["b"])  # one common set of groups
    assert "translation" in auto["a"] and auto["a"]["translation"].n == 0
