"""fusionlab-qmt against qmt called directly, the simulator's truth and the conformance kit."""

from __future__ import annotations

import math
import sys
from functools import cache

import numpy as np
import pytest
import qmt
from fusionlab_qmt.heading import QmtHeading, aligning_rotation, olsson_axes
from scipy.spatial.transform import Rotation

from fusionlab import quaternion as quat
from fusionlab.analysis import metrics
from fusionlab.constraints import SensorJoint
from fusionlab.errors import InputDataError, MissingDependencyError, ParameterError
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.joints import Joint
from fusionlab.recording import Recording
from fusionlab.runner import estimate_sensors
from fusionlab.sources.synthetic.source import SyntheticArmSource
from fusionlab.testing import check_plugin_registration, parametrize_constraint_checks
from fusionlab.testing.chain_signals import ChainSignal, chain_signal
from fusionlab.testing.constraint_checks import offset_inputs


class QmtHingeOnly(QmtHeading):
    """The same method on hinge joints only (the conformance kit then checks the hinge signal alone)."""

    joint_types = ("hinge",)


@parametrize_constraint_checks(
    {"qmt-heading": QmtHeading, "qmt-heading, hinges only": QmtHingeOnly},
    expected_failures={"qmt-heading": {"check_constraint_heading_invariance": (
        "qmt's 2-DoF start-up chooses between δ and δ+π by comparing two nearly equal costs (the Euler "
        "constraint barely tells them apart in the first windows), so round-off decides and a common 70° turn "
        "of the inputs changes the first 2 s of the output by up to 124°; from then on the outputs agree "
        "(0.63° RMS relative heading after 15 s either way). The hinge passes (the second entry)")}},
)
def test_conformance(constraint_factory, check):
    check(constraint_factory)


def test_registered_through_the_entry_point():
    check_plugin_registration("fusionlab-qmt", {"qmt-heading": QmtHeading}, kind="constraint")


def test_qmt_uses_fusionlabs_quaternion_convention():
    # (w, x, y, z), Hamilton product, sensor -> reference: nothing to convert
    rng = np.random.default_rng(1)
    p, q = quat.normalize(rng.normal(size=(2, 50, 4)))
    v = rng.normal(size=(50, 3))
    assert np.allclose(qmt.qmult(p, q), quat.multiply(p, q), atol=1e-15)
    assert np.allclose(qmt.rotate(p, v), quat.rotate(p, v), atol=1e-14)
    assert np.allclose(qmt.quatFromAngleAxis(0.3, [0, 0, 1]), quat.from_rotvec([0.0, 0.0, 0.3]), atol=1e-15)


def direct(s: ChainSignal, q: dict[str, np.ndarray], joint: np.ndarray, child: np.ndarray | None = None,
           gyr_child: np.ndarray | None = None):
    """qmt.headingCorrection called as its documentation shows, qmt's default settings."""
    t = np.arange(s.n_samples) / s.rate
    return qmt.headingCorrection(s.imu["upper_arm"].gyr, s.imu["forearm"].gyr if gyr_child is None else gyr_child,
                                 q["upper_arm"], q["forearm"] if child is None else child, t, joint, None)


@cache
def inputs(kind: str) -> tuple[ChainSignal, dict[str, np.ndarray]]:
    s = chain_signal(kind)
    return s, offset_inputs(s, QmtHeading())


def relative_rms_deg(s: ChainSignal, q_parent, q_child, first: int = 375) -> float:
    e = metrics.relative_heading_error(q_parent, s.truth["upper_arm"], q_child, s.truth["forearm"])
    return math.degrees(float(np.sqrt(np.mean(e[first:] ** 2))))


# -- equal to qmt ---------------------------------------------------------------------


def test_two_dof_equals_qmt_called_directly():
    s, q = inputs("2dof")
    result = QmtHeading().apply(s.imu, q, rate=s.rate, joints=s.joints)
    corrected, _, delta_filt, rating, _ = direct(s, q, np.array(s.joints[0].axes))
    assert np.max(np.abs(result.orientations["forearm"] - quat.normalize(corrected))) < 1e-12
    assert np.array_equal(result.orientations["upper_arm"], q["upper_arm"])
    assert np.allclose(result.series["elbow.heading_offset"], delta_filt, atol=0, rtol=0)
    assert np.allclose(result.series["elbow.rating"], rating, atol=0, rtol=0)


