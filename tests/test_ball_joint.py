"""ball-joint-acc: the relative heading across the shoulder from the joint centre's
acceleration (fusionlab.constraints.ball_joint), against the simulator's truth."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis import metrics
from fusionlab.constraints.ball_joint import (
    BallJointAcc,
    bias_update,
    center_force,
    heading_offset,
    initial_covariance,
    measurement_matrix,
    measurement_update,
    propagate,
    rotation,
    up_in_sensor,
)
from fusionlab.constraints.base import SensorJoint
from fusionlab.constraints.joint_center import joint_center_specific_force
from fusionlab.constraints.stage import constrain_sensors
from fusionlab.errors import FusionlabError, ParameterError
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.joints import Joint
from fusionlab.kinematics.upper_limb import UpperLimb
from fusionlab.recording import Recording
from fusionlab.registry import build_registry
from fusionlab.runner import compare, estimate_sensors
from fusionlab.sources.synthetic.source import SyntheticArmSource
from fusionlab.stream import SensorReading
from fusionlab.testing import parametrize_constraint_checks

#: The shoulder centre in the default trunk and upper-arm sensors' frames (meta["joint_centers"]).
SHOULDER_CENTERS = [[-0.15, -0.17, -0.08], [-0.15, 0.0, -0.045]]


@parametrize_constraint_checks({
    "ball-joint-acc": BallJointAcc,
    # centres from the first 10 s (the checks judge the heading after 15 s)
    "ball-joint-acc, estimated centres": lambda: BallJointAcc(estimate_centers=True, center_window=10.0),
})
def test_conformance(constraint_factory, check):
    check(constraint_factory)


@cache
def trial(seed: int, trunk_deg: float = 12.0, trunk_period: float = 4.0, sensor_model: str = "mtx",
          motion: str = "joint_exercise") -> Recording:
    """60 s, trunk, upper arm and forearm; a trunk leaning 12° every 4 s carries the shoulder
    (its centre's horizontal acceleration ≈ 0.26 m/s² RMS)."""
    source = SyntheticArmSource(motion=motion, duration=60.0, sensor_model=sensor_model, trunk_motion_deg=trunk_deg,
                                trunk_period=trunk_period, trunk_sensor=True)
    return next(iter(source.recordings([seed])))


@cache
def kf(seed: int, **kw) -> dict[str, np.ndarray]:
    """Each sensor's zhou-hu-kf orientations (6D: the headings drift apart)."""
    return estimate_sensors(ZhouHuKF(), trial(seed, **kw), "static")


def shoulder(rec: Recording, centers=SHOULDER_CENTERS) -> tuple[SensorJoint, ...]:
    return (SensorJoint(Joint("shoulder", "spherical", "trunk", "upper_arm", centers=centers), "trunk", "upper_arm"),)


def arm_joints(rec: Recording, declared: bool) -> tuple[SensorJoint, ...]:
    centers = rec.meta["joint_centers"]
    joints = (Joint("shoulder", "spherical", "trunk", "upper_arm", centers=centers["shoulder"] if declared else None),
              Joint("elbow", "2dof", "upper_arm", "forearm", axes=rec.meta["joint_axes"]["elbow"]["2dof"],
                    centers=centers["elbow"] if declared else None))
    return tuple(SensorJoint(j, j.parent, j.child) for j in joints)


def relative_rms_deg(rec: Recording, q: dict[str, np.ndarray], first: int = 0) -> float:
    truth = rec.truth.sensor_orientations
    e = metrics.relative_heading_error(q["trunk"], truth["trunk"], q["upper_arm"], truth["upper_arm"])
    return math.degrees(float(np.sqrt(np.mean(e[first:] ** 2))))


# -- the headline: the shoulder's relative heading without a magnetometer ---------------


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_relative_heading_across_the_shoulder_within_3_deg_over_60_s(seed):
    # MTx-like sensors (turn-on gyro bias σ 0.5 °/s): the 6D filter's trunk and upper-arm
    # headings drift apart (2.5, 4.7, 4.4° RMS); the shoulder centre's acceleration brings
    # them within 3° RMS over the whole minute (measured 0.6, 1.5, 1.9°)
    rec = trial(seed)
    q = kf(seed)
    before = relative_rms_deg(rec, q)
    result = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=shoulder(rec))
    assert result.ok, result.failures
    after = relative_rms_deg(rec, result.orientations)
    assert after <= 3.0 and after < 0.5 * before, f"{before:.1f}° -> {after:.2f}°"
    assert result.diagnostics["shoulder.unobservable_fraction"] < 0.1
    assert np.array_equal(result.orientations["trunk"], q["trunk"])  # the parent is not touched


