"""Arm motions: starting pose, the paper's sinusoid, joint-angle motions, the ramp."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.errors import ParameterError
from fusionlab.kinematics.arm import STARTING_POSES
from fusionlab.sources.synthetic.motion import (
    MOTIONS,
    ConstantRate,
    Elevation,
    FlexionExtension,
    Sinusoid,
    Static,
    arm_orientations,
    make_motion,
    smooth_step,
)

Q_U0 = STARTING_POSES["paper"]["upper_arm"]
Q_F0 = STARTING_POSES["paper"]["forearm"]
EX = np.array([1.0, 0.0, 0.0])
EY = np.array([0.0, 1.0, 0.0])


def test_registry_has_the_required_motions() -> None:
    assert {"sinusoid", "elevation", "flexion_extension", "static"} <= set(MOTIONS)
    for name, cls in MOTIONS.items():
        assert cls.name == name


def test_smooth_step_ends_symmetry_and_monotonicity() -> None:
    x = np.linspace(-0.5, 1.5, 2001)
    s = smooth_step(x)
    assert np.all(s[x <= 0] == 0.0) and np.all(s[x >= 1] == 1.0)
    assert np.all(np.diff(s) >= 0)
    np.testing.assert_allclose(smooth_step(x) + smooth_step(1 - x), 1.0, atol=1e-15)
    assert smooth_step(0.5) == pytest.approx(0.5)
    # flat at the ends: the first and second derivatives vanish
    h = 1e-3
    for x0 in (0.0, 1.0):
        d1 = (smooth_step(x0 + h) - smooth_step(x0 - h)) / (2 * h)
        d2 = (smooth_step(x0 + h) - 2 * smooth_step(x0) + smooth_step(x0 - h)) / h**2
        assert abs(d1) < 1e-12 and abs(d2) < 1e-9


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_still_period_is_the_starting_pose(name: str) -> None:
    motion = make_motion(name, static_duration=1.5)
    t = np.linspace(-1.0, 1.5, 51)
    q_u, q_f = motion.orientations(t)
    assert q_u.shape == (51, 4) and q_f.shape == (51, 4)
    assert np.max(quat.angle_between(q_u, Q_U0)) < 1e-12
    assert np.max(quat.angle_between(q_f, Q_F0)) < 1e-12


@pytest.mark.parametrize("name", ["sinusoid", "elevation", "flexion_extension", "constant_rate"])
def test_motion_moves_after_the_ramp(name: str) -> None:
    motion = make_motion(name)
    t = np.linspace(3.0, 8.0, 200)
    q_u, q_f = motion.orientations(t)
    moved = np.maximum(quat.angle_between(q_u, Q_U0), quat.angle_between(q_f, Q_F0))
    assert np.max(moved) > math.radians(20)
    np.testing.assert_allclose(np.linalg.norm(q_u, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q_f, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize(("period", "amplitude_deg"), [(1.0, 60.0), (2.5, 35.0)])
def test_sinusoid_euler_angles_follow_the_paper(period: float, amplitude_deg: float) -> None:
    motion = Sinusoid(
        period=period, amplitude_deg=amplitude_deg, static_duration=2.0, ramp_duration=1.0
    )
    t = np.linspace(3.0, 13.0, 777)  # after the still period and the ramp
    q_u, q_f = motion.orientations(t)
    expected = math.radians(amplitude_deg) * np.sin(2 * math.pi * (t - 2.0) / period + 0.5)
    for q, q0 in ((q_u, Q_U0), (q_f, Q_F0)):
        euler = quat.to_euler_zyx(quat.multiply(q, quat.conjugate(q0)))  # R_seg R_seg0^T
        for axis in range(3):
            np.testing.assert_allclose(euler[:, axis], expected, atol=1e-10)


def test_sinusoid_forearm_phase_moves_the_elbow() -> None:
    same = Sinusoid()
    other = Sinusoid(forearm_phase=2.0)
    t = np.linspace(3.0, 5.0, 100)
    for motion, moves in ((same, False), (other, True)):
        q_u, q_f = motion.orientations(t)
        elbow = quat.angle_between(q_f, q_u)  # rotation angle between the segments
        spread = np.ptp(elbow)
        assert (spread > 0.1) if moves else (spread < 1e-9)


def test_arm_orientations_frames() -> None:
    """β = 90° is the starting pose (forearm = world frame); β = 0 straightens the arm;
    flexion lifts the hand; the axial rotation turns about the forearm's own x axis."""
    zero = np.zeros((1, 3))
    q_u, q_f = arm_orientations(zero, [math.pi / 2])
    np.testing.assert_allclose(q_u[0], Q_U0, atol=1e-15)
    assert quat.angle_between(q_f[0], Q_F0) < 1e-12
    _, q_straight = arm_orientations(zero, [0.0])
    assert quat.angle_between(q_straight[0], Q_U0) < 1e-12
    _, q_flexed = arm_orientations(zero, [math.radians(135.0)])
    x_f = quat.rotate(q_flexed[0], EX)
    np.testing.assert_allclose(x_f, [math.sqrt(0.5), 0.0, math.sqrt(0.5)], atol=1e-12)
    _, q_rot = arm_orientations(zero, [math.pi / 2], [0.3])
    np.testing.assert_allclose(quat.rotate(q_rot[0], EX), EX, atol=1e-12)  # axis unchanged
    assert quat.angle_between(q_rot[0], Q_F0) == pytest.approx(0.3)


