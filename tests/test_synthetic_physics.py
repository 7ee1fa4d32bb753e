"""Simulator physics: gravity, earth field, lever arms, gyro sampling, ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.kinematics.arm import STARTING_POSES, forward_kinematics
from fusionlab.sources.synthetic.motion import (
    ConstantRate,
    Elevation,
    Sinusoid,
    Static,
    make_motion,
)
from fusionlab.sources.synthetic.simulator import (
    GRAVITY,
    SensorMount,
    default_mounts,
    earth_field,
    simulate_ideal,
)

UP = np.array([0.0, 0.0, GRAVITY])
FIELD = np.array([0.0, 49.0 * math.cos(math.radians(64.0)), -49.0 * math.sin(math.radians(64.0))])

# deliberately awkward mounts: off-axis positions and non-trivial rotations
MOUNTS = {
    "upper_arm": SensorMount.from_euler_deg("upper_arm", (0.17, -0.05, 0.01), (90.0, 10.0, -25.0)),
    "forearm": SensorMount.from_euler_deg("forearm", (0.22, 0.01, 0.025), (-30.0, 5.0, 140.0)),
}


def test_earth_field_enu() -> None:
    np.testing.assert_allclose(earth_field(49.0, 64.0), FIELD, atol=1e-12)
    assert earth_field(49.0, 64.0)[2] < 0  # points down in the northern hemisphere


@pytest.mark.parametrize("motion", [Static(), Sinusoid(static_duration=3.0)])
def test_sensor_at_rest_reads_gravity_and_the_field(motion) -> None:
    rec = simulate_ideal(motion, MOUNTS, rate=50.0, duration=10.0)
    still = slice(0, rec.static_samples) if isinstance(motion, Sinusoid) else slice(None)
    assert rec.static_samples == (150 if isinstance(motion, Sinusoid) else 100)
    for name, imu in rec.sensors.items():
        q = rec.truth.sensor_orientations[name][still]
        np.testing.assert_allclose(imu.acc[still], quat.rotate(quat.conjugate(q), UP), atol=1e-9)
        np.testing.assert_allclose(imu.mag[still], quat.rotate(quat.conjugate(q), FIELD), atol=1e-9)
        np.testing.assert_allclose(imu.gyr[still], 0.0, atol=1e-12)


def test_default_mounts_read_as_designed_in_the_starting_pose() -> None:
    rec = simulate_ideal(Static(), default_mounts(), rate=25.0, duration=1.0)
    # upper-arm sensor: x along the hanging arm (down), z lateral (-y world), y forward
    np.testing.assert_allclose(rec.sensors["upper_arm"].acc[0], [-GRAVITY, 0.0, 0.0], atol=1e-12)
    mag_upper = rec.sensors["upper_arm"].mag[0]
    np.testing.assert_allclose(mag_upper, [-FIELD[2], 0.0, -FIELD[1]], atol=1e-12)
    # forearm sensor: aligned with the forearm frame = world frame
    np.testing.assert_allclose(rec.sensors["forearm"].acc[0], UP, atol=1e-12)
    np.testing.assert_allclose(rec.sensors["forearm"].mag[0], FIELD, atol=1e-12)


def test_truth_sensor_orientation_is_segment_times_mount() -> None:
    rec = simulate_ideal(Sinusoid(), MOUNTS, rate=25.0, duration=6.0)
    for name, mount in MOUNTS.items():
        q_seg = rec.truth.segment_orientations[mount.segment]
        expected = quat.multiply(q_seg, np.asarray(mount.rotation))
        assert np.max(quat.angle_between(rec.truth.sensor_orientations[name], expected)) < 1e-7


@pytest.mark.parametrize(
    ("segment", "axis"),
    [("upper_arm", (0.0, 1.0, 0.0)), ("upper_arm", (1.0, 0.0, 0.0)), ("forearm", (0.0, 0.0, 1.0)),
     ("forearm", (0.0, -1.0, 0.0))],
)
def test_constant_rate_gives_centripetal_acceleration_and_the_rate(segment: str, axis) -> None:
    motion = ConstantRate(
        segment=segment, axis=axis, period=1.5, static_duration=1.0, ramp_duration=1.0
    )
    omega = 2 * math.pi / 1.5
    n_axis = np.asarray(axis) / np.linalg.norm(axis)
    rec = simulate_ideal(motion, MOUNTS, rate=100.0, duration=6.0)
    after = rec.time > 2.05
    for name, mount in MOUNTS.items():
        imu = rec.sensors[name]
        q = rec.truth.sensor_orientations[name]
        q_seg = rec.truth.segment_orientations[mount.segment]
        # position relative to a point on the rotation axis: the shoulder when the whole
        # arm turns, the elbow when only the forearm does
        pivot = rec.truth.joint_positions["elbow"] if segment == "forearm" else 0.0
        if mount.segment == "forearm":
            elbow = rec.truth.joint_positions["elbow"]
            pos = elbow + quat.rotate(q_seg, np.asarray(mount.position))
        else:
            pos = quat.rotate(q_seg, np.asarray(mount.position))
        moving = mount.segment == segment or segment == "upper_arm"
        r = pos - pivot
        r_perp = r - (r @ n_axis)[:, None] * n_axis
        a_world = -(omega**2) * r_perp if moving else np.zeros_like(r)
        np.testing.assert_allclose(
            imu.acc[after], quat.rotate(quat.conjugate(q[after]), a_world[after] + UP), atol=1e-7
        )
        w_world = omega * n_axis if moving else np.zeros(3)
        gyr_world = quat.rotate(q[after], imu.gyr[after])
        np.testing.assert_allclose(gyr_world, np.tile(w_world, (after.sum(), 1)), atol=1e-9)
        if moving:
            assert np.linalg.norm(a_world[after], axis=1).min() > 0.1  # the test has teeth


def test_gyro_axis_and_sign_for_the_default_sensors() -> None:
    """Whole arm turning about world +y. The default upper-arm sensor's z axis points
    laterally (world -y), so it reads -ω on z; the forearm sensor is aligned with the
    world axes in the starting pose and the rotation keeps its y axis on world y, so it
    reads +ω on y. A +y rotation swings the hanging elbow backwards (-x)."""
    motion = ConstantRate(segment="upper_arm", axis=(0.0, 1.0, 0.0), period=2.0)
    rec = simulate_ideal(motion, default_mounts(), rate=100.0, duration=5.0)
    after = rec.time > 3.05
    n = int(after.sum())
    gyr_u = rec.sensors["upper_arm"].gyr[after]
    gyr_f = rec.sensors["forearm"].gyr[after]
    np.testing.assert_allclose(gyr_u, [[0.0, 0.0, -math.pi]] * n, atol=1e-9)
    np.testing.assert_allclose(gyr_f, [[0.0, math.pi, 0.0]] * n, atol=1e-9)
    early = (rec.time > 2.1) & (rec.time < 2.5)
    assert np.all(rec.truth.joint_positions["elbow"][early][:, 0] < 0.0)


def _world_rates(motion, t: np.ndarray, segment: int) -> tuple[np.ndarray, np.ndarray]:
    """World angular velocity and acceleration of a segment by Richardson-extrapolated
    central differences of the motion's orientation (independent of the simulator)."""

    def chord(tt: np.ndarray, h: float) -> np.ndarray:
        qm = motion.orientations(tt - h)[segment]
        qp = motion.orientations(tt + h)[segment]
        return quat.to_rotvec(quat.multiply(qp, quat.conjugate(qm))) / (2 * h)  # world frame

    def omega(tt: np.ndarray) -> np.ndarray:
        h = 1e-3
        return (4 * chord(tt, h) - chord(tt, 2 * h)) / 3

    k = 1e-3
    alpha = (-omega(t + 2 * k) + 8 * omega(t + k) - 8 * omega(t - k) + omega(t - 2 * k)) / (12 * k)
    return omega(t), alpha


