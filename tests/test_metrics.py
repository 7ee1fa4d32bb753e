"""Orientation and position error metrics against constructed errors of known size."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis import metrics
from fusionlab.errors import InputDataError
from fusionlab.kinematics.arm import STARTING_POSES, forward_kinematics
from fusionlab.kinematics.base import Pose
from fusionlab.recording import GroundTruth

DEG = math.pi / 180.0
EX, EY, EZ = np.eye(3)


def _random_orientations(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return quat.normalize(rng.normal(size=(n, 4)))


def _offset(axis: np.ndarray, angle: float, q: np.ndarray) -> np.ndarray:
    """World-frame offset: ``Rot(axis, angle) ⊗ q``."""
    return quat.multiply(quat.from_rotvec(angle * axis), q)


# -- BROAD errors ----------------------------------------------------------------------


def test_pure_heading_offset():
    q_ref = _random_orientations(200)
    q_est = _offset(EZ, 5 * DEG, q_ref)
    np.testing.assert_allclose(metrics.heading_error(q_est, q_ref), 5 * DEG, atol=1e-9)
    np.testing.assert_allclose(metrics.inclination_error(q_est, q_ref), 0.0, atol=1e-7)
    np.testing.assert_allclose(metrics.total_angle_error(q_est, q_ref), 5 * DEG, atol=1e-9)
    assert metrics.rms_heading_error(q_est, q_ref) == pytest.approx(5 * DEG, abs=1e-9)


@pytest.mark.parametrize("axis", [EX, EY, (EX + EY) / math.sqrt(2)])
def test_pure_tilt(axis):
    q_ref = _random_orientations(200, seed=1)
    q_est = _offset(axis, 3 * DEG, q_ref)
    np.testing.assert_allclose(metrics.inclination_error(q_est, q_ref), 3 * DEG, atol=1e-9)
    np.testing.assert_allclose(metrics.heading_error(q_est, q_ref), 0.0, atol=1e-9)
    assert metrics.rms_total_angle_error(q_est, q_ref) == pytest.approx(3 * DEG, abs=1e-9)


def test_inclination_ignores_a_constant_heading_offset():
    q_ref = _random_orientations(200, seed=2)
    tilted = _offset(EX, 4 * DEG, q_ref)
    both = _offset(EZ, 40 * DEG, tilted)
    np.testing.assert_allclose(
        metrics.inclination_error(both, q_ref), metrics.inclination_error(tilted, q_ref), atol=1e-9
    )
    np.testing.assert_allclose(metrics.inclination_error(both, q_ref), 4 * DEG, atol=1e-9)
    # but the total error sees it
    assert np.all(metrics.total_angle_error(both, q_ref) > 39 * DEG)


def test_errors_are_sign_invariant():
    q_ref = _random_orientations(50, seed=3)
    q_est = _offset(EY, 7 * DEG, q_ref)
    for f in (metrics.total_angle_error, metrics.heading_error, metrics.inclination_error):
        np.testing.assert_allclose(f(-q_est, q_ref), f(q_est, q_ref), atol=1e-12)


# -- Euler errors ----------------------------------------------------------------------


def _smooth_euler(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 4.0, n)[:, None]
    amp = np.array([1.0, 0.6, 2.0])  # pitch stays well inside ±90°
    return amp * np.sin(2 * np.pi * rng.uniform(0.2, 0.5, size=3) * t + rng.uniform(0, 6, size=3))


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_euler_error_of_a_known_offset_about_each_axis(axis):
    ang = _smooth_euler(300)
    delta = np.zeros(3)
    delta[axis] = 2.5 * DEG
    q_ref = quat.from_euler_zyx(ang)
    q_est = quat.from_euler_zyx(ang + delta)
    err = metrics.euler_angle_errors(q_est, q_ref)
    np.testing.assert_allclose(err, np.tile(delta, (300, 1)), atol=1e-9)
    rms = metrics.rms_euler_angle_errors(q_est, q_ref)
    np.testing.assert_allclose(rms, np.abs(delta), atol=1e-9)


def test_yaw_crossing_180_is_not_a_360_error():
    yaw = np.linspace(170, 190, 101) * DEG  # crosses +180°, wraps to -170° in to_euler_zyx
    zeros = np.zeros_like(yaw)
    q_ref = quat.from_euler_zyx(np.stack([zeros, zeros, yaw], axis=1))
    q_est = quat.from_euler_zyx(np.stack([zeros, zeros, yaw + 3 * DEG], axis=1))
    err = metrics.euler_angle_errors(q_est, q_ref)
    np.testing.assert_allclose(err[:, 2], 3 * DEG, atol=1e-9)
    np.testing.assert_allclose(err[:, :2], 0.0, atol=1e-9)
    # the unwrapped truth is continuous past 180°
    truth_yaw = metrics.euler_angles(q_ref)[:, 2]
    assert np.max(np.abs(np.diff(truth_yaw))) < 1 * DEG
    assert truth_yaw[-1] == pytest.approx(190 * DEG, abs=1e-9)


def test_wrap_angle_range():
    a = np.array([-np.pi, np.pi, 3 * np.pi, -3 * np.pi + 0.1, 0.5, 2 * np.pi])
    w = metrics.wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(w[[0, 1, 2]], np.pi)


def test_starting_pose_reference_avoids_the_gimbal_lock_of_the_hanging_arm():
    ua0 = STARTING_POSES["paper"]["upper_arm"]
    n = 100
    # the hanging upper arm swings a little about world y, estimate has a 1° roll error
    swing = np.linspace(-5, 5, n) * DEG
    q_ref = quat.multiply(quat.from_rotvec(swing[:, None] * EY), ua0)
    q_est = _offset(EX, 1 * DEG, q_ref)
    rel = metrics.rms_euler_angle_errors(q_est, q_ref, ua0)
    # relative to the starting pose: about 1° about x only (small cross terms from the swing)
    assert rel[0] == pytest.approx(1 * DEG, rel=0.02)
    assert rel[1] < 0.05 * DEG and rel[2] < 0.1 * DEG
    # absolute ZYX angles of the same arm sit at pitch ≈ 90°, where roll and yaw blow up
    absolute = metrics.rms_euler_angle_errors(q_est, q_ref)
    assert max(absolute[0], absolute[2]) > 10 * DEG


# -- positions -------------------------------------------------------------------------


def _path(n: int = 500, rate: float = 50.0):
    t = np.arange(n) / rate
    p = np.stack([0.1 * np.cos(t), 0.1 * np.sin(1.3 * t), -0.3 + 0.05 * np.sin(0.7 * t)], axis=1)
    return t, p


def test_rms_of_a_constant_offset():
    _, p = _path()
    assert metrics.rms_position_error(p + [0.02, 0.0, 0.0], p) == pytest.approx(0.02, rel=1e-12)
    assert metrics.rms_position_error(p + [0.012, -0.016, 0.0], p) == pytest.approx(0.02, rel=1e-12)
    per_axis = metrics.rms_position_error_per_axis(p + [0.012, -0.016, 0.0], p)
    np.testing.assert_allclose(per_axis, [0.012, 0.016, 0.0], atol=1e-15)


def test_drift_of_a_linearly_growing_error():
    t, p = _path()
    direction = np.array([1.0, 2.0, -2.0]) / 3.0
    p_est = p + 0.01 * t[:, None] * direction
    assert metrics.position_drift(t, p_est, p) == pytest.approx(0.01, rel=1e-9)
    assert metrics.slope(t, 3.0 - 0.5 * t) == pytest.approx(-0.5, rel=1e-12)
    assert math.isnan(metrics.slope(t[:1], t[:1]))


def test_angle_drift():
    t = np.arange(250) / 25.0
    q_ref = _random_orientations(250, seed=4)
    q_est = quat.multiply(quat.from_rotvec(0.02 * t[:, None] * EX), q_ref)
    assert metrics.angle_drift(t, q_est, q_ref) == pytest.approx(0.02, rel=1e-6)


def test_correlation():
    _, p = _path()
    np.testing.assert_allclose(metrics.pearson_per_axis(p, p), 1.0, atol=1e-12)
    assert metrics.mean_correlation(p, p) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(metrics.pearson_per_axis(-p + 3.0, p), -1.0, atol=1e-12)
    # against numpy's corrcoef on a noisy estimate
    rng = np.random.default_rng(5)
    p_est = p + rng.normal(scale=0.02, size=p.shape)
    r = metrics.pearson_per_axis(p_est, p)
    for i in range(3):
        assert r[i] == pytest.approx(np.corrcoef(p_est[:, i], p[:, i])[0, 1], rel=1e-10)
    assert metrics.mean_correlation(p_est, p) == pytest.approx(r.mean(), rel=1e-12)


def test_correlation_of_a_constant_axis_is_nan_and_left_out_of_the_mean():
    _, p = _path()
    flat = p.copy()
    flat[:, 1] = 0.25
    r = metrics.pearson_per_axis(p, flat)
    assert math.isnan(r[1])
    assert r[0] == pytest.approx(1.0) and r[2] == pytest.approx(1.0)
    assert metrics.mean_correlation(p, flat) == pytest.approx(1.0)
    assert math.isnan(metrics.mean_correlation(p[:1], p[:1]))


def test_masks_select_samples():
    t, p = _path()
    p_est = p.copy()
    p_est[:100] += 1.0  # a huge error only in the first 100 samples
    mask = np.arange(len(t)) >= 100
    assert metrics.rms_position_error(p_est, p, mask) == pytest.approx(0.0, abs=1e-15)
    assert metrics.rms_position_error(p_est, p) > 0.5
    assert math.isnan(metrics.rms_position_error(p_est, p, np.zeros(len(t), dtype=bool)))
    with pytest.raises(InputDataError):
        metrics.rms_position_error(p_est, p, mask[:-1])
    q = _random_orientations(len(t))
    q_bad = q.copy()
    q_bad[:100] = _offset(EZ, 1.0, q[:100])
    assert metrics.rms_heading_error(q_bad, q, mask) == pytest.approx(0.0, abs=1e-7)
    np.testing.assert_allclose(metrics.rms_euler_angle_errors(q_bad, q, mask=mask), 0.0, atol=1e-7)


def test_shape_errors():
    with pytest.raises(InputDataError, match="shape"):
        metrics.total_angle_error(np.zeros((3, 3)), np.zeros((3, 4)))
    with pytest.raises(InputDataError, match="sample counts"):
        metrics.position_error(np.zeros((3, 3)), np.zeros((4, 3)))


# -- evaluate_arm ----------------------------------------------------------------------


def _arm_case(n: int = 300, rate: float = 25.0):
    t = np.arange(n) / rate
    pose0 = STARTING_POSES["paper"]
    q = {}
    for i, s in enumerate(("upper_arm", "forearm")):
        rv = np.stack(
            [0.5 * np.sin(t + i), 0.3 * np.sin(0.5 * t), 0.4 * np.sin(0.8 * t + 1)], axis=1
        )
        q[s] = quat.multiply(quat.from_rotvec(rv), pose0[s])
    elbow, wrist = forward_kinematics(q["upper_arm"], q["forearm"], 0.3, 0.25)
    return t, q, {"elbow": elbow, "wrist": wrist}


SEGMENT_METRICS = {
    "rms_angle_x": "deg",
    "rms_angle_y": "deg",
    "rms_angle_z": "deg",
    "rms_inclination": "deg",
    "rms_heading": "deg",
    "rms_total": "deg",
    "drift_angle": "deg/s",
}
JOINT_METRICS = {
    "rms_position": "m",
    "rms_position_x": "m",
    "rms_position_y": "m",
    "rms_position_z": "m",
    "drift_position": "m/s",
    "correlation": "1",
    "relative_displacement": "%",
    "relative_displacement_sd": "%",
    "wilcoxon_truth_p": "p",
}
#: Reported for the wrist only (path_correlation only with a designed path in the truth).
WRIST_METRICS = {"wrist_speed": "m/s", "path_correlation": "1"}
#: Properties of the reference and of its alignment (never put through paired tests).
#: Per joint, of the joint constraints: the heading across the joint, the estimated axes.
CONSTRAINT_METRICS = {"rms_relative_heading": "deg", "joint_axis_error": "deg"}

REFERENCE_METRICS = {
    "alignment_world": "deg",
    "alignment_sensor": "deg",
    "alignment_residual": "deg",
    "alignment_excitation": "1",
    "calibration_window": "s",
    "clock_offset": "ms",
    "sync_correlation": "1",
    "cluster_residual": "mm",
}


def test_metric_table_describes_every_metric():
    every = SEGMENT_METRICS | JOINT_METRICS | WRIST_METRICS | CONSTRAINT_METRICS | REFERENCE_METRICS
    assert set(metrics.METRICS) == set(every)
    for name, info in metrics.METRICS.items():
        assert info.unit == every[name]
        assert info.description and "\n" not in info.description
        assert info.compared == (name not in REFERENCE_METRICS and name not in ("wrist_speed", "wilcoxon_truth_p"))


def test_evaluate_arm_names_units_and_values():
    t, q, p = _arm_case()
    truth = GroundTruth(segment_orientations=q, joint_positions=p)
    est_q = {
        "upper_arm": _offset(EZ, 5 * DEG, q["upper_arm"]),  # pure heading offset
        "forearm": q["forearm"],
    }
    est_p = {"elbow": p["elbow"] + [0.0, 0.0, 0.02], "wrist": p["wrist"] + 0.001 * t[:, None] * EX}
    pose = Pose(est_q, est_p)
    out = metrics.evaluate_arm(truth, pose, STARTING_POSES["paper"], t, first=25)
    table = {(m.target, m.metric): m for m in out}
    assert len(table) == len(out) == 2 * 7 + 2 * 9 + 1 + 1  # + the wrist's wrist_speed, the elbow's heading
    for seg in ("upper_arm", "forearm"):
        for name, unit in SEGMENT_METRICS.items():
            assert table[seg, name].unit == unit
    for joint in ("elbow", "wrist"):
        for name, unit in JOINT_METRICS.items():
            assert table[joint, name].unit == unit
    v = {k: m.value for k, m in table.items()}
    assert v["upper_arm", "rms_heading"] == pytest.approx(5.0, abs=1e-6)
    assert v["elbow", "rms_relative_heading"] == pytest.approx(5.0, abs=1e-6)  # the forearm is not turned
    assert v["upper_arm", "rms_total"] == pytest.approx(5.0, abs=1e-6)
    assert v["upper_arm", "rms_inclination"] == pytest.approx(0.0, abs=1e-4)
    assert v["upper_arm", "drift_angle"] == pytest.approx(0.0, abs=1e-6)
    assert v["forearm", "rms_total"] == pytest.approx(0.0, abs=1e-4)
    assert v["elbow", "rms_position"] == pytest.approx(0.02, rel=1e-9)
    assert v["elbow", "rms_position_z"] == pytest.approx(0.02, rel=1e-9)
    assert v["elbow", "rms_position_x"] == pytest.approx(0.0, abs=1e-15)
    assert v["elbow", "drift_position"] == pytest.approx(0.0, abs=1e-12)
    assert v["elbow", "correlation"] == pytest.approx(1.0, abs=1e-12)
    assert v["wrist", "drift_position"] == pytest.approx(0.001, rel=1e-9)


def test_evaluate_arm_respects_first_sample_and_valid():
    t, q, p = _arm_case()
    n = len(t)
    valid = np.ones(n, dtype=bool)
    valid[200:220] = False
    bad_q = {s: v.copy() for s, v in q.items()}
    bad_p = {j: v.copy() for j, v in p.items()}
    for s in bad_q:
        bad_q[s][:25] = _offset(EX, 0.5, q[s][:25])
        bad_q[s][200:220] = _offset(EY, 0.5, q[s][200:220])
    for j in bad_p:
        bad_p[j][:25] += 1.0
        bad_p[j][200:220] -= 1.0
    truth = GroundTruth(segment_orientations=q, joint_positions=p, valid=valid)
    pose = Pose(bad_q, bad_p)
    out = metrics.evaluate_arm(truth, pose, STARTING_POSES["paper"], t, first=25)
    for m in out:
        if m.metric == "correlation":
            assert m.value == pytest.approx(1.0, abs=1e-12)
        elif m.metric == "wilcoxon_truth_p":  # no difference at all on the scored samples
            assert m.value == 1.0
        elif m.metric == "wrist_speed":  # a property of the truth, not an error
            assert m.value > 0.0
        else:
            assert m.value == pytest.approx(0.0, abs=1e-4), m
    # without the mask the corrupted samples count
    out_all = metrics.evaluate_arm(
        GroundTruth(segment_orientations=q, joint_positions=p), Pose(bad_q, bad_p), {}, t
    )
    assert {(m.target, m.metric): m.value for m in out_all}["wrist", "rms_position"] > 0.3


def test_evaluate_arm_skips_missing_targets():
    t, q, p = _arm_case(n=50)
    truth = GroundTruth(
        segment_orientations={"forearm": q["forearm"]}, joint_positions={"wrist": p["wrist"]}
    )
    out = metrics.evaluate_arm(truth, Pose(q, p), STARTING_POSES["paper"], t)
    assert {m.target for m in out} == {"forearm", "wrist"}


def test_evaluate_arm_on_the_body_model_output():
    """The runner's path: calibrate + solve through a mount, then evaluate."""
    from fusionlab.kinematics.upper_limb import UpperLimb

    t, q, p = _arm_case()
    n_still = 25
    for s in q:
        q[s][:n_still] = STARTING_POSES["paper"][s]
    elbow, wrist = forward_kinematics(q["upper_arm"], q["forearm"], 0.3, 0.25)
    truth = GroundTruth(segment_orientations=q, joint_positions={"elbow": elbow, "wrist": wrist})
    mount = quat.from_rotvec([0.3, -0.2, 1.0])
    sensors = {s: quat.multiply(v, mount) for s, v in q.items()}
    # a 2° world-heading error on the forearm sensor, after the still period
    sensors["forearm"][n_still:] = _offset(EZ, 2 * DEG, sensors["forearm"][n_still:])
    model = UpperLimb()
    model.calibrate({s: v[:n_still] for s, v in sensors.items()})
    pose = model.solve(sensors, rate=25.0)
    out = metrics.evaluate_arm(
        truth, pose, reference=model.starting_orientations(), time=t, first=n_still
    )
    v = {(m.target, m.metric): m.value for m in out}
    assert v["upper_arm", "rms_total"] == pytest.approx(0.0, abs=1e-5)
    assert v["elbow", "rms_position"] == pytest.approx(0.0, abs=1e-12)
    assert v["forearm", "rms_heading"] == pytest.approx(2.0, abs=1e-6)
    assert v["forearm", "rms_inclination"] == pytest.approx(0.0, abs=1e-4)
    # the wrist moves on a 0.25 m arc turned by 2° about the elbow: chord 2 sin(1°) 0.25
    dist = 2 * math.sin(1 * DEG) * 0.25
    horizontal = np.linalg.norm(wrist[n_still:, :2] - elbow[n_still:, :2], axis=1)
    expected = np.sqrt(np.mean((2 * math.sin(1 * DEG) * horizontal) ** 2))
    assert v["wrist", "rms_position"] == pytest.approx(expected, rel=1e-9)
    assert 0 < v["wrist", "rms_position"] <= dist
    assert 0.99 < v["wrist", "correlation"] < 1.0


