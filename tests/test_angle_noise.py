"""The angle-noise pseudo-estimator: the paper's synthetic test (Table I) on the truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis.metrics import wrap_angle
from fusionlab.errors import InputDataError, ParameterError, ScenarioError
from fusionlab.estimators.angle_noise import AngleNoise, perturb_euler_zyx
from fusionlab.kinematics.arm import STARTING_POSES
from fusionlab.kinematics.upper_limb import UpperLimb
from fusionlab.recording import GroundTruth, Recording
from fusionlab.runner import estimate_sensors, evaluate_run, plan_scenario, run_scenario
from fusionlab.scenario import parse_scenario
from fusionlab.sources.synthetic.source import SyntheticArmSource

POSE0 = STARTING_POSES["paper"]


@pytest.fixture(scope="module")
def recordings():
    src = SyntheticArmSource(motion="sinusoid", period=2.0, duration=22.0, rate=25.0, sensor_model="ideal")
    return list(src.recordings([101, 202]))


def _segment_of(rec: Recording, sensor: str) -> str:
    return rec.sensors[sensor].placement.segment


def _angle_perturbation_deg(rec: Recording, sensor: str, q_sensor: np.ndarray) -> np.ndarray:
    """(N, 3) ZYX Euler-angle change (deg) of the segment implied by a sensor estimate,
    computed independently: segment = sensor ⊗ conj(true mount)."""
    truth = rec.truth
    seg = _segment_of(rec, sensor)
    q_seg = truth.segment_orientations[seg]
    mount = quat.multiply(quat.conjugate(q_seg), truth.sensor_orientations[sensor])
    noisy_seg = quat.multiply(q_sensor, quat.conjugate(mount))

    def rel(q: np.ndarray) -> np.ndarray:
        return quat.to_euler_zyx(quat.multiply(q, quat.conjugate(POSE0[seg])))

    return np.degrees(wrap_angle(rel(noisy_seg) - rel(q_seg)))


@pytest.mark.parametrize("variance", [2.0, 12.0])
def test_euler_perturbation_has_the_declared_variance_and_zero_mean(recordings, variance):
    rec = recordings[0]
    out = AngleNoise(variance_deg2=variance).estimate_recording(rec)
    draws = {}
    for sensor in rec.sensors:
        d = _angle_perturbation_deg(rec, sensor, out[sensor])
        n = d.size
        # sample variance of n normal draws: SD sigma² sqrt(2 / (n - 1)); mean: SD sigma / sqrt(n)
        assert np.var(d, ddof=1) == pytest.approx(variance, abs=5 * variance * math.sqrt(2 / (n - 1)))
        assert abs(np.mean(d)) < 5 * math.sqrt(variance / n)
        for axis in range(3):  # every axis is perturbed, with the same variance
            m = d.shape[0]
            assert np.var(d[:, axis], ddof=1) == pytest.approx(variance, abs=5 * variance * math.sqrt(2 / (m - 1)))
        draws[sensor] = d.ravel()
    # independent per sensor: the correlation of the two sensors' draws is ~ N(0, 1/n)
    r = np.corrcoef(draws["upper_arm"], draws["forearm"])[0, 1]
    assert abs(r) < 5 / math.sqrt(draws["forearm"].size)


def test_zero_variance_returns_the_true_sensor_orientation_and_exact_joints(recordings):
    rec = recordings[0]
    out = AngleNoise(variance_deg2=0.0).estimate_recording(rec)
    for sensor, q in out.items():
        assert np.max(quat.angle_between(q, rec.truth.sensor_orientations[sensor])) < 1e-7
    body = UpperLimb()
    metrics = evaluate_run(rec, out, body)
    values = {(m.target, m.metric): m.value for m in metrics}
    for joint in ("elbow", "wrist"):
        assert values[joint, "relative_displacement"] == pytest.approx(0.0, abs=1e-9)
        assert values[joint, "rms_position"] == pytest.approx(0.0, abs=1e-12)
        assert values[joint, "wilcoxon_truth_p"] == 1.0  # no difference beyond rounding
    # the body model's calibration recovers the true mounts
    for sensor, q in out.items():
        seg = _segment_of(rec, sensor)
        true_mount = quat.multiply(quat.conjugate(rec.truth.segment_orientations[seg][0]),
                                   rec.truth.sensor_orientations[sensor][0])
        assert quat.angle_between(body.alignment_[seg], true_mount) < 1e-7


def test_noise_is_seeded_by_recording_seed_and_parameter_and_scales_with_sigma(recordings):
    rec_a, rec_b = recordings
    base = AngleNoise(variance_deg2=2.0)
    first = base.estimate_recording(rec_a)
    again = AngleNoise(variance_deg2=2.0).estimate_recording(rec_a)
    other_rec = base.estimate_recording(rec_b)
    other_seed = AngleNoise(variance_deg2=2.0, seed=1).estimate_recording(rec_a)
    d = {k: _angle_perturbation_deg(rec_a, "forearm", v["forearm"])
         for k, v in (("first", first), ("again", again), ("seed", other_seed))}
    assert np.array_equal(first["forearm"], again["forearm"])
    assert not np.allclose(d["first"], d["seed"])
    assert not np.allclose(_angle_perturbation_deg(rec_b, "forearm", other_rec["forearm"]), d["first"])
    # the variance does not enter the seed: variance 8 is exactly twice the draws of variance 2
    quad = _angle_perturbation_deg(rec_a, "forearm", AngleNoise(variance_deg2=8.0).estimate_recording(rec_a)["forearm"])
    assert np.allclose(quad, 2.0 * d["first"], atol=1e-9)


def test_perturb_euler_zyx_adds_to_the_angles_from_the_reference():
    ref = POSE0["upper_arm"]
    ang = np.radians([[10.0, -20.0, 30.0], [0.0, 0.0, 0.0]])
    q = quat.multiply(quat.from_euler_zyx(ang), ref)
    noise = np.radians([[1.0, 2.0, -3.0], [0.5, 0.0, 0.0]])
    out = perturb_euler_zyx(q, ref, noise)
    got = quat.to_euler_zyx(quat.multiply(out, quat.conjugate(ref)))
    assert np.allclose(got, ang + noise, atol=1e-12)


def test_sample_paths_and_bad_input_raise_clear_errors(recordings):
    est = AngleNoise(variance_deg2=2.0)
    imu = recordings[0].sensors["forearm"]
    with pytest.raises(InputDataError, match="needs the recording's ground truth"):
        est.estimate(imu.gyr, imu.acc, rate=25.0)
    with pytest.raises(ParameterError, match="variance_deg2"):
        AngleNoise(variance_deg2=-1.0)
    with pytest.raises(ParameterError, match="seed"):
        AngleNoise(seed=-3)
    rec = recordings[0]
    no_segments = Recording(rec.name, rec.rate, dict(rec.sensors), rec.static_samples,
                            GroundTruth(sensor_orientations=dict(rec.truth.sensor_orientations)),
                            meta=dict(rec.meta))
    with pytest.raises(InputDataError, match="segment 'upper_arm'"):
        est.estimate_recording(no_segments)
    no_truth = Recording(rec.name, rec.rate, dict(rec.sensors), rec.static_samples, meta=dict(rec.meta))
    with pytest.raises(InputDataError, match="ground truth"):
        estimate_sensors(est, no_truth, "static")


def test_estimate_sensors_hands_the_recording_to_truth_based_estimators(recordings):
    rec = recordings[1]
    est = AngleNoise(variance_deg2=4.0)
    # the initial-orientation mode does not apply: same output for every mode
    for mode in ("static", "accelerometer", "truth"):
        q = estimate_sensors(est, rec, mode)
        assert set(q) == set(rec.sensors)
        assert np.array_equal(q["upper_arm"], est.estimate_recording(rec)["upper_arm"])


def test_variance_sweep_in_a_scenario_grows_the_relative_displacement():
    doc = {
        "scenario": {"name": "noise", "repetitions": 2, "seed": 3},
        "sources": [{"label": "T2", "name": "synthetic-arm",
                     "params": {"motion": "sinusoid", "period": 2.0, "duration": 12.0, "sensor_model": "ideal"}}],
        "estimators": [{"label": "noise", "name": "angle-noise"}],
        "sweeps": [{"target": "estimators.noise", "param": "variance_deg2", "values": [0, 2, 8]}],
        "body_model": {"name": "upper-limb"},
    }
    sc = parse_scenario(doc)
    outcomes = list(run_scenario(sc, plan=plan_scenario(sc)))
    assert all(o.ok for o in outcomes), [o.error for o in outcomes if not o.ok]
    rel = {}
    for o in outcomes:
        for m in o.metrics:
            if m.target == "wrist" and m.metric == "relative_displacement":
                rel.setdefault(o.estimator, []).append(m.value)
    labels = [e.label for e in sc.estimators]
    assert labels == ["noise [variance_deg2=0.0]", "noise [variance_deg2=2.0]", "noise [variance_deg2=8.0]"]
    means = [np.mean(rel[lab]) for lab in labels]
    assert means[0] < 1e-9
    # small angles: the displacement grows with sigma, so variance 8 gives about twice variance 2
    assert means[2] / means[1] == pytest.approx(2.0, rel=0.05)
    with pytest.raises(ScenarioError, match=r"estimators\[0\]\.params"):
        parse_scenario({**doc, "estimators": [{"name": "angle-noise", "params": {"variance_deg2": -2}}],
                        "sweeps": []})


def test_star_leaves_truth_based_estimators_out():
    sc = parse_scenario({"sources": [{"name": "synthetic-arm"}], "estimators": [{"name": "*"}]})
    assert "angle-noise" not in {e.name for e in sc.estimators}
