"""The synthetic-arm source: parameters, recordings, seeding, registration."""

from __future__ import annotations

import inspect
import json

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.errors import ParameterError
from fusionlab.registry import build_registry
from fusionlab.sources.synthetic import (
    SyntheticArmSource,
    make_motion,
    simulate_arm,
    simulate_ideal,
)
from fusionlab.sources.synthetic.simulator import default_mounts


def _small(**kwargs) -> SyntheticArmSource:
    params = {"duration": 6.0, "static_duration": 2.0, "rate": 25.0}
    params.update(kwargs)
    return SyntheticArmSource(**params)


def test_registered_as_synthetic_arm() -> None:
    registry = build_registry(autoload=False)
    assert registry.load("source", "synthetic-arm") is SyntheticArmSource
    assert SyntheticArmSource.stochastic is True


def test_parameters_are_the_signature_and_round_trip() -> None:
    source = _small(motion="elevation", amplitude_deg=70.0)
    names = [p for p in inspect.signature(SyntheticArmSource.__init__).parameters if p != "self"]
    assert SyntheticArmSource.param_names() == names
    for p in inspect.signature(SyntheticArmSource.__init__).parameters.values():
        if p.name != "self":
            assert p.annotation is not inspect.Parameter.empty
    clone = SyntheticArmSource(**source.get_params())
    a = next(source.recordings([5]))
    b = next(clone.recordings([5]))
    np.testing.assert_array_equal(a.sensors["forearm"].acc, b.sensors["forearm"].acc)


def test_count_names_shapes_and_static_samples() -> None:
    source = _small(motion="flexion_extension")
    seeds = [3, 1, 4]
    assert source.count(seeds) == 3
    recs = list(source.recordings(seeds))
    assert [r.name for r in recs] == [f"flexion_extension/rep{i:02d}" for i in range(3)]
    for rec in recs:
        assert rec.rate == 25.0 and rec.n_samples == 150 and rec.static_samples == 50
        assert set(rec.sensors) == {"upper_arm", "forearm"}
        for name, imu in rec.sensors.items():
            assert imu.gyr.shape == imu.acc.shape == imu.mag.shape == (150, 3)
            assert imu.placement.segment == name
        assert set(rec.truth.sensor_orientations) == {"upper_arm", "forearm"}
        assert set(rec.truth.segment_orientations) == {"upper_arm", "forearm"}
        assert set(rec.truth.joint_positions) == {"shoulder", "elbow", "wrist"}
        assert rec.truth.joint_positions["wrist"].shape == (150, 3)
        json.dumps(dict(rec.meta))
        assert rec.meta["source"] == "synthetic-arm"
    assert [r.meta["seed"] for r in recs] == seeds
    assert list(_small().recordings([])) == []


def test_static_samples_follow_static_duration_and_rate() -> None:
    rec = next(_small(static_duration=1.2, rate=50.0).recordings([0]))
    assert rec.static_samples == 60
    q_u = rec.truth.segment_orientations["upper_arm"]
    assert np.max(quat.angle_between(q_u[:60], q_u[0])) == 0.0
    assert quat.angle_between(q_u[-1], q_u[0]) > 0.1


def test_same_seed_identical_other_seed_differs_only_in_sensor_errors() -> None:
    source = _small()
    a, b = source.recordings([9, 9])
    c = next(source.recordings([10]))
    for name in ("upper_arm", "forearm"):
        for field in ("gyr", "acc", "mag"):
            va, vb, vc = (getattr(r.sensors[name], field) for r in (a, b, c))
            np.testing.assert_array_equal(va, vb)
            assert np.abs(va - vc).max() > 0
        qa, qc = (r.truth.sensor_orientations[name] for r in (a, c))
        np.testing.assert_array_equal(qa, qc)
    wa, wc = (r.truth.joint_positions["wrist"] for r in (a, c))
    np.testing.assert_array_equal(wa, wc)
    # the two sensors of one recording have different errors
    diff = a.sensors["upper_arm"].gyr[:50] - a.sensors["forearm"].gyr[:50]
    assert np.abs(diff).max() > 0


def test_ideal_source_matches_the_ideal_simulation() -> None:
    source = _small(sensor_model="ideal", motion="sinusoid", period=2.0)
    rec = next(source.recordings([0]))
    motion = make_motion("sinusoid", period=2.0, static_duration=2.0)
    ideal = simulate_ideal(motion, default_mounts(), rate=25.0, duration=6.0)
    for name in ideal.sensors:
        np.testing.assert_array_equal(rec.sensors[name].acc, ideal.sensors[name].acc)
        np.testing.assert_array_equal(rec.sensors[name].gyr, ideal.sensors[name].gyr)


