"""Where the CPU time of ``fusionlab report`` goes: runs, tables, traces, figures.

Run from the repository root after installing fusionlab (``pip install -e .``)::

    python benchmarks/report_parts.py                      # scenarios/, into a temporary folder
    python benchmarks/report_parts.py scenarios/kf_vs_strapdown.toml --out /tmp/rep

The report runs in this process, serially (no workers, so that every figure is
drawn here and its CPU time counted), every scenario re-run (``--rerun``). Its
stages are wrapped with CPU timers (``time.process_time``), per scenario:

* runs — iterating :func:`fusionlab.runner.run_scenario` (simulation, estimators,
  body model, metrics);
* tables — :meth:`fusionlab.analysis.results.ScenarioResult.write` (statistics, bootstrap
  CIs, results.csv/json, the summary tables);
* traces — :func:`fusionlab.analysis.traces.trace_scenario` (one trial per source re-run
  with its time series kept);
* building — :func:`fusionlab.figures.scenario.scenario_figures` (the matplotlib
  figures created and filled);
* drawing — :func:`fusionlab.figures.scenario.write_figures` (layout, rasterising,
  PNG encoding).

"other" is the rest of the process (imports, loading scenarios, report.md). With
``--workers N`` the drawing moves to the workers and costs, on top, pickling each
figure here and unpickling it there.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from typing import Any

from machine import describe as describe_machine

PARTS = ("runs", "tables", "traces", "building", "drawing")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="*", default=["scenarios/"], help="scenario files or folders")
    parser.add_argument("--out", help="output folder (default: a temporary one, removed)")
    args = parser.parse_args()

    import fusionlab.analysis.report as report
    import fusionlab.analysis.traces as traces
    import fusionlab.figures.scenario as figures
    from fusionlab.analysis.results import ScenarioResult
    from fusionlab.cli.main import main as fusionlab_main

    cpu: dict[str, dict[str, float]] = collections.defaultdict(lambda: collections.defaultdict(float))
    current = ["?"]

    def timed(part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def inner(*a: Any, **k: Any) -> Any:
            start = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                cpu[current[0]][part] += time.process_time() - start
        return inner

    run_scenario = report.run_scenario

    def timed_runs(scenario: Any, *a: Any, **k: Any) -> Iterator[Any]:
        current[0] = scenario.name
        outcomes = run_scenario(scenario, *a, **k)
        while True:
            start = time.process_time()
            try:
                outcome = next(outcomes)
            except StopIteration:
                return
            finally:
                cpu[current[0]]["runs"] += time.process_time() - start
            yield outcome

    report.run_scenario = timed_runs
    ScenarioResult.write = timed("tables", ScenarioResult.write)  # type: ignore[method-assign]
    traces.trace_scenario = timed("traces", traces.trace_scenario)
    figures.scenario_figures = timed("building", figures.scenario_figures)
    figures.write_figures = timed("drawing", figures.write_figures)

    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or os.path.join(tmp, "report")
        load_before = " ".join(f"{x:.2f}" for x in os.getloadavg())
        start_cpu, start_wall = time.process_time(), time.perf_counter()
        status = fusionlab_main(["report", *args.paths, "--out", out, "--quiet", "--rerun"])
        total, wall = time.process_time() - start_cpu, time.perf_counter() - start_wall
    print(f"machine: {describe_machine()}")
    print(f"load average before -> after: {load_before} -> {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print()
    print(f"{'scenario (CPU s)':28s}" + "".join(f"{p:>10s}" for p in PARTS) + f"{'sum':>10s}")
    for name, parts in cpu.items():
        print(f"{name:28s}" + "".join(f"{parts[p]:10.1f}" for p in PARTS) + f"{sum(parts.values()):10.1f}")
    sums = {p: sum(parts[p] for parts in cpu.values()) for p in PARTS}
    print(f"{'all':28s}" + "".join(f"{sums[p]:10.1f}" for p in PARTS) + f"{sum(sums.values()):10.1f}")
    print()
    print(f"process CPU {total:.1f} s (other {total - sum(sums.values()):.1f} s), wall {wall:.1f} s, exit {status}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
