"""All of fusionlab's benchmarks in one command.

Run from the repository root after installing fusionlab (``pip install -e .[fast]``)::

    python benchmarks/run.py
    python benchmarks/run.py --estimators-args "--seconds 60" --sweeps-args "--repetitions 1"

First the estimator benchmark (``benchmarks/estimators.py``: samples per second of
every registered estimator on one BROAD trial, the online path's cost, whether the
compiled kernels are in use and their compile time), then, if
``benchmarks/sweeps.py`` exists, the sweep benchmark (wall time of a representative
sweep at 1 and 2 workers). The exit status is the first non-zero one of the two.
"""

from __future__ import annotations

import argparse
import importlib.util
import shlex
import sys
import time
from pathlib import Path
from types import ModuleType

HERE = Path(__file__).resolve().parent


def _load(name: str) -> ModuleType | None:
    """Import ``benchmarks/<name>.py`` as a module, or ``None`` if the file is absent."""
    path = HERE / f"{name}.py"
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location(f"fusionlab_benchmark_{name}", path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _section(title: str) -> None:
    print(f"\n== {title} " + "=" * max(0, 70 - len(title)), flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run the estimator benchmark, then the sweep benchmark if present."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--estimators-args", default="", help="arguments for benchmarks/estimators.py")
    p.add_argument("--sweeps-args", default="", help="arguments for benchmarks/sweeps.py")
    args = p.parse_args(argv)

    status = 0
    t0 = time.perf_counter()
    estimators = _load("estimators")
    if estimators is None:
        print("benchmarks/estimators.py is missing", file=sys.stderr)
        return 2
    _section("estimators (benchmarks/estimators.py)")
    status = estimators.main(shlex.split(args.estimators_args)) or 0
    sweeps = _load("sweeps")
    if sweeps is None:
        print("\n(benchmarks/sweeps.py not found: no sweep benchmark)")
    else:
        _section("sweeps (benchmarks/sweeps.py)")
        status = status or (sweeps.main(shlex.split(args.sweeps_args)) or 0)
    print(f"\nall benchmarks: {time.perf_counter() - t0:.0f} s")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
