"""The synthetic-arm parameters behind the ablations: noise scale, subjects, measured
segment lengths, held starting-pose error, shoulder sway and desk-path geometry."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.errors import InputDataError, ParameterError
from fusionlab.kinematics.inverse import swivel_angle
from fusionlab.kinematics.upper_limb import UpperLimb
from fusionlab.runner import evaluate_run
from fusionlab.sources.synthetic import SyntheticArmSource
from fusionlab.sources.synthetic.sensor_model import PRESETS, ChannelErrors
from fusionlab.sources.synthetic.subjects import SUBJECTS

MTX = PRESETS["mtx"]


def _one(**kwargs):
    params = {"duration": 8.0, "static_duration": 2.0, "rate": 25.0}
    params.update(kwargs)
    seed = params.pop("seed", 7)
    return next(SyntheticArmSource(**params).recordings([seed]))


def _metric(values, target: str, metric: str) -> float:
    found = [m.value for m in values if m.target == target and m.metric == metric]
    assert len(found) == 1, (target, metric)
    return found[0]


# -- noise_scale ----------------------------------------------------------------------


def test_noise_scale_scales_the_white_noise_linearly_and_keeps_the_rest() -> None:
    common = {"motion": "static", "duration": 60.0, "rate": 25.0, "seed": 3}
    recs = {s: _one(noise_scale=s, **common) for s in (0.0, 1.0, 2.5)}
    ideal = _one(sensor_model="ideal", **common)
    for sensor in ("upper_arm", "forearm"):
        for channel in ("gyr", "acc", "mag"):
            lsb = getattr(MTX, channel).lsb[0]
            y0, y1, y25 = (getattr(recs[s].sensors[sensor], channel) for s in (0.0, 1.0, 2.5))
            d1, d25 = y1 - y0, y25 - y0
            # the same draw, scaled: exact up to one rounding step per quantised sample
            assert np.max(np.abs(d25 - 2.5 * d1)) <= (1 + 2.5) * lsb * (1 + 1e-9)
            sigma = getattr(MTX, channel).noise_sigma(25.0)
            if sigma[0] > 4 * lsb:  # noise well above the quantisation: check its size
                np.testing.assert_allclose(d1.std(axis=0), sigma, rtol=0.06)
                np.testing.assert_allclose(d25.std(axis=0), 2.5 * sigma, rtol=0.06)
            # noise_scale = 0: the biases are still there, the white noise is gone
            rest = y0 - getattr(ideal.sensors[sensor], channel)
            assert np.max(np.abs(np.diff(rest, axis=0))) <= 2 * lsb
    gyro_bias = recs[0.0].sensors["forearm"].gyr - ideal.sensors["forearm"].gyr
    assert np.abs(gyro_bias.mean(axis=0)).max() > 1e-4  # the turn-on bias was kept
    assert recs[1.0].meta["params"]["noise_scale"] == 1.0


def test_noise_scale_on_the_model() -> None:
    scaled = MTX.with_noise_scale(3.0)
    np.testing.assert_allclose(scaled.gyr.noise_density, 3 * np.asarray(MTX.gyr.noise_density))
    np.testing.assert_allclose(scaled.mag.noise_std, 3 * np.asarray(MTX.mag.noise_std))
    assert scaled.gyr.turn_on_bias_sigma == MTX.gyr.turn_on_bias_sigma
    assert scaled.acc.bias_walk_density == MTX.acc.bias_walk_density
    assert MTX.with_noise_scale(1.0) is MTX
    assert MTX.with_noise_scale(0.0).gyr.noise_sigma(25.0).max() == 0.0
    assert ChannelErrors().with_noise_scale(2.0).is_ideal


@pytest.mark.parametrize("value", [-0.5, float("nan"), float("inf"), True, "2"])
def test_bad_noise_scale_is_named(value) -> None:
    with pytest.raises(ParameterError, match="noise_scale"):
        SyntheticArmSource(noise_scale=value)
    with pytest.raises(ParameterError, match="noise_scale"):
        MTX.with_noise_scale(value)


# -- subjects and measured lengths ----------------------------------------------------


def test_subject_table_spans_the_statures_after_winter() -> None:
    statures = [s.stature for s in SUBJECTS.values()]
    assert list(SUBJECTS) == [f"S{i}" for i in range(1, 9)]
    assert min(statures) == 1.55 and max(statures) == 1.90
    for s in SUBJECTS.values():
        assert s.upper_arm_length == pytest.approx(0.186 * s.stature, abs=1e-4)
        assert s.forearm_length == pytest.approx(0.146 * s.stature, abs=1e-4)


def test_subjects_multiply_the_recordings_and_carry_their_lengths() -> None:
    source = SyntheticArmSource(motion="reach", duration=6.0, subjects=("S1", "S8"))
    seeds = [11, 12, 13]
    assert source.count(seeds) == 6
    recs = list(source.recordings(seeds))
    assert [r.name for r in recs] == [f"reach/{s}/rep{i:02d}" for s in ("S1", "S8") for i in range(3)]
    for rec in recs:
        subject = SUBJECTS[rec.meta["subject"]]
        assert rec.meta["stature"] == subject.stature
        lengths = {"upper_arm": subject.upper_arm_length, "forearm": subject.forearm_length}
        assert rec.meta["segment_lengths"] == lengths == rec.meta["true_segment_lengths"]
        joints = rec.truth.joint_positions
        np.testing.assert_allclose(np.linalg.norm(joints["elbow"], axis=1), lengths["upper_arm"])
        np.testing.assert_allclose(np.linalg.norm(joints["wrist"] - joints["elbow"], axis=1),
                                   lengths["forearm"])
        # default sensor positions follow the subject's segments
        assert rec.sensors["forearm"].placement.position[0] == pytest.approx(lengths["forearm"] - 0.01)
    assert [r.meta["seed"] for r in recs] == seeds * 2
    # one subject's recordings do not depend on the other subjects listed
    alone = list(SyntheticArmSource(motion="reach", duration=6.0, subjects=("S8",)).recordings(seeds))
    for a, b in zip(alone, recs[3:], strict=True):
        np.testing.assert_array_equal(a.sensors["upper_arm"].gyr, b.sensors["upper_arm"].gyr)
    # two subjects never share a noise realisation for the same seed
    noise = [r.sensors["forearm"].gyr[:40] for r in (recs[0], recs[3])]  # still period
    assert np.abs(noise[0] - noise[1]).max() > 1e-3


def test_measured_lengths_carry_the_measurement_error() -> None:
    rec = _one(motion="drink", length_measurement_error=(0.08, -0.04), upper_arm_length=0.31)
    assert rec.meta["true_segment_lengths"] == {"upper_arm": 0.31, "forearm": 0.25}
    assert rec.meta["segment_lengths"]["upper_arm"] == pytest.approx(0.31 * 1.08)
    assert rec.meta["segment_lengths"]["forearm"] == pytest.approx(0.25 * 0.96)
    # the simulation itself uses the true lengths
    np.testing.assert_allclose(np.linalg.norm(rec.truth.joint_positions["elbow"], axis=1), 0.31)


@pytest.mark.parametrize("error", [-0.1, 0.0, 0.05])
def test_body_model_uses_the_measured_lengths(error: float) -> None:
    """Perfect orientations: the only error left is the length error, so the elbow is
    off by exactly ``error · L_u`` and the wrist by the vector sum of both."""
    rec = _one(motion="drink", sensor_model="ideal", length_measurement_error=error)
    perfect = dict(rec.truth.sensor_orientations)
    values = evaluate_run(rec, perfect, UpperLimb())
    assert _metric(values, "elbow", "rms_position") == pytest.approx(abs(error) * 0.30, abs=1e-9)
    joints = rec.truth.joint_positions
    wrist_error = error * joints["wrist"][rec.static_samples:]
    expected = math.sqrt(np.mean(np.sum(wrist_error**2, axis=1)))
    assert _metric(values, "wrist", "rms_position") == pytest.approx(expected, abs=1e-9)
    # explicit lengths in the scenario still win
    explicit = evaluate_run(rec, perfect, UpperLimb(upper_arm_length=0.30, forearm_length=0.25))
    assert _metric(explicit, "wrist", "rms_position") < 1e-9


def test_adopt_recording_fills_only_the_unset_lengths() -> None:
    rec = _one(motion="reach", sensor_model="ideal", length_measurement_error=0.1)
    body = UpperLimb(forearm_length=0.2)
    assert body.segment_lengths_ == {"upper_arm": 0.30, "forearm": 0.2}
    body.adopt_recording(rec)
    assert body.segment_lengths_ == {"upper_arm": pytest.approx(0.33), "forearm": 0.2}
    assert body.get_params()["upper_arm_length"] is None  # parameters are not touched
    # a recording without lengths resets to the defaults
    bare = dataclasses.replace(rec, meta={})
    body.adopt_recording(bare)
    assert body.segment_lengths_ == {"upper_arm": 0.30, "forearm": 0.2}
    be, bf = UpperLimb(limit_displacement=True).step_bounds(25.0)
    adopted = UpperLimb(limit_displacement=True)
    adopted.adopt_recording(rec)
    assert adopted.step_bounds(25.0) == pytest.approx((be * 1.1, bf * 1.1))


@pytest.mark.parametrize("bad", [{"upper_arm": -0.3}, {"forearm": "long"}, [0.3, 0.25]])
def test_malformed_recording_lengths_are_named(bad) -> None:
    rec = dataclasses.replace(_one(motion="static", sensor_model="ideal"),
                              meta={"segment_lengths": bad})
    with pytest.raises(InputDataError, match="segment_lengths"):
        UpperLimb().adopt_recording(rec)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"subjects": ("S1", "S9")}, "S9"),
        ({"subjects": ()}, "subjects"),
        ({"subjects": "S1"}, "subjects"),
        ({"subjects": ("S2", "S2")}, "subjects"),
        ({"subjects": ("S1",), "upper_arm_length": 0.3}, "upper_arm_length"),
        ({"length_measurement_error": -1.0}, "length_measurement_error"),
        ({"length_measurement_error": (0.1, 0.1, 0.1)}, "length_measurement_error"),
        ({"length_measurement_error": float("nan")}, "length_measurement_error"),
        ({"start_pose_error_deg": -1.0}, "start_pose_error_deg"),
        ({"start_pose_error_deg": 180.0}, "start_pose_error_deg"),
        ({"shoulder_motion_m": -0.01}, "shoulder_motion_m"),
        ({"shoulder_period": 0.0}, "shoulder_period"),
        ({"motion": "reach", "path_center": (0.3, 0.0)}, "path_center"),
        ({"motion": "rectangle", "circle_radius": 0.1}, "circle_radius"),
        ({"motion": "circle", "rectangle_size": (0.2, 0.1)}, "rectangle_size"),
        ({"motion": "rectangle", "rectangle_size": (0.2,)}, "rectangle_size"),
        ({"motion": "circle", "circle_radius": -0.1}, "radius"),
        ({"motion": "circle", "shoulder_height": 1.6}, "reach"),
    ],
)
def test_bad_ablation_parameters_are_named(kwargs: dict, name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        SyntheticArmSource(duration=6.0, **kwargs)


def test_unknown_subject_lists_the_built_in_ones() -> None:
    with pytest.raises(ParameterError) as info:
        SyntheticArmSource(subjects=("S0",))
    assert "S1 (1.55 m)" in str(info.value) and "S8 (1.90 m)" in str(info.value)


# -- held starting-pose error -----------------------------------------------------------


def test_start_pose_error_is_drawn_per_repetition_and_calibrated_in() -> None:
    source = SyntheticArmSource(motion="drink", duration=8.0, sensor_model="ideal",
                                start_pose_error_deg=7.5)
    a, b, a2 = source.recordings([1, 2, 1])
    for rec in (a, b):
        for seg, rv in rec.meta["start_pose_error"].items():
            assert np.linalg.norm(rv) == pytest.approx(7.5)
    ua, ub = (np.asarray(r.meta["start_pose_error"]["upper_arm"]) for r in (a, b))
    assert np.degrees(math.acos(ua @ ub / 7.5**2)) > 1.0  # a new axis per repetition
    np.testing.assert_array_equal(a.sensors["forearm"].acc, a2.sensors["forearm"].acc)
    # the sensor errors of a seed do not depend on the pose error
    noisy0 = _one(motion="drink", seed=1)
    noisy = next(SyntheticArmSource(motion="drink", duration=8.0, rate=25.0,
                                    start_pose_error_deg=7.5).recordings([1]))
    still = slice(0, noisy.static_samples)  # the true rate is zero in both
    for sensor in ("upper_arm", "forearm"):
        np.testing.assert_array_equal(noisy.sensors[sensor].gyr[still],
                                      noisy0.sensors[sensor].gyr[still])
    # the body model calibrated on the still period is off by the angle, per segment
    body = UpperLimb()
    n = a.static_samples
    body.calibrate({s: q[:n] for s, q in a.truth.sensor_orientations.items()})
    mounts = source._mounts(0.30, 0.25)
    for seg in ("upper_arm", "forearm"):
        off = quat.angle_between(body.alignment_[seg], np.asarray(mounts[seg].rotation))
        assert math.degrees(off) == pytest.approx(7.5, abs=1e-9)
    values = evaluate_run(a, dict(a.truth.sensor_orientations), UpperLimb())
    assert _metric(values, "elbow", "rms_position") > 0.01  # a real cost in position


# -- shoulder sway ------------------------------------------------------------------------


def test_shoulder_sway_moves_the_truth_and_costs_the_fixed_shoulder_model() -> None:
    rec = _one(motion="elevation", sensor_model="ideal", shoulder_motion_m=0.03, duration=12.0)
    fixed = _one(motion="elevation", sensor_model="ideal", duration=12.0)
    shoulder = rec.truth.joint_positions["shoulder"]
    assert np.ptp(shoulder[:, 0]) == pytest.approx(0.06, rel=1e-3)
    assert np.ptp(shoulder[:, 2]) == pytest.approx(0.03, rel=1e-3)
    np.testing.assert_allclose(shoulder[:, 1], 0.0, atol=0)
    values = evaluate_run(rec, dict(rec.truth.sensor_orientations), UpperLimb())
    # perfect orientations: the wrist error is exactly the shoulder displacement
    first = rec.static_samples
    expected = math.sqrt(np.mean(np.sum(shoulder[first:] ** 2, axis=1)))
    assert _metric(values, "wrist", "rms_position") == pytest.approx(expected, abs=1e-9)
    assert rec.meta["motion"]["shoulder_motion_m"] == 0.03
    np.testing.assert_array_equal(rec.sensors["upper_arm"].gyr, fixed.sensors["upper_arm"].gyr)


# -- desk paths -----------------------------------------------------------------------------


@pytest.mark.parametrize("motion", ["circle", "rectangle"])
def test_desk_geometry_is_stated_through_the_source(motion: str) -> None:
    geometry = {"desk_height": 0.72, "shoulder_height": 1.04, "path_center": (0.30, 0.05),
                "swivel_deg": 30.0}
    size = {"circle_radius": 0.08} if motion == "circle" else {"rectangle_size": (0.16, 0.10),
                                                              "corner_radius": 0.015}
    rec = _one(motion=motion, sensor_model="ideal", duration=12.0, period=6.0,
               **geometry, **size)
    joints = rec.truth.joint_positions
    wrist, designed = joints["wrist"], joints["wrist_path"]
    np.testing.assert_allclose(wrist, designed, atol=1e-9)  # the IK puts the wrist there
    on_path = rec.time >= 3.0
    xy = wrist[on_path, :2] - [0.30, 0.05]
    np.testing.assert_allclose(wrist[on_path, 2], -(1.04 - 0.72), atol=1e-9)
    if motion == "circle":
        np.testing.assert_allclose(np.linalg.norm(xy, axis=1), 0.08, atol=1e-9)
    else:
        assert np.ptp(xy[:, 0]) == pytest.approx(0.10, abs=1e-3)
        assert np.ptp(xy[:, 1]) == pytest.approx(0.16, abs=1e-3)
    phi = swivel_angle(joints["elbow"][on_path], wrist[on_path])
    np.testing.assert_allclose(np.degrees(phi), 30.0, atol=1e-6)
    m = rec.meta["motion"]
    assert (m["desk_height"], m["shoulder_height"], m["swivel_deg"]) == (0.72, 1.04, 30.0)


def test_desk_path_with_a_swaying_shoulder_stays_on_the_desk() -> None:
    rec = _one(motion="circle", sensor_model="ideal", duration=12.0, shoulder_motion_m=0.02)
    joints = rec.truth.joint_positions
    assert np.ptp(joints["shoulder"][:, 0]) > 0.03
    np.testing.assert_allclose(joints["wrist"], joints["wrist_path"], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(joints["elbow"] - joints["shoulder"], axis=1), 0.30)


def test_metrics_ignore_the_designed_path() -> None:
    rec = _one(motion="rectangle", duration=10.0)
    values = evaluate_run(rec, dict(rec.truth.sensor_orientations), UpperLimb())
    assert {m.target for m in values} == {"upper_arm", "forearm", "elbow", "wrist"}
    assert "wrist_path" not in {m.target for m in values}
    assert "wrist_path" not in _one(motion="reach").truth.joint_positions
