"""Heading correction across a hinge (Laidig et al. 2017) and a 2-DoF joint (Laidig et
al. 2019): the conformance kit, the issue's target on the simulated three-segment arm,
the stillness hold, and where the methods refuse (a wrong axis, a joint that is not of
their type, an axis that the motion never makes identifiable)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis.metrics import relative_heading_error
from fusionlab.constraints.base import SensorJoint
from fusionlab.constraints.heading import (
    HingeHeading,
    TwoDofHeading,
    dot_coefficients,
    euler_row,
    filter_update,
    heading_change,
    solve_offset,
)
from fusionlab.constraints.stage import constrain_sensors
from fusionlab.errors import FusionlabWarning, InputDataError, ParameterError
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.upper_limb import UpperLimb
from fusionlab.live import LivePipeline
from fusionlab.recording import ImuData
from fusionlab.runner import compare, estimate_sensors
from fusionlab.scenario import parse_scenario
from fusionlab.sources.synthetic.source import SyntheticArmSource
from fusionlab.stream import SensorReading, StreamSample, StreamStatus
from fusionlab.testing import parametrize_constraint_checks
from fusionlab.testing.chain_signals import chain_signal
from fusionlab.testing.constraint_checks import offset_inputs

FACTORIES = {
    "hinge-heading": HingeHeading,
    "2dof-heading": TwoDofHeading,
    "hinge-heading(estimated gyro axis)": lambda: HingeHeading(estimate_axes=True),
    "hinge-heading(estimated acc axis)": lambda: HingeHeading(estimate_axes=True, axis_method="acc"),
    "2dof-heading(unknown start)": lambda: TwoDofHeading(initial_offset_deg=None),
}


@parametrize_constraint_checks(FACTORIES)
def test_conformance(constraint_factory, check):
    check(constraint_factory)


def _rms_relative_deg(s, out, after: float = 15.0) -> float:
    k = int(after * s.rate)
    e = relative_heading_error(out["upper_arm"][k:], s.truth["upper_arm"][k:], out["forearm"][k:],
                               s.truth["forearm"][k:])
    return float(np.degrees(np.sqrt(np.mean(e * e))))


def _with_axes(joint: SensorJoint, axes, type_=None) -> SensorJoint:
    return replace(joint, joint=replace(joint.joint, axes=axes, type=type_ or joint.type))


# -- the pieces ------------------------------------------------------------------------


def test_dot_coefficients_expand_the_dot_product_with_a_turned_vector():
    rng = np.random.default_rng(3)
    p, v = rng.normal(size=3), rng.normal(size=3)
    a, b, c = dot_coefficients(p, v)
    for delta in (-2.0, 0.3, 1.7):
        turned = quat.rotate(quat.from_rotvec([0.0, 0.0, delta]), v)
        assert p @ turned == pytest.approx(a * math.cos(delta) + b * math.sin(delta) + c, abs=1e-12)


def test_solve_offset_finds_the_global_minimum_and_the_one_near_a_prediction():
    # rows of the x, y components of v_a − Rz(δ) v_b for a horizontal axis turned by 40°
    v_b = np.array([1.0, 0.0, 0.0])
    v_a = quat.rotate(quat.from_rotvec([0.0, 0.0, math.radians(40.0)]), v_b)
    rows = np.array([[-v_b[0], v_b[1], v_a[0]], [-v_b[1], -v_b[0], v_a[1]]])
    delta, cost, curvature = solve_offset(rows.T @ rows)
    assert math.degrees(delta) == pytest.approx(40.0, abs=1e-6)
    assert cost == pytest.approx(0.0, abs=1e-12) and curvature > 0
    # the Euler constraint of two horizontal axes at 90°: minima at 40° and −140°, and
    # the prediction picks the side
    j2 = np.array([math.cos(math.radians(50.0)), math.sin(math.radians(50.0)), 0.0])
    row = euler_row(np.array([1.0, 0.0, 0.0]), j2, 0.0)
    m = np.outer(row, row)
    near = [math.degrees(solve_offset(m, around=math.radians(a))[0]) for a in (20.0, -160.0)]
    assert near == pytest.approx([40.0, -140.0], abs=1e-4)


def test_the_offset_filter_converges_without_overshoot_on_a_step():
    delta, drift = 0.0, 0.0
    path = []
    for _ in range(30):
        delta, drift = filter_update(delta, drift, 1.0, 0.0, 1.0, 1.0, 1.5, math.radians(10.0))
        path.append(delta)
    assert path[-1] == pytest.approx(1.0, abs=1e-3)
    # critically damped: the clipped drift allows some overshoot, never more than 10 %
    assert max(path) < 1.1


def test_heading_change_is_the_turn_about_the_vertical():
    q0 = quat.from_rotvec([0.3, -0.2, 0.0])
    q = quat.multiply(quat.from_rotvec([0.0, 0.0, 0.5]), q0)
    assert heading_change(q, q0) == pytest.approx(0.5, abs=1e-12)


# -- the issue's target: the simulated three-segment arm, 60 s, MTx-like 6D sensors -------


ARM = {"motion": "drink", "duration": 62.0, "rate": 25.0, "sensor_model": "mtx", "trunk_motion_deg": 10.0,
       "trunk_period": 6.0, "trunk_sensor": True}
ELBOW_2DOF = {"type": "2dof", "axes": [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]}


def _arm_doc(source=ARM, elbow=ELBOW_2DOF, constraint="2dof-heading", repetitions=2):
    return {
        "scenario": {"name": "jc", "repetitions": repetitions, "seed": 4242, "initial_orientation": "static"},
        "sources": [{"name": "synthetic-arm", "label": "arm", "params": source}],
        "estimators": [{"name": "zhou-hu-kf", "label": "kf"}],
        "constraints": [{"name": constraint}],
        "body_model": {"name": "upper-limb", "params": {"trunk": True, "joints": {"elbow": elbow}}},
        "metrics": {"include": ["rms_relative_heading", "joint_axis_error"]},
    }


def _values(result, estimator, target, metric):
    values = [m.value for o in result.outcomes if o.estimator == estimator for m in o.metrics
              if m.target == target and m.metric == metric]
    assert values, (estimator, target, metric, [o.error for o in result.outcomes])
    return values


@pytest.fixture(scope="module")
def arm_results():
    return compare(parse_scenario(_arm_doc()))


def test_the_elbow_correction_brings_the_relative_heading_within_2_degrees(arm_results):
    assert all(o.ok for o in arm_results.outcomes), [o.error for o in arm_results.outcomes]
    corrected = _values(arm_results, "kf + 2dof-heading", "elbow", "rms_relative_heading")
    alone = _values(arm_results, "kf", "elbow", "rms_relative_heading")
    assert len(corrected) == 2 and max(corrected) <= 2.0, corrected
    # the 6D filter alone is off by 5.0° and 0.7° (measured; 1.1° and 0.5° corrected)
    assert all(c < a for c, a in zip(corrected, alone, strict=True)), (alone, corrected)
    assert sum(alone) > 2.0 * sum(corrected), (alone, corrected)


def test_a_hinge_elbow_with_its_axis_estimated_online():
    """The hinge joint exercise: the axis estimated from the gyroscopes while the
    correction runs, reported as joint_axis_error, within 2° of the truth."""
    source = {"motion": "joint_exercise", "duration": 62.0, "rate": 25.0, "sensor_model": "mtx",
              "motion_params": {"pronation_deg": 0.0}, "trunk_sensor": True}
    result = compare(parse_scenario(_arm_doc(source, {"type": "hinge", "axes": "estimate"}, "hinge-heading", 1)))
    assert all(o.ok for o in result.outcomes), [o.error for o in result.outcomes]
    [axis_error] = _values(result, "kf + hinge-heading", "elbow", "joint_axis_error")
    assert axis_error < 2.0
    [corrected] = _values(result, "kf + hinge-heading", "elbow", "rms_relative_heading")
    [alone] = _values(result, "kf", "elbow", "rms_relative_heading")
    # uncorrected until the axis is found (10 s at the earliest): 1.75° against 4.70° measured
    assert corrected < 2.0 and corrected < 0.5 * alone, (corrected, alone)


def test_an_axis_never_identified_fails_the_run_with_the_reason():
    source = {"motion": "flexion_extension", "duration": 20.0, "rate": 25.0, "sensor_model": "mtx"}
    doc = _arm_doc(source, {"type": "hinge", "axes": "estimate"}, "hinge-heading", 1)
    doc["body_model"]["params"]["trunk"] = False
    with pytest.warns(FusionlabWarning, match="failed in every run: kf \\+ hinge-heading"):
        result = compare(parse_scenario(doc))
    failed = [o for o in result.outcomes if o.estimator == "kf + hinge-heading"]
    assert failed and not failed[0].ok
    assert "elbow: the joint axis was not identified: the motion does not make the axis identifiable" \
        in failed[0].error
    assert [o.ok for o in result.outcomes if o.estimator == "kf"] == [True]  # the filter alone is kept


# -- the stillness hold, and the refusals ---------------------------------------------------


def _still_tail(s, seconds: float, child_drift_deg_s: float):
    """The chain signal followed by ``seconds`` of a still arm, during which the child's
    input heading drifts at ``child_drift_deg_s``; returns (imu, inputs, truth, n_moving)."""
    method = TwoDofHeading()
    q_in = offset_inputs(s, method)
    n0, n1 = s.n_samples, int(seconds * s.rate)
    imu, inputs, truth = {}, {}, {}
    for name, data in s.imu.items():
        imu[name] = ImuData(time=np.arange(n0 + n1) / s.rate, gyr=np.vstack([data.gyr, np.zeros((n1, 3))]),
                            acc=np.vstack([data.acc, np.repeat(data.acc[-1:], n1, axis=0)]))
        truth[name] = np.vstack([s.truth[name], np.repeat(s.truth[name][-1:], n1, axis=0)])
        still = np.repeat(q_in[name][-1:], n1, axis=0)
        if name == "forearm":
            turn = quat.from_rotvec(np.radians(child_drift_deg_s) * (np.arange(1, n1 + 1) / s.rate)[:, None]
                                    * np.array([0.0, 0.0, 1.0]))
            still = quat.multiply(turn, still)
        inputs[name] = np.vstack([q_in[name], still])
    return imu, inputs, truth, n0


def test_a_still_arm_holds_the_relative_heading():
    s = chain_signal("2dof")
    imu, inputs, truth, n0 = _still_tail(s, 20.0, child_drift_deg_s=2.0)
    r = TwoDofHeading().apply(imu, inputs, rate=s.rate, joints=s.joints)
    holding = r.series["elbow.holding"]
    start = n0 + int(3.0 * s.rate)  # still_time
    assert not holding[:n0].any() and holding[start + 1:].all()
    e = relative_heading_error(r.orientations["upper_arm"], truth["upper_arm"], r.orientations["forearm"],
                               truth["forearm"])
    held = np.degrees(e[start + 1:])
    # the relative heading found when the hold began is kept (3.5° off: the 2°/s drift of
    # the first 3 s, which the windows follow with a lag); without the hold the input's
    # drift would add 34° by the end
    assert np.ptp(held) < 1e-6 and np.max(np.abs(held)) < 5.0
    # the hold stops the filter: the offset applied follows the input's drift exactly
    offset = np.degrees(r.series["elbow.heading_offset"][start + 1:])
    assert np.allclose(np.diff(offset), -2.0 / s.rate, atol=1e-6)


def _hinge_with_axis_off(degrees: float):
    """``hinge-heading`` on the hinge test signal with its declared axis, and with the
    parent-side axis turned ``degrees`` about the sensor's x: (right, wrong) results."""
    s = chain_signal("hinge")
    j = s.joints[0]
    off = quat.rotate(quat.from_rotvec([math.radians(degrees), 0.0, 0.0]), np.asarray(j.axes[0]))
    right = HingeHeading().apply(s.imu, offset_inputs(s, HingeHeading()), rate=s.rate, joints=s.joints)
    wrong = HingeHeading().apply(s.imu, offset_inputs(s, HingeHeading()), rate=s.rate,
                                 joints=(_with_axes(j, (tuple(off), j.axes[1])),))
    return right, wrong