@pytest.mark.parametrize("segment", ["upper_arm", "forearm"])
def test_moving_the_sensor_along_the_segment_adds_exactly_the_lever_arm_term(segment: str) -> None:
    motion = Sinusoid(period=2.0)
    rot = (20.0, -40.0, 75.0)
    mounts = {
        "near": SensorMount.from_euler_deg(segment, (0.05, -0.04, 0.01), rot),
        "far": SensorMount.from_euler_deg(segment, (0.22, -0.04, 0.01), rot),
    }
    rec = simulate_ideal(motion, mounts, rate=50.0, duration=8.0)
    seg_index = 0 if segment == "upper_arm" else 1
    w, alpha = _world_rates(motion, rec.time, seg_index)
    q_seg = rec.truth.segment_orientations[segment]
    d = quat.rotate(q_seg, np.array([0.17, 0.0, 0.0]))  # far - near, world frame
    lever = np.cross(alpha, d) + np.cross(w, np.cross(w, d))
    q = rec.truth.sensor_orientations["near"]
    diff_world = quat.rotate(q, rec.sensors["far"].acc - rec.sensors["near"].acc)
    np.testing.assert_allclose(diff_world, lever, atol=1e-6)
    assert np.abs(lever).max() > 1.0  # tangential + centripetal terms are substantial
    np.testing.assert_array_equal(rec.sensors["far"].gyr, rec.sensors["near"].gyr)
    np.testing.assert_array_equal(rec.sensors["far"].mag, rec.sensors["near"].mag)


