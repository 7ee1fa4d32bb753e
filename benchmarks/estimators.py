"""Samples per second of every registered estimator on one BROAD sample trial.

Run from the repository root after installing fusionlab::

    python benchmarks/estimators.py                 # every estimator, whole trial
    python benchmarks/estimators.py --seconds 30    # only the first 30 s of the trial

Each estimator runs its batch path (``Estimator.estimate``) once over the same data
(6D: gyroscope + accelerometer; 9D as well for estimators that use a magnetometer),
and the table shows the wall time, samples per second and µs per sample, plus the
per-sample cost of the online path (``update`` in a Python loop) on a short stretch.
Figures depend on the machine; the machine is printed with them.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from fusionlab.data import broad_sample_trials
from fusionlab.registry import get_registry
from fusionlab.sources.broad import load_broad_trial


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trial", default="02_undisturbed_slow_rotation_B", help="BROAD sample trial stem")
    p.add_argument("--seconds", type=float, default=None, help="use only the first N seconds")
    p.add_argument("--online-samples", type=int, default=2000, help="samples for the online-path timing")
    args = p.parse_args()

    path = next(t for t in broad_sample_trials() if t.stem == args.trial)
    rec = load_broad_trial(path)
    imu = rec.sensors["imu"]
    n = len(imu) if args.seconds is None else min(len(imu), int(args.seconds * rec.rate))
    gyr, acc, mag = imu.gyr[:n], imu.acc[:n], imu.mag[:n] if imu.mag is not None else None
    q0 = rec.truth.sensor_orientations["imu"][0] if rec.truth is not None else None
    print(f"machine: {_machine()}")
    print(f"data: BROAD {path.stem}, {n} samples at {rec.rate:.1f} Hz ({n / rec.rate:.0f} s)\n")

    reg = get_registry()
    header = f"{'estimator':<24} {'mode':<4} {'batch s':>9} {'samples/s':>12} {'µs/sample':>10} {'online µs/sample':>17}"
    print(header)
    print("-" * len(header))
    for comp in reg.components("estimator"):
        try:
            cls = comp.load()
        except Exception as exc:  # noqa: BLE001
            print(f"{comp.name:<24} failed to load: {exc}")
            continue
        modes = [("6D", {})]
        if "use_magnetometer" in cls.param_names():
            modes.append(("9D", {"use_magnetometer": True}))
        for mode, params in modes:
            est = cls(**params)
            m = mag if est.uses_magnetometer else None
            t0 = time.perf_counter()
            est.estimate(gyr, acc, m, rate=rec.rate, q0=q0)
            dt = time.perf_counter() - t0
            k = min(args.online_samples, n)
            est.reset(rec.rate, q0)
            t1 = time.perf_counter()
            for i in range(k):
                est.update(gyr[i], acc[i], None if m is None else m[i])
            online = (time.perf_counter() - t1) / k
            print(f"{comp.name:<24} {mode:<4} {dt:9.2f} {n / dt:12,.0f} {dt / n * 1e6:10.2f} {online * 1e6:17.2f}")


if __name__ == "__main__":
    main()