def test_unobservable_when_the_joint_centre_does_not_accelerate():
    # the trunk is still, so the shoulder centre does not move: the relative heading has no
    # reference and the method says so (instead of handing on a drifting estimate)
    rec = trial(1, trunk_deg=0.0)
    q = kf(1, trunk_deg=0.0)
    result = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=shoulder(rec))
    assert result.diagnostics["shoulder.unobservable_fraction"] > 0.5
    assert result.diagnostics["shoulder.horizontal_acc_rms"] < 0.1  # 0.083 m/s² measured: Γ's errors
    (failure,) = result.failures
    assert failure.startswith("shoulder: relative heading unobservable for ")
    assert "horizontal acceleration was 0.0" in failure
    # the 1σ series says where: it grows beyond the limit while nothing moves the centre
    std = result.series["shoulder.heading_std"]
    assert std.shape == (len(rec.sensors["trunk"]),) and np.mean(std > 10.0) > 0.5
    # and the same recording with a moving trunk is observable throughout
    moving = BallJointAcc().apply(trial(1).sensors, kf(1), rate=25.0, joints=shoulder(rec))
    assert moving.ok and moving.series["shoulder.heading_std"][-1] < 10.0


def test_a_run_whose_shoulder_is_unobservable_fails_with_the_reason():
    rec = trial(1, trunk_deg=0.0)
    body = UpperLimb(trunk=True, joints={"shoulder": {"type": "spherical", "centers": SHOULDER_CENTERS}})
    with pytest.raises(FusionlabError, match="shoulder: shoulder: relative heading unobservable"):
        constrain_sensors([("shoulder", BallJointAcc())], rec, kf(1, trunk_deg=0.0), body)


def test_estimated_centres_and_the_upper_arm_length():
    # no centre declared: both joints' centres from the first 20 s, the upper arm's length
    # from them; the heading is corrected from then on
    rec = trial(2)
    q = kf(2)
    result = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=arm_joints(rec, declared=False))
    assert result.ok, result.failures
    assert set(result.joint_centers) == {"shoulder", "elbow"}
    for joint, (limit_parent, limit_child) in {"shoulder": (0.05, 0.035), "elbow": (0.035, 0.015)}.items():
        true_a, true_b = (np.asarray(c) for c in rec.meta["joint_centers"][joint])
        est_a, est_b = result.joint_centers[joint]
        assert np.linalg.norm(est_a - true_a) < limit_parent and np.linalg.norm(est_b - true_b) < limit_child
    assert result.segment_lengths["upper_arm"] == pytest.approx(0.30, abs=0.015)
    window = round(20.0 * rec.rate)
    assert np.array_equal(result.orientations["upper_arm"][:window - 1], q["upper_arm"][:window - 1])
    assert relative_rms_deg(rec, result.orientations, first=window) <= 3.0
    assert result.diagnostics["shoulder.center_rms_residual"] < 0.1


def test_a_centre_fit_the_motion_does_not_support_fails_the_run():
    # the arm raised and lowered in one plane, trunk still: the shoulder turns about one axis
    rec = trial(1, trunk_deg=0.0, motion="elevation")
    q = kf(1, trunk_deg=0.0, motion="elevation")
    result = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=shoulder(rec, centers=None))
    assert any(f.startswith("shoulder: joint centre not estimated from the first 20 s:") and "not determined" in f
               for f in result.failures), result.failures
    short = BallJointAcc(center_window=90.0).apply(rec.sensors, q, rate=rec.rate, joints=shoulder(rec, centers=None))
    assert any("the centre window 90 s" in f for f in short.failures), short.failures


def test_the_body_model_takes_the_estimated_upper_arm_length():
    rec = trial(2)
    body = UpperLimb(trunk=True, joints={"shoulder": {"type": "spherical"},
                                         "elbow": {"type": "2dof", "axes": [[0, 0, -1], [1, 0, 0]]}})
    _, [(_, result)] = constrain_sensors([("shoulder", BallJointAcc())], rec, kf(2), body)
    assert body.segment_lengths_["upper_arm"] == result.segment_lengths["upper_arm"] != 0.30


