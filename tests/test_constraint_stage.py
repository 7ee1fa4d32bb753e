"""The constraint stage: joint definitions, [[constraints]] in scenarios, the runner and
the live pipeline (Source → Estimators → Constraints → BodyModel)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from fusionlab.cli.main import main
from fusionlab.constraints.heading import HingeHeading
from fusionlab.constraints.stage import constrain_sensors, sensor_joints, sensor_segments
from fusionlab.errors import FusionlabWarning, InputDataError, ParameterError, ScenarioError
from fusionlab.estimators.strapdown import Strapdown
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.joints import Joint, parse_joints
from fusionlab.kinematics.upper_limb import UpperLimb
from fusionlab.live import LivePipeline
from fusionlab.registry import build_registry
from fusionlab.runner import compare, estimate_sensors
from fusionlab.scenario import parse_scenario
from fusionlab.sources.synthetic.source import SyntheticArmSource
from fusionlab.stream import SensorReading, StreamSample, StreamStatus

from .fakes import FakeConstraints, FakePlugin, HingeReference

#: The simulated hinge elbow's axis in the default mounts' sensor frames: the upper-arm
#: sensor's z points laterally (−y of the segment), the forearm sensor is aligned with
#: the forearm (meta["joint_axes"] of the source, checked below).
HINGE_AXES = [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
SOURCE = {"motion": "joint_exercise", "duration": 24.0, "motion_params": {"pronation_deg": 0.0}}


@pytest.fixture(scope="module")
def registry():
    return build_registry(autoload=False, extra_plugins=[("fake", FakePlugin()),
                                                         ("fake-constraints", FakeConstraints())])


@pytest.fixture(scope="module")
def recording():
    return next(iter(SyntheticArmSource(**SOURCE).recordings([5])))


def _doc(**changes):
    doc = {
        "scenario": {"name": "c", "repetitions": 1, "seed": 3},
        "sources": [{"name": "synthetic-arm", "label": "arm", "params": SOURCE}],
        "estimators": [{"name": "strapdown", "label": "sd"}, {"name": "frozen", "label": "fr"}],
        "constraints": [{"name": "hinge-reference"}],
        "body_model": {"name": "upper-limb", "params": {"joints": {"elbow": {"type": "hinge", "axes": HINGE_AXES}}}},
    }
    doc.update(changes)
    return doc


# -- joint definitions -------------------------------------------------------------------


def test_the_simulated_hinge_axes_are_the_declared_ones(recording):
    assert np.allclose(recording.meta["joint_axes"]["elbow"]["hinge"], HINGE_AXES, atol=1e-12)
    assert np.allclose(recording.meta["joint_axes"]["elbow"]["2dof"], [[0, 0, -1], [1, 0, 0]], atol=1e-12)


def test_joints_are_validated_with_their_key_path():
    segments = {"shoulder": ("trunk", "upper_arm"), "elbow": ("upper_arm", "forearm")}
    joints = parse_joints({"elbow": {"type": "2dof", "axes": [[0, 0, -2], [1, 0, 0]]},
                           "shoulder": {"type": "spherical"}}, segments)
    assert [j.name for j in joints] == ["shoulder", "elbow"]  # proximal first
    assert joints[1].axes == ((0.0, 0.0, -1.0), (1.0, 0.0, 0.0))  # normalised
    assert parse_joints({"elbow": {"type": "hinge", "axes": "estimate"}}, segments)[0].axes is None
    for table, message in [
        ({"elbo": {"type": "hinge"}}, r"joints\.elbo: the body model has no joint 'elbo'.*did you mean 'elbow'"),
        ({"elbow": {"type": "hing"}}, r"joints\.elbow\.type must be one of.*did you mean 'hinge'"),
        ({"elbow": {"type": "hinge", "axis": [1, 0, 0]}}, r"joints\.elbow: unknown key 'axis'.*did you mean 'axes'"),
        ({"elbow": {"type": "hinge", "axes": [[0, 0, 0], [1, 0, 0]]}}, r"first \(parent sensor\) axis is the zero"),
        ({"elbow": {"type": "hinge", "axes": [1, 0, 0]}}, r"joints\.elbow\.axes must be two axes"),
        ({"elbow": {"type": "spherical", "axes": HINGE_AXES}}, r"joints\.elbow\.axes does not apply to a spherical"),
        ({"elbow": {"type": "hinge", "angle_deg": 80}}, r"angle_deg does not apply to a hinge"),
        ({"elbow": {"type": "2dof", "angle_deg": 120}}, r"angle_deg must be a number of degrees in \(0, 90\]"),
        ({"elbow": {"axes": HINGE_AXES}}, r"joints\.elbow needs a type"),
    ]:
        with pytest.raises(ParameterError, match=message):
            parse_joints(table, segments)


def test_upper_limb_declares_its_joints_and_needs_a_trunk_for_the_shoulder():
    model = UpperLimb(trunk=True, joints={"shoulder": {"type": "spherical"}, "elbow": {"type": "hinge"}})
    assert [(j.name, j.parent, j.child) for j in model.joint_definitions()] == [
        ("shoulder", "trunk", "upper_arm"), ("elbow", "upper_arm", "forearm")]
    assert UpperLimb().joint_definitions() == ()
    with pytest.raises(ParameterError, match="set trunk = true"):
        UpperLimb(joints={"shoulder": {"type": "spherical"}})


def test_joints_map_to_the_sensors_on_their_segments(recording):
    joints = (Joint("elbow", "hinge", "upper_arm", "forearm"),)
    assert sensor_segments(recording) == {"upper_arm": "upper_arm", "forearm": "forearm"}
    [j] = sensor_joints(joints, {"ua": "upper_arm", "fa": "forearm"})
    assert (j.parent, j.child) == ("ua", "fa")
    assert sensor_joints(joints, {"ua": "upper_arm"}) == ()  # no sensor on the forearm
    with pytest.raises(InputDataError, match="both on segment 'forearm'"):
        sensor_joints(joints, {"a": "forearm", "b": "forearm"})


# -- scenarios -----------------------------------------------------------------------------


def test_every_estimator_is_kept_alone_and_with_each_chain(registry):
    doc = _doc(constraints=[{"name": "hinge-reference", "label": "h"},
                            {"name": "hinge-reference", "label": "slow", "params": {"tau": 9.0}, "estimators": ["sd"]},
                            {"name": "hinge-reference", "after": "h", "params": {"tau": 1.0}}])
    sc = parse_scenario(doc, registry=registry)
    assert [e.label for e in sc.estimators] == ["sd", "sd + h", "sd + slow", "sd + h + hinge-reference",
                                                "fr", "fr + h", "fr + h + hinge-reference"]
    chain = next(e for e in sc.estimators if e.label == "fr + h + hinge-reference").constraints
    assert [(c.kind, c.label, dict(c.params)) for c in chain] == [
        ("constraint", "h", {}), ("constraint", "h + hinge-reference", {"tau": 1.0})]
    assert [c.label for c in sc.constraints] == ["h", "slow", "h + hinge-reference"]
    assert sc.baseline == "sd"


@pytest.mark.parametrize(("changes", "message"), [
    ({"body_model": None}, r"constraints: joint constraints need a \[body_model\]"),
    ({"constraints": [{"name": "hinge-refrence"}]}, r"constraints\[0\]\.name: unknown constraint.*hinge-reference"),
    ({"constraints": [{"name": "hinge-reference", "params": {"tua": 1.0}}]},
     r"constraints\[0\]\.params\.tua: hinge-reference has no parameter 'tua'.*did you mean 'tau'"),
    ({"constraints": [{"name": "hinge-reference", "after": "x"}]},
     r"constraints\[0\]\.after: no earlier \[\[constraints\]\] entry is labelled 'x'"),
    ({"constraints": [{"name": "hinge-reference", "estimators": ["kf"]}]},
     r"constraints\[0\]\.estimators\[0\]: no estimator is labelled 'kf'"),
    ({"constraints": [{"name": "hinge-reference", "for": ["sd"]}]}, r"constraints\[0\]\.for: unknown key 'for'"),
    ({"constraints": [{"name": "hinge-reference"}, {"name": "hinge-reference"}]},
     r"constraints\[1\]\.label: label 'hinge-reference' is already used"),
    ({"body_model": {"name": "upper-limb", "params": {"joints": {"elbow": {"type": "2dof"}}}}},
     (r"constraints\[0\]\.name: hinge-reference acts on hinge joints, and the body model declares none of them "
      r"\(joints: elbow \(2dof\)\)")),
    ({"body_model": {"name": "upper-limb", "params": {"joints": {"elbow": {"type": "hinj"}}}}},
     r"body_model\.params: joints\.elbow\.type must be one of"),
])
def test_bad_constraint_entries_name_the_key(registry, changes, message):
    doc = _doc(**changes)
    doc = {k: v for k, v in doc.items() if v is not None}
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(doc, file="s.toml", registry=registry)


# -- the runner ----------------------------------------------------------------------------


def test_the_runner_applies_the_chain_between_estimator_and_body_model(registry):
    result = compare(_doc(estimators=[{"name": "zhou-hu-kf", "label": "kf"}]), registry=registry)
    assert [o.estimator for o in result.outcomes] == ["kf", "kf + hinge-reference"]
    assert all(o.ok for o in result.outcomes), [o.error for o in result.outcomes]
    value = {(o.estimator, m.target, m.metric): m.value for o in result.outcomes for m in o.metrics}
    # the 6D filter's headings drift apart on the two segments; the hinge brings them together
    alone = value[("kf", "elbow", "rms_relative_heading")]
    fixed = value[("kf + hinge-reference", "elbow", "rms_relative_heading")]
    assert fixed < 0.6 * alone, (alone, fixed)  # 0.82° and 0.42° measured
    assert value[("kf + hinge-reference", "upper_arm", "rms_heading")] == value[("kf", "upper_arm", "rms_heading")]
    assert ("kf + hinge-reference", "elbow", "joint_axis_error") not in value  # nothing was estimated


def test_constrain_sensors_matches_the_method_run_directly(recording):
    body = UpperLimb(joints={"elbow": {"type": "hinge", "axes": HINGE_AXES}})
    q = estimate_sensors(Strapdown(), recording, "static")
    out, [(label, result)] = constrain_sensors([("h", HingeReference())], recording, q, body)
    joints = sensor_joints(body.joint_definitions(), sensor_segments(recording))
    direct = HingeReference().apply(recording.sensors, q, rate=recording.rate, joints=joints)
    assert label == "h" and np.array_equal(out["forearm"], direct.orientations["forearm"])
    assert np.array_equal(out["upper_arm"], q["upper_arm"])  # the parent passes through
    assert result.series["elbow.heading_offset"].shape == (len(recording.time),)


def test_a_method_with_no_usable_joint_fails_its_runs_with_the_reason(registry, recording):
    body = UpperLimb(trunk=True, joints={"shoulder": {"type": "hinge"}})  # no trunk sensor
    q = estimate_sensors(Strapdown(), recording, "static")
    with pytest.raises(InputDataError, match=r"h: acts on hinge joints, and none is usable; the body model "
                                             r"declares shoulder \(hinge, no sensor on trunk\)"):
        constrain_sensors([("h", HingeReference())], recording, q, body)


# -- the live pipeline -----------------------------------------------------------------------


def _stream(rec):
    status = StreamStatus(rate=rec.rate)
    for k in range(len(rec.time)):
        yield StreamSample(k / rec.rate, k, {n: SensorReading(imu.gyr[k], imu.acc[k], imu.mag[k])
                                             for n, imu in rec.sensors.items()}, status)


def test_live_constraints_equal_the_batch_path(recording):
    body = UpperLimb(joints={"elbow": {"type": "hinge", "axes": HINGE_AXES}})
    pipe = LivePipeline({"sd": Strapdown()}, body, static_seconds=2.0, constraints={"h": [HingeReference()]})
    assert pipe.labels == ("sd", "sd + h")
    frames = [f for f in pipe.run(_stream(recording)) if f.phase == "running"]
    live_q = np.array([f.estimators["sd + h"].orientations["forearm"] for f in frames])
    q = estimate_sensors(Strapdown(), recording, "static")
    batch, _ = constrain_sensors([("h", HingeReference())], recording, q, body)
    assert np.max(np.abs(live_q - batch["forearm"])) < 1e-12
    assert np.max(np.abs(np.array([f.estimators["sd"].orientations["forearm"] for f in frames])
                         - q["forearm"])) < 1e-12
    assert set(frames[-1].estimators["sd + h"].joints) == {"elbow", "wrist"}
    with pytest.raises(ParameterError, match="constraints need a body model"):
        LivePipeline({"sd": Strapdown()}, None, constraints={"h": [HingeReference()]})


# -- the command line ------------------------------------------------------------------------


def test_plugins_and_describe_know_the_constraint_kind(capsys):
    assert main(["describe", "upper-limb", "--kind", "body_model"]) == 0
    out = capsys.readouterr().out
    assert "joints" in out and "(undocumented)" not in out
    assert main(["describe", "upper-limb", "--kind", "constraint"]) == 2
    assert "no constraint is registered as 'upper-limb'" in capsys.readouterr().err


def test_a_live_chain_says_at_the_end_that_its_axes_fit_poorly(recording):
    """The hinge elbow of the joint exercise declared with its axis 20° off: the live
    chain corrects sample by sample like the batch path, and when the stream ends it
    warns, naming the chain, as compare flags the run."""
    tilt = math.radians(20.0)
    wrong = [[0.0, math.sin(tilt), -math.cos(tilt)], HINGE_AXES[1]]
    body = UpperLimb(joints={"elbow": {"type": "hinge", "axes": wrong}})
    pipe = LivePipeline({"kf": ZhouHuKF()}, body, static_seconds=2.0, constraints={"hinge": [HingeHeading()]})
    with pytest.warns(FusionlabWarning) as caught:
        frames = list(pipe.run(_stream(recording)))
    lines = [str(w.message) for w in caught if "fit the motion poorly" in str(w.message)]
    assert len(lines) == 1 and lines[0].startswith("kf + hinge: elbow: the joint's axes fit the motion poorly")
    right = LivePipeline({"kf": ZhouHuKF()}, UpperLimb(joints={"elbow": {"type": "hinge", "axes": HINGE_AXES}}),
                         static_seconds=2.0, constraints={"hinge": [HingeHeading()]})
    with warnings.catch_warnings():
        warnings.simplefilter("error", FusionlabWarning)
        assert len(list(right.run(_stream(recording)))) == len(frames)
