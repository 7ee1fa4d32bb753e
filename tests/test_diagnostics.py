"""Per-run diagnostics of estimators and divergence flags: from the estimator to the
results files and the printed tables."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis.results import FLAG, ScenarioResult
from fusionlab.estimators.base import Diagnostic
from fusionlab.hookspecs import hookimpl
from fusionlab.recording import GroundTruth, ImuData, Recording
from fusionlab.registry import build_registry
from fusionlab.runner import growth_flag, plan_scenario, run_scenario
from fusionlab.scenario import parse_scenario

from .fakes import Frozen, StillSource


class Reporting(Frozen):
    """Frozen, and reports a made-up offset peak (and a divergence when ``gain`` > 0.5)."""

    @property
    def diagnostics_(self):
        return {
            "offset_peak": Diagnostic(3.5, "deg/s", "made up"),
            "rms_inclination": Diagnostic(99.0, "deg", "must not pass for the metric"),
        }

    @property
    def divergence_(self):
        return ("offset estimate beyond what a gyroscope has",) if self.gain > 0.5 else ()


class Plugin:
    @staticmethod
    @hookimpl
    def fusionlab_register_estimators(register):
        register("reporting", Reporting)

    @staticmethod
    @hookimpl
    def fusionlab_register_sources(register):
        register("still", StillSource)


REGISTRY = build_registry(autoload=False, extra_plugins=[("diag", Plugin())])


def run(table: dict) -> ScenarioResult:
    reg = REGISTRY
    sc = parse_scenario(table, registry=reg)
    plan = plan_scenario(sc, reg)
    return ScenarioResult(sc, plan, list(run_scenario(sc, registry=reg, plan=plan)))


SCENARIO = {
    "scenario": {"repetitions": 3, "baseline": "ok"},
    "sources": [{"name": "still", "label": "s"}],
    "estimators": [{"name": "reporting", "label": "ok", "params": {"gain": 0.2}},
                   {"name": "reporting", "label": "bad", "params": {"gain": 0.9}}],
    "metrics": {"include": ["rms_inclination"]},
}


def test_estimator_diagnostics_become_metrics_and_its_divergence_flags_the_run(tmp_path):
    result = run(SCENARIO)
    by_label = {o.estimator: o for o in result.outcomes}
    ok, bad = by_label["ok"], by_label["bad"]
    assert ok.flags == ()
    assert bad.flags == ("imu: offset estimate beyond what a gyroscope has",)
    for o in (ok, bad):
        metrics = {(m.target, m.metric): m for m in o.metrics}
        # kept although [metrics] include names only rms_inclination
        assert metrics[("imu", "offset_peak")].value == 3.5
        assert metrics[("imu", "offset_peak")].unit == "deg/s"
        # a diagnostic named like a metric is left out: the metric is the real one
        assert metrics[("imu", "rms_inclination")].value == pytest.approx(0.0, abs=1e-9)
        assert sum(m.metric == "rms_inclination" for m in o.metrics) == 1
    result.write(tmp_path, registry=REGISTRY)
    with open(tmp_path / "results.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    peaks = [r for r in rows if r["metric"] == "offset_peak"]
    assert len(peaks) == 6 and {r["unit"] for r in peaks} == {"deg/s"}
    doc = json.loads((tmp_path / "results.json").read_text(encoding="utf-8"))
    assert [f["estimator"] for f in doc["flags"]] == ["bad"] * 3
    assert doc["flags"][0]["reasons"] == ["imu: offset estimate beyond what a gyroscope has"]
    assert any(r["metric"] == "offset_peak" for r in doc["results"])


def test_the_table_marks_flagged_runs_and_says_why():
    result = run(SCENARIO)
    table = result.tables()[0]
    cells = dict(zip(table.columns, table.rows[0][3], strict=True))
    assert FLAG not in cells["ok"]
    assert cells["bad"].endswith(f" {FLAG}3")
    note = next(n for n in table.notes if n.startswith(FLAG))
    assert "bad: 3 of 3 runs are flagged and are in the mean" in note
    assert "offset estimate beyond what a gyroscope has" in note
    # the diagnostics are not rows of the printed table
    assert {row[1] for row in table.rows} == {"rms_inclination"}


def _tilting(rate: float, n: int, slope_deg_s: float, static: int = 10) -> tuple[Recording, np.ndarray]:
    """A still sensor (truth: identity) and an estimate tilting at ``slope_deg_s``."""
    t = np.arange(n) / rate
    imu = ImuData(t, np.zeros((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1)))
    truth = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    rec = Recording("tilt", rate, {"imu": imu}, static_samples=static,
                    truth=GroundTruth(sensor_orientations={"imu": truth}))
    tilt = np.radians(slope_deg_s) * np.clip(t - static / rate, 0.0, None)
    est = quat.from_rotvec(np.stack([tilt, 0 * t, 0 * t], axis=1))
    return rec, est


def test_growth_flag_marks_an_inclination_error_that_grows_without_bound():
    rec, growing = _tilting(10.0, 600, 0.5)  # 0.5 °/s for 59 s: 29.5° at the end
    flags = growth_flag(rec, {"imu": growing}, None)
    assert len(flags) == 1 and flags[0].startswith("imu: inclination error grows without bound")
    assert "28." in flags[0] or "29." in flags[0]
    # a constant error, however large, does not grow; a small growth stays under 10°
    constant = np.tile(quat.from_rotvec([math.radians(20.0), 0.0, 0.0]), (600, 1))
    assert growth_flag(rec, {"imu": constant}, None) == []
    _, slow = _tilting(10.0, 600, 0.1)  # 5.9° at the end
    assert growth_flag(rec, {"imu": slow}, None) == []
    # invalid reference samples are not scored (the tilt is 7° when the reference stops)
    rec_invalid = Recording(rec.name, rec.rate, rec.sensors, rec.static_samples,
                            GroundTruth(sensor_orientations=rec.truth.sensor_orientations,
                                        valid=np.arange(600) < 150))
    assert growth_flag(rec_invalid, {"imu": growing}, None) == []


def test_zhou_hu_diagnostics_reach_the_results_on_a_broad_trial():
    result = run({
        "sources": [{"name": "broad", "label": "BROAD",
                     "params": {"trials": ["11_undisturbed_slow_translation_B"]}}],
        "estimators": [{"name": "zhou-hu-kf"}, {"name": "strapdown"}],
        "metrics": {"include": ["rms_inclination"]},
    })
    kf = next(o for o in result.outcomes if o.estimator == "zhou-hu-kf")
    names = {m.metric for m in kf.metrics}
    assert {"offset_peak", "rest_fraction", "offset_gated_fraction", "iterated_fraction",
            "nis_mean", "nis_high_fraction"} <= names
    values = {m.metric: m.value for m in kf.metrics}
    assert 0.0 < values["rest_fraction"] < 1.0  # the trial rests ~30 s at both ends
    assert values["offset_peak"] < 2.0
    assert kf.flags == ()
    sd = next(o for o in result.outcomes if o.estimator == "strapdown")
    assert {m.metric for m in sd.metrics} == {"rms_inclination"}  # strapdown reports none