# -- the steps ---------------------------------------------------------------------------


def test_propagation_follows_the_true_relative_orientation():
    # error-free interval-mean gyroscopes: the relative orientation stays exact to round-off
    rec = trial(1, sensor_model="ideal")
    truth = rec.truth.sensor_orientations
    q_r = quat.multiply(quat.conjugate(truth["trunk"][0]), truth["upper_arm"][0])
    p = initial_covariance(np.array([0.0, 0.0, 1.0]), 0.1, 0.5, 0.01)
    zero = np.zeros(3)
    worst = 0.0
    for k in range(1, len(rec.sensors["trunk"])):
        q_r, p = propagate(q_r, p, rec.sensors["trunk"].gyr[k], rec.sensors["upper_arm"].gyr[k], zero, zero, 0.04,
                           np.zeros(9))
        true_r = quat.multiply(quat.conjugate(truth["trunk"][k]), truth["upper_arm"][k])
        worst = max(worst, float(quat.angle_between(q_r, true_r)))
    assert worst < 1e-9


def test_the_measurement_matrix_is_the_derivative_of_the_residual():
    # the residual e = f_a − R̂ f_b when the truth is R = Exp(η) R̂ (f_a = Exp(η) R̂ f_b):
    # H = ∂e/∂η, by central differences, while the joint centre accelerates horizontally
    # well above the noise (ρ = 1 to 1e-9)
    rng = np.random.default_rng(3)
    q_r = quat.normalize(rng.normal(size=4))
    f_b = np.array([0.8, -2.5, 9.7])
    v = quat.to_matrix(q_r) @ f_b
    up = np.array([0.0, 0.6, 0.8])

    def residual(eta):
        return rotation(eta) @ v - v

    h = 1e-6
    numeric = np.column_stack([(residual(h * e) - residual(-h * e)) / (2 * h) for e in np.eye(3)])
    assert np.allclose(measurement_matrix(v, up, 1e-12), numeric, atol=1e-6)
    # at twice the noise power the heading column is shrunk by sqrt(1/2), the others are kept
    acc_var = 0.5 * (v @ v - (v @ up) ** 2)
    shrunk = measurement_matrix(v, up, acc_var)
    assert np.allclose(shrunk @ up, math.sqrt(0.5) * (numeric @ up), atol=1e-6)
    side = np.cross(up, [1.0, 0.0, 0.0])
    assert np.allclose(shrunk @ side, numeric @ side, atol=1e-6)


def test_a_vertical_joint_centre_force_does_not_move_the_heading():
    # no horizontal acceleration (v along the vertical): the heading column is zero, the
    # relative heading and its variance stay as they were
    up = np.array([0.0, 0.0, 1.0])
    p = initial_covariance(up, math.radians(5), math.radians(30), 0.01)
    q_r = quat.from_rotvec([0.0, 0.0, 0.4])
    f_b = quat.rotate(quat.conjugate(q_r), np.array([0.03, -0.02, 9.81]))   # 3.6 cm/s²: noise level
    f_a = np.array([0.0, 0.01, 9.81])
    q_new, _, _, p_new = measurement_update(q_r, np.zeros(3), np.zeros(3), p, f_a, f_b, up, 0.1 ** 2)
    turn = quat.multiply(q_new, quat.conjugate(q_r))
    assert abs(2 * math.atan2(turn[3], turn[0])) < 1e-9
    assert up @ p_new[:3, :3] @ up == pytest.approx(up @ p[:3, :3] @ up, rel=1e-9)


def test_the_heading_offset_is_the_turn_about_the_vertical():
    rng = np.random.default_rng(5)
    q_a, q_r = quat.normalize(rng.normal(size=(2, 4)))
    q_b = quat.multiply(quat.from_rotvec([0.0, 0.0, -0.7]), quat.multiply(q_a, q_r))
    assert heading_offset(q_a, q_b, q_r) == pytest.approx(0.7, abs=1e-12)
    assert np.allclose(up_in_sensor(q_a), quat.rotate(quat.conjugate(q_a), [0.0, 0.0, 1.0]), atol=1e-14)
    w, wd, c, acc = rng.normal(size=(4, 3))
    assert np.allclose(center_force(acc, w, wd, c), joint_center_specific_force(acc, w, wd, c), atol=1e-14)


