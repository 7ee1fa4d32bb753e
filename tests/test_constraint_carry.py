"""A joint correction carries the segments below it (fusionlab.constraints.base,
carry_descendants): a shoulder-only method turns the forearm with the upper arm, so
the elbow keeps the relative orientation the estimators gave it."""

from __future__ import annotations

import math
from functools import cache
from itertools import pairwise

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis import metrics
from fusionlab.constraints.ball_joint import BallJointAcc
from fusionlab.constraints.base import SensorJoint, carry_descendants
from fusionlab.constraints.heading import TwoDofHeading
from fusionlab.constraints.stage import constrain_sensors
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.joints import Joint
from fusionlab.kinematics.upper_limb import UpperLimb
from fusionlab.recording import Recording
from fusionlab.runner import estimate_sensors
from fusionlab.sources.synthetic.source import SyntheticArmSource
from fusionlab.stream import SensorReading


@cache
def trial() -> Recording:
    """30 s of the joint exercise (a training motion), MTx errors, a trunk leaning 12°
    every 4 s: the shoulder's relative heading is observable and gets corrected."""
    source = SyntheticArmSource(motion="joint_exercise", duration=30.0, sensor_model="mtx", trunk_motion_deg=12.0,
                                trunk_period=4.0, trunk_sensor=True)
    return next(iter(source.recordings([4])))


@cache
def kf() -> dict[str, np.ndarray]:
    return estimate_sensors(ZhouHuKF(), trial(), "static")


def arm_joints(rec: Recording) -> tuple[SensorJoint, ...]:
    joints = (Joint("shoulder", "spherical", "trunk", "upper_arm", centers=rec.meta["joint_centers"]["shoulder"]),
              Joint("elbow", "2dof", "upper_arm", "forearm", axes=rec.meta["joint_axes"]["elbow"]["2dof"]))
    return tuple(SensorJoint(j, j.parent, j.child) for j in joints)


def relative(q: dict[str, np.ndarray], parent: str, child: str) -> np.ndarray:
    """(N, 4) child in the parent's frame, ``q_p^* ⊗ q_c``, sign fixed (w ≥ 0)."""
    r = quat.multiply(quat.conjugate(q[parent]), q[child])
    return r * np.where(r[:, :1] < 0.0, -1.0, 1.0)


def elbow_relative_heading_deg(rec: Recording, q: dict[str, np.ndarray]) -> np.ndarray:
    truth = rec.truth.sensor_orientations
    return np.degrees(metrics.relative_heading_error(q["upper_arm"], truth["upper_arm"], q["forearm"],
                                                     truth["forearm"]))


@pytest.mark.parametrize("relative_inclination", [False, True])
def test_a_shoulder_correction_leaves_the_elbow_as_the_estimators_had_it(relative_inclination):
    rec, q = trial(), kf()
    result = BallJointAcc(relative_inclination=relative_inclination).apply(rec.sensors, q, rate=rec.rate,
                                                                            joints=arm_joints(rec))
    assert result.ok, result.failures
    out = result.orientations
    # the shoulder was corrected (the upper arm turned by several degrees) ...
    assert np.max(np.abs(np.degrees(result.series["shoulder.heading_offset"]))) > 2.0
    assert np.degrees(quat.angle_between(out["upper_arm"], q["upper_arm"])).max() > 2.0
    # ... and the forearm turned with it: the elbow's relative orientation is unchanged
    assert np.max(np.abs(relative(out, "upper_arm", "forearm") - relative(q, "upper_arm", "forearm"))) < 1e-9
    assert np.array_equal(out["trunk"], q["trunk"])
    change = np.abs(elbow_relative_heading_deg(rec, out) - elbow_relative_heading_deg(rec, q))
    if relative_inclination:
        # a correction that also tilts the upper arm tilts the elbow's axes in the world, and
        # the relative-heading metric (a difference of world headings) moves a little with them
        assert np.max(change) < 0.05  # 0.017° measured
    else:  # a turn about the vertical: the elbow's relative heading exactly as it was
        assert np.max(change) < 1e-9


def test_the_online_path_carries_the_forearm_as_the_batch_path_does():
    rec, q = trial(), kf()
    joints = arm_joints(rec)
    batch = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=joints).orientations
    method = BallJointAcc()
    method.reset(rec.rate, joints, tuple(q))
    n = 400
    online = [method.update({s: SensorReading(d.gyr[k], d.acc[k], None) for s, d in rec.sensors.items()},
                            {s: v[k] for s, v in q.items()}) for k in range(n)]
    for s in q:
        assert np.max(np.abs(np.array([o[s] for o in online]) - batch[s][:n])) < 1e-12


