"""fusionlab-dfjimu against dfjimu called directly, the simulator's truth and the conformance kit."""

from __future__ import annotations

import math
import sys
from functools import cache

import dfjimu
import numpy as np
import pytest
from dfjimu.utils.common import quat2matrix, quatmultiply
from fusionlab_dfjimu.ball_joint import DfjimuAcc, advanced, heading_offsets

from fusionlab import quaternion as quat
from fusionlab.analysis import metrics
from fusionlab.constraints import SensorJoint
from fusionlab.errors import (
    FusionlabWarning,
    InputDataError,
    MissingDependencyError,
    ParameterError,
)
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.joints import Joint
from fusionlab.recording import Recording
from fusionlab.runner import estimate_sensors
from fusionlab.sources.synthetic.source import SyntheticArmSource
from fusionlab.testing import check_plugin_registration, parametrize_constraint_checks

#: gyroscope noise for the MAP smoother (dfjimu's map_acc needs one), rad/s
MAP_NOISE = 0.005


@parametrize_constraint_checks({
    "dfjimu-acc": DfjimuAcc,
    "dfjimu-acc, MAP": lambda: DfjimuAcc(solver="map", gyr_noise_std=MAP_NOISE),
})
def test_conformance(constraint_factory, check):
    check(constraint_factory)


def test_registered_through_the_entry_point():
    check_plugin_registration("fusionlab-dfjimu", {"dfjimu-acc": DfjimuAcc}, kind="constraint")


def test_dfjimu_uses_fusionlabs_quaternion_convention():
    # (w, x, y, z), Hamilton product, sensor -> reference: nothing to convert
    rng = np.random.default_rng(2)
    p, q = quat.normalize(rng.normal(size=(2, 50, 4)))
    v = rng.normal(size=(50, 3))
    assert np.allclose(quatmultiply(p, q), quat.multiply(p, q), atol=1e-15)
    assert np.allclose(np.einsum("nij,nj->ni", quat2matrix(p), v), quat.rotate(p, v), atol=1e-14)


@cache
def trial(seed: int = 1, sensor_model: str = "ideal", trunk_deg: float = 12.0) -> Recording:
    """60 s, trunk, upper arm and forearm; the leaning trunk carries the shoulder."""
    source = SyntheticArmSource(motion="joint_exercise", duration=60.0, sensor_model=sensor_model,
                                trunk_motion_deg=trunk_deg, trunk_period=4.0, trunk_sensor=True)
    return next(iter(source.recordings([seed])))


@cache
def kf(seed: int = 1, sensor_model: str = "ideal", trunk_deg: float = 12.0) -> dict[str, np.ndarray]:
    return estimate_sensors(ZhouHuKF(), trial(seed, sensor_model, trunk_deg), "static")


def shoulder(rec: Recording, declared: bool = True) -> tuple[SensorJoint, ...]:
    centers = rec.meta["joint_centers"]["shoulder"] if declared else None
    return (SensorJoint(Joint("shoulder", "spherical", "trunk", "upper_arm", centers=centers), "trunk", "upper_arm"),)


def direct_inputs(rec: Recording, q: dict[str, np.ndarray], shift: bool = True, sign: float = -1.0):
    """dfjimu's inputs made by hand: the child turned to start at the parent, r = sign · c."""
    a, b = rec.sensors["trunk"], rec.sensors["upper_arm"]
    m = quat.multiply(quat.conjugate(q["trunk"][0]), q["upper_arm"][0])
    c_a, c_b = (np.asarray(c, dtype=float) for c in rec.meta["joint_centers"]["shoulder"])
    g1, g2 = a.gyr, quat.rotate(m, b.gyr)
    if shift:
        g1, g2 = np.vstack([g1[1:], g1[-1:]]), np.vstack([g2[1:], g2[-1:]])
    return m, (g1, g2, a.acc, quat.rotate(m, b.acc), sign * c_a, sign * quat.rotate(m, c_b))


def corrected_child(q: dict[str, np.ndarray], q1, q2, m) -> np.ndarray:
    q_r = quat.multiply(quat.multiply(quat.conjugate(q1), q2), m)
    delta = heading_offsets(q["trunk"], q["upper_arm"], q_r)
    return quat.normalize(quat.multiply(quat.from_rotvec(delta[:, None] * np.array([0.0, 0.0, 1.0])), q["upper_arm"]))


def relative_rms_deg(rec: Recording, q_parent, q_child, first: int = 0) -> float:
    truth = rec.truth.sensor_orientations
    e = metrics.relative_heading_error(q_parent, truth["trunk"], q_child, truth["upper_arm"])
    return math.degrees(float(np.sqrt(np.mean(e[first:] ** 2))))