def test_a_hinge_with_different_axis_coordinates_equals_qmt_on_the_turned_child():
    # fusionlab's hinge has the axis in each sensor's frame, (0, 0, -1) and (0, 1, 0) here;
    # qmt's 1-DoF correction takes one vector for both: the plugin turns the child's frame
    s, q = inputs("hinge")
    ja, jb = (np.asarray(a) for a in s.joints[0].axes)
    assert np.degrees(np.arccos(ja @ jb)) > 45.0
    result = QmtHeading().apply(s.imu, q, rate=s.rate, joints=s.joints)
    # the same turn, made independently: scipy's alignment of j_child onto j_parent
    m = np.roll(Rotation.align_vectors([ja], [jb])[0].as_quat(), 1)
    assert np.allclose(quat.rotate(m, jb), ja, atol=1e-12)
    corrected, _, delta_filt, _, _ = direct(s, q, ja, child=quat.multiply(q["forearm"], quat.conjugate(m)),
                                            gyr_child=quat.rotate(m, s.imu["forearm"].gyr))
    assert np.max(quat.angle_between(result.orientations["forearm"], quat.multiply(corrected, m))) < 1e-9
    assert np.max(np.abs(result.series["elbow.heading_offset"] - delta_filt)) < 1e-9  # the turns' round-off
    assert relative_rms_deg(s, q["upper_arm"], result.orientations["forearm"]) < 1.0
    # without the turn, qmt reads the parent's axis coordinates in the child's frame: wrong
    naive, *_ = direct(s, q, ja)
    assert relative_rms_deg(s, q["upper_arm"], naive) > 10.0


def test_a_hinge_with_equal_axis_coordinates_is_handed_to_qmt_as_it_is():
    s, q = inputs("hinge")
    ja, jb = (np.asarray(a) for a in s.joints[0].axes)
    m = aligning_rotation(jb, ja)
    # the forearm sensor re-expressed so that the axis reads j_parent in both frames
    child = quat.multiply(q["forearm"], quat.conjugate(m))
    imu = dict(s.imu)
    f = s.imu["forearm"]
    imu["forearm"] = type(f)(f.time, quat.rotate(m, f.gyr), quat.rotate(m, f.acc), None, f.placement)
    joints = (SensorJoint(Joint("elbow", "hinge", "upper_arm", "forearm", axes=(ja, ja)), "upper_arm", "forearm"),)
    result = QmtHeading().apply(imu, {**q, "forearm": child}, rate=s.rate, joints=joints)
    corrected, *_ = direct(s, {**q, "forearm": child}, ja, gyr_child=imu["forearm"].gyr)
    assert np.max(np.abs(result.orientations["forearm"] - quat.normalize(corrected))) < 1e-12


def test_settings_reach_qmt():
    s, q = inputs("2dof")
    method = QmtHeading(window_time=4.0, tau_delta=2.0, constraint="euler", stillness_threshold_deg_s=2.0)
    settings = method.est_settings("2dof")
    assert settings["windowTime"] == 4.0 and settings["tauDelta"] == 2.0 and settings["constraint"] == "euler"
    assert settings["stillnessThreshold"] == pytest.approx(math.radians(2.0))
    result = method.apply(s.imu, q, rate=s.rate, joints=s.joints)
    t = np.arange(s.n_samples) / s.rate
    corrected, *_ = qmt.headingCorrection(s.imu["upper_arm"].gyr, s.imu["forearm"].gyr, q["upper_arm"],
                                          q["forearm"], t, np.array(s.joints[0].axes), None, estSettings=settings)
    assert np.max(np.abs(result.orientations["forearm"] - quat.normalize(corrected))) < 1e-12


# -- Olsson's joint axis -------------------------------------------------------------------


@cache
def hinge_arm(sensor_model: str, seed: int = 3) -> Recording:
    source = SyntheticArmSource(motion="joint_exercise", duration=40.0, sensor_model=sensor_model,
                                motion_params={"pronation_deg": 0.0})
    return next(iter(source.recordings([seed])))


