"""End-to-end checks of the foundation issue's acceptance criteria."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis.metrics import METRICS
from fusionlab.analysis.results import ScenarioResult
from fusionlab.cli.main import main
from fusionlab.estimators.strapdown import Strapdown
from fusionlab.registry import get_registry
from fusionlab.runner import plan_scenario, run_scenario
from fusionlab.scenario import load_scenario
from fusionlab.sources.synthetic.source import SyntheticArmSource

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "kf_vs_strapdown.toml"


@pytest.mark.parametrize("motion", ["elevation", "flexion_extension", "sinusoid"])
def test_exact_strapdown_with_ideal_sensors_reproduces_truth(motion):
    source = SyntheticArmSource(motion=motion, duration=60.0, rate=100.0, sensor_model="ideal")
    rec = next(iter(source.recordings([1])))
    assert rec.duration == pytest.approx(60.0)
    for name, imu in rec.sensors.items():
        truth = rec.truth.sensor_orientations[name]
        est = Strapdown(integration="exact").estimate(imu.gyr, imu.acc, rate=rec.rate, q0=truth[0])
        worst = np.degrees(quat.to_rotvec(quat.multiply(est, quat.conjugate(truth)))).__abs__()
        assert np.max(np.linalg.norm(worst, axis=-1)) < 0.1, name


@pytest.mark.slow
def test_kf_inclination_at_least_three_times_better_than_strapdown():
    scenario = load_scenario(SCENARIO)
    keep = tuple(e for e in scenario.estimators if e.name in ("zhou-hu-kf", "strapdown"))
    scenario = replace(scenario, estimators=keep)  # all 20 repetitions: the criterion is on the scenario
    plan = plan_scenario(scenario)
    result = ScenarioResult(scenario, plan, list(run_scenario(scenario, plan=plan)))
    assert not result.failures()
    rows = result.rows()
    for source in (s.label for s in scenario.sources):
        for segment in ("upper_arm", "forearm"):
            def mean(est):
                v = [r["value"] for r in rows if r["source"] == source and r["estimator"] == est
                     and r["target"] == segment and r["metric"] == "rms_inclination"]
                assert len(v) == scenario.repetitions
                return float(np.mean(v))
            kf, sd = mean("zhou-hu-kf"), mean("strapdown")
            assert 3 * kf <= sd, f"{source}/{segment}: KF {kf:.2f}° vs strapdown {sd:.2f}°"


def test_compare_command_writes_results(tmp_path, capsys):
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(
        """
[scenario]
name = "tiny"
repetitions = 2
seed = 3
[[sources]]
label = "elev"
name = "synthetic-arm"
params = { motion = "elevation", duration = 8.0 }
[[estimators]]
name = "zhou-hu-kf"
[[estimators]]
name = "strapdown"
[body_model]
name = "upper-limb"
"""
    )
    out = tmp_path / "out"
    assert main(["compare", str(scenario), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "inclination" in printed and "zhou-hu-kf" in printed and "±" in printed
    data = json.loads((out / "results.json").read_text())
    assert data["scenario"]["as_loaded"]["scenario"]["name"] == "tiny"
    assert len(data["seeds"]) == 2
    metrics = {(r["target"], r["metric"]) for r in data["results"]}
    for seg in ("upper_arm", "forearm"):
        for m in ("rms_angle_x", "rms_angle_y", "rms_angle_z", "rms_inclination", "rms_heading"):
            assert (seg, m) in metrics
    for joint in ("elbow", "wrist"):
        assert (joint, "rms_position") in metrics and (joint, "drift_position") in metrics
    # errors against the truth: 2 estimators x 2 repetitions x (2 segments x 7 + 2 joints x 9
    # + the wrist's wrist_speed + the relative heading across the elbow); the rest are
    # zhou-hu-kf's diagnostics, per segment
    errors = [r for r in data["results"] if r["metric"] in METRICS]
    assert len(errors) == 2 * 2 * (2 * 7 + 2 * 9 + 1 + 1)
    assert ("elbow", "rms_relative_heading") in metrics
    diagnostics = [r for r in data["results"] if r["metric"] not in METRICS]
    assert {r["estimator"] for r in diagnostics} == {"zhou-hu-kf"}
    assert {r["target"] for r in diagnostics} == {"upper_arm", "forearm"}
    names = {r["metric"] for r in diagnostics}
    assert {"offset_peak", "rest_fraction"} <= names and len(diagnostics) == 2 * 2 * len(names)
    assert (out / "table.md").read_text().count("±") > 10


def test_example_plugin_is_discovered_and_usable(tmp_path):
    pytest.importorskip("fusionlab_tilt", reason="install plugins/fusionlab-tilt (README test command)")
    comp = get_registry().get("estimator", "tilt-complementary")
    assert comp.origin.distribution == "fusionlab-tilt"
    scenario = tmp_path / "p.toml"
    scenario.write_text(
        """
[[sources]]
name = "synthetic-arm"
params = { duration = 6.0 }
[[estimators]]
name = "tilt-complementary"
params = { gain = 0.5 }
[body_model]
name = "upper-limb"
"""
    )
    sc = load_scenario(scenario)
    outcomes = list(run_scenario(sc))
    assert outcomes and all(o.ok for o in outcomes)
