"""fusionlab: comparative research on inertial motion capture of the human arm.

Conventions used everywhere inside fusionlab (adapters convert at the edges):

* quaternions are scalar-first ``(w, x, y, z)``, Hamilton product, and rotate
  sensor-frame vectors into the world frame (sensor-to-world);
* the world frame is ENU (x east, y north, z up) unless a source says otherwise;
* units are rad/s, m/s² (specific force: a sensor at rest, z up, reads +9.81 on z),
  µT, metres and seconds.

From Python, :func:`compare` runs a scenario file as ``fusionlab compare`` does::

    import fusionlab

    result = fusionlab.compare("scenarios/kf_vs_strapdown.toml", repetitions=2)
    result.to_pandas()          # tidy rows (needs the "pandas" extra)
    result.tables()             # the printed tables, as data

:func:`parameter_docs` lists what a component accepts (``fusionlab describe``).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("fusionlab")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"

#: The public API: name -> the module that defines it (imported on first use, so that
#: ``import fusionlab`` stays cheap).
_API = {
    "compare": "fusionlab.runner",
    "run_scenario": "fusionlab.runner",
    "plan_scenario": "fusionlab.runner",
    "load_scenario": "fusionlab.scenario",
    "parse_scenario": "fusionlab.scenario",
    "Scenario": "fusionlab.scenario",
    "ScenarioResult": "fusionlab.analysis.results",
    "get_registry": "fusionlab.registry",
    "parameter_docs": "fusionlab.scenario.schema",
    "FusionlabError": "fusionlab.errors",
    "FusionlabWarning": "fusionlab.errors",
}

__all__ = [
    "FusionlabError", "FusionlabWarning", "Scenario", "ScenarioResult", "__version__", "compare",
    "get_registry", "load_scenario", "parameter_docs", "parse_scenario", "plan_scenario", "run_scenario",
]


def __getattr__(name: str):  # noqa: ANN202
    if name in _API:
        import importlib

        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'fusionlab' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
