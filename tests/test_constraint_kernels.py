"""The compiled kernel of ball-joint-acc (fusionlab.constraints.ball_joint_kernel)
against its reference, the per-sample filter of fusionlab.constraints.ball_joint."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from fusionlab.constraints import ball_joint
from fusionlab.constraints.ball_joint import BallJointAcc
from fusionlab.estimators import kernels
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.recording import ImuData, Recording
from fusionlab.runner import estimate_sensors
from fusionlab.sources.synthetic.source import SyntheticArmSource

from .test_ball_joint import arm_joints

needs_kernels = pytest.mark.skipif(not kernels.AVAILABLE, reason=f"kernels off: {kernels.REASON}")

TOL = 1e-9


@cache
def trial(rate: float, duration: float = 30.0, trunk_deg: float = 12.0) -> tuple[Recording, dict[str, np.ndarray]]:
    source = SyntheticArmSource(motion="joint_exercise", duration=duration, rate=rate, sensor_model="mtx",
                                trunk_motion_deg=trunk_deg, trunk_period=4.0, trunk_sensor=True)
    rec = next(iter(source.recordings([3])))
    return rec, estimate_sensors(ZhouHuKF(), rec, "static")


def reference(monkeypatch, method: BallJointAcc, rec: Recording, q: dict[str, np.ndarray], declared: bool):
    with monkeypatch.context() as m:
        m.setattr(kernels, "AVAILABLE", False)
        return method.apply(rec.sensors, q, rate=rec.rate, joints=arm_joints(rec, declared))


def assert_same(got, want) -> None:
    assert got.failures == want.failures
    assert set(got.orientations) == set(want.orientations)
    for s, q in want.orientations.items():
        assert np.max(np.abs(got.orientations[s] - q)) <= TOL, s
    assert set(got.series) == set(want.series)
    for key, v in want.series.items():
        assert got.series[key].shape == v.shape
        assert np.max(np.abs(got.series[key] - v)) <= TOL, key
    assert set(got.diagnostics) == set(want.diagnostics)
    for key, v in want.diagnostics.items():
        if isinstance(v, str):
            assert got.diagnostics[key] == v, key
        else:
            assert got.diagnostics[key] == pytest.approx(v, rel=1e-9, abs=1e-12), key
    assert set(got.joint_centers) == set(want.joint_centers)
    for name, (a, b) in want.joint_centers.items():
        assert np.array_equal(got.joint_centers[name][0], a) and np.array_equal(got.joint_centers[name][1], b)
    assert got.segment_lengths == want.segment_lengths


CASES = {
    "defaults": ({}, True),
    "heading only": ({"relative_inclination": False}, True),
    "no still update": ({"still_threshold_deg_s": 0.0}, True),
    "held often": ({"max_heading_std_deg": 2.0, "smoothing_window": 0.3}, True),
    "estimated centres": ({"center_window": 10.0}, False),
    "estimated although declared": ({"estimate_centers": True, "center_window": 8.0, "acc_noise": 0.2}, True),
}


@needs_kernels
@pytest.mark.parametrize("rate", [25.0, 100.0])
@pytest.mark.parametrize("case", list(CASES))
def test_the_kernel_equals_the_per_sample_filter(monkeypatch, case, rate):
    params, declared = CASES[case]
    rec, q = trial(rate)
    got = BallJointAcc(**params).apply(rec.sensors, q, rate=rec.rate, joints=arm_joints(rec, declared))
    want = reference(monkeypatch, BallJointAcc(**params), rec, q, declared)
    assert_same(got, want)
    assert got.ok or case == "held often"


@needs_kernels
def test_a_run_shorter_than_the_centre_window_fails_alike(monkeypatch):
    rec, q = trial(25.0, duration=12.0)
    got = BallJointAcc(center_window=20.0).apply(rec.sensors, q, rate=rec.rate, joints=arm_joints(rec, False))
    want = reference(monkeypatch, BallJointAcc(center_window=20.0), rec, q, False)
    assert_same(got, want)
    assert any("not estimated: the run has 12" in f for f in got.failures)


@needs_kernels
def test_an_unobservable_shoulder_fails_alike(monkeypatch):
    rec, q = trial(25.0, trunk_deg=0.0)
    got = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=arm_joints(rec, True))
    want = reference(monkeypatch, BallJointAcc(), rec, q, True)
    assert_same(got, want)
    assert got.failures and "unobservable" in got.failures[0]


@needs_kernels
def test_the_batch_path_runs_the_kernel_not_the_reference(monkeypatch):
    calls = []
    mod = kernels.load("ball_joint_kernel")
    real = mod.run

    def spy(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    def refuse(*args, **kwargs):
        raise AssertionError("the per-sample filter ran in batch")

    monkeypatch.setattr(mod, "run", spy)
    monkeypatch.setattr(ball_joint.JointFilter, "feed", refuse)
    rec, q = trial(25.0)
    result = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=arm_joints(rec, True))
    assert result.ok and calls == [1]


@needs_kernels
def test_the_kernel_leaves_the_filter_in_the_per_sample_state(monkeypatch):
    # the kernel leaves each joint's filter in the state the per-sample path leaves it in
    rec, q = trial(25.0)
    half = len(rec.sensors["trunk"].time) // 2
    method = BallJointAcc()
    first = {s: ImuData(d.time[:half], d.gyr[:half], d.acc[:half]) for s, d in rec.sensors.items()}
    method.apply(first, {s: v[:half] for s, v in q.items()}, rate=rec.rate, joints=arm_joints(rec, True))
    filt = method._filters["shoulder"]
    with monkeypatch.context() as m:
        m.setattr(kernels, "AVAILABLE", False)
        fresh = BallJointAcc()
        fresh.apply(first, {s: v[:half] for s, v in q.items()}, rate=rec.rate, joints=arm_joints(rec, True))
    ref = fresh._filters["shoulder"]
    assert filt.k == ref.k and filt.still == ref.still
    assert np.max(np.abs(filt.q_r - ref.q_r)) <= TOL and np.max(np.abs(filt.p - ref.p)) <= TOL
    assert np.max(np.abs(filt._window - ref._window)) <= TOL
    assert np.max(np.abs(filt.f_parent - ref.f_parent)) <= TOL
    assert np.max(np.abs(filt.relative_now() - ref.relative_now())) <= TOL