def relative_orientation_rms_deg(rec: Recording, q1, q2, m) -> float:
    truth = rec.truth.sensor_orientations
    q_r = quat.multiply(quat.multiply(quat.conjugate(q1), q2), m)
    true_r = quat.multiply(quat.conjugate(truth["trunk"]), truth["upper_arm"])
    return math.degrees(float(np.sqrt(np.mean(quat.angle_between(q_r, true_r) ** 2))))


# -- equal to dfjimu ---------------------------------------------------------------------


def test_mekf_equals_dfjimu_called_directly():
    rec, q = trial(), kf()
    result = DfjimuAcc().apply(rec.sensors, q, rate=rec.rate, joints=shoulder(rec))
    assert result.ok, result.failures
    m, args = direct_inputs(rec, q)
    q1, q2 = dfjimu.mekf_acc(*args, Fs=rec.rate, q_init=q["trunk"][0])
    assert np.max(np.abs(result.orientations["upper_arm"] - corrected_child(q, q1, q2, m))) < 1e-12
    assert np.array_equal(result.orientations["trunk"], q["trunk"])  # the parent is not touched
    assert np.array_equal(result.orientations["forearm"], q["forearm"])
    # and the heading across the shoulder follows the truth (ideal sensors: 0.9° RMS over 60 s)
    assert relative_rms_deg(rec, q["trunk"], result.orientations["upper_arm"]) < 1.5


def test_map_equals_dfjimu_called_directly():
    rec, q = trial(), kf()
    result = DfjimuAcc(solver="map", gyr_noise_std=MAP_NOISE, link_noise_var=0.02, initial_var=0.05).apply(
        rec.sensors, q, rate=rec.rate, joints=shoulder(rec))
    assert result.ok, result.failures
    m, args = direct_inputs(rec, q)
    q1, q2 = dfjimu.map_acc(*args, Fs=rec.rate, q_init=q["trunk"][0], cov_w=MAP_NOISE ** 2 * np.eye(6),
                            cov_i=0.05 * np.eye(3), cov_lnk=0.02 * np.eye(3))
    assert np.max(np.abs(result.orientations["upper_arm"] - corrected_child(q, q1, q2, m))) < 1e-12
    assert result.diagnostics["shoulder.converged"] == "yes"
    assert relative_rms_deg(rec, q["trunk"], result.orientations["upper_arm"]) < 1.0  # measured 0.4°


def test_estimated_lever_arms_equal_dfjimu_and_the_truth():
    rec, q = trial(), kf()
    result = DfjimuAcc().apply(rec.sensors, q, rate=rec.rate, joints=shoulder(rec, declared=False))
    assert result.ok, result.failures
    m, args = direct_inputs(rec, q)
    r1, r2 = dfjimu.estimate_lever_arms(*args[:4], rec.rate)
    c_a, c_b = result.joint_centers["shoulder"]
    assert np.allclose(c_a, -r1, atol=1e-12)
    assert np.allclose(c_b, -quat.rotate(quat.conjugate(m), r2), atol=1e-12)  # back in the upper-arm sensor's frame
    q1, q2 = dfjimu.mekf_acc(*args[:4], Fs=rec.rate, q_init=q["trunk"][0])
    assert np.max(np.abs(result.orientations["upper_arm"] - corrected_child(q, q1, q2, m))) < 1e-12
    true_a, true_b = (np.asarray(c) for c in rec.meta["joint_centers"]["shoulder"])
    # ideal sensors: measured 2.8 mm (upper arm) and 6.3 mm (trunk, which turns less)
    assert np.linalg.norm(c_b - true_b) < 0.005
    assert np.linalg.norm(c_a - true_a) < 0.01
    assert result.diagnostics["shoulder.centers"].startswith("estimated")


def test_the_conversions_matter():
    # dfjimu's r points from the centre to the sensor, and it integrates with the previous
    # gyroscope sample: handing it fusionlab's c and samples unchanged is wrong
    rec, q = trial(), kf()
    results = {}
    for label, kw in (("converted", {}), ("c as r", {"sign": 1.0}), ("unshifted", {"shift": False})):
        m, args = direct_inputs(rec, q, **kw)
        q1, q2 = dfjimu.mekf_acc(*args, Fs=rec.rate, q_init=q["trunk"][0])
        results[label] = relative_orientation_rms_deg(rec, q1, q2, m)
    assert results["converted"] < 1.5  # measured 0.9°
    assert results["c as r"] > 10.0
    assert results["unshifted"] > 2.0 * results["converted"]  # measured 3.0°