def test_estimated_hinge_axes_equal_qmt_and_the_truth():
    for model, limit in (("ideal", 0.5), ("mtx", 2.0)):
        rec = hinge_arm(model)
        q = estimate_sensors(ZhouHuKF(), rec, "static")
        joints = (SensorJoint(Joint("elbow", "hinge", "upper_arm", "forearm"), "upper_arm", "forearm"),)
        result = QmtHeading().apply(rec.sensors, q, rate=rec.rate, joints=joints)
        assert result.ok, result.failures
        ja, jb = result.joint_axes["elbow"]
        a, b = rec.sensors["upper_arm"], rec.sensors["forearm"]
        with np.errstate(all="ignore"):  # qmt divides by |ω| = 0 at still samples
            direct_a, direct_b = qmt.jointAxisEstHingeOlsson(a.acc, b.acc, a.gyr, b.gyr, estSettings={"w0": 50.0})
        for got, ref in ((ja, direct_a), (jb, direct_b)):
            assert abs(abs(float(got @ np.ravel(ref))) - 1.0) < 1e-12  # qmt's axis, up to the sign convention
        true_a, true_b = (np.asarray(v) for v in rec.meta["joint_axes"]["elbow"]["hinge"])
        # fusionlab's sign: both point the same way in the world (so the true axes, sign included)
        assert np.degrees(np.arccos(min(1.0, ja @ true_a))) < limit
        assert np.degrees(np.arccos(min(1.0, jb @ true_b))) < limit
        assert result.diagnostics["elbow.axes"].startswith("estimated")
        if model == "mtx":  # and the heading across the elbow follows, from the 6D filter's drift
            e = metrics.relative_heading_error(q["upper_arm"], rec.truth.sensor_orientations["upper_arm"],
                                               result.orientations["forearm"], rec.truth.sensor_orientations["forearm"])
            assert math.degrees(float(np.sqrt(np.mean(e[375:] ** 2)))) < 2.0


def test_olsson_output_stays_off_the_terminal(capsys):
    rec = hinge_arm("ideal")
    a, b = rec.sensors["upper_arm"], rec.sensors["forearm"]
    ja, jb = olsson_axes(qmt, a.gyr, a.acc, b.gyr, b.acc)
    assert ja.shape == jb.shape == (3,)
    assert capsys.readouterr().out == ""


def test_a_two_dof_joint_without_axes_is_a_failure():
    s, q = inputs("2dof")
    joints = (SensorJoint(Joint("elbow", "2dof", "upper_arm", "forearm"), "upper_arm", "forearm"),)
    result = QmtHeading().apply(s.imu, q, rate=s.rate, joints=joints)
    (failure,) = result.failures
    assert failure == "elbow: qmt estimates the axes of hinge joints only; declare the axes of this 2dof joint"
    assert np.array_equal(result.orientations["forearm"], q["forearm"])


# -- reported clearly -------------------------------------------------------------------------


def test_a_rate_qmt_cannot_decimate_is_named():
    s, q = inputs("hinge")
    with pytest.raises(InputDataError, match=r"sample rate 286 Hz is not a multiple of data_rate 5 Hz") as info:
        QmtHeading().apply(s.imu, q, rate=286.0, joints=s.joints)
    assert "2 or 11" in info.value.hint
    with pytest.raises(InputDataError, match=r"constraint 'gyro' is not one of qmt's for a hinge joint"):
        QmtHeading(constraint="gyro").apply(s.imu, q, rate=s.rate, joints=s.joints)
    short = {k: v[:150] for k, v in q.items()}
    imu = {k: type(v)(v.time[:150], v.gyr[:150], v.acc[:150], None, v.placement) for k, v in s.imu.items()}
    with pytest.raises(InputDataError, match=r"needs more than window_time = 8 s of samples, got 6 s"):
        QmtHeading().apply(imu, short, rate=s.rate, joints=s.joints)
    with pytest.raises(ParameterError, match="axes must be 'declared' or 'estimate'"):
        QmtHeading(axes="olsson")
    with pytest.raises(RuntimeError, match="offline"):
        m = QmtHeading()
        m.reset(s.rate, s.joints, tuple(q))
        m.update({}, {})


def test_an_error_inside_qmt_is_a_failure_with_its_message():
    # qmt 0.2.4's 2-DoF gyro constraint builds a ragged array and raises
    s, q = inputs("2dof")
    result = QmtHeading(constraint="gyro").apply(s.imu, q, rate=s.rate, joints=s.joints)
    (failure,) = result.failures
    assert failure.startswith("elbow: qmt.headingCorrection failed (gyro constraint): ValueError: ")
    assert np.array_equal(result.orientations["forearm"], q["forearm"])


def test_a_missing_qmt_is_reported_with_what_to_install(monkeypatch):
    s, q = inputs("hinge")
    monkeypatch.setitem(sys.modules, "qmt", None)  # import qmt now raises ImportError
    with pytest.raises(MissingDependencyError, match="qmt-heading needs the qmt package") as info:
        QmtHeading().apply(s.imu, q, rate=s.rate, joints=s.joints)
    assert "pip install qmt==0.2.4" in info.value.hint
