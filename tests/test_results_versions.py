"""results.json records the version of every library that can change a number."""

from __future__ import annotations

import platform
from importlib import metadata

from fusionlab.analysis.results import ScenarioResult, versions
from fusionlab.runner import plan_scenario
from fusionlab.scenario import parse_scenario


def _json(estimators):
    scenario = parse_scenario({"sources": [{"name": "broad", "params": {"trials": ["02_undisturbed_slow_rotation_B"]}}],
                               "estimators": [{"name": n} for n in estimators]})
    return ScenarioResult(scenario, plan_scenario(scenario)).to_json()


def test_numerical_libraries_and_python_are_recorded():
    v = _json(["zhou-hu-kf"])["versions"]
    assert v["python"] == platform.python_version()
    for dist in ("fusionlab", "numpy", "scipy", "numba", "filterpy", "ahrs"):
        assert v[dist] == metadata.version(dist), dist
    assert "vqf" not in v and "imufusion" not in v  # not used, not listed


def test_a_plugin_in_use_brings_its_own_libraries():
    v = _json(["zhou-hu-kf", "vqf", "imufusion"])["versions"]
    for dist in ("fusionlab-vqf", "vqf", "fusionlab-imufusion", "imufusion"):
        assert v[dist] == metadata.version(dist), dist


def test_a_library_that_is_not_installed_says_so():
    assert versions(["no-such-distribution-xyz"])["no-such-distribution-xyz"] == "not installed"