def test_evaluate_orientations():
    n = 200
    t = np.arange(n) / 100.0
    q_a = _random_orientations(n, seed=6)
    q_b = _random_orientations(n, seed=7)
    valid = np.ones(n, dtype=bool)
    valid[150:] = False
    truth = GroundTruth(sensor_orientations={"imu": q_a, "other": q_b}, valid=valid)
    est = _offset(EZ, 4 * DEG, q_a)
    est[150:] = q_b[150:]  # garbage where the truth is not valid
    est[:10] = q_b[:10]  # and before the first evaluated sample
    out = metrics.evaluate_orientations(truth, {"imu": est, "missing": est}, first=10)
    v = {(m.target, m.metric): m for m in out}
    assert set(v) == {("imu", "rms_inclination"), ("imu", "rms_heading"), ("imu", "rms_total")}
    assert v["imu", "rms_heading"].value == pytest.approx(4.0, abs=1e-6)
    assert v["imu", "rms_inclination"].value == pytest.approx(0.0, abs=1e-4)
    assert v["imu", "rms_total"].unit == "deg"
    with_time = metrics.evaluate_orientations(truth, {"imu": est}, first=10, time=t)
    drift = [m for m in with_time if m.metric == "drift_angle"]
    assert len(drift) == 1 and drift[0].unit == "deg/s"
    assert drift[0].value == pytest.approx(0.0, abs=1e-6)


def test_evaluate_arm_rejects_mismatched_lengths():
    t, q, p = _arm_case(n=50)
    truth = GroundTruth(segment_orientations=q, joint_positions=p)
    with pytest.raises(InputDataError):
        metrics.evaluate_arm(truth, Pose(q, p), {}, t[:-1])
