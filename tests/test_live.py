"""The live pipeline (fusionlab.live) against the batch path on synthetic recordings."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis.metrics import inclination_error
from fusionlab.calibration import static_orientation
from fusionlab.errors import InputDataError, ParameterError
from fusionlab.estimators.ahrs_filters import AhrsMahony
from fusionlab.estimators.base import Estimator
from fusionlab.estimators.strapdown import Strapdown
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.upper_limb import UpperLimb
from fusionlab.live import LivePipeline, LiveSummary, limit_duration, paced
from fusionlab.sources.synthetic.source import SyntheticArmSource
from fusionlab.stream import SensorReading, StreamSample, StreamStatus, stream_from_recording

N_STATIC = 50  # 2 s at 25 Hz


@pytest.fixture(scope="module")
def rec():
    return next(SyntheticArmSource(duration=6, rate=25).recordings([7]))


def _estimators():
    return {"kf": ZhouHuKF(), "strapdown": Strapdown(), "mahony-9d": AhrsMahony(use_magnetometer=True)}


def _batch(rec, est: Estimator, body: UpperLimb | None, n_static: int = N_STATIC):
    """The batch path: estimate() from the static orientation, calibrate + solve."""
    q = {}
    for name, imu in rec.sensors.items():
        q0 = static_orientation(imu, n_static)
        mag = imu.mag if est.uses_magnetometer else None
        q[name] = est.estimate(imu.gyr, imu.acc, mag, rate=rec.rate, q0=q0)
    pose = None
    if body is not None:
        body.calibrate({name: qq[:n_static] for name, qq in q.items()})
        pose = body.solve(q, rate=rec.rate)
    return q, pose


def _running(frames):
    return [f for f in frames if f.phase == "running"]


def test_online_equals_batch_with_body_model(rec):
    pipe = LivePipeline(_estimators(), UpperLimb(limit_displacement=True), static_seconds=2.0)
    frames = list(pipe.run(stream_from_recording(rec)))
    calibrating = [f for f in frames if f.phase == "calibrating"]
    running = _running(frames)
    assert [f.counter for f in calibrating] == list(range(N_STATIC))
    assert calibrating[-1].calibration_progress == 1.0 and calibrating[0].calibration_progress == 1 / 50
    assert all(not f.estimators["kf"].orientations for f in calibrating)
    # every sample has exactly one running frame, in order
    assert [f.counter for f in running] == list(range(rec.n_samples))
    assert [f.samples for f in running] == list(range(1, rec.n_samples + 1))
    for label, est in _estimators().items():
        q, pose = _batch(rec, est, UpperLimb(limit_displacement=True))
        for name in rec.sensors:
            online = np.array([f.estimators[label].orientations[name] for f in running])
            assert np.max(np.abs(online - q[name])) < 1e-9, (label, name)
            euler = np.array([f.estimators[label].euler_deg[name] for f in running])
            assert np.max(np.abs(euler - np.degrees(quat.to_euler_zyx(q[name])))) < 1e-9
        for joint in ("elbow", "wrist"):
            online = np.array([f.estimators[label].joints[joint] for f in running])
            assert np.max(np.abs(online - pose.joint_positions[joint])) < 1e-9, (label, joint)
    # the arm moves: the comparison is not between constants
    elbow = np.array([f.estimators["kf"].joints["elbow"] for f in running])
    assert np.ptp(elbow, axis=0).max() > 0.1
    # and the estimate is near the truth (the pipeline is not merely self-consistent)
    truth = rec.truth.joint_positions["elbow"]
    assert np.max(np.linalg.norm(elbow[:N_STATIC] - truth[:N_STATIC], axis=1)) < 0.005
    for name in rec.sensors:
        est_q = np.array([f.estimators["kf"].orientations[name] for f in running])
        incl = inclination_error(est_q, rec.truth.sensor_orientations[name])
        assert np.degrees(np.max(incl)) < 6.0, name
    summary = pipe.summary()
    assert summary.samples == 150 and summary.calibrated and not summary.failures
    assert summary.duration == pytest.approx(149 / 25)
    np.testing.assert_array_equal(summary.final_orientations["kf"]["forearm"],
                                  running[-1].estimators["kf"].orientations["forearm"])


def test_input_estimators_are_not_modified(rec):
    kf = ZhouHuKF()
    list(LivePipeline({"kf": kf}, None).run(stream_from_recording(rec)))
    assert not hasattr(kf, "rate_")


class Breaks(Estimator):
    """Strapdown-like integrator that raises at a given sample of its run."""

    def __init__(self, at: int = 80, nan: bool = False):
        self.at = at
        self.nan = nan

    def _reset(self, rate, q0):
        self.q_ = np.array([1.0, 0, 0, 0]) if q0 is None else q0
        self.k_ = 0

    def _update(self, gyr, acc, mag, first):
        self.k_ += 1
        if self.k_ > self.at:
            if self.nan:
                return np.full(4, np.nan)
            raise RuntimeError("diverged")
        return self.q_


@pytest.mark.parametrize("at", [20, 80])  # during the buffered still period and after it
def test_failing_estimator_is_isolated(rec, at):
    pipe = LivePipeline({"broken": Breaks(at=at), "nan": Breaks(at=at + 5, nan=True), "kf": ZhouHuKF()},
                        UpperLimb())
    running = _running(pipe.run(stream_from_recording(rec)))
    assert len(running) == rec.n_samples
    for f in running[:at]:
        assert not f.estimators["broken"].failed
    assert running[at - 1].estimators["broken"].orientations
    for f in running[at:]:
        assert f.estimators["broken"].failed and not f.estimators["broken"].orientations
    reason = running[-1].estimators["broken"].failure
    assert "RuntimeError: diverged" in reason and f"counter {at}" in reason and "upper_arm" in reason
    assert "not a finite (4,) quaternion" in running[-1].estimators["nan"].failure
    assert running[at + 4].estimators["nan"].orientations and running[at + 5].estimators["nan"].failed
    # the healthy estimator is untouched by its neighbours' failures
    q, pose = _batch(rec, ZhouHuKF(), UpperLimb())
    kf = np.array([f.estimators["kf"].orientations["forearm"] for f in running])
    assert np.max(np.abs(kf - q["forearm"])) < 1e-9
    wrist = np.array([f.estimators["kf"].joints["wrist"] for f in running])
    assert np.max(np.abs(wrist - pose.joint_positions["wrist"])) < 1e-9
    s = pipe.summary()
    assert set(s.failures) == {"broken", "nan"} and set(s.final_orientations) == {"kf"}


def _with_gaps(rec, skip=range(70, 73), status_from=100):
    out = []
    for s in stream_from_recording(rec):
        if s.counter in skip:
            continue
        if s.counter >= status_from:
            s = replace(s, status=StreamStatus(rate=25.0, dropped_samples=3, checksum_errors=2,
                                               bytes_skipped=17))
        out.append(s)
    return out


def test_counters_dropped_and_checksum_errors_reported(rec):
    pipe = LivePipeline({"kf": ZhouHuKF()}, None)
    running = _running(pipe.run(_with_gaps(rec)))
    assert len(running) == rec.n_samples - 3
    by_counter = {f.counter: f for f in running}
    assert 70 not in by_counter and by_counter[73].samples == 71
    assert by_counter[69].missing_counters == 0 and by_counter[73].missing_counters == 3
    assert by_counter[99].dropped_samples == 0 and by_counter[99].checksum_errors == 0
    last = running[-1]
    assert (last.counter, last.dropped_samples, last.checksum_errors, last.bytes_skipped) == (149, 3, 2, 17)
    assert last.lost_samples == 3
    assert last.rate == pytest.approx(25.0, rel=1e-12) and last.nominal_rate == 25.0
    s = pipe.summary(interrupted=True)
    assert (s.samples, s.counter, s.dropped_samples, s.checksum_errors, s.interrupted) == (147, 149, 3, 2, True)


def test_rate_measured_when_the_source_does_not_know_it(rec):
    unknown = [replace(s, status=StreamStatus(rate=float("nan"))) for s in stream_from_recording(rec)]
    running = _running(LivePipeline({"kf": ZhouHuKF()}, UpperLimb()).run(unknown))
    assert running[-1].rate == pytest.approx(25.0, rel=1e-12)
    _, pose = _batch(rec, ZhouHuKF(), UpperLimb())
    online = np.array([f.estimators["kf"].joints["wrist"] for f in running])
    assert np.max(np.abs(online - pose.joint_positions["wrist"])) < 1e-9


def test_arrival_rate_from_the_host_clock(rec):
    ticks = iter(np.arange(10_000) * 0.02)  # the host sees a sample every 20 ms
    running = _running(LivePipeline({"sd": Strapdown()}, None, clock=lambda: next(ticks))
                       .run(stream_from_recording(rec)))
    assert running[-1].arrival_rate == pytest.approx(50.0)


def test_sensors_mapped_to_segments_in_stream_order(rec):
    renamed = [replace(s, sensors={"MT-1": s.sensors["upper_arm"], "MT-2": s.sensors["forearm"]})
               for s in stream_from_recording(rec)]
    running = _running(LivePipeline({"kf": ZhouHuKF()}, UpperLimb()).run(renamed))
    assert dict(running[0].segments) == {"MT-1": "upper_arm", "MT-2": "forearm"}
    _, pose = _batch(rec, ZhouHuKF(), UpperLimb())
    online = np.array([f.estimators["kf"].joints["elbow"] for f in running])
    assert np.max(np.abs(online - pose.joint_positions["elbow"])) < 1e-9
    swapped = LivePipeline({"kf": ZhouHuKF()}, UpperLimb(), segments={"MT-2": "upper_arm", "MT-1": "forearm"})
    assert dict(_running(swapped.run(renamed))[0].segments) == {"MT-2": "upper_arm", "MT-1": "forearm"}
    with pytest.raises(InputDataError, match="body model needs sensors"):
        list(LivePipeline({"kf": ZhouHuKF()}, UpperLimb()).run(
            [replace(s, sensors={"MT-1": s.sensors["MT-1"]}) for s in renamed]))


def test_stream_ending_in_the_still_period(rec):
    short = list(stream_from_recording(rec))[:30]
    pipe = LivePipeline({"kf": ZhouHuKF()}, UpperLimb())
    frames = list(pipe.run(short))
    assert [f.phase for f in frames] == ["calibrating"] * 30 + ["running"] * 30
    q, _ = _batch(rec, ZhouHuKF(), None, n_static=30)
    online = np.array([f.estimators["kf"].orientations["upper_arm"] for f in _running(frames)])
    assert np.max(np.abs(online - q["upper_arm"][:30])) < 1e-9
    assert pipe.summary().samples == 30 and pipe.summary().calibrated
    empty = LivePipeline({"kf": ZhouHuKF()}, None)
    assert list(empty.run([])) == []
    nothing = empty.summary()
    assert isinstance(nothing, LiveSummary) and nothing.samples == 0 and nothing.counter is None
    assert not nothing.calibrated and nothing.estimators == ("kf",)


def test_static_seconds_zero_uses_the_first_sample(rec):
    running = _running(LivePipeline({"kf": ZhouHuKF()}, UpperLimb(), static_seconds=0).run(
        stream_from_recording(rec)))
    _, pose = _batch(rec, ZhouHuKF(), UpperLimb(), n_static=1)
    online = np.array([f.estimators["kf"].joints["wrist"] for f in running])
    assert np.max(np.abs(online - pose.joint_positions["wrist"])) < 1e-9


def test_device_orientation_is_passed_through():
    q = quat.from_euler_zyx(np.radians([10.0, 20.0, 30.0]))
    r = SensorReading(np.zeros(3), np.array([0, 0, 9.81]), None, q)
    samples = [StreamSample(k / 10, k, {"imu": r}, StreamStatus(rate=10.0)) for k in range(5)]
    frames = list(LivePipeline({"sd": Strapdown()}, None, static_seconds=0.2).run(samples))
    np.testing.assert_array_equal(frames[-1].device_orientations["imu"], q)


class Offline(Breaks):
    online = False


def test_bad_parameters():
    with pytest.raises(ParameterError, match="non-empty"):
        LivePipeline({}, None)
    with pytest.raises(ParameterError, match="offline"):
        LivePipeline({"o": Offline()}, None)
    with pytest.raises(ParameterError, match="static_seconds"):
        LivePipeline({"kf": ZhouHuKF()}, None, static_seconds=-1)
    with pytest.raises(ParameterError, match="not an Estimator"):
        LivePipeline({"kf": object()}, None)


def test_paced_sleeps_until_each_sample_is_due(rec):
    now = [100.0]
    slept = []

    def sleep(dt):
        slept.append(dt)
        now[0] += dt

    samples = list(stream_from_recording(rec))[:11]
    out = list(paced(samples, speed=2.0, clock=lambda: now[0], sleep=sleep))
    assert [s.counter for s in out] == list(range(11))
    assert np.allclose(slept, 0.02) and len(slept) == 10  # 40 ms samples at twice real time
    assert now[0] == pytest.approx(100.2)
    with pytest.raises(ParameterError):
        list(paced(samples, speed=0))


def test_limit_duration(rec):
    out = list(limit_duration(stream_from_recording(rec), 2.0))
    assert [s.counter for s in out] == list(range(50))
    assert len(list(limit_duration(stream_from_recording(rec), None))) == 150
