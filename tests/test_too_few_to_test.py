"""Paired tests that cannot say anything say so: "too few (n=…)" instead of p = 1 under
a "* adjusted p < 0.05" legend, and every paired table states n."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from fusionlab.analysis.results import ScenarioResult
from fusionlab.analysis.stats import (
    friedman_smallest_p,
    holm_smallest_p,
    wilcoxon_pairs_needed,
    wilcoxon_smallest_p,
)
from fusionlab.runner import plan_scenario, run_scenario
from fusionlab.scenario import parse_scenario


@pytest.mark.parametrize("n", [2, 3, 5, 6, 9])
def test_wilcoxon_floor_is_the_exact_p_of_all_differences_of_one_sign(n):
    exact = sps.wilcoxon(np.arange(1.0, n + 1), alternative="two-sided", method="exact").pvalue
    assert wilcoxon_smallest_p(n) == pytest.approx(exact, rel=1e-12)


def test_wilcoxon_floor_around_the_05_level():
    assert wilcoxon_smallest_p(5) == 0.0625 and wilcoxon_smallest_p(6) == 0.03125
    assert wilcoxon_smallest_p(1) == 1.0 and wilcoxon_smallest_p(0) == 1.0
    assert wilcoxon_pairs_needed(0.05, 1) == 6
    assert wilcoxon_pairs_needed(0.05, 5) == 8  # 5 · 2/2^7 = 0.078, 5 · 2/2^8 = 0.039
    assert holm_smallest_p([0.03125] * 5) == pytest.approx(0.15625)
    assert holm_smallest_p([]) == 1.0


@pytest.mark.parametrize(("n", "k"), [(2, 3), (3, 3), (4, 5)])
def test_friedman_floor_is_the_p_of_identical_rankings(n, k):
    rows = np.tile(np.arange(k, dtype=float), (n, 1))
    assert friedman_smallest_p(n, k) == pytest.approx(sps.friedmanchisquare(*rows.T).pvalue, rel=1e-12)


def _result(repetitions: int, *, estimators: int = 3) -> ScenarioResult:
    names = ["zhou-hu-kf", "strapdown", "ahrs-madgwick"][:estimators]
    scenario = parse_scenario({
        "scenario": {"name": "few", "repetitions": repetitions, "seed": 3},
        "sources": [{"label": "elev", "name": "synthetic-arm",
                     "params": {"motion": "elevation", "duration": 6.0}}],
        "estimators": [{"name": n} for n in names],
        "body_model": {"name": "upper-limb"},
        "metrics": {"include": ["rms_inclination", "rms_position"]},
    })
    plan = plan_scenario(scenario)
    return ScenarioResult(scenario, plan, list(run_scenario(scenario, plan=plan)))


def test_two_repetitions_say_too_few_instead_of_p(tmp_path):
    result = _result(2)
    paired = next(t for t in result.tables() if "paired Wilcoxon" in t.title)
    assert "n = 2 pairs" in paired.title
    cells = [c for *_, row in paired.rows for c in row]
    assert cells and all(c == "too few (n=2)" for c in cells)
    note = next(n for n in paired.notes if n.startswith("too few"))
    assert "2/2^n = 0.5" in note and "at least 7 pairs" in note  # two comparisons against the baseline
    for test in result.paired_tests("elev"):
        assert test["p_floor"] == 1.0  # min(1, 2 · 2/2²)
    result.write(tmp_path)
    assert "too few (n=2)" in (tmp_path / "table.md").read_text()
    assert "too few: with n = 2 pairs" in (tmp_path / "paired_elev.tex").read_text()


def test_enough_repetitions_print_p_and_n():
    result = _result(6, estimators=2)
    paired = next(t for t in result.tables() if "paired Wilcoxon" in t.title)
    assert "n = 6 pairs" in paired.title
    cells = [c for *_, row in paired.rows for c in row]
    assert not any(c.startswith("too few") for c in cells)
    tests = result.paired_tests("elev")
    assert [c.split()[0] for c in cells] == [f"{t['p_holm']:.3g}" for t in tests]
    assert all(t["p_floor"] == 0.03125 for t in tests)
    assert not any(n.startswith("too few") for n in paired.notes)


def test_conditions_with_two_repetitions_say_too_few_for_wilcoxon_and_friedman():
    scenario = parse_scenario({
        "scenario": {"name": "speeds", "repetitions": 2, "paired": "sources"},
        "sources": [{"label": f"T{t}", "name": "synthetic-arm",
                     "params": {"motion": "sinusoid", "period": float(t), "duration": 5.0}} for t in (1, 2, 4)],
        "estimators": [{"name": "strapdown"}],
        "body_model": {"name": "upper-limb"},
        "metrics": {"include": ["rms_position"]},
    })
    plan = plan_scenario(scenario)
    result = ScenarioResult(scenario, plan, list(run_scenario(scenario, plan=plan)))
    paired = next(t for t in result.tables() if "paired Wilcoxon" in t.title)
    assert paired.columns == ("T2", "T4", "Friedman")
    assert all(c == "too few (n=2)" for *_, row in paired.rows for c in row)
    assert any(n.startswith("too few (Friedman)") for n in paired.notes)
