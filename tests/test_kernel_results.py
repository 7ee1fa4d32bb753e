"""A comparison gives the same numbers with the compiled kernels and without them,
and its results.json says which ran.

The scenario is a short version of ``scenarios/kf_vs_strapdown.toml`` (every
estimator of the README's first command, through the upper-limb body model).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from fusionlab.analysis.results import ScenarioResult
from fusionlab.estimators import kernels
from fusionlab.runner import plan_scenario, run_scenario
from fusionlab.scenario import parse_scenario

ESTIMATORS = {
    "zhou-hu-kf": ("zhou-hu-kf", {}),
    "strapdown": ("strapdown", {"integration": "first_order"}),
    "madgwick": ("ahrs-madgwick", {}),
    "mahony": ("ahrs-mahony", {"use_magnetometer": True}),
    "ekf": ("ahrs-ekf", {}),
    "complementary": ("ahrs-complementary", {"gain": 0.98}),
}
DOC = {
    "scenario": {"name": "kernels", "repetitions": 2, "seed": 7, "initial_orientation": "static"},
    "sources": [{"label": "sinusoid", "name": "synthetic-arm",
                 "params": {"motion": "sinusoid", "period": 4.0, "duration": 14.0, "rate": 25.0,
                            "sensor_model": "mtx"}}],
    "estimators": [{"label": label, "name": name, "params": params}
                   for label, (name, params) in ESTIMATORS.items()],
    "body_model": {"name": "upper-limb"},
}


def _result(monkeypatch, on: bool) -> ScenarioResult:
    with monkeypatch.context() as m:
        m.setattr(kernels, "AVAILABLE", on and kernels.AVAILABLE)
        scenario = parse_scenario(DOC)
        plan = plan_scenario(scenario)
        return ScenarioResult(scenario, plan, list(run_scenario(scenario, plan=plan)))


@pytest.mark.skipif(not kernels.AVAILABLE, reason=f"kernels off: {kernels.REASON}")
def test_results_with_kernels_equal_results_without_them(monkeypatch, tmp_path):
    fast, ref = _result(monkeypatch, True), _result(monkeypatch, False)
    assert all(o.ok for o in fast.outcomes + ref.outcomes)
    assert len(fast.rows()) == len(ref.rows()) > 100
    for a, b in zip(fast.rows(), ref.rows(), strict=True):
        assert {k: v for k, v in a.items() if k != "value"} == {
            k: v for k, v in b.items() if k != "value"}
        assert math.isclose(a["value"], b["value"], rel_tol=0.0, abs_tol=1e-9), (a, b)
    # the tables print the same digits
    assert fast.tables() == ref.tables()
    for result, backend in ((fast, "kernel"), (ref, "reference")):
        data = result.to_json()
        recorded = {c["label"]: c["backend"] for c in data["components"]
                    if c["kind"] == "estimator"}
        # zhou-hu-kf says which ran once its estimator sets backend_ (branch i10's rework)
        assert recorded.pop("zhou-hu-kf") in ({backend: 2}, {"unspecified": 2})
        assert recorded == {label: {backend: 2} for label in ESTIMATORS if label != "zhou-hu-kf"}
        assert data["versions"]["numba"] not in ("", "not installed")


def test_an_estimator_without_a_backend_is_counted_as_unspecified():
    from fusionlab.runner import RunOutcome

    scenario = parse_scenario(DOC)
    result = ScenarioResult(scenario, plan_scenario(scenario), [
        RunOutcome("sinusoid", "t0", 0, 1, "madgwick", backend="kernel"),
        RunOutcome("sinusoid", "t1", 1, 2, "madgwick", backend=None),
        RunOutcome("sinusoid", "t2", 2, 3, "madgwick", error="boom"),
    ])
    assert result.backends("madgwick") == {"kernel": 1, "unspecified": 1}
    assert result.backends("ekf") == {}


SMALL = """
[scenario]
name = "no-kernels"
repetitions = 1
initial_orientation = "static"
[[sources]]
name = "synthetic-arm"
params = { motion = "sinusoid", duration = 6.0, rate = 25.0, sensor_model = "mtx" }
[[estimators]]
name = "strapdown"
[[estimators]]
name = "ahrs-ekf"
[body_model]
name = "upper-limb"
"""


def test_compare_with_the_environment_variable_runs_and_records_the_reference(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text(SMALL, encoding="utf-8")
    out = tmp_path / "out"
    subprocess.run([sys.executable, "-m", "fusionlab.cli.main", "compare", str(path), "--out",
                    str(out), "--quiet"], check=True, capture_output=True, text=True,
                   env={**os.environ, "FUSIONLAB_NO_KERNELS": "1"})
    data = json.loads((out / "results.json").read_text(encoding="utf-8"))
    backends = {c["label"]: c["backend"] for c in data["components"] if c["kind"] == "estimator"}
    assert backends == {"strapdown": {"reference": 1}, "ahrs-ekf": {"reference": 1}}
    assert "FUSIONLAB_NO_KERNELS" in data["kernels"]