def test_forearm_sensor_feels_the_elbow_acceleration() -> None:
    """Whole arm turning rigidly: a forearm sensor at the elbow reads the elbow's
    centripetal acceleration about the shoulder."""
    motion = ConstantRate(segment="upper_arm", axis=(1.0, 0.0, 0.0), period=2.0)
    mounts = {"at_elbow": SensorMount("forearm", (0.0, 0.0, 0.0))}
    rec = simulate_ideal(motion, mounts, rate=100.0, duration=5.0, upper_arm_length=0.3)
    after = rec.time > 3.05
    q = rec.truth.sensor_orientations["at_elbow"]
    acc_world = quat.rotate(q, rec.sensors["at_elbow"].acc)[after] - UP
    np.testing.assert_allclose(np.linalg.norm(acc_world, axis=1), math.pi**2 * 0.3, rtol=1e-8)
    elbow = rec.truth.joint_positions["elbow"][after]
    # directed from the elbow towards the shoulder (the axis passes through it)
    np.testing.assert_allclose(acc_world / np.linalg.norm(acc_world, axis=1)[:, None],
                               -elbow / np.linalg.norm(elbow, axis=1)[:, None], atol=1e-8)


def _strapdown_exact(q0: np.ndarray, gyr: np.ndarray, dt: float) -> np.ndarray:
    out = np.empty((len(gyr), 4))
    q = q0
    out[0] = q
    for k in range(1, len(gyr)):
        q = quat.multiply(q, quat.from_rotvec(gyr[k] * dt))
        out[k] = q
    return out


@pytest.mark.parametrize("motion", [Sinusoid(), Elevation(period=3.0)])
def test_exact_strapdown_of_the_interval_gyro_reproduces_the_truth(motion) -> None:
    rec = simulate_ideal(motion, MOUNTS, rate=100.0, duration=60.0)
    for name, imu in rec.sensors.items():
        truth = rec.truth.sensor_orientations[name]
        est = _strapdown_exact(truth[0], imu.gyr, 1.0 / rec.rate)
        assert np.max(quat.angle_between(est, truth)) < 1e-6


def test_instantaneous_gyro_is_the_rate_at_the_sample() -> None:
    motion = Sinusoid(period=2.0)
    rec = simulate_ideal(motion, MOUNTS, rate=50.0, duration=6.0, gyro_sampling="instantaneous")
    w, _ = _world_rates(motion, rec.time, 1)
    q = rec.truth.sensor_orientations["forearm"]
    np.testing.assert_allclose(quat.rotate(q, rec.sensors["forearm"].gyr), w, atol=1e-8)
    interval = simulate_ideal(motion, MOUNTS, rate=50.0, duration=6.0)
    # the two differ by about dt/2 · dω/dt during the motion
    assert np.abs(interval.sensors["forearm"].gyr - rec.sensors["forearm"].gyr).max() > 0.05


def test_joint_positions_are_forward_kinematics_and_start_in_the_declared_pose() -> None:
    lu, lf = 0.32, 0.27
    rec = simulate_ideal(
        Sinusoid(), MOUNTS, rate=25.0, duration=8.0, upper_arm_length=lu, forearm_length=lf
    )
    seg = rec.truth.segment_orientations
    elbow, wrist = forward_kinematics(seg["upper_arm"], seg["forearm"], lu, lf)
    np.testing.assert_allclose(rec.truth.joint_positions["elbow"], elbow, atol=1e-12)
    np.testing.assert_allclose(rec.truth.joint_positions["wrist"], wrist, atol=1e-12)
    np.testing.assert_array_equal(rec.truth.joint_positions["shoulder"], 0.0)
    still = slice(0, rec.static_samples)
    assert rec.static_samples == 50
    joints = rec.truth.joint_positions
    np.testing.assert_allclose(joints["elbow"][still], [[0.0, 0.0, -lu]] * 50, atol=1e-12)
    np.testing.assert_allclose(joints["wrist"][still], [[lf, 0.0, -lu]] * 50, atol=1e-12)
    for name in ("upper_arm", "forearm"):
        assert np.max(quat.angle_between(seg[name][still], STARTING_POSES["paper"][name])) < 1e-12
    # the sensor sits at joint + R_seg p_s, at the right distance from the elbow
    moved = np.linalg.norm(wrist - elbow, axis=1)
    np.testing.assert_allclose(moved, lf, atol=1e-12)