# -- parameters and the pipeline -----------------------------------------------------------


def test_parameters_are_checked():
    for kwargs, message in [({"acc_noise": 0.0}, "acc_noise must be a finite number > 0"),
                            ({"max_unobservable_fraction": 1.5}, r"max_unobservable_fraction must be in \[0, 1\]"),
                            ({"initial_heading_std_deg": 0}, "initial_heading_std_deg must be in"),
                            ({"estimate_centers": "yes"}, "estimate_centers must be true or false"),
                            ({"smoothing_window": -1}, "smoothing_window must be a finite number > 0")]:
        with pytest.raises(ParameterError, match=message):
            BallJointAcc(**kwargs)
    assert BallJointAcc().joint_types == ("spherical",)


def test_a_scenario_with_ball_joint_acc_corrects_the_shoulder():
    registry = build_registry(autoload=False)
    assert "ball-joint-acc" in registry.names("constraint")
    doc = {
        "scenario": {"name": "shoulder", "repetitions": 3, "seed": 4, "initial_orientation": "static"},
        "sources": [{"name": "synthetic-arm", "label": "arm",
                     "params": {"motion": "joint_exercise", "duration": 60.0, "trunk_motion_deg": 12.0,
                                "trunk_period": 4.0, "trunk_sensor": True}}],
        "estimators": [{"name": "zhou-hu-kf", "label": "kf"}],
        "constraints": [{"name": "ball-joint-acc", "label": "shoulder"}],
        "body_model": {"name": "upper-limb", "params": {"trunk": True, "joints": {
            "shoulder": {"type": "spherical", "centers": SHOULDER_CENTERS}}}},
    }
    result = compare(doc, registry=registry)
    assert all(o.ok for o in result.outcomes), [o.error for o in result.outcomes]
    rms: dict[tuple[str, str], list[float]] = {}
    for o in result.outcomes:
        for m in o.metrics:
            if m.metric == "rms_relative_heading":
                rms.setdefault((o.estimator, m.target), []).append(m.value)
    alone, corrected = np.mean(rms[("kf", "shoulder")]), np.mean(rms[("kf + shoulder", "shoulder")])
    assert corrected < 2.0 and corrected < 0.75 * alone, rms  # 1.61° and 2.52° measured


# -- the still start measures the gyroscope biases --------------------------------------


def test_a_still_sample_pulls_the_biases_to_the_gyroscopes_readings():
    rng = np.random.default_rng(7)
    p = initial_covariance(np.array([0.0, 0.0, 1.0]), 0.1, 0.5, math.radians(0.5))
    true_a, true_b = np.radians([0.4, -0.3, 0.6]), np.radians([-0.5, 0.2, 0.1])
    q_r, b_a, b_b = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.zeros(3)
    sigma = math.radians(0.1) * 5.0  # one sample of 0.1 °/s/√Hz at 25 Hz
    for _ in range(25):
        q_r, b_a, b_b, p = bias_update(q_r, b_a, b_b, p, true_a + sigma * rng.normal(size=3),
                                       true_b + sigma * rng.normal(size=3), sigma ** 2)
    # 25 samples: the mean's 1σ is 0.1 °/s per axis, against 0.5 °/s before
    assert np.degrees(np.abs(b_a - true_a)).max() < 0.3 and np.degrees(np.abs(b_b - true_b)).max() < 0.3
    assert np.degrees(np.sqrt(np.diag(p)[3:])).max() < 0.12
    assert np.array_equal(q_r, [1.0, 0.0, 0.0, 0.0])  # no correlation yet: the rotation is not moved


def _bias_deg_s(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split()[:3]])


@pytest.mark.parametrize("threshold", [3.0, 0.0])
def test_the_biases_are_learnt_in_the_still_start(threshold):
    # the synthetic arm starts with 2 s of stillness, where each gyroscope reads its bias
    # and noise; with the still update the filter's biases are that mean, without it
    # they stay near zero (the MTx turn-on bias has σ 0.5 °/s)
    rec, q = trial(2), kf(2)
    method = BallJointAcc(still_threshold_deg_s=threshold)
    method.reset(rec.rate, shoulder(rec), tuple(q))
    n = round(2.0 * rec.rate)
    for k in range(n):
        method.update(_readings(rec, k), {s: v[k] for s, v in q.items()})
    got = method.result().diagnostics
    for side, sensor in (("parent", "trunk"), ("child", "upper_arm")):
        still_mean = np.degrees(rec.sensors[sensor].gyr[:n].mean(axis=0))
        error = np.abs(_bias_deg_s(got[f"shoulder.gyr_bias_{side}"]) - still_mean).max()
        if threshold:
            assert error < 0.15, (sensor, still_mean)
        else:
            assert error > 0.3, (sensor, still_mean)


