"""Scoring against a reference in another frame: fit, apply, and say so."""

from __future__ import annotations

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis.metrics import evaluate_orientations
from fusionlab.errors import ScenarioError
from fusionlab.recording import GroundTruth
from fusionlab.registry import build_registry
from fusionlab.runner import align_reference
from fusionlab.scenario import parse_scenario

from .fakes import FakePlugin


def _motion(n=600, seed=3):
    rng = np.random.default_rng(seed)
    rv = np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0)
    return quat.from_rotvec(rv)


def test_rotated_reference_is_aligned_and_reported():
    q_est = _motion()
    q_w = quat.from_rotvec([0.1, -0.3, 1.2])   # reference world -> ENU
    q_s = quat.from_rotvec([0.4, 0.2, -0.1])   # sensor -> marker cluster
    q_ref = quat.multiply(quat.conjugate(q_w), quat.multiply(q_est, quat.conjugate(q_s)))
    truth = GroundTruth(sensor_orientations={"imu": q_ref})
    before = {m.metric: m.value for m in evaluate_orientations(truth, {"imu": q_est})}
    assert before["rms_total"] > 20.0
    aligned, found = align_reference(truth, {"imu": q_est}, "world+sensor", first=0)
    after = {m.metric: m.value for m in evaluate_orientations(aligned, {"imu": q_est})}
    assert after["rms_total"] < 1e-6
    got = {m.metric: m.value for m in found}
    assert got["alignment_world"] == pytest.approx(np.degrees(np.linalg.norm([0.1, -0.3, 1.2])), abs=1e-4)
    assert got["alignment_sensor"] == pytest.approx(np.degrees(np.linalg.norm([0.4, 0.2, -0.1])), abs=1e-4)
    assert got["alignment_residual"] < 1e-6


def test_heading_only_alignment_leaves_inclination_alone():
    q_est = _motion(seed=5)
    q_ref = quat.multiply(quat.from_rotvec([0, 0, -0.8]), q_est)
    truth = GroundTruth(sensor_orientations={"imu": q_ref})
    aligned, found = align_reference(truth, {"imu": q_est}, "heading", first=0)
    after = {m.metric: m.value for m in evaluate_orientations(aligned, {"imu": q_est})}
    assert after["rms_heading"] < 1e-6
    assert {m.metric: m.value for m in found}["alignment_world"] == pytest.approx(np.degrees(0.8), abs=1e-4)


def test_scenario_key_is_validated():
    reg = build_registry(autoload=False, extra_plugins=[("fake", FakePlugin())])
    base = {"sources": [{"name": "still"}], "estimators": [{"name": "frozen"}]}
    sc = parse_scenario({**base, "scenario": {"reference_alignment": "world+sensor"}}, registry=reg)
    assert sc.reference_alignment == "world+sensor"
    with pytest.raises(ScenarioError, match="unknown value") as info:
        parse_scenario({**base, "scenario": {"reference_alignment": "wrld"}}, registry=reg)
    assert "'world'" in (info.value.hint or "")