def test_advanced_gyroscope():
    g = np.arange(12.0).reshape(4, 3)
    assert np.array_equal(advanced(g), np.array([g[1], g[2], g[3], g[3]]))


# -- reported clearly -------------------------------------------------------------------------


def test_unobservable_when_the_joint_centre_does_not_accelerate():
    rec, q = trial(trunk_deg=0.0), kf(trunk_deg=0.0)
    result = DfjimuAcc().apply(rec.sensors, q, rate=rec.rate, joints=shoulder(rec))
    (failure,) = result.failures
    assert failure.startswith("shoulder: relative heading unobservable: the joint centre's horizontal acceleration")
    assert result.diagnostics["shoulder.horizontal_acc_rms"] < 0.01
    assert np.array_equal(result.orientations["upper_arm"], q["upper_arm"])
    moving = DfjimuAcc().apply(trial().sensors, kf(), rate=rec.rate, joints=shoulder(rec))
    assert moving.diagnostics["shoulder.horizontal_acc_rms"] > 0.2
    # MTx-like noise alone stays below the limit (measured 0.066), the moving trunk above it (0.26)
    for trunk_deg, unobservable in ((0.0, True), (12.0, False)):
        rec, q = trial(1, "mtx", trunk_deg), kf(1, "mtx", trunk_deg)
        result = DfjimuAcc().apply(rec.sensors, q, rate=rec.rate, joints=shoulder(rec))
        assert bool(result.failures) == unobservable, result.diagnostics


def test_bad_settings_and_data_are_named():
    with pytest.raises(ParameterError, match="solver 'map' needs gyr_noise_std"):
        DfjimuAcc(solver="map")
    with pytest.raises(ParameterError, match="solver must be 'mekf' or 'map'"):
        DfjimuAcc(solver="ekf")
    with pytest.raises(ParameterError, match="gyr_bias must be 'none' or 'static'"):
        DfjimuAcc(gyr_bias=True)
    rec, q = trial(), kf()
    short = {k: v[:4] for k, v in q.items()}
    imu = {k: type(v)(v.time[:4], v.gyr[:4], v.acc[:4], None, v.placement) for k, v in rec.sensors.items()}
    with pytest.raises(InputDataError, match="needs at least 5 samples"):
        DfjimuAcc().apply(imu, short, rate=rec.rate, joints=shoulder(rec))
    with pytest.raises(RuntimeError, match="offline"):
        method = DfjimuAcc()
        method.reset(rec.rate, shoulder(rec), tuple(q))
        method.update({}, {})


def test_a_missing_dfjimu_is_reported_with_what_to_install(monkeypatch):
    rec, q = trial(), kf()
    monkeypatch.setitem(sys.modules, "dfjimu", None)  # import dfjimu now raises ImportError
    with pytest.raises(MissingDependencyError, match="dfjimu-acc needs the dfjimu package") as info:
        DfjimuAcc().apply(rec.sensors, q, rate=rec.rate, joints=shoulder(rec))
    assert "pip install dfjimu==0.4.1" in info.value.hint


def test_in_a_scenario_an_unobservable_shoulder_fails_its_run_only():
    from fusionlab.registry import build_registry
    from fusionlab.runner import compare

    centers = [list(c) for c in trial().meta["joint_centers"]["shoulder"]]
    doc = {
        "scenario": {"name": "shoulder", "repetitions": 1, "seed": 4, "initial_orientation": "static"},
        "sources": [{"name": "synthetic-arm", "label": "arm",
                     "params": {"motion": "joint_exercise", "duration": 30.0, "trunk_motion_deg": 0.0,
                                "trunk_sensor": True}}],
        "estimators": [{"name": "zhou-hu-kf", "label": "kf"}],
        "constraints": [{"name": "dfjimu-acc", "label": "dfjimu"}],
        "body_model": {"name": "upper-limb", "params": {"trunk": True, "joints": {
            "shoulder": {"type": "spherical", "centers": centers}}}},
    }
    with pytest.warns(FusionlabWarning, match=r"failed in every run: kf \+ dfjimu"):
        result = compare(doc, registry=build_registry())
    outcomes = {o.estimator: o for o in result.outcomes}
    assert outcomes["kf"].ok
    assert not outcomes["kf + dfjimu"].ok
    assert "relative heading unobservable" in str(outcomes["kf + dfjimu"].error)