def test_recording_layout() -> None:
    rec = simulate_ideal(Sinusoid(), None, rate=25.0, duration=4.0)
    assert set(rec.sensors) == {"upper_arm", "forearm"}
    assert rec.n_samples == 100
    np.testing.assert_allclose(rec.time, np.arange(100) / 25.0)
    assert rec.sensors["forearm"].placement.segment == "forearm"
    assert rec.sensors["forearm"].placement.position == (0.24, 0.0, 0.02)


def test_moving_the_sensor_with_the_mtx_model_keeps_the_gyro_and_adds_the_lever_arm() -> None:
    """Same seed, MTx errors, forearm sensor moved 7 cm towards the elbow: every gyro
    and magnetometer sample is bit-identical, and the accelerometers differ by the
    lever-arm term seen through the sensor's own (I + C) misalignment, to within one
    quantisation step."""
    from fusionlab.sources.synthetic import SyntheticArmSource
    from fusionlab.sources.synthetic.sensor_model import PRESETS

    common = {"motion": "sinusoid", "period": 2.0, "duration": 8.0, "rate": 50.0,
              "sensor_model": "mtx"}
    near = next(SyntheticArmSource(forearm_sensor_position=(0.17, 0.0, 0.02), **common)
                .recordings([42]))
    far = next(SyntheticArmSource(forearm_sensor_position=(0.24, 0.0, 0.02), **common)
               .recordings([42]))
    for name in ("upper_arm", "forearm"):
        np.testing.assert_array_equal(near.sensors[name].gyr, far.sensors[name].gyr)
        np.testing.assert_array_equal(near.sensors[name].mag, far.sensors[name].mag)
    np.testing.assert_array_equal(near.sensors["upper_arm"].acc, far.sensors["upper_arm"].acc)

    motion = make_motion("sinusoid", period=2.0)
    w, alpha = _world_rates(motion, far.time, 1)
    d = quat.rotate(far.truth.segment_orientations["forearm"], np.array([0.07, 0.0, 0.0]))
    lever_world = np.cross(alpha, d) + np.cross(w, np.cross(w, d))
    lever = quat.rotate(quat.conjugate(far.truth.sensor_orientations["forearm"]), lever_world)
    diff = far.sensors["forearm"].acc - near.sensors["forearm"].acc
    # diff = (I + C) lever + rounding: fit the 3x3 gain, then check what is left
    gain, *_ = np.linalg.lstsq(lever, diff, rcond=None)
    gain = gain.T
    lsb = PRESETS["mtx"].acc.lsb[0]
    assert np.max(np.abs(gain - np.eye(3))) < 5 * math.radians(0.1)  # 5σ of the MTx misalignment
    assert np.max(np.abs(diff - lever @ gain.T)) <= lsb * (1 + 1e-6) + 1e-5
    assert np.abs(lever).max() > 1.0  # the lever-arm term is far above the rounding
    # and the plain lever-arm term already explains the difference to misalignment level
    assert np.max(np.abs(diff - lever)) < 0.01 * np.abs(lever).max() + lsb


def _sensor_world_position(motion, mount, t, lu=0.30, lf=0.25):
    q_u, q_f = motion.orientations(t)
    shoulder = motion.shoulder_position(t)
    elbow = shoulder + lu * quat.to_matrix(q_u)[:, :, 0]
    q_seg, joint = (q_u, shoulder) if mount.segment == "upper_arm" else (q_f, elbow)
    return joint + quat.to_matrix(q_seg) @ np.asarray(mount.position)


