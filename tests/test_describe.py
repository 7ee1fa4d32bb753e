"""``fusionlab describe``: each component's parameters from its docstring, the same
parameters scenario validation accepts."""

from __future__ import annotations

import pytest

from fusionlab.cli.main import main
from fusionlab.registry import get_registry
from fusionlab.scenario import params as P
from fusionlab.scenario import parse_scenario
from fusionlab.scenario.schema import (
    REQUIRED,
    documented_parameters,
    first_sentence,
    parameter_docs,
    plain_text,
    toml_literal,
    unit_of,
)

COMPONENTS = [(c.kind, c.name) for c in get_registry().components()]


@pytest.mark.parametrize(("kind", "name"), COMPONENTS, ids=[f"{k}:{n}" for k, n in COMPONENTS])
def test_documented_parameters_are_the_accepted_parameters(kind, name):
    cls = get_registry().load(kind, name)
    accepted = P.signature_params(cls)
    assert set(documented_parameters(cls)) == set(accepted)
    docs = parameter_docs(cls)
    assert [d.name for d in docs] == list(accepted)
    assert all(d.summary for d in docs), [d.name for d in docs if not d.summary]


@pytest.mark.parametrize(("kind", "name"), COMPONENTS, ids=[f"{k}:{n}" for k, n in COMPONENTS])
def test_every_described_default_passes_validation(kind, name):
    cls = get_registry().load(kind, name)
    hints = P.type_hints(cls)
    for d in parameter_docs(cls):
        if d.required or d.default is None:
            continue
        annotation = hints.get(d.name, P.signature_params(cls)[d.name].annotation)
        assert P.coerce(d.default, annotation) == d.default, d.name


@pytest.mark.parametrize("name", ["zhou-hu-kf", "strapdown", "ahrs-madgwick", "angle-noise"])
def test_a_scenario_setting_every_described_default_loads(name):
    params = {d.name: d.default for d in parameter_docs(get_registry().load("estimator", name))
              if not d.required and d.default is not None}
    doc = {"sources": [{"name": "synthetic-arm", "params": {"duration": 5.0}}],
           "estimators": [{"name": name, "params": params}],
           "body_model": {"name": "upper-limb", "params": {
               d.name: d.default for d in parameter_docs(get_registry().load("body_model", "upper-limb"))
               if d.default is not None}}}
    scenario = parse_scenario(doc)
    assert dict(scenario.estimators[0].params) == params


class _Broken:
    """A component whose docstring forgets a parameter.

    Parameters
    ----------
    rate:
        Sample rate, Hz.
    lengths, width:
        Segment lengths, metres; two names share one entry.
    """

    def __init__(self, rate: float = 25.0, lengths: float = 0.3, width: float = 0.1,
                 gain: float = 1.0) -> None:
        pass


def test_an_undocumented_parameter_is_reported_not_invented():
    assert documented_parameters(_Broken) == {"rate": "Sample rate, Hz.",
                                              "lengths": "Segment lengths, metres; two names share one entry.",
                                              "width": "Segment lengths, metres; two names share one entry."}
    by_name = {d.name: d for d in parameter_docs(_Broken)}
    assert by_name["gain"].summary == "" and by_name["gain"].description == ""
    assert (by_name["rate"].unit, by_name["lengths"].unit, by_name["gain"].unit) == ("Hz", "m", "")


class _Child(_Broken):
    """Only the defaults change; the descriptions are the parent's."""

    def __init__(self, rate: float = 100.0, lengths: float = 0.3, width: float = 0.1,
                 gain: float = 1.0) -> None:
        pass


def test_a_subclass_keeps_its_parents_descriptions():
    assert documented_parameters(_Child)["rate"] == "Sample rate, Hz."
    assert parameter_docs(_Child)[0].default == 100.0


@pytest.mark.parametrize(("name", "text", "unit"), [
    ("gyr_noise", "Gyroscope noise density, rad/s/√Hz (> 0); the prior.", "rad/s/√Hz"),
    ("acc_noise", "Standard deviation of one sample at rest, m/s² (> 0).", "m/s²"),
    ("upper_arm_length", "Simulated lengths, metres; ``None`` = 0.30.", "m"),
    ("period", "Motion period T, s; ``None`` = the motion's default.", "s"),
    ("rate", "Sample rate, Hz (the paper's is 25).", "Hz"),
    ("field_ut", "Earth magnetic field strength, µT.", "µT"),
    ("timeout", "Seconds to wait for each reply of the device.", "s"),
    ("start_pose_error_deg", "Misalignment of the pose, degrees in [0, 180): more.", "deg"),
    ("variance_deg2", "Variance of the noise on each angle.", "deg²"),
    ("c_a", "Linear acceleration model weight (eq. 7), in [0, 1): the weight.", ""),
    # a unit in a later sentence is not this parameter's unit
    ("gain", "Weight of the prediction. The rate is 3 Hz, s.", ""),
])
def test_unit_from_the_first_sentence_or_the_name(name, text, unit):
    assert unit_of(name, text) == unit


def test_first_sentence_and_plain_text():
    assert first_sentence("Rate (e.g. 25 Hz). Default 0.5.") == "Rate (e.g. 25 Hz)."
    assert first_sentence("Gain 0.5 per step, see eq. 7 for it. More.") == "Gain 0.5 per step, see eq. 7 for it."
    assert plain_text("Key of :data:`fusionlab.kinematics.arm.STARTING_POSES`, ``None`` = "
                      ":func:`~fusionlab.analysis.stats.summarize`") == (
        "Key of fusionlab.kinematics.arm.STARTING_POSES, None = summarize")


def test_defaults_are_spelt_as_in_a_scenario_file():
    assert [toml_literal(v) for v in (True, 3, 0.5, "exact", (90.0, 0.0, 0.0), None, REQUIRED)] == [
        "true", "3", "0.5", '"exact"', "[90, 0, 0]", "(unset)", "(required)"]


def test_describe_prints_one_line_per_parameter(capsys):
    assert main(["describe", "strapdown"]) == 0
    out = capsys.readouterr().out
    assert "strapdown (estimator, fusionlab" in out
    line = next(row for row in out.splitlines() if row.strip().startswith("integration"))
    assert '"exact"' in line and "one of 'exact', 'first_order'" in line
    assert "quaternion exponential update" in line


def test_describe_shows_defaults_and_units(capsys):
    assert main(["describe", "zhou-hu-kf"]) == 0
    rows = {r.split()[0]: r for r in capsys.readouterr().out.splitlines() if r.strip()}
    assert "0.00174533" in rows["gyr_noise"] and "rad/s/√Hz" in rows["gyr_noise"]
    assert "9.81" in rows["gravity"] and "m/s²" in rows["gravity"]
    assert "true" in rows["iterate"]
    for d in parameter_docs(get_registry().load("estimator", "zhou-hu-kf")):
        assert d.name in rows


def test_describe_an_unknown_name_exits_2_with_the_closest(capsys):
    assert main(["describe", "strapdwn"]) == 2
    err = capsys.readouterr().err
    assert "no component is registered as 'strapdwn'" in err and "strapdown" in err
    assert "Traceback" not in err


def test_describe_kind_narrows_the_search(capsys):
    assert main(["describe", "replay", "--kind", "estimator"]) == 2
    assert "no estimator is registered as 'replay'" in capsys.readouterr().err
    assert main(["describe", "replay", "--kind", "source"]) == 0
    assert "time_column" in capsys.readouterr().out
