"""The five daily activities of the paper's Task 2 as simulator motions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.kinematics.arm import STARTING_POSES, forward_kinematics
from fusionlab.sources.synthetic.activities import (
    DAILY_ACTIVITIES,
    Drink,
    HandToMouth,
    Reach,
)
from fusionlab.sources.synthetic.motion import MOTIONS, make_motion
from fusionlab.sources.synthetic.source import SyntheticArmSource

Q_U0 = STARTING_POSES["paper"]["upper_arm"]
Q_F0 = STARTING_POSES["paper"]["forearm"]
NEW = ["reach", "hand_to_mouth", "drink"]


def test_all_five_activities_are_registered() -> None:
    assert set(DAILY_ACTIVITIES) <= set(MOTIONS)
    assert MOTIONS["reach"] is Reach
    assert MOTIONS["hand_to_mouth"] is HandToMouth
    assert MOTIONS["drink"] is Drink


@pytest.mark.parametrize("name", NEW)
def test_cycles_start_and_end_in_the_starting_pose(name: str) -> None:
    m = make_motion(name, period=5.0)
    ends = m.static_duration + 5.0 * np.arange(0, 5)  # cycle boundaries (blend is 1 after 1 s)
    q_u, q_f = m.orientations(ends[1:])
    assert np.max(quat.angle_between(q_u, Q_U0)) < 1e-9
    assert np.max(quat.angle_between(q_f, Q_F0)) < 1e-9
    # periodic after the ramp
    t = m.static_duration + 1.0 + np.linspace(0.0, 5.0, 101)
    a_u, a_f = m.orientations(t)
    b_u, b_f = m.orientations(t + 10.0)
    assert np.max(quat.angle_between(a_u, b_u)) < 1e-9
    assert np.max(quat.angle_between(a_f, b_f)) < 1e-9


@pytest.mark.parametrize("name", NEW)
def test_joint_angles_are_c2_smooth(name: str) -> None:
    m = make_motion(name)
    h = 1e-3
    t = np.arange(0.0, m.static_duration + 1.0 + 2 * m.period, h)
    sh, beta, rho = m.joint_angles(t)
    angles = np.column_stack([sh, beta, rho])
    d1 = np.diff(angles, axis=0) / h
    d2 = np.diff(angles, 2, axis=0) / h**2
    d3 = np.diff(angles, 3, axis=0) / h**3
    # bounded second differences and bounded third differences: no jump in
    # velocity or acceleration anywhere (a jump of size J in the acceleration would
    # show as a third difference of about J / h)
    assert np.max(np.abs(d1)) < math.radians(400)
    assert np.max(np.abs(d2)) < math.radians(3000)
    assert np.max(np.abs(d3)) < math.radians(60000)


@pytest.mark.parametrize(
    ("name", "elbow_range", "flexion_peak"),
    [("reach", (20, 90), 80), ("hand_to_mouth", (90, 140), 45), ("drink", (50, 135), 50)],
)
def test_ranges_are_the_documented_ones(
    name: str, elbow_range: tuple[float, float], flexion_peak: float
) -> None:
    m = make_motion(name)
    t = np.linspace(m.static_duration + 1.0, m.static_duration + 1.0 + m.period, 4001)
    a = m.anatomical_angles(m.motion_time(t))
    assert a[:, 3].min() == pytest.approx(elbow_range[0], abs=0.01)
    assert a[:, 3].max() == pytest.approx(elbow_range[1], abs=0.01)
    assert a[:, 0].max() == pytest.approx(flexion_peak, abs=0.01)
    # and the composed joint angles are those: elbow flexion is the angle between segments
    q_u, q_f = m.orientations(t)
    x_u = quat.rotate(q_u, [1.0, 0.0, 0.0])
    x_f = quat.rotate(q_f, [1.0, 0.0, 0.0])
    between = np.degrees(np.arccos(np.clip((x_u * x_f).sum(axis=1), -1, 1)))
    np.testing.assert_allclose(between, a[:, 3], atol=1e-6)
    # shoulder flexion only: the upper arm's elevation from hanging reaches the peak
    elevation = np.degrees(np.arccos(np.clip(-x_u[:, 2], -1, 1)))
    assert elevation.max() >= flexion_peak - 0.01


def test_hand_to_mouth_and_reach_end_where_they_should() -> None:
    """The wrist reaches forward near shoulder height, and up and medial to the face."""
    for name, lo, hi in (
        ("reach", [0.45, -0.15, -0.05], [0.56, 0.0, 0.05]),
        ("hand_to_mouth", [0.10, 0.08, 0.0], [0.20, 0.16, 0.08]),
    ):
        m = make_motion(name)
        t = m.static_duration + np.array([0.4 * m.period])  # during the hold
        q_u, q_f = m.orientations(t)
        _, wrist = forward_kinematics(q_u, q_f, 0.30, 0.25)
        assert np.all(wrist[0] >= lo) and np.all(wrist[0] <= hi), (name, wrist)


@pytest.mark.parametrize(("lu", "lf"), [(0.26, 0.22), (0.34, 0.28)])
def test_activities_simulate_for_other_subjects(lu: float, lf: float) -> None:
    for name in DAILY_ACTIVITIES:
        src = SyntheticArmSource(
            motion=name, duration=6.0, rate=25.0, sensor_model="ideal",
            upper_arm_length=lu, forearm_length=lf,
        )
        rec = next(src.recordings([1]))
        elbow = rec.truth.joint_positions["elbow"]
        wrist = rec.truth.joint_positions["wrist"]
        np.testing.assert_allclose(np.linalg.norm(elbow, axis=1), lu, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(wrist - elbow, axis=1), lf, atol=1e-12)
        moved = np.max(np.linalg.norm(wrist - wrist[0], axis=1))
        assert moved > 0.1, name
        for s in rec.sensors.values():
            assert np.all(np.isfinite(s.acc)) and np.all(np.isfinite(s.gyr))


def test_period_is_validated() -> None:
    from fusionlab.errors import ParameterError

    with pytest.raises(ParameterError, match="period"):
        make_motion("drink", period=-1.0)
    with pytest.raises(ParameterError, match="amplitude_deg is not used"):
        SyntheticArmSource(motion="reach", amplitude_deg=30.0)