def test_windows_of_a_wrong_axis_are_rejected():
    """An axis 30° off makes the residual exceed max_residual: most windows are ignored,
    so the correction does not follow a wrong constraint."""
    right, wrong = _hinge_with_axis_off(30.0)
    assert right.diagnostics["elbow.windows_used"] == right.diagnostics["elbow.windows_rated"]
    assert wrong.diagnostics["elbow.windows_used"] < 0.3 * wrong.diagnostics["elbow.windows_rated"]
    assert np.median(wrong.series["elbow.residual"]) > HingeHeading().max_residual


def test_an_axis_a_little_off_passes_every_window_and_is_warned_about():
    """An axis 10° off keeps every window's residual under max_residual, so the
    correction follows it; the median residual of the windows gives it away."""
    right, wrong = _hinge_with_axis_off(10.0)
    method = HingeHeading()
    assert right.warnings == () and right.diagnostics["elbow.median_residual"] < 0.1 * method.poor_fit_residual
    assert wrong.diagnostics["elbow.windows_used"] == wrong.diagnostics["elbow.windows_rated"]
    assert method.poor_fit_residual < wrong.diagnostics["elbow.median_residual"] < method.max_residual
    [warning] = wrong.warnings
    assert warning == ("elbow: the joint's axes fit the motion poorly: median window residual 0.026, above "
                       "poor_fit_residual 0.02; check the joint's axes and type")


