"""Scenario files are validated before anything runs, with messages naming file, key and fix."""

from __future__ import annotations

import pytest

from fusionlab.errors import ScenarioError
from fusionlab.registry import build_registry
from fusionlab.scenario import load_scenario, parse_scenario

from .fakes import FakePlugin


@pytest.fixture(scope="module")
def registry():
    return build_registry(autoload=False, extra_plugins=[("fake", FakePlugin())])


def doc(**over):
    d = {
        "scenario": {"name": "t", "repetitions": 2, "seed": 7},
        "sources": [{"name": "still", "label": "s"}],
        "estimators": [{"name": "frozen", "label": "A", "params": {"gain": 0.2}}, {"name": "frozen", "label": "B"}],
    }
    d.update(over)
    return d


def error_of(data, registry) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, file="x.toml", registry=registry)
    return info.value


def test_valid_document_loads_with_typed_params(registry):
    sc = parse_scenario(doc(), file="x.toml", registry=registry)
    assert [e.label for e in sc.estimators] == ["A", "B"]
    assert sc.estimators[0].params == {"gain": 0.2}
    assert sc.baseline == "A"
    assert sc.repetitions == 2 and sc.seed == 7


def test_unknown_estimator_names_key_and_suggests(registry):
    e = error_of(doc(estimators=[{"name": "frozn"}]), registry)
    assert e.where == "x.toml: estimators[0].name"
    assert "frozen" in (e.hint or "")


def test_misspelt_parameter_suggests_closest(registry):
    e = error_of(doc(estimators=[{"name": "frozen", "params": {"gian": 0.1}}]), registry)
    assert e.where == "x.toml: estimators[0].params.gian"
    assert "'gain'" in (e.hint or "")


def test_wrong_type_names_expected_type(registry):
    e = error_of(doc(estimators=[{"name": "frozen", "params": {"gain": "high"}}]), registry)
    assert e.where == "x.toml: estimators[0].params.gain"
    assert "a number" in e.message and "str" in e.message


def test_literal_and_tuple_types(registry):
    e = error_of(doc(estimators=[{"name": "frozen", "params": {"mode": "c"}}]), registry)
    assert "one of 'a', 'b'" in e.message
    e = error_of(doc(estimators=[{"name": "frozen", "params": {"axes": [1.0, 2.0]}}]), registry)
    assert "array of 3" in e.message
    sc = parse_scenario(doc(estimators=[{"name": "frozen", "params": {"axes": [1, 2, 3]}}]), registry=registry)
    assert sc.estimators[0].params["axes"] == (1.0, 2.0, 3.0)


def test_out_of_range_is_reported_by_the_component(registry):
    e = error_of(doc(estimators=[{"name": "frozen", "params": {"gain": 3.0}}]), registry)
    assert e.where == "x.toml: estimators[0].params" and "gain must be in [0, 1]" in e.message


def test_unknown_top_level_and_nested_keys(registry):
    e = error_of({**doc(), "estimator": []}, registry)
    assert e.where == "x.toml: estimator" and "'estimators'" in (e.hint or "")
    e = error_of(doc(scenario={"repetitons": 3}), registry)
    assert e.where == "x.toml: scenario.repetitons" and "repetitions" in (e.hint or "")


def test_duplicate_labels_and_missing_sections(registry):
    e = error_of(doc(estimators=[{"name": "frozen"}, {"name": "frozen"}]), registry)
    assert "already used" in e.message
    d = doc()
    del d["estimators"]
    assert error_of(d, registry).where == "x.toml: estimators"


def test_sweep_expands_labels_and_checks_values(registry):
    sc = parse_scenario(doc(sweeps=[{"target": "estimators.A", "param": "gain", "values": [0.1, 0.9]}]),
                        registry=registry)
    assert [e.label for e in sc.estimators] == ["A [gain=0.1]", "A [gain=0.9]", "B"]
    assert [e.params["gain"] for e in sc.estimators[:2]] == [0.1, 0.9]
    e = error_of(doc(sweeps=[{"target": "estimators.A", "param": "gain", "values": [0.1, "x"]}]), registry)
    assert e.where == "x.toml: sweeps[0].values[1]"
    e = error_of(doc(sweeps=[{"target": "estimators.Z", "param": "gain", "values": [0.1]}]), registry)
    assert e.where == "x.toml: sweeps[0].target"


def test_bad_baseline_and_initial_orientation(registry):
    e = error_of(doc(scenario={"baseline": "C"}), registry)
    assert e.where == "x.toml: scenario.baseline"
    e = error_of(doc(scenario={"initial_orientation": "statc"}), registry)
    assert "'static'" in (e.hint or "")


def test_file_errors_name_the_file(tmp_path, registry):
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "missing.toml", registry=registry)
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario\nname = 1\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad, registry=registry)
    assert str(bad) in str(info.value) and "TOML" in info.value.message


def test_body_model_sweep_runs_every_estimator_once_per_variant():
    data = {
        "scenario": {"name": "t"},
        "sources": [{"name": "synthetic-arm", "label": "s"}],
        "estimators": [{"name": "strapdown"}, {"name": "zhou-hu-kf", "label": "kf"}],
        "body_model": {"name": "upper-limb", "params": {"upper_arm_length": 0.31}},
        "sweeps": [{"target": "body_model", "param": "limit_displacement", "values": [False, True]}],
    }
    sc = parse_scenario(data, file="x.toml")
    assert [e.label for e in sc.estimators] == [
        "strapdown [limit_displacement=False]", "strapdown [limit_displacement=True]",
        "kf [limit_displacement=False]", "kf [limit_displacement=True]"]
    variants = [sc.body_model_for(e) for e in sc.estimators]
    assert [v.params["limit_displacement"] for v in variants] == [False, True, False, True]
    # the variant keeps the body model's other parameters
    assert all(v.params["upper_arm_length"] == 0.31 for v in variants)
    assert sc.baseline == "strapdown [limit_displacement=False]"


def test_body_model_sweep_without_a_body_model_is_refused(registry):
    e = error_of(doc(sweeps=[{"target": "body_model", "param": "x", "values": [1]}]), registry)
    assert e.where == "x.toml: sweeps[0].target" and "[body_model]" in e.message


def test_paired_sources_and_baseline_source(registry):
    two = [{"name": "still", "label": "s"}, {"name": "still", "label": "t"}]
    sc = parse_scenario(doc(sources=two, scenario={"name": "t", "paired": "sources", "baseline_source": "t"}),
                        file="x.toml", registry=registry)
    assert sc.paired == "sources" and sc.baseline_source == "t"
    assert parse_scenario(doc(sources=two), file="x.toml", registry=registry).baseline_source == "s"
    e = error_of(doc(scenario={"name": "t", "paired": "speeds"}), registry)
    assert e.where == "x.toml: scenario.paired" and "'sources'" in (e.hint or "")
    e = error_of(doc(sources=two, scenario={"name": "t", "baseline_source": "u"}), registry)
    assert e.where == "x.toml: scenario.baseline_source"
