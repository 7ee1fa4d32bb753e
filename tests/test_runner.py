"""The runner: failures stay with the estimator that failed; results are reproducible."""

from __future__ import annotations

import csv
import json

import pytest

from fusionlab.analysis.results import ScenarioResult
from fusionlab.registry import build_registry
from fusionlab.runner import plan_scenario, repetition_seed, run_scenario
from fusionlab.scenario import parse_scenario

from .fakes import FakePlugin


@pytest.fixture(scope="module")
def registry():
    return build_registry(autoload=False, extra_plugins=[("fake", FakePlugin())])


def _run(data, registry):
    sc = parse_scenario(data, registry=registry)
    plan = plan_scenario(sc, registry)
    result = ScenarioResult(sc, plan, list(run_scenario(sc, registry=registry, plan=plan)))
    return sc, plan, result


DOC = {
    "scenario": {"name": "t", "repetitions": 3, "seed": 11},
    "sources": [{"name": "still", "label": "s"}],
    "estimators": [{"name": "frozen", "label": "ok"}, {"name": "exploding", "label": "bad"}],
}


def test_one_estimator_raising_does_not_take_the_comparison_down(registry):
    _, plan, result = _run(DOC, registry)
    assert plan.total == 6 and len(result.outcomes) == 6
    bad = [o for o in result.outcomes if o.estimator == "bad"]
    good = [o for o in result.outcomes if o.estimator == "ok"]
    assert all(not o.ok and "boom at sample k" in o.error for o in bad)
    assert all(o.ok and o.metrics for o in good)
    table = result.tables()[0]
    col = table.columns.index("bad")
    assert all(row[3][col] == "failed" for row in table.rows)
    assert any("bad: failed in 3 of 3 runs" in n and "boom" in n for n in table.notes)
    # the good estimator's numbers: identity truth, identity estimate -> zero error
    inc = [m.value for o in good for m in o.metrics if m.metric == "rms_inclination"]
    assert inc == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)


def test_seeds_are_derived_reproducibly(registry):
    _, plan, _ = _run(DOC, registry)
    assert plan.seeds == tuple(repetition_seed(11, i) for i in range(3))
    assert len(set(plan.seeds)) == 3
    assert repetition_seed(11, 0) != repetition_seed(12, 0)


def test_outputs_written(tmp_path, registry):
    _, _, result = _run(DOC, registry)
    paths = result.write(tmp_path, registry=registry)
    assert [p.name for p in paths[:3]] == ["results.csv", "results.json", "table.md"]
    names = {p.name for p in paths[3:]}
    assert {"summary_s.tex", "summary_s.csv", "summary_s_ci.tex", "summary_s_ci.csv"} <= names
    tex = (tmp_path / "summary_s.tex").read_text()
    assert "\\toprule" in tex and "imu.rms\\_inclination" in tex and "$\\pm$" in tex
    with open(paths[0], newline="") as f:
        rows = list(csv.DictReader(f))
    assert {"estimator", "trial", "target", "metric", "value", "unit"} <= set(rows[0])
    assert {r["estimator"] for r in rows} == {"ok"}
    data = json.loads(paths[1].read_text())
    assert data["seeds"] == list(result.plan.seeds)
    assert {f["estimator"] for f in data["failures"]} == {"bad"}
    assert data["versions"]["fusionlab"]
    assert {c["name"] for c in data["components"]} == {"still", "frozen", "exploding"}
    assert "| target | metric | unit | ok | bad |" in paths[2].read_text()


def test_paired_tests_match_scipy_and_are_holm_adjusted(registry):
    from scipy.stats import wilcoxon

    from fusionlab.analysis.metrics import MetricValue
    from fusionlab.runner import RunOutcome

    sc = parse_scenario({**DOC, "estimators": [{"name": "frozen", "label": "base"},
                                               {"name": "frozen", "label": "b"},
                                               {"name": "frozen", "label": "c"}]}, registry=registry)
    plan = plan_scenario(sc, registry)
    vals = {"base": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
            "b": [1.5, 2.9, 3.2, 5.1, 5.3, 7.4, 7.9],
            "c": [0.9, 2.1, 2.8, 4.2, 4.7, 6.1, 7.05]}
    outcomes = [RunOutcome("s", f"t{i}", i, None, est, (MetricValue("imu", "rms_inclination", v, "deg"),))
                for est, vs in vals.items() for i, v in enumerate(vs)]
    tests = {t["estimator"]: t for t in ScenarioResult(sc, plan, outcomes).paired_tests("s")
             if t["metric"] == "rms_inclination"}
    raw = {e: wilcoxon(vals[e], vals["base"]).pvalue for e in ("b", "c")}
    assert tests["b"]["p_value"] == pytest.approx(raw["b"])
    assert tests["c"]["p_value"] == pytest.approx(raw["c"])
    lo, hi = sorted(raw.values())
    holm = {e: (min(1.0, 2 * p) if p == lo else min(1.0, max(2 * lo, p))) for e, p in raw.items()}
    assert tests["b"]["p_holm"] == pytest.approx(holm["b"])
    assert tests["c"]["p_holm"] == pytest.approx(holm["c"])


def test_printed_paired_table_shows_holm_adjusted_p(registry):
    from fusionlab.analysis.metrics import MetricValue
    from fusionlab.runner import RunOutcome

    sc = parse_scenario({**DOC, "estimators": [{"name": "frozen", "label": "base"},
                                               {"name": "frozen", "label": "b"},
                                               {"name": "frozen", "label": "c"}]}, registry=registry)
    plan = plan_scenario(sc, registry)
    vals = {"base": [1, 2, 3, 4, 5, 6, 7], "b": [2, 3, 4, 5, 6, 7, 8], "c": [1.1, 1.9, 3.2, 3.9, 5.1, 6.2, 6.8]}
    outcomes = [RunOutcome("s", f"t{i}", i, None, est, (MetricValue("imu", "rms_inclination", float(v), "deg"),))
                for est, vs in vals.items() for i, v in enumerate(vs)]
    result = ScenarioResult(sc, plan, outcomes)
    tests = {t["estimator"]: t for t in result.paired_tests("s")}
    table = next(t for t in result.tables() if "Holm-adjusted" in t.title)
    row = next(r for r in table.rows if r[1] == "rms_inclination")
    assert row[3][table.columns.index("b")].startswith(f"{tests['b']['p_holm']:.3g}")
    assert tests["b"]["p_holm"] >= tests["b"]["p_value"]


def test_each_subjects_recording_reports_the_seed_it_was_made_with():
    from fusionlab.runner import plan_scenario, run_scenario
    from fusionlab.scenario import parse_scenario

    sc = parse_scenario({"scenario": {"name": "t", "repetitions": 2, "seed": 3},
                         "sources": [{"name": "synthetic-arm",
                                      "params": {"motion": "reach", "duration": 4.0, "subjects": ["S1", "S4"]}}],
                         "estimators": [{"name": "strapdown"}], "body_model": {"name": "upper-limb"}})
    seeds = plan_scenario(sc).seeds
    got = [(o.trial, o.seed) for o in run_scenario(sc)]
    assert got == [("reach/S1/rep00", seeds[0]), ("reach/S1/rep01", seeds[1]),
                   ("reach/S4/rep00", seeds[0]), ("reach/S4/rep01", seeds[1])]