def test_the_elbow_method_after_the_shoulder_finds_what_it_finds_alone():
    # the chain of the scenario: ball-joint-acc on the shoulder, then 2dof-heading on the
    # elbow. With the forearm carried, the elbow's offset does not move with the
    # shoulder's correction, so the elbow ends as the elbow method alone leaves it
    rec, q = trial(), kf()
    body = UpperLimb(trunk=True, joints={"shoulder": {"type": "spherical",
                                                      "centers": rec.meta["joint_centers"]["shoulder"]},
                                         "elbow": {"type": "2dof", "axes": rec.meta["joint_axes"]["elbow"]["2dof"]}})
    alone, _ = constrain_sensors([("e", TwoDofHeading())], rec, q, body)
    # the shoulder's heading alone: the elbow method's inputs differ by a common turn
    # about the vertical, which its offset does not depend on
    chain, _ = constrain_sensors([("s", BallJointAcc(relative_inclination=False)), ("e", TwoDofHeading())],
                                 rec, q, body)
    # (to rounding: the offset's Newton steps on inputs turned by a common heading)
    assert np.max(np.abs(relative(chain, "upper_arm", "forearm") - relative(alone, "upper_arm", "forearm"))) < 1e-8
    shoulder, _ = constrain_sensors([("s", BallJointAcc(relative_inclination=False))], rec, q, body)
    assert np.array_equal(chain["upper_arm"], shoulder["upper_arm"])
    # the relative orientation (the default) also tilts both segments a little, and the
    # elbow's offset moves with its axes' tilt (0.14° at most, measured)
    chain, _ = constrain_sensors([("s", BallJointAcc()), ("e", TwoDofHeading())], rec, q, body)
    moved = quat.angle_between(relative(chain, "upper_arm", "forearm"), relative(alone, "upper_arm", "forearm"))
    assert np.degrees(np.max(moved)) < 0.3


def _rz(deg: float) -> np.ndarray:
    return quat.from_rotvec([0.0, 0.0, math.radians(deg)])


@pytest.fixture
def chain4():
    """Four sensors a-b-c-d on three joints, random unit orientations (3 samples each)."""
    rng = np.random.default_rng(12)
    names = "abcd"
    joints = tuple(SensorJoint(Joint(f"j{i}", "hinge", p, c, axes=((0.0, 0.0, 1.0), (0.0, 0.0, 1.0))), p, c)
                   for i, (p, c) in enumerate(pairwise(names)))
    inputs = {s: quat.normalize(rng.normal(size=(3, 4))) for s in names}
    return joints, inputs


def test_a_joint_below_one_not_acted_on_keeps_the_method_relative_orientation(chain4):
    # the method acts on a-b and c-d: it turns b by 10°, and d by 5° relative to c as it
    # saw c; b-c is not its joint, so c turns with b, and d with c
    joints, q_in = chain4
    out = dict(q_in)
    out["b"] = quat.multiply(_rz(10.0), q_in["b"])
    out["d"] = quat.multiply(_rz(5.0), q_in["d"])
    final = carry_descendants(joints, {"j0", "j2"}, q_in, out)
    assert final["a"] is out["a"] and final["b"] is out["b"]
    assert np.allclose(relative(final, "b", "c"), relative(q_in, "b", "c"), atol=1e-12)
    assert np.allclose(relative(final, "c", "d"), relative(out, "c", "d"), atol=1e-12)
    assert np.allclose(final["c"], quat.multiply(_rz(10.0), q_in["c"]), atol=1e-12)


def test_nothing_corrected_passes_through_bit_for_bit(chain4):
    joints, q_in = chain4
    final = carry_descendants(joints, {"j1"}, q_in, dict(q_in))
    assert all(final[s] is q_in[s] for s in q_in)


def test_the_diagnostics_still_count_the_measurements():
    rec, q = trial(), kf()
    result = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=arm_joints(rec))
    h = result.series["shoulder.horizontal_acc"]
    measured = h[h > 0.0]
    assert len(measured) > 0.9 * len(h)
    assert result.diagnostics["shoulder.horizontal_acc_rms"] == pytest.approx(float(np.sqrt(np.mean(measured ** 2))))
