"""The Python API: fusionlab.compare(path_or_scenario, **overrides) and its result."""

from __future__ import annotations

import sys
import warnings

import pytest

import fusionlab
from fusionlab.analysis.results import ScenarioResult
from fusionlab.errors import (
    FusionlabError,
    FusionlabWarning,
    MissingDependencyError,
    ParameterError,
    ScenarioError,
)
from fusionlab.registry import build_registry
from fusionlab.runner import plan_scenario, run_scenario
from fusionlab.scenario import parse_scenario

from .fakes import FakePlugin

DOC = {"scenario": {"name": "api", "repetitions": 3, "seed": 1},
       "sources": [{"label": "still", "name": "still"}],
       "estimators": [{"label": "frozen", "name": "frozen"}, {"label": "f2", "name": "frozen",
                                                             "params": {"gain": 0.2}}]}


@pytest.fixture(scope="module")
def registry():
    return build_registry(autoload=False, extra_plugins=[("fake", FakePlugin())])


def test_all_lists_the_public_api_and_every_name_resolves():
    assert {"compare", "load_scenario", "ScenarioResult", "parameter_docs", "__version__"} <= set(fusionlab.__all__)
    for name in fusionlab.__all__:
        assert getattr(fusionlab, name) is not None, name
    assert "compare" in dir(fusionlab)
    namespace: dict = {}
    exec("from fusionlab import *", namespace)  # noqa: S102
    assert namespace["compare"] is fusionlab.compare
    with pytest.raises(AttributeError, match="no attribute 'comparе'"):
        fusionlab.comparе  # noqa: B018 - a Cyrillic 'е'


def test_compare_a_mapping_with_overrides(registry):
    result = fusionlab.compare(DOC, repetitions=2, seed=4, registry=registry)
    assert isinstance(result, ScenarioResult)
    assert result.scenario.repetitions == 2 and result.scenario.seed == 4
    assert len(result.outcomes) == result.plan.total == 4 and all(o.ok for o in result.outcomes)
    assert repr(result) == "<ScenarioResult 'api': 1 source(s) × 2 estimator(s), 2 repetition(s), 4 runs, 0 failed>"


def test_compare_a_file_equals_the_cli_route(tmp_path, registry):
    path = tmp_path / "s.toml"
    path.write_text('[scenario]\nname = "file"\nrepetitions = 2\n[[sources]]\nname = "still"\n'
                    '[[estimators]]\nname = "frozen"\n')
    result = fusionlab.compare(path, registry=registry)
    scenario = fusionlab.load_scenario(path, registry=registry)
    direct = list(run_scenario(scenario, registry=registry))
    assert [(o.trial, o.estimator, o.metrics) for o in result.outcomes] == [
        (o.trial, o.estimator, o.metrics) for o in direct]
    assert result.scenario.path == str(path)


def test_to_pandas_is_the_tidy_rows(registry):
    pd = pytest.importorskip("pandas")
    result = fusionlab.compare({**DOC, "sweeps": [{"target": "estimators.frozen", "param": "gain",
                                                   "values": [0.1, 0.9]}]}, registry=registry)
    df = result.to_pandas()
    rows = result.rows()
    assert isinstance(df, pd.DataFrame) and len(df) == len(rows) > 0
    assert list(df.columns) == ["source", "estimator", "trial", "repetition", "seed", "gain", "target", "metric",
                                "value", "unit"]
    assert df["value"].tolist() == [r["value"] for r in rows]
    assert sorted(df["gain"].dropna().unique()) == [0.1, 0.9]


def test_to_pandas_without_pandas_names_the_extra(registry, monkeypatch):
    result = fusionlab.compare(DOC, registry=registry)
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    with pytest.raises(MissingDependencyError, match="needs pandas") as exc:
        result.to_pandas()
    assert 'fusionlab[pandas]' in exc.value.hint


def test_the_notebook_repr_holds_the_tables(registry):
    html = fusionlab.compare(DOC, registry=registry)._repr_html_()
    assert html.count("<table>") >= 1 and "api — still" in html and "rms_inclination" in html


@pytest.mark.parametrize(("overrides", "error", "text"), [
    ({"repetitons": 2}, ParameterError, "did you mean 'repetitions'"),
    ({"workers_": 2}, ParameterError, "no override 'workers_'"),
    ({"repetitions": 0}, ScenarioError, "scenario.repetitions: must be at least 1"),
    ({"baseline": "nope"}, ScenarioError, "no estimator is labelled 'nope'"),
    ({"data": "/somewhere"}, ScenarioError, "no source of this scenario reads files"),
])
def test_a_wrong_override_is_an_error_before_anything_runs(registry, overrides, error, text):
    with pytest.raises(error) as exc:
        fusionlab.compare(DOC, registry=registry, **overrides)
    assert text in str(exc.value)


def test_a_wrong_kind_of_scenario_is_an_error(registry):
    with pytest.raises(ParameterError, match="got int"):
        fusionlab.compare(42, registry=registry)
    with pytest.raises(ScenarioError, match="file not found"):
        fusionlab.compare("scenarios/no_such_file.toml", registry=registry)


def test_an_estimator_failing_everywhere_warns(registry):
    doc = {**DOC, "estimators": [{"name": "frozen"}, {"name": "exploding"}]}
    with pytest.warns(FusionlabWarning, match="failed in every run: exploding"):
        result = fusionlab.compare(doc, registry=registry)
    assert result.failed_everywhere() == ["exploding"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fusionlab.compare(DOC, registry=registry)  # no warning when everything ran


def test_an_empty_result_is_never_silently_empty(registry):
    scenario = parse_scenario(DOC, registry=registry)
    plan = plan_scenario(scenario, registry)
    empty = ScenarioResult(scenario, plan)
    assert "0 of 6 runs" in repr(empty)
    with pytest.raises(FusionlabError, match="holds no runs"):
        empty.to_pandas()
    # handing it run_scenario()'s generator keeps every outcome, however often it is read
    full = ScenarioResult(scenario, plan, run_scenario(scenario, registry=registry, plan=plan))
    assert len(full.rows()) == len(full.rows()) > 0
    assert len(full.outcomes) == 6


def test_all_and_the_lazy_table_agree():
    assert set(fusionlab.__all__) == {"__version__", *fusionlab._API}
