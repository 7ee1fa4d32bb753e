"""paired = "sources": conditions compared per estimator; Table I (type A / type B)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from scipy import stats as sps

from fusionlab.analysis.metrics import MetricValue
from fusionlab.analysis.results import TABLE1_COLUMNS, ScenarioResult
from fusionlab.analysis.stats import friedman_test
from fusionlab.errors import ParameterError
from fusionlab.registry import build_registry
from fusionlab.runner import RunOutcome, plan_scenario
from fusionlab.scenario import parse_scenario

from .fakes import FakePlugin

#: source -> estimator -> one value per repetition (7 repetitions)
VALUES = {
    "slow": {"kf": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], "sd": [2.0, 2.5, 3.1, 4.4, 5.0, 6.9, 7.7]},
    "mid": {"kf": [1.5, 2.9, 3.2, 5.1, 5.3, 7.4, 7.9], "sd": [2.1, 2.4, 3.0, 4.5, 5.2, 6.8, 7.9]},
    "fast": {"kf": [0.9, 2.1, 2.8, 4.2, 4.7, 6.1, 7.05], "sd": [3.0, 3.5, 4.2, 5.6, 6.1, 8.0, 9.2]},
}


@pytest.fixture(scope="module")
def registry():
    return build_registry(autoload=False, extra_plugins=[("fake", FakePlugin())])


def _scenario(registry, paired: str = "sources", sources=("slow", "mid", "fast")):
    return parse_scenario({
        "scenario": {"name": "speeds", "repetitions": 7, "seed": 5, "paired": paired},
        "sources": [{"name": "still", "label": s} for s in sources],
        "estimators": [{"name": "frozen", "label": "kf"}, {"name": "frozen", "label": "sd"}],
    }, registry=registry)


def _result(registry, paired: str = "sources", sources=("slow", "mid", "fast")) -> ScenarioResult:
    sc = _scenario(registry, paired, sources)
    outcomes = [RunOutcome(src, f"{src}/{i}", i, None, est, (MetricValue("wrist", "rms_position", v, "m"),))
                for src in sources for est, vs in VALUES[src].items() for i, v in enumerate(vs)]
    # pairs are matched by repetition, not by the order the outcomes arrive in
    outcomes = [outcomes[i] for i in np.random.default_rng(0).permutation(len(outcomes))]
    return ScenarioResult(sc, plan_scenario(sc, registry), outcomes)


def test_sources_are_tested_against_the_baseline_source_with_holm_per_row(registry):
    result = _result(registry)
    for est in ("kf", "sd"):
        tests = result.source_tests(est)
        pairs = {t["source"]: t for t in tests if t["kind"] == "sources"}
        assert set(pairs) == {"mid", "fast"}
        raw = {s: sps.wilcoxon(VALUES[s][est], VALUES["slow"][est]).pvalue for s in ("mid", "fast")}
        lo = min(raw.values())
        holm = {s: (min(1.0, 2 * p) if p == lo else min(1.0, max(2 * lo, p))) for s, p in raw.items()}
        for s in ("mid", "fast"):
            assert pairs[s]["baseline"] == "slow" and pairs[s]["estimator"] == est and pairs[s]["n"] == 7
            assert pairs[s]["p_value"] == pytest.approx(raw[s])
            assert pairs[s]["p_holm"] == pytest.approx(holm[s])
            diffs = np.subtract(VALUES[s][est], VALUES["slow"][est])
            assert pairs[s]["median_difference"] == pytest.approx(np.median(diffs))
        (fr,) = [t for t in tests if t["kind"] == "friedman"]
        ref = sps.friedmanchisquare(*(VALUES[s][est] for s in ("slow", "mid", "fast")))
        assert fr["statistic"] == pytest.approx(ref.statistic) and fr["p_value"] == pytest.approx(ref.pvalue)
        assert fr["n"] == 7 and fr["k"] == 3 and fr["sources"] == ["slow", "mid", "fast"]
    # the fast condition raises strapdown's error on every repetition: exact p = 2 / 2^7
    fast_sd = next(t for t in result.source_tests("sd") if t.get("source") == "fast")
    assert fast_sd["p_value"] == pytest.approx(2 / 2**7)


def test_tables_per_estimator_conditions_then_p_values(registry):
    result = _result(registry)
    tables = result.tables()
    titles = [t.title for t in tables]
    assert not any("— slow:" in t for t in titles)  # no per-source tables in this mode
    cond = next(t for t in tables if t.title.startswith("speeds — sd:"))
    assert cond.columns == ("slow", "mid", "fast")
    (row,) = cond.rows
    fast = VALUES["fast"]["sd"]
    assert row[:3] == ("wrist", "rms_position", "m")
    assert row[3][2] == f"{np.mean(fast):.3f}±{np.std(fast, ddof=1):.3f}"
    paired = next(t for t in tables if t.title.startswith("sd: paired Wilcoxon"))
    assert paired.columns == ("mid", "fast", "Friedman")
    tests = {t.get("source", "Friedman"): t for t in result.source_tests("sd")}
    cells = paired.rows[0][3]
    assert cells[1] == f"{tests['fast']['p_holm']:.3g}" + (" *" if tests["fast"]["p_holm"] < 0.05 else "")
    assert cells[2].startswith(f"{tests['Friedman']['p_value']:.3g}")


def test_two_sources_have_no_friedman_test(registry):
    result = _result(registry, sources=("slow", "fast"))
    assert {t["kind"] for t in result.source_tests("kf")} == {"sources"}
    paired = next(t for t in result.tables() if t.title.startswith("kf: paired"))
    assert paired.columns == ("fast",)


def test_estimators_mode_is_unchanged_and_tags_its_tests(registry):
    result = _result(registry, paired="estimators")
    tests = result.paired_tests("fast")
    assert [t["kind"] for t in tests] == ["estimators"]
    assert tests[0]["p_value"] == pytest.approx(sps.wilcoxon(VALUES["fast"]["sd"], VALUES["fast"]["kf"]).pvalue)
    titles = [t.title for t in result.tables()]
    assert any(t.startswith("speeds — fast:") for t in titles)
    assert not any("one column per source" in t for t in titles)


def test_files_of_the_sources_mode(tmp_path, registry):
    result = _result(registry)
    names = {p.name for p in result.write(tmp_path, registry=registry)}
    for est in ("kf", "sd"):
        assert {f"conditions_{est}.csv", f"paired_{est}.csv", f"friedman_{est}.csv", f"paired_{est}.tex"} <= names
    data = json.loads((tmp_path / "results.json").read_text())
    kinds = {(t["kind"], t["estimator"]) for t in data["paired_tests"]}
    assert kinds == {("sources", "kf"), ("sources", "sd"), ("friedman", "kf"), ("friedman", "sd")}
    with open(tmp_path / "friedman_sd.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    ref = sps.friedmanchisquare(*(VALUES[s]["sd"] for s in ("slow", "mid", "fast")))
    assert float(row["p"]) == pytest.approx(ref.pvalue)


# -- Table I ----------------------------------------------------------------------------


def test_table1_type_a_and_type_b_against_numpy(registry, tmp_path):
    sc = parse_scenario({
        "scenario": {"name": "t1", "repetitions": 5, "seed": 1},
        "sources": [{"name": "still", "label": "T1"}],
        "estimators": [{"name": "frozen", "label": "var0"}, {"name": "frozen", "label": "var2"}],
        "metrics": {"include": ["relative_displacement", "relative_displacement_sd"]},
    }, registry=registry)
    rng = np.random.default_rng(3)
    means = {(e, j): rng.uniform(1, 4, 5) for e in ("var0", "var2") for j in ("elbow", "wrist")}
    sds = {(e, j): rng.uniform(0.5, 2, 5) for e in ("var0", "var2") for j in ("elbow", "wrist")}
    outcomes = [RunOutcome("T1", f"T1/{r}", r, None, e, tuple(
        m for j in ("elbow", "wrist") for m in (MetricValue(j, "relative_displacement", means[e, j][r], "%"),
                                                 MetricValue(j, "relative_displacement_sd", sds[e, j][r], "%"))))
        for e in ("var0", "var2") for r in range(5)]
    result = ScenarioResult(sc, plan_scenario(sc, registry), outcomes)
    data = {(d["estimator"], d["joint"]): d for d in result.table1_data("T1")}
    assert list(data) == [("var0", "elbow"), ("var0", "wrist"), ("var2", "elbow"), ("var2", "wrist")]
    for key, d in data.items():
        assert d["type_b_mean"] == pytest.approx(np.mean(means[key]))
        assert d["type_b_sd"] == pytest.approx(np.mean(sds[key]))
        assert d["type_a_sd"] == pytest.approx(np.std(means[key], ddof=1))
        assert d["n"] == 5
    (table,) = [t for t in result.tables() if "Table I" in t.title]
    assert table.columns == TABLE1_COLUMNS
    row = next(r for r in table.rows if r[:2] == ("var2", "wrist"))
    assert row[3][2] == f"{np.std(means['var2', 'wrist'], ddof=1):.3f}"
    assert "type A SD = SD over trials" in table.notes[0]
    result.write(tmp_path, registry=registry)
    with open(tmp_path / "table1_T1.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert float(rows[0]["type B mean (%)"]) == pytest.approx(np.mean(means["var0", "elbow"]))
    assert json.loads((tmp_path / "results.json").read_text())["table1"][0]["type_a_sd"] == pytest.approx(
        np.std(means["var0", "elbow"], ddof=1))


def test_no_table1_without_relative_displacement(registry):
    result = _result(registry, paired="estimators")
    assert not any("Table I" in t.title for t in result.tables())


# -- the Friedman test itself -------------------------------------------------------------


def test_friedman_test_matches_scipy_on_complete_blocks_and_handles_degenerate_cases():
    table = {"a": {"1": 1.0, "2": 2.0, "3": 3.0, "4": 4.0, "5": np.nan},
             "b": {"1": 1.2, "2": 2.5, "3": 2.9, "4": 4.4, "5": 1.0},
             "c": {"1": 1.9, "2": 2.6, "3": 3.3, "4": 4.5}}
    res = friedman_test(table)
    ref = sps.friedmanchisquare([1.0, 2.0, 3.0, 4.0], [1.2, 2.5, 2.9, 4.4], [1.9, 2.6, 3.3, 4.5])
    assert (res.n, res.k) == (4, 3)
    assert res.statistic == pytest.approx(ref.statistic) and res.p_value == pytest.approx(ref.pvalue)
    tied = friedman_test({k: {"1": 1.0, "2": 2.0} for k in "abc"})
    assert (tied.statistic, tied.p_value) == (0.0, 1.0)
    one = friedman_test({k: {"1": 1.0} for k in "abc"})
    assert np.isnan(one.p_value) and one.n == 1
    with pytest.raises(ParameterError, match="at least three"):
        friedman_test({"a": {"1": 1.0}, "b": {"1": 2.0}})


def test_no_table1_unless_asked_and_reference_properties_are_never_tested(registry):
    sc = parse_scenario({
        "scenario": {"name": "t", "repetitions": 4, "seed": 1, "paired": "sources"},
        "sources": [{"name": "still", "label": "a"}, {"name": "still", "label": "b"}],
        "estimators": [{"name": "frozen", "label": "A"}],
    }, registry=registry)
    rng = np.random.default_rng(0)
    outcomes = [RunOutcome(src, f"{src}/{r}", r, None, "A", (
        MetricValue("wrist", "relative_displacement", float(rng.uniform(1, 2)), "%"),
        MetricValue("wrist", "wrist_speed", 0.1 * (1 + (src == "b")) + 0.01 * r, "m/s"),
        MetricValue("wrist", "rms_position", float(rng.uniform(0.01, 0.02)), "m")))
        for src in ("a", "b") for r in range(4)]
    result = ScenarioResult(sc, plan_scenario(sc, registry), outcomes)
    assert not [t for t in result.tables() if "Table I" in t.title]
    tested = {t["metric"] for t in result.source_tests("A")}
    assert "rms_position" in tested
    assert "wrist_speed" not in tested
