"""Inverse kinematics of the two-segment arm, and the desk path motions built on it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.errors import ParameterError
from fusionlab.kinematics.arm import STARTING_POSES, forward_kinematics
from fusionlab.kinematics.inverse import (
    elbow_flexion_from_distance,
    inverse_kinematics,
    swivel_angle,
)
from fusionlab.sources.synthetic.motion import MOTIONS, arm_orientations, make_motion
from fusionlab.sources.synthetic.paths import Circle, Rectangle
from fusionlab.sources.synthetic.source import SyntheticArmSource

LU, LF = 0.30, 0.25


def _random_targets(rng: np.random.Generator, n: int, lu: float, lf: float) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = rng.uniform(abs(lu - lf) * 1.001, (lu + lf) * 0.999, size=(n, 1))
    return d * r


@pytest.mark.parametrize(("lu", "lf"), [(0.30, 0.25), (0.26, 0.22), (0.25, 0.32)])
def test_fk_of_ik_is_the_target(lu: float, lf: float) -> None:
    rng = np.random.default_rng(7)
    p = _random_targets(rng, 2000, lu, lf)
    phi = rng.uniform(-math.pi, math.pi, size=2000)
    rho = rng.uniform(-1.5, 1.5, size=2000)
    sol = inverse_kinematics(p, lu, lf, swivel=phi, axial_rotation=rho)
    elbow, wrist = forward_kinematics(sol.upper_arm, sol.forearm, lu, lf)
    np.testing.assert_allclose(wrist, p, atol=1e-9)
    np.testing.assert_allclose(elbow, sol.elbow, atol=1e-9)
    # the joint angles rebuild the same segment orientations through the motion model
    q_u, q_f = arm_orientations(sol.shoulder_zyx, sol.elbow_flexion, sol.axial_rotation)
    assert np.max(quat.angle_between(q_u, sol.upper_arm)) < 1e-7
    assert np.max(quat.angle_between(q_f, sol.forearm)) < 1e-7


def test_elbow_angle_is_the_law_of_cosines() -> None:
    rng = np.random.default_rng(3)
    p = _random_targets(rng, 500, LU, LF)
    sol = inverse_kinematics(p, LU, LF, swivel=rng.uniform(-1, 1, 500))
    d = np.linalg.norm(p, axis=1)
    interior = np.arccos((LU**2 + LF**2 - d**2) / (2 * LU * LF))  # angle at the elbow
    np.testing.assert_allclose(sol.elbow_flexion, math.pi - interior, atol=1e-12)
    # and it is the actual angle between the segments' x axes
    x_u = quat.rotate(sol.upper_arm, [1.0, 0.0, 0.0])
    x_f = quat.rotate(sol.forearm, [1.0, 0.0, 0.0])
    between = np.arccos(np.clip((x_u * x_f).sum(axis=1), -1, 1))
    np.testing.assert_allclose(between, sol.elbow_flexion, atol=1e-7)
    # known value: wrist at (L_f, 0, -L_u) is the starting pose's 90 degrees
    assert elbow_flexion_from_distance(math.hypot(LU, LF), LU, LF) == pytest.approx(math.pi / 2)


def test_starting_pose_is_swivel_zero() -> None:
    sol = inverse_kinematics([LF, 0.0, -LU], LU, LF, swivel=0.0)
    assert quat.angle_between(sol.upper_arm, STARTING_POSES["paper"]["upper_arm"]) < 1e-7
    assert quat.angle_between(sol.forearm, STARTING_POSES["paper"]["forearm"]) < 1e-7
    np.testing.assert_allclose(sol.elbow, [0.0, 0.0, -LU], atol=1e-12)


def test_swivel_zero_is_the_lowest_elbow_and_positive_is_outward() -> None:
    target = np.array([0.30, 0.05, -0.25])
    phis = np.linspace(-math.pi, math.pi, 3601)
    sol = inverse_kinematics(np.tile(target, (phis.size, 1)), LU, LF, swivel=phis)
    # the elbow runs on a circle about the shoulder-wrist axis
    n = target / np.linalg.norm(target)
    along = sol.elbow @ n
    radial = np.linalg.norm(sol.elbow - along[:, None] * n, axis=1)
    assert np.ptp(along) < 1e-12 and np.ptp(radial) < 1e-12 and radial[0] > 0.1
    # lowest elbow at swivel 0
    assert abs(phis[np.argmin(sol.elbow[:, 2])]) < 2e-3
    # positive swivel: elbow moves laterally (-y for the right arm)
    i0 = np.argmin(np.abs(phis))
    i20 = np.argmin(np.abs(phis - math.radians(20)))
    assert sol.elbow[i20, 1] < sol.elbow[i0, 1] - 0.02
    assert sol.elbow[i20, 2] > sol.elbow[i0, 2]  # and up a little
    # swivel_angle inverts the choice
    sel = slice(100, 3500)
    np.testing.assert_allclose(swivel_angle(sol.elbow[sel], np.tile(target, (3400, 1))),
                               phis[sel], atol=1e-9)
    # the swivel rotates the elbow about the shoulder-wrist axis by -phi (right-hand rule)
    q = quat.from_rotvec(-math.radians(20) * n)
    np.testing.assert_allclose(quat.rotate(q, sol.elbow[i0]), sol.elbow[i20], atol=1e-12)


def test_vertical_target_uses_the_limit_from_the_front() -> None:
    below = inverse_kinematics([0.0, 0.0, -0.4], LU, LF, swivel=0.0)
    near = inverse_kinematics([1e-7, 0.0, -0.4], LU, LF, swivel=0.0)
    np.testing.assert_allclose(below.elbow, near.elbow, atol=1e-6)
    assert below.elbow[0] < 0  # elbow behind the shoulder-wrist line


@pytest.mark.parametrize("target", [[0.56, 0.0, 0.0], [0.0, 0.4, 0.4], [0.02, 0.0, -0.01]])
def test_unreachable_targets_raise(target: list[float]) -> None:
    with pytest.raises(ParameterError, match=r"unreachable.*distance .* m.*reaches from 0.05 to 0.55 m"):
        inverse_kinematics(np.array([[0.3, 0.0, -0.2], target]), LU, LF)


def test_full_reach_is_the_straight_arm() -> None:
    sol = inverse_kinematics([0.0, -LU - LF, 0.0], LU, LF)
    assert sol.elbow_flexion == pytest.approx(0.0, abs=1e-6)
    _, wrist = forward_kinematics(sol.upper_arm, sol.forearm, LU, LF)
    np.testing.assert_allclose(wrist, [0.0, -LU - LF, 0.0], atol=1e-12)


# --- path motions -------------------------------------------------------------


def _distance_to_rounded_rectangle(xy: np.ndarray, a: float, b: float, rc: float) -> np.ndarray:
    """Unsigned distance to the boundary of a rectangle with half-sides a (x), b (y),
    corners rounded with radius rc (rounded-box signed distance)."""
    q = np.abs(xy) - np.array([a - rc, b - rc])
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return np.abs(outside + inside - rc)


def _wrist(motion, t, lu=LU, lf=LF):
    q_u, q_f = motion.orientations(t)
    return forward_kinematics(q_u, q_f, lu, lf)[1]


@pytest.mark.parametrize(("lu", "lf"), [(0.30, 0.25), (0.28, 0.23)])
def test_circle_wrist_on_the_designed_path_at_the_set_speed(lu: float, lf: float) -> None:
    m = Circle(upper_arm_length=lu, forearm_length=lf, period=6.0)
    t = 3.0 + np.arange(0, 12.0, 0.01)  # after the still period (2 s) and the ramp (1 s)
    w = _wrist(m, t, lu, lf)
    horiz = np.linalg.norm(w[:, :2] - [0.27, 0.0], axis=1)
    assert np.max(np.abs(horiz - 0.1)) < 1e-3
    assert np.max(np.abs(w[:, 2] + 0.30)) < 1e-3
    speed = np.linalg.norm(np.diff(w, axis=0), axis=1) / 0.01
    np.testing.assert_allclose(speed, 2 * math.pi * 0.1 / 6.0, rtol=1e-3)
    # one lap per period, counter-clockwise from above
    np.testing.assert_allclose(_wrist(m, t[:50] + 6.0, lu, lf), w[:50], atol=1e-9)
    ang = np.unwrap(np.arctan2(w[:, 1], w[:, 0] - 0.27))
    assert ang[-1] - ang[0] == pytest.approx(2 * math.pi * 2 * (1 - 0.01 / 12), rel=1e-3)


def test_rectangle_wrist_on_the_designed_path_at_the_set_speed() -> None:
    m = Rectangle(period=8.0)
    t = 3.0 + np.arange(0, 16.0, 0.005)
    w = _wrist(m, t)
    d = _distance_to_rounded_rectangle(w[:, :2] - [0.27, 0.0], 0.07, 0.10, 0.02)
    assert np.max(d) < 1e-3
    assert np.max(np.abs(w[:, 2] + 0.30)) < 1e-3
    # the sharp 0.2 x 0.14 m rectangle is within (sqrt 2 - 1) * r_c of the path
    sharp = np.abs(w[:, :2] - [0.27, 0.0]) - [0.07, 0.10]
    assert np.max(np.abs(np.max(sharp, axis=1))) < 0.0084
    assert np.ptp(w[:, 0]) == pytest.approx(0.14, abs=1e-4)
    assert np.ptp(w[:, 1]) == pytest.approx(0.20, abs=1e-4)
    perimeter = 2 * (0.2 + 0.14) - 8 * 0.02 + 2 * math.pi * 0.02
    speed = np.linalg.norm(np.diff(w, axis=0), axis=1) / 0.005
    np.testing.assert_allclose(speed, perimeter / 8.0, rtol=1e-3)
    assert m.speed == pytest.approx(perimeter / 8.0)
    # accelerations stay bounded by v^2 / r_c (finite differences, small slack)
    acc = np.linalg.norm(np.diff(w, 2, axis=0), axis=1) / 0.005**2
    assert np.max(acc) < 1.2 * (perimeter / 8.0) ** 2 / 0.02


@pytest.mark.parametrize("name", ["circle", "rectangle"])
def test_path_motion_is_smooth_from_the_starting_pose(name: str) -> None:
    m = make_motion(name)
    rate = 100.0
    t = np.arange(0.0, 10.0, 1.0 / rate)
    q_u, q_f = m.orientations(t)
    still = t < m.static_duration
    assert np.max(quat.angle_between(q_u[still], STARTING_POSES["paper"]["upper_arm"])) < 1e-12
    for q in (q_u, q_f):
        step = quat.angle_between(q[1:], q[:-1])
        assert np.max(step) < math.radians(1.5)  # < 150 deg/s everywhere
        rate_ = step * rate
        assert np.max(np.abs(np.diff(rate_))) < math.radians(10)  # no jump in angular rate
    # the wrist leaves the starting position continuously and joins the path
    w = _wrist(m, t)
    assert np.max(np.linalg.norm(np.diff(w, axis=0), axis=1)) < 0.004
    on_path = t >= m.static_duration + m.ramp_duration
    np.testing.assert_allclose(w[on_path], m.path_position(t[on_path]), atol=1e-9)


def test_path_motions_registered_and_check_reach() -> None:
    assert MOTIONS["circle"] is Circle and MOTIONS["rectangle"] is Rectangle
    with pytest.raises(ParameterError, match="leaves the arm's reach"):
        Circle(upper_arm_length=0.22, forearm_length=0.18)
    with pytest.raises(ParameterError, match="corner_radius"):
        Rectangle(corner_radius=0.08)


def test_source_passes_segment_lengths_to_path_motions() -> None:
    src = SyntheticArmSource(
        motion="circle", duration=5.0, sensor_model="ideal", upper_arm_length=0.28,
        forearm_length=0.24, period=4.0,
    )
    rec = next(src.recordings([0]))
    wrist = rec.truth.joint_positions["wrist"]
    after = rec.time >= 3.0
    horiz = np.linalg.norm(wrist[after, :2] - [0.27, 0.0], axis=1)
    assert np.max(np.abs(horiz - 0.1)) < 1e-3
    assert rec.meta["motion"]["upper_arm_length"] == 0.28
    # the existing motions take no geometry; an unreachable path fails at construction
    assert "upper_arm_length" not in next(
        SyntheticArmSource(motion="elevation", duration=3.0, sensor_model="ideal").recordings([0])
    ).meta["motion"]
    with pytest.raises(ParameterError, match="leaves the arm's reach"):
        SyntheticArmSource(motion="rectangle", upper_arm_length=0.2, forearm_length=0.2)


@pytest.mark.parametrize("name", ["circle", "rectangle"])
def test_every_subject_puts_the_wrist_on_the_designed_path(name: str) -> None:
    """Independent of the simulator's own record: forward kinematics (rotation-matrix
    columns) of the simulated segment orientations with each subject's lengths lands
    within a millimetre of the designed path, and on the desk plane."""
    from fusionlab.sources.synthetic.subjects import SUBJECTS

    src = SyntheticArmSource(motion=name, duration=12.0, sensor_model="ideal",
                             subjects=tuple(SUBJECTS), period=6.0)
    for rec in src.recordings([0]):
        lu, lf = (rec.meta["true_segment_lengths"][s] for s in ("upper_arm", "forearm"))
        seg = rec.truth.segment_orientations
        wrist = (lu * quat.to_matrix(seg["upper_arm"])[:, :, 0]
                 + lf * quat.to_matrix(seg["forearm"])[:, :, 0])
        on_path = rec.time >= 3.0  # after the still period and the ramp
        designed = rec.truth.joint_positions["wrist_path"]
        assert np.max(np.linalg.norm(wrist - designed, axis=1)) < 1e-3
        np.testing.assert_allclose(wrist[on_path, 2], -0.30, atol=1e-3)
        if name == "circle":
            horiz = np.linalg.norm(wrist[on_path, :2] - [0.27, 0.0], axis=1)
            assert np.max(np.abs(horiz - 0.1)) < 1e-3