def test_a_wrong_axis_flags_the_run_and_the_table_says_why():
    """Through compare: the flexion axis declared 20° off on the joint exercise (a
    training motion) is followed; the run is scored, flagged on the forearm and the
    joint positions, and the note gives the reason. The filter alone is not flagged."""
    tilted = [[0.0, math.sin(math.radians(20.0)), -math.cos(math.radians(20.0))], [1.0, 0.0, 0.0]]
    source = {**ARM, "motion": "joint_exercise"}
    doc = _arm_doc(source, {"type": "2dof", "axes": tilted}, repetitions=1)
    doc["metrics"]["include"] += ["rms_inclination"]
    result = compare(parse_scenario(doc))
    by_label = {o.estimator: o for o in result.outcomes}
    assert by_label["kf"].flags == ()
    corrected = by_label["kf + 2dof-heading"]
    assert corrected.ok
    [flag] = corrected.flags
    assert flag.startswith("forearm: 2dof-heading: elbow: the joint's axes fit the motion poorly")
    [table] = result.tables()
    column = table.columns.index("kf + 2dof-heading")
    cells = {(row[0], row[1]): row[3][column] for row in table.rows}
    assert cells[("forearm", "rms_inclination")].endswith(" †1")
    assert "†" not in cells[("upper_arm", "rms_inclination")]
    assert any("kf + 2dof-heading: 1 of 1 runs are flagged and are in the mean" in n and "elbow: the joint's axes"
               in n for n in table.notes)