def test_simulate_arm_without_the_source() -> None:
    motion = make_motion("elevation", static_duration=1.0)
    a = simulate_arm(motion, rng=np.random.default_rng(2), rate=50.0, duration=3.0)
    b = simulate_arm(motion, rng=np.random.default_rng(2), rate=50.0, duration=3.0)
    ideal = simulate_arm(
        motion, sensor_model="ideal", rng=np.random.default_rng(2), rate=50.0, duration=3.0
    )
    np.testing.assert_array_equal(a.sensors["forearm"].gyr, b.sensors["forearm"].gyr)
    noise = a.sensors["forearm"].acc - ideal.sensors["forearm"].acc
    assert 0.005 < noise[:50].std() < 0.1  # MTx: 0.002 m/s²/√Hz at 50 Hz ≈ 0.014 m/s²


def test_sensor_positions_and_rotations_are_used() -> None:
    moved = next(_small(sensor_model="ideal", forearm_sensor_position=(0.1, 0.0, 0.02),
                        upper_arm_sensor_rotation_deg=[0.0, 0.0, 0.0]).recordings([0]))
    assert moved.sensors["forearm"].placement.position == (0.1, 0.0, 0.02)
    assert moved.meta["sensor_positions"]["forearm"] == [0.1, 0.0, 0.02]
    # upper-arm sensor now aligned with the upper-arm frame (x_u down, y_u north, z_u east):
    # the field (0, F_y, F_z) reads (-F_z, F_y, 0); the default mount would read (-F_z, 0, -F_y)
    f_y, f_z = 49.0 * np.cos(np.radians(64.0)), -49.0 * np.sin(np.radians(64.0))
    np.testing.assert_allclose(moved.sensors["upper_arm"].mag[0], [-f_z, f_y, 0.0], atol=1e-12)
    np.testing.assert_allclose(moved.sensors["upper_arm"].acc[0], [-9.81, 0.0, 0.0], atol=1e-12)
    q_u = moved.truth.segment_orientations["upper_arm"]
    np.testing.assert_allclose(moved.truth.sensor_orientations["upper_arm"], q_u, atol=1e-12)
    default = next(_small(sensor_model="ideal").recordings([0]))
    assert default.sensors["forearm"].placement.position == (0.24, 0.0, 0.02)
    assert default.sensors["upper_arm"].placement.position == (0.15, -0.045, 0.0)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"motion": "juggling"}, "motion"),
        ({"period": 0.0}, "period"),
        ({"period": "fast"}, "period"),
        ({"amplitude_deg": 120.0}, "amplitude_deg"),
        ({"motion": "static", "amplitude_deg": 10.0}, "amplitude_deg"),
        ({"duration": -1.0}, "duration"),
        ({"static_duration": 7.0}, "static_duration"),
        ({"static_duration": -0.5}, "static_duration"),
        ({"ramp_duration": 0.0}, "ramp_duration"),
        ({"rate": 0.0}, "rate"),
        ({"rate": float("nan")}, "rate"),
        ({"sensor_model": "mti"}, "sensor_model"),
        ({"upper_arm_length": 0.0}, "upper_arm_length"),
        ({"forearm_length": -0.2}, "forearm_length"),
        ({"upper_arm_sensor_position": (0.1, 0.0)}, "upper_arm_sensor_position"),
        ({"forearm_sensor_position": (0.1, "a", 0.0)}, "forearm_sensor_position"),
        ({"upper_arm_sensor_rotation_deg": (0.0, np.inf, 0.0)}, "upper_arm_sensor_rotation_deg"),
        ({"forearm_sensor_rotation_deg": 5.0}, "forearm_sensor_rotation_deg"),
        ({"field_ut": -3.0}, "field_ut"),
        ({"dip_deg": 95.0}, "dip_deg"),
        ({"gyro_sampling": "mean"}, "gyro_sampling"),
    ],
)
def test_bad_parameters_raise_parameter_error_naming_them(kwargs: dict, name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        _small(**kwargs)


def test_unknown_motion_lists_the_valid_ones() -> None:
    with pytest.raises(ParameterError) as info:
        SyntheticArmSource(motion="juggling")
    for valid in ("sinusoid", "elevation", "flexion_extension", "static"):
        assert valid in str(info.value)
