"""Scoring against an optical reference: shoulder-relative and trunk-frame positions, and a
sensor-to-segment calibration that does not peek."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis.metrics import evaluate_arm
from fusionlab.analysis.results import ScenarioResult
from fusionlab.errors import FusionlabError, ScenarioError
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.base import Pose
from fusionlab.kinematics.upper_limb import UpperLimb
from fusionlab.recording import GroundTruth
from fusionlab.runner import RunOutcome, estimate_sensors, evaluate_run
from fusionlab.scenario import parse_scenario
from fusionlab.sources.synthetic.lab import SyntheticLabSource

ARM = {"motion": "drink", "duration": 16.0, "trunk_motion_deg": 10.0, "trunk_sensor": True}


def _arm(n=300, seed=0):
    rng = np.random.default_rng(seed)
    q = {s: quat.from_rotvec(np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0)) for s in ("trunk", "upper_arm", "forearm")}
    shoulder = np.cumsum(rng.normal(0, 0.002, (n, 3)), axis=0) + np.array([1.0, 2.0, 1.3])
    elbow = shoulder + quat.rotate(q["upper_arm"], [0.3, 0.0, 0.0])
    wrist = elbow + quat.rotate(q["forearm"], [0.25, 0.0, 0.0])
    truth = GroundTruth(segment_orientations=q, joint_positions={"shoulder": shoulder, "elbow": elbow, "wrist": wrist})
    pose = Pose(segment_orientations=q, joint_positions={"elbow": elbow - shoulder, "wrist": wrist - shoulder})
    return truth, pose, np.arange(n) / 25.0


def _values(metrics):
    return {(m.target, m.metric): m.value for m in metrics}


def test_positions_relative_to_the_shoulder_and_in_the_trunk_frame():
    truth, pose, t = _arm()
    exact = _values(evaluate_arm(truth, pose, {}, t, origin="shoulder"))
    for target in ("elbow", "wrist", "elbow_in_trunk", "wrist_in_trunk"):
        assert exact[(target, "rms_position")] < 1e-12, target
    # compared as they are, the lab's shoulder position is all error
    raw = _values(evaluate_arm(truth, pose, {}, t))
    assert raw[("elbow", "rms_position")] > 1.0 and raw[("elbow_in_trunk", "rms_position")] < 1e-12
    # a heading error of the trunk alone moves the trunk-frame positions only
    turned = dict(pose.segment_orientations)
    turned["trunk"] = quat.multiply(quat.from_rotvec([0.0, 0.0, 0.2]), turned["trunk"])
    off = _values(evaluate_arm(truth, Pose(turned, pose.joint_positions), {}, t, origin="shoulder"))
    assert off[("elbow", "rms_position")] < 1e-12
    assert off[("elbow_in_trunk", "rms_position")] == pytest.approx(2 * np.sin(0.1) * 0.3, rel=0.2)
    # a gap in the reference leaves those samples out of that target only
    gappy = dict(truth.joint_positions)
    gappy["wrist"] = truth.joint_positions["wrist"].copy()
    gappy["wrist"][100:150] = np.nan
    bad = dict(pose.joint_positions)
    bad["wrist"] = pose.joint_positions["wrist"] + np.where(np.arange(300)[:, None] // 50 == 2, 1.0, 0.0)
    gap = _values(evaluate_arm(dataclasses.replace(truth, joint_positions=gappy), Pose(pose.segment_orientations, bad),
                               {}, t, origin="shoulder"))
    assert gap[("wrist", "rms_position")] < 1e-12 and np.isfinite(gap[("wrist", "drift_position")])


@pytest.fixture(scope="module")
def lab_trial():
    return next(SyntheticLabSource(arm=ARM).recordings([31]))


def _alignment(metrics):
    return {(m.target, m.metric): m.value for m in metrics if m.metric.startswith("alignment_")}


def test_the_window_calibration_never_looks_past_the_window(lab_trial):
    q = estimate_sensors(ZhouHuKF(), lab_trial, "static")
    stop = lab_trial.meta["calibration_window"][1]
    # the reference after the window replaced by something else altogether
    truth = lab_trial.truth
    later = {s: np.concatenate([v[:stop], quat.multiply(quat.from_rotvec([0.0, 0.0, 1.0]), v[stop:])])
             for s, v in truth.segment_orientations.items()}
    other = dataclasses.replace(lab_trial, truth=dataclasses.replace(truth, segment_orientations=later))
    window = _alignment(evaluate_run(lab_trial, q, UpperLimb(trunk=True), segment_calibration="reference-window"))
    window_other = _alignment(evaluate_run(other, q, UpperLimb(trunk=True), segment_calibration="reference-window"))
    assert window == window_other
    trial = _alignment(evaluate_run(lab_trial, q, UpperLimb(trunk=True), segment_calibration="reference-trial"))
    trial_other = _alignment(evaluate_run(other, q, UpperLimb(trunk=True), segment_calibration="reference-trial"))
    assert trial != trial_other  # the whole-trial fit sees every sample: it peeks
    auto = _alignment(evaluate_run(lab_trial, q, UpperLimb(trunk=True)))
    assert auto == window


def test_scores_start_after_the_calibration_window(lab_trial):
    q = estimate_sensors(ZhouHuKF(), lab_trial, "static")
    # an estimate that is exact up to the end of the window and wrong after it
    stop = lab_trial.meta["calibration_window"][1]
    m = {(x.target, x.metric): x.value for x in evaluate_run(lab_trial, q, UpperLimb(trunk=True))}
    q_bad = {s: np.concatenate([v[:stop], quat.multiply(quat.from_rotvec([0.4, 0.0, 0.0]), v[stop:])])
             for s, v in q.items()}
    m_bad = {(x.target, x.metric): x.value for x in evaluate_run(lab_trial, q_bad, UpperLimb(trunk=True))}
    assert m_bad[("upper_arm", "rms_inclination")] > m[("upper_arm", "rms_inclination")] + 10.0
    assert m[("reference", "calibration_window")] == pytest.approx(stop / lab_trial.rate, abs=0.05)


def test_the_whole_trial_fit_is_labelled_optimistic(lab_trial):
    base = {
        "sources": [{"name": "synthetic-lab", "params": {"arm": ARM}}],
        "estimators": [{"name": "zhou-hu-kf"}],
        "body_model": {"name": "upper-limb", "params": {"trunk": True}},
    }
    sc = parse_scenario({**base, "scenario": {"segment_calibration": "reference-trial"}})
    assert sc.segment_calibration == "reference-trial"
    q = estimate_sensors(ZhouHuKF(), lab_trial, "static")
    metrics = evaluate_run(lab_trial, q, UpperLimb(trunk=True), segment_calibration="reference-trial")
    outcome = RunOutcome("synthetic-lab", lab_trial.name, 0, 1, "zhou-hu-kf", tuple(metrics))
    result = ScenarioResult(sc, None, [outcome])  # type: ignore[arg-type]
    assert any(n.startswith("OPTIMISTIC") for n in result.tables()[0].notes)
    with pytest.raises(ScenarioError, match="unknown value 'reference-windw'") as info:
        parse_scenario({**base, "scenario": {"segment_calibration": "reference-windw"}})
    assert "reference-window" in info.value.hint
    with pytest.raises(ScenarioError, match="applies to scenarios with a \\[body_model\\]"):
        parse_scenario({k: v for k, v in base.items() if k != "body_model"}
                       | {"scenario": {"segment_calibration": "reference-window"}})


def test_a_body_model_that_cannot_use_a_measured_pose_says_so(lab_trial):
    class Declared(UpperLimb):
        def calibrate(self, static_orientations):  # the signature before measured calibration
            super().calibrate(static_orientations)

    q = estimate_sensors(ZhouHuKF(), lab_trial, "static")
    with pytest.raises(FusionlabError, match="cannot calibrate against a measured reference"):
        evaluate_run(lab_trial, q, Declared(trunk=True))