@pytest.mark.parametrize("motion_name", ["drink", "static"])
def test_swaying_shoulder_is_felt_by_both_accelerometers(motion_name: str) -> None:
    sway = make_motion(motion_name, shoulder_motion_m=0.04, shoulder_period=2.5)
    fixed = make_motion(motion_name)
    rec = simulate_ideal(sway, MOUNTS, rate=50.0, duration=12.0)
    ref = simulate_ideal(fixed, MOUNTS, rate=50.0, duration=12.0)
    t = rec.time
    # 1. against a second-order central difference of the sensor's world position,
    #    computed here from the motion alone
    h = 1e-3
    for name, mount in MOUNTS.items():
        p = [_sensor_world_position(sway, mount, t + k * h) for k in (-1, 0, 1)]
        acc_fd = (p[2] - 2 * p[1] + p[0]) / h**2
        q = rec.truth.sensor_orientations[name]
        acc_world = quat.rotate(q, rec.sensors[name].acc) - UP
        np.testing.assert_allclose(acc_world, acc_fd, atol=2e-4)
        np.testing.assert_array_equal(rec.sensors[name].gyr, ref.sensors[name].gyr)
    # 2. after the ramp the extra acceleration is the analytic one of the sway
    after = t >= sway.static_duration + sway.ramp_duration
    tau = t[after] - sway.static_duration
    om = 2 * math.pi / 2.5
    a_sh = np.zeros((after.sum(), 3))
    a_sh[:, 0] = -0.04 * om**2 * np.sin(om * tau)
    a_sh[:, 2] = -0.5 * 0.04 * (2 * om) ** 2 * np.sin(2 * om * tau)
    for name in MOUNTS:
        q = rec.truth.sensor_orientations[name][after]
        extra = quat.rotate(q, rec.sensors[name].acc[after] - ref.sensors[name].acc[after])
        np.testing.assert_allclose(extra, a_sh, atol=1e-6)
    assert np.abs(a_sh).max() > 0.4
    # 3. the true joints move with the shoulder; still while the subject is still
    joints, joints0 = rec.truth.joint_positions, ref.truth.joint_positions
    for j in ("elbow", "wrist"):
        np.testing.assert_allclose(joints[j] - joints0[j], joints["shoulder"], atol=1e-12)
    expected = np.zeros((after.sum(), 3))
    expected[:, 0] = 0.04 * np.sin(om * tau)
    expected[:, 2] = 0.02 * np.sin(2 * om * tau)
    np.testing.assert_allclose(joints["shoulder"][after], expected, atol=1e-12)
    np.testing.assert_array_equal(joints["shoulder"][: rec.static_samples], 0.0)


def test_held_starting_pose_error_offsets_the_calibrated_mount_by_the_angle() -> None:
    from fusionlab.kinematics.upper_limb import UpperLimb

    angle = math.radians(12.0)
    errors = {"upper_arm": angle * np.array([0.6, -0.8, 0.0]),
              "forearm": angle * np.array([0.0, 0.6, 0.8])}
    motion = make_motion("reach")
    rec = simulate_ideal(motion, MOUNTS, rate=25.0, duration=8.0, start_pose_error=errors)
    ref = simulate_ideal(motion, MOUNTS, rate=25.0, duration=8.0)
    n0 = rec.static_samples
    seg, seg0 = rec.truth.segment_orientations, ref.truth.segment_orientations
    after = rec.time >= motion.static_duration + motion.ramp_duration
    for s in ("upper_arm", "forearm"):
        # held rotated by exactly the error about the declared pose, the designed motion later
        held = quat.multiply(seg[s][:n0], quat.conjugate(STARTING_POSES["paper"][s]))
        np.testing.assert_allclose(quat.to_rotvec(held), np.tile(errors[s], (n0, 1)), atol=1e-12)
        np.testing.assert_array_equal(seg[s][after], seg0[s][after])
    # the still accelerometer reads gravity in the pose actually held
    for name, imu in rec.sensors.items():
        q = rec.truth.sensor_orientations[name][:n0]
        np.testing.assert_allclose(imu.acc[:n0], quat.rotate(quat.conjugate(q), UP), atol=1e-9)
    body = UpperLimb()
    body.calibrate({m.segment: rec.truth.sensor_orientations[n][:n0] for n, m in MOUNTS.items()})
    for name, mount in MOUNTS.items():
        off = quat.angle_between(body.alignment_[mount.segment], np.asarray(mount.rotation))
        assert off == pytest.approx(angle, abs=1e-9)
    pose = body.solve({m.segment: rec.truth.sensor_orientations[n] for n, m in MOUNTS.items()},
                      rate=25.0)
    for s in ("upper_arm", "forearm"):
        err = quat.angle_between(pose.segment_orientations[s], seg[s])
        np.testing.assert_allclose(err[after], angle, atol=1e-9)  # for the whole trial


def test_start_pose_error_names_a_bad_segment() -> None:
    from fusionlab.errors import ParameterError

    with pytest.raises(ParameterError, match="start_pose_error"):
        simulate_ideal(Sinusoid(), MOUNTS, duration=4.0, start_pose_error={"hand": (0.1, 0, 0)})