def _readings(rec: Recording, k: int) -> dict[str, SensorReading]:
    return {s: SensorReading(d.gyr[k], d.acc[k], None) for s, d in rec.sensors.items()}


# -- what is handed on: the relative orientation, or its heading alone ----------------------


def _relative_total_deg(rec: Recording, q: dict[str, np.ndarray]) -> float:
    truth = rec.truth.sensor_orientations
    est = quat.multiply(quat.conjugate(q["trunk"]), q["upper_arm"])
    ref = quat.multiply(quat.conjugate(truth["trunk"]), truth["upper_arm"])
    return math.degrees(float(np.sqrt(np.mean(metrics.total_angle_error(est, ref) ** 2))))


def test_the_relative_orientation_handed_on_beats_the_heading_alone():
    # the 6D filter's inclination errors of the two sensors add up across the joint; the
    # joint filter has the relative inclination from gravity in both frames (seed 1:
    # 2.9° alone, 1.6° the heading handed on, 0.6° the relative orientation, measured)
    rec, q = trial(1), kf(1)
    full = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=shoulder(rec)).orientations
    heading = BallJointAcc(relative_inclination=False).apply(rec.sensors, q, rate=rec.rate,
                                                             joints=shoulder(rec)).orientations
    alone, by_heading, by_full = (_relative_total_deg(rec, x) for x in (q, heading, full))
    assert by_full < 0.6 * by_heading and by_heading < 0.7 * alone, (alone, by_heading, by_full)
    # the heading alone keeps the estimator's inclination; the relative orientation does not
    truth = rec.truth.sensor_orientations["upper_arm"]
    incl = metrics.inclination_error
    assert np.max(np.abs(incl(heading["upper_arm"], truth) - incl(q["upper_arm"], truth))) < 1e-9
    assert np.max(np.abs(incl(full["upper_arm"], truth) - incl(q["upper_arm"], truth))) > math.radians(0.5)
    # both hand on the same relative heading
    e_full = metrics.relative_heading_error(full["trunk"], rec.truth.sensor_orientations["trunk"],
                                            full["upper_arm"], truth)
    e_heading = metrics.relative_heading_error(heading["trunk"], rec.truth.sensor_orientations["trunk"],
                                               heading["upper_arm"], truth)
    assert np.degrees(np.sqrt(np.mean((e_full - e_heading) ** 2))) < 0.2


def test_an_unobservable_relative_heading_is_held_not_corrected():
    # a still trunk: the shoulder's relative heading has nothing to go by, so where its 1σ
    # is above max_heading_std_deg the child keeps the estimators' relative heading
    rec, q = trial(1, trunk_deg=0.0), kf(1, trunk_deg=0.0)
    truth = rec.truth.sensor_orientations
    for relative_inclination in (False, True):
        result = BallJointAcc(relative_inclination=relative_inclination).apply(rec.sensors, q, rate=rec.rate,
                                                                                joints=shoulder(rec))
        held = result.series["shoulder.heading_std"] > 10.0
        assert held[:50].all() and held.mean() > 0.5  # the still start, and most of the run
        assert np.all(result.series["shoulder.heading_offset"][held] == 0.0)
        out = result.orientations
        change = (metrics.relative_heading_error(out["trunk"], truth["trunk"], out["upper_arm"], truth["upper_arm"])
                  - metrics.relative_heading_error(q["trunk"], truth["trunk"], q["upper_arm"], truth["upper_arm"]))
        # exactly the estimators' with the heading alone; with the relative tilt handed
        # on, the twist about the vertical moves a little with the tilt
        assert np.degrees(np.max(np.abs(change[held]))) < (0.05 if relative_inclination else 1e-9)
        if not relative_inclination:
            assert np.allclose(out["upper_arm"][held], q["upper_arm"][held], rtol=0.0, atol=1e-12)
