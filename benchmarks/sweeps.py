"""Wall time of a representative sweep: serial, process pool (1 and 2 workers), Dask.

Run from the repository root after installing fusionlab (with the ``dask`` extra
for the Dask line)::

    python benchmarks/sweeps.py                    # the default sweep (~20 s serial)
    python benchmarks/sweeps.py --rounds 3         # fastest of three runs each (a busy machine)
    python benchmarks/sweeps.py --repetitions 2    # a shorter one
    python benchmarks/sweeps.py --no-dask          # without the Dask local cluster

The sweep: the simulated arm (MTx error model, 62 s at 25 Hz) doing three motions,
``--repetitions`` seeds each; the Zhou-Hu KF at three accelerometer-noise settings
(a parameter sweep), strapdown integration and three ahrs filters, all through the
upper-limb body model — one independent run per estimator × recording (tasks of
whole recordings here: :attr:`fusionlab.executors.Executor.task_granularity`). Each
executor runs the same scenario from the same parent process; the table shows the
wall time, the speed-up over serial and whether every outcome (all fields but
``seconds``, NaN equal to NaN) is identical to the serial one, in the same order.

Before timing, a short warm-up run loads every module and compiled kernel in this
process, so serial is not charged for imports; the process pool's workers fork
from it warm. Dask's workers are spawned and import everything themselves: the
cluster start and a warm-up run on it are shown separately.
Figures depend on the machine and on what else runs on it (the load average is
printed).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable
from typing import Any

from machine import describe as describe_machine

from fusionlab.executors import DaskExecutor, Executor, ProcessExecutor, SerialExecutor
from fusionlab.runner import RunOutcome, plan_scenario, run_scenario
from fusionlab.scenario import parse_scenario
from fusionlab.scenario.model import Scenario

MOTIONS = ("elevation", "flexion_extension", "sinusoid")


def sweep_document(repetitions: int, duration: float = 62.0) -> dict[str, Any]:
    """The benchmark scenario as a TOML-like document."""
    return {
        "scenario": {"name": "sweep-benchmark", "repetitions": repetitions, "seed": 2010},
        "sources": [
            {"label": m, "name": "synthetic-arm",
             "params": {"motion": m, "period": 4.0, "duration": duration, "rate": 25.0,
                        "sensor_model": "mtx"}}
            for m in MOTIONS
        ],
        "estimators": [
            {"label": "kf", "name": "zhou-hu-kf"},
            {"label": "strapdown", "name": "strapdown"},
            {"label": "madgwick", "name": "ahrs-madgwick"},
            {"label": "mahony", "name": "ahrs-mahony"},
            {"label": "ekf", "name": "ahrs-ekf"},
        ],
        "sweeps": [{"target": "estimators.kf", "param": "acc_noise", "values": [0.005, 0.02, 0.08]}],
        "body_model": {"name": "upper-limb"},
    }


def outcome_key(o: RunOutcome) -> tuple:
    """Every field of an outcome but ``seconds``, NaN made comparable."""
    metrics = tuple((m.target, m.metric, m.unit, "nan" if math.isnan(m.value) else m.value)
                    for m in o.metrics)
    return dataclasses.astuple(dataclasses.replace(o, seconds=0.0, metrics=())) + (metrics,)


def timed(scenario: Scenario, executor: Executor) -> tuple[float, list[tuple]]:
    plan = plan_scenario(scenario)
    start = time.perf_counter()
    keys = [outcome_key(o) for o in run_scenario(scenario, plan=plan, executor=executor)]
    return time.perf_counter() - start, keys


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; 0 if every executor gave the serial outcomes, 1 otherwise."""
    p = argparse.ArgumentParser(prog="benchmarks/sweeps.py", description=__doc__.splitlines()[0])
    p.add_argument("--repetitions", type=int, default=8, help="seeds per motion (default 8)")
    p.add_argument("--rounds", type=int, default=1,
                   help="time each executor this many times and keep the fastest (default 1)")
    p.add_argument("--duration", type=float, default=62.0, help="seconds per recording (default 62)")
    p.add_argument("--no-dask", action="store_true", help="skip the Dask local cluster")
    p.add_argument("--granularity", action="store_true",
                   help="also time 2 workers with one task per run and one per recording "
                        "(all its estimators), instead of the pool's automatic choice")
    args = p.parse_args(argv)

    scenario = parse_scenario(sweep_document(args.repetitions, args.duration))
    n_runs = plan_scenario(scenario).total
    print(f"machine: {describe_machine()}; load average {_load()}")
    print(f"sweep: {len(MOTIONS)} motions x {args.repetitions} repetitions x "
          f"{len(scenario.estimators)} estimators = {n_runs} runs, {args.duration:g} s at 25 Hz each")
    timed(parse_scenario(sweep_document(1, 6.0)), SerialExecutor())  # warm-up: imports, kernels

    def best(make: Callable[[], Executor]) -> tuple[float, list[tuple]]:
        runs = [timed(scenario, make()) for _ in range(max(1, args.rounds))]
        return min(t for t, _ in runs), runs[0][1] if all(k == runs[0][1] for _, k in runs) else []

    rows: list[tuple[str, float, bool | None, str]] = []
    serial_time, reference = best(SerialExecutor)
    rows.append(("serial", serial_time, None, ""))

    def add(label: str, make: Callable[[], Executor], note: str = "") -> None:
        seconds, keys = best(make)
        rows.append((label, seconds, keys == reference, note))

    add("process, 1 worker", lambda: ProcessExecutor(1))
    add("process, 2 workers", lambda: ProcessExecutor(2))
    if args.granularity:
        for mode in ("run", "recording"):
            def pool(mode: str = mode) -> Executor:
                ex = ProcessExecutor(2)
                ex.task_granularity = mode
                return ex

            add(f"process, 2 workers, per {mode}", pool)
    if not args.no_dask:
        try:
            import distributed  # noqa: F401
        except ImportError:
            print("(dask.distributed is not installed: pip install 'fusionlab[dask]'; no Dask line)")
        else:
            ex = DaskExecutor(workers=2)
            start = time.perf_counter()
            ex.start()
            started = time.perf_counter() - start
            try:
                # spawned workers import everything on first use: warm them as this process was
                warm, _ = timed(parse_scenario(sweep_document(1, 6.0)), ex)
                add("dask local cluster, 2 workers", lambda: ex,
                    f"+ {started:.1f} s cluster start, {warm:.1f} s first use")
            finally:
                ex.shutdown()

    print()
    print(f"{'executor':<36} {'wall s':>8} {'speed-up':>9} {'identical':>10}")
    for label, seconds, same, note in rows:
        flag = "-" if same is None else ("yes" if same else "NO")
        print(f"{label:<36} {seconds:8.2f} {serial_time / seconds:8.2f}x {flag:>10}  {note}".rstrip())
    print(f"\nload average after: {_load()}")
    return 0 if all(same is not False for _, _, same, _ in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