def test_shoulder_forward_flexion_is_negative_pitch() -> None:
    q_u, _ = arm_orientations(np.array([[0.0, -math.pi / 2, 0.0]]), [math.pi / 2])
    np.testing.assert_allclose(quat.rotate(q_u[0], EX), [1.0, 0.0, 0.0], atol=1e-12)  # arm forward


def test_elevation_stays_sagittal_and_reaches_the_amplitude() -> None:
    motion = Elevation(period=4.0, amplitude_deg=90.0)
    t = np.linspace(3.0, 11.0, 1601)
    q_u, q_f = motion.orientations(t)
    x_u = quat.rotate(q_u, EX)
    np.testing.assert_allclose(x_u[:, 1], 0.0, atol=1e-12)  # in the x-z plane
    elevation = np.degrees(np.arccos(np.clip(-x_u[:, 2], -1, 1)))
    assert elevation.min() == pytest.approx(0.0, abs=1e-6)
    assert elevation.max() == pytest.approx(90.0, abs=1e-3)
    assert np.all(x_u[:, 0] >= -1e-12)  # forward, never backward
    elbow = np.degrees(quat.angle_between(q_f, q_u))
    np.testing.assert_allclose(elbow, 90.0, atol=1e-9)  # elbow held at 90°


def test_flexion_extension_moves_only_the_elbow_in_the_sagittal_plane() -> None:
    motion = FlexionExtension(period=2.0, amplitude_deg=50.0)
    t = np.linspace(3.0, 9.0, 1201)
    q_u, q_f = motion.orientations(t)
    assert np.max(quat.angle_between(q_u, Q_U0)) < 1e-12
    x_f = quat.rotate(q_f, EX)
    np.testing.assert_allclose(x_f[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(quat.rotate(q_f, EY), np.tile(EY, (len(t), 1)), atol=1e-12)
    beta = np.degrees(quat.angle_between(q_f, q_u))
    assert beta.min() == pytest.approx(40.0, abs=1e-3)
    assert beta.max() == pytest.approx(140.0, abs=1e-3)


def test_constant_rate_turns_at_the_rate_after_the_ramp() -> None:
    motion = ConstantRate(segment="forearm", axis=(0.0, 0.0, 2.0), period=3.0)
    t = np.array([4.0, 4.1])
    _, q_f = motion.orientations(t)
    rel = quat.multiply(q_f[1], quat.conjugate(q_f[0]))  # world-frame increment
    np.testing.assert_allclose(quat.to_rotvec(rel), [0.0, 0.0, 0.1 * 2 * math.pi / 3.0], atol=1e-12)


def test_static_motion_never_moves() -> None:
    q_u, q_f = Static().orientations(np.linspace(0, 100, 11))
    assert np.all(q_u == Q_U0) and np.all(q_f == Q_F0)


def test_make_motion_rejects_unknown_names_and_parameters() -> None:
    with pytest.raises(ParameterError, match="motion") as info:
        make_motion("swimming")
    assert "sinusoid" in str(info.value) and "elevation" in str(info.value)
    with pytest.raises(ParameterError, match="amplitude_deg"):
        make_motion("static", amplitude_deg=30.0)
    with pytest.raises(ParameterError, match="period"):
        make_motion("elevation", period=-1.0)
    with pytest.raises(ParameterError, match="amplitude_deg"):
        make_motion("sinusoid", amplitude_deg=95.0)
    with pytest.raises(ParameterError, match="amplitude_deg"):
        make_motion("flexion_extension", amplitude_deg=100.0)
    with pytest.raises(ParameterError, match="ramp_duration"):
        make_motion("sinusoid", ramp_duration=0.0)
    assert make_motion("elevation", period=None).period == Elevation().period
