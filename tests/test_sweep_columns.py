"""A swept parameter has its own column in the rows and results.csv, and a figure of
the metric against it."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from fusionlab.analysis.results import ScenarioResult
from fusionlab.figures.scenario import result_figures
from fusionlab.runner import plan_scenario, run_scenario
from fusionlab.scenario import parse_scenario


def _run(doc):
    scenario = parse_scenario(doc)
    plan = plan_scenario(scenario)
    return ScenarioResult(scenario, plan, list(run_scenario(scenario, plan=plan)))


ARM = {"sources": [{"label": "elev", "name": "synthetic-arm", "params": {"motion": "elevation", "duration": 4.0}}],
       "body_model": {"name": "upper-limb"},
       "metrics": {"include": ["rms_inclination", "rms_position"]}}


@pytest.fixture(scope="module")
def gain_sweep():
    return _run({**ARM, "scenario": {"name": "gains", "repetitions": 2},
                 "estimators": [{"name": "ahrs-madgwick", "label": "madgwick"}, {"name": "strapdown"}],
                 "sweeps": [{"target": "estimators.madgwick", "param": "gain", "values": [0.01, 0.1]}]})


def test_the_swept_value_is_a_column_of_every_row(gain_sweep):
    rows = gain_sweep.rows()
    assert list(rows[0])[:7] == ["source", "estimator", "trial", "repetition", "seed", "gain", "target"]
    by_estimator = {(r["estimator"], r["gain"]) for r in rows}
    assert by_estimator == {("madgwick [gain=0.01]", 0.01), ("madgwick [gain=0.1]", 0.1), ("strapdown", None)}


def test_results_csv_has_the_column(gain_sweep, tmp_path):
    gain_sweep.write(tmp_path)
    with open(tmp_path / "results.csv", newline="") as f:
        reader = csv.DictReader(f)
        assert reader.fieldnames[5] == "gain"
        rows = list(reader)
    assert {r["gain"] for r in rows if r["estimator"] == "strapdown"} == {""}
    assert {float(r["gain"]) for r in rows if r["estimator"].startswith("madgwick")} == {0.01, 0.1}


def test_a_figure_of_the_metric_against_the_swept_value(gain_sweep):
    figs = {f.stem: f for f in result_figures(gain_sweep.scenario, gain_sweep)}
    fd = figs["rms_position__madgwick__gain"].figure
    np.testing.assert_array_equal(fd["x"], [0.01, 0.1])
    assert list(fd["groups"]) == ["elev"] and list(fd["targets"]) == ["elbow", "wrist"]
    for k, gain in enumerate((0.01, 0.1)):
        v = [r["value"] for r in gain_sweep.rows() if r["gain"] == gain and r["target"] == "wrist"
             and r["metric"] == "rms_position"]
        assert fd["wrist/n"][k, 0] == len(v) == 2
        assert fd["wrist/mean"][k, 0] == pytest.approx(np.mean(v), rel=1e-12)
    assert "rms_inclination__madgwick__gain" in figs
    assert fd.figure.axes[0].get_xlabel() == "gain"
    assert "against gain — estimator madgwick" in fd.figure.get_suptitle()
    assert "results.csv column 'gain'" in figs["rms_position__madgwick__gain"].caption


def test_two_sweeps_of_one_name_get_their_targets_in_the_column():
    result = _run({**ARM, "scenario": {"name": "two gains"},
                   "estimators": [{"name": "ahrs-madgwick", "label": "m"}, {"name": "ahrs-complementary", "label": "c"}],
                   "sweeps": [{"target": "estimators.m", "param": "gain", "values": [0.01, 0.1]},
                              {"target": "estimators.c", "param": "gain", "values": [0.5, 0.9]}]})
    assert [c for c, _ in result.sweep_columns()] == ["estimators.m.gain", "estimators.c.gain"]
    seen = {(r["estimator"], r["estimators.m.gain"], r["estimators.c.gain"]) for r in result.rows()}
    assert seen == {("m [gain=0.01]", 0.01, None), ("m [gain=0.1]", 0.1, None),
                    ("c [gain=0.5]", None, 0.5), ("c [gain=0.9]", None, 0.9)}


def test_source_and_body_model_sweeps_fill_their_columns(tmp_path):
    result = _run({**ARM, "scenario": {"name": "src"},
                   "estimators": [{"name": "strapdown"}],
                   "sweeps": [{"target": "sources.elev", "param": "period", "values": [2.0, 4.0]},
                              {"target": "body_model", "param": "limit_displacement", "values": [False, True]}]})
    seen = {(r["source"], r["estimator"], r["period"], r["limit_displacement"]) for r in result.rows()}
    assert len(seen) == 4 and {(p, lim) for *_, p, lim in seen} == {(2.0, False), (2.0, True), (4.0, False),
                                                                      (4.0, True)}
    figs = {f.stem: f for f in result_figures(result.scenario, result)}
    # a numeric source sweep gets its figure (one line per estimator); a true/false one does not
    fd = figs["rms_position__elev__period"].figure
    assert set(fd["groups"]) == {"strapdown [limit_displacement=False]", "strapdown [limit_displacement=True]"}
    assert not [s for s in figs if "limit_displacement" in s]
    result.write(tmp_path)
    with open(tmp_path / "results.csv", newline="") as f:
        assert {r["limit_displacement"] for r in csv.DictReader(f)} == {"true", "false"}