def test_a_2dof_elbow_treated_as_a_hinge_is_rejected_window_by_window():
    s = chain_signal("2dof")
    j = s.joints[0]
    hinge = _with_axes(j, (j.axes[0], j.axes[0]), "hinge")
    r = HingeHeading().apply(s.imu, offset_inputs(s, TwoDofHeading()), rate=s.rate, joints=(hinge,))
    assert r.diagnostics["elbow.windows_used"] < 0.3 * r.diagnostics["elbow.windows_rated"]


def test_a_joint_without_axes_is_refused_by_the_2dof_method():
    s = chain_signal("2dof")
    with pytest.raises(InputDataError, match=r"joint elbow \(2dof, upper_arm–forearm\) has no axes"):
        TwoDofHeading().apply(s.imu, dict(s.truth), rate=s.rate, joints=(_with_axes(s.joints[0], None),))


@pytest.mark.parametrize(("cls", "params", "message"), [
    (HingeHeading, {"window": 0.0}, "window"),
    (HingeHeading, {"min_rating": 1.5}, "min_rating"),
    (HingeHeading, {"axis_method": "mag"}, "axis_method must be one of 'gyro', 'acc'"),
    (HingeHeading, {"initial_offset_deg": 200.0}, "initial_offset_deg"),
    (TwoDofHeading, {"constraints": "all"}, "constraints must be 'both', 'euler' or 'gyro'"),
    (TwoDofHeading, {"gyro_weight": -1.0}, "gyro_weight"),
])
def test_bad_parameters_are_named(cls, params, message):
    with pytest.raises(ParameterError, match=message):
        cls(**params)


# -- the live pipeline -----------------------------------------------------------------------


def test_live_hinge_heading_with_an_estimated_axis_equals_the_batch_path():
    """Online, sample by sample, the axis found and the heading corrected exactly as in
    batch (the runner's path)."""
    rec = next(iter(SyntheticArmSource(motion="joint_exercise", duration=24.0, sensor_model="mtx",
                                       motion_params={"pronation_deg": 0.0}).recordings([11])))
    body = UpperLimb(joints={"elbow": {"type": "hinge", "axes": "estimate"}})
    status = StreamStatus(rate=rec.rate)
    stream = (StreamSample(k / rec.rate, k, {n: SensorReading(imu.gyr[k], imu.acc[k], imu.mag[k])
                                             for n, imu in rec.sensors.items()}, status)
              for k in range(len(rec.time)))
    pipe = LivePipeline({"kf": ZhouHuKF()}, body, static_seconds=2.0, constraints={"h": [HingeHeading()]})
    frames = [f for f in pipe.run(stream) if f.phase == "running"]
    live_q = np.array([f.estimators["kf + h"].orientations["forearm"] for f in frames])
    q = estimate_sensors(ZhouHuKF(), rec, "static")
    batch, [(_, result)] = constrain_sensors([("h", HingeHeading())], rec, q, body)
    assert "elbow" in result.joint_axes  # found within the 24 s
    assert np.max(np.abs(live_q - batch["forearm"])) < 1e-9
