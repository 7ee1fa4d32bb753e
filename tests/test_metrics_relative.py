"""Table I's ΔD/D, the wrist speed, the correlation with a designed path and the
Wilcoxon test against the truth (metrics.evaluate_arm)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from fusionlab.analysis import metrics
from fusionlab.kinematics.arm import STARTING_POSES
from fusionlab.kinematics.base import Pose
from fusionlab.recording import GroundTruth
from fusionlab.sources.synthetic.source import SyntheticArmSource


def test_relative_displacement_by_hand():
    p_ref = np.array([[0.3, 0.0, 0.0], [0.0, 0.4, 0.0], [0.1, 0.2, 0.3]])
    p_est = p_ref + np.array([[0.003, 0.0, 0.0], [0.0, 0.0, 0.002], [0.0, 0.0, 0.0]])
    assert metrics.relative_displacement(p_est, p_ref) == pytest.approx([1.0, 0.5, 0.0])
    # D measured from the shoulder: |(0.3, 0, 0) - (0, 0, 0.4)| = 0.5
    shoulder = np.array([0.0, 0.0, 0.4])
    got = metrics.relative_displacement(p_est[:1], p_ref[:1], shoulder)
    assert got == pytest.approx([100 * 0.003 / 0.5])
    # a joint at the shoulder has no relative displacement
    assert np.isnan(metrics.relative_displacement(p_est[:1], np.zeros((1, 3)))[0])


def _case(n: int = 300, seed: int = 4) -> tuple[np.ndarray, GroundTruth, Pose]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 25.0
    elbow = np.column_stack([0.3 * np.sin(t), np.zeros(n), -0.3 * np.cos(t)])
    wrist = elbow + np.column_stack([0.25 * np.cos(0.5 * t), 0.25 * np.sin(0.5 * t), np.zeros(n)])
    q = {s: np.tile(v, (n, 1)) for s, v in STARTING_POSES["paper"].items()}
    truth = GroundTruth(segment_orientations=q, joint_positions={"elbow": elbow, "wrist": wrist})
    pose = Pose(q, {"elbow": elbow + rng.normal(0, 0.004, (n, 3)), "wrist": wrist + rng.normal(0.001, 0.006, (n, 3))})
    return t, truth, pose


def test_evaluate_arm_relative_displacement_matches_numpy_over_the_scored_samples():
    t, truth, pose = _case()
    valid = np.ones(len(t), dtype=bool)
    valid[100:120] = False
    truth = GroundTruth(dict(truth.sensor_orientations), dict(truth.segment_orientations),
                        dict(truth.joint_positions), valid)
    first = 25
    out = {(m.target, m.metric): m for m in metrics.evaluate_arm(truth, pose, STARTING_POSES["paper"], t, first)}
    keep = valid & (np.arange(len(t)) >= first)
    for joint in ("elbow", "wrist"):
        p, e = truth.joint_positions[joint][keep], pose.joint_positions[joint][keep]
        ratio = 100 * np.sqrt(((e - p) ** 2).sum(axis=1)) / np.sqrt((p**2).sum(axis=1))
        assert out[joint, "relative_displacement"].value == pytest.approx(ratio.mean(), rel=1e-12)
        assert out[joint, "relative_displacement_sd"].value == pytest.approx(ratio.std(ddof=1), rel=1e-12)
        assert out[joint, "relative_displacement"].unit == "%"
        # the Wilcoxon test against the truth: the smallest p of the three axes
        p_axes = [sps.wilcoxon(e[:, i], p[:, i]).pvalue for i in range(3)]
        assert out[joint, "wilcoxon_truth_p"].value == pytest.approx(min(p_axes), rel=1e-9)
    # the wrist's estimate has a +1 mm bias on every axis: clearly "different" over 255 samples
    assert out["wrist", "wilcoxon_truth_p"].value < 0.05
    assert ("elbow", "wrist_speed") not in out and ("wrist", "path_correlation") not in out


def test_wrist_speed_is_the_circle_design_speed():
    period = 4.0
    src = SyntheticArmSource(motion="circle", period=period, duration=12.0, rate=25.0, sensor_model="ideal")
    rec = next(iter(src.recordings([1])))
    truth = rec.truth
    pose = Pose(dict(truth.segment_orientations),
                {j: truth.joint_positions[j] for j in ("elbow", "wrist")})
    # from the end of the 2 s still period and the 1 s ramp on, the wrist is on the path
    first = round((src.static_duration + src.ramp_duration) * rec.rate)
    out = {(m.target, m.metric): m for m in metrics.evaluate_arm(truth, pose, {}, rec.time, first)}
    design = 2 * math.pi * 0.1 / period
    assert out["wrist", "wrist_speed"].value == pytest.approx(design, rel=0.01)
    assert out["wrist", "wrist_speed"].unit == "m/s"


def test_path_correlation_with_the_designed_path():
    n = 250
    t = np.arange(n) / 25.0
    angle = 2 * math.pi * t / 6.0
    path = np.column_stack([0.27 + 0.1 * np.cos(angle), 0.1 * np.sin(angle), np.full(n, -0.3)])
    wrist = path + np.column_stack([0.002 * np.sin(7 * t), 0.001 * np.cos(3 * t), 0.003 * np.sin(t)])
    q = {s: np.tile(v, (n, 1)) for s, v in STARTING_POSES["paper"].items()}
    truth = GroundTruth(segment_orientations=q, joint_positions={"wrist": wrist, metrics.WRIST_PATH: path})

    def value(estimate: np.ndarray) -> float:
        out = metrics.evaluate_arm(truth, Pose(q, {"wrist": estimate}), {}, t)
        return next(m.value for m in out if m.metric == "path_correlation")

    assert value(path) == pytest.approx(1.0, abs=1e-12)
    rng = np.random.default_rng(0)
    noisy = wrist + rng.normal(0, 0.01, (n, 3))
    # the designed path is flat (z constant): only x and y count
    expect = np.mean([np.corrcoef(noisy[:, i], path[:, i])[0, 1] for i in (0, 1)])
    assert value(noisy) == pytest.approx(expect, rel=1e-9)
    # without a designed path there is no path_correlation
    plain = GroundTruth(segment_orientations=q, joint_positions={"wrist": wrist})
    names = {m.metric for m in metrics.evaluate_arm(plain, Pose(q, {"wrist": path}), {}, t)}
    assert "path_correlation" not in names and "wrist_speed" in names


def test_wilcoxon_per_axis_ignores_rounding_residues():
    rng = np.random.default_rng(2)
    p = rng.normal(0, 0.1, (200, 3))
    assert list(metrics.wilcoxon_per_axis(p + 1e-17, p)) == [1.0, 1.0, 1.0]
    shifted = p + np.array([0.0, 0.0, 0.01]) + rng.normal(0, 0.001, (200, 3))
    got = metrics.wilcoxon_per_axis(shifted, p)
    assert got[2] == pytest.approx(sps.wilcoxon(shifted[:, 2], p[:, 2]).pvalue)
    assert got[2] < 1e-10 < got[0]


def test_speed_and_mean_sd():
    t = np.arange(5) * 0.5
    p = np.column_stack([3.0 * t, 4.0 * t, np.zeros(5)])  # 5 m/s along a straight line
    assert metrics.speed(t, p) == pytest.approx(np.full(5, 5.0))
    mask = np.array([False, True, True, True, False])
    assert metrics.mean_sd(np.array([9.0, 1.0, 2.0, np.nan, 9.0]), mask) == pytest.approx((1.5, math.sqrt(0.5)))
