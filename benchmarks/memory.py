"""Peak memory of long recordings and of long sweeps, next to the size of the data.

Run from the repository root after installing fusionlab::

    python benchmarks/memory.py                  # one-hour recording (.npz and CSV) + sweeps
    python benchmarks/memory.py --minutes 10     # a shorter recording
    python benchmarks/memory.py --no-sweep       # only the long recording

1. A one-hour, 100 Hz recording of the two arm sensors is simulated and written the
   way a user would have it: a fusionlab ``.npz`` (:func:`fusionlab.recording_io.save_recording`,
   what ``fusionlab simulate`` writes) and a CSV table with a time column and the
   sensors' reference quaternions (what a logger export looks like).
2. ``fusionlab compare`` runs a scenario over each file (replay source; Zhou-Hu KF
   and strapdown through the upper-limb body model), in a fresh subprocess, and
   so does a "load only" run. Each line shows the subprocess's peak resident
   memory (``getrusage(RUSAGE_SELF).ru_maxrss``, plus ``RUSAGE_CHILDREN`` for
   worker processes), what the data added to it (compare: over the same command
   on a tiny scenario, the interpreter and the libraries; load only: over the
   same process just before loading), and the data's own size: N samples ×
   channels × 8 bytes.
3. Sweeps of 2 × R short runs (R repetitions of a 20 s simulated recording, two
   estimators) for growing R: the peak must not grow with R beyond the outcomes
   kept (a few kB per run).

Figures depend on the platform's allocator; what matters is the difference to
the tiny scenario and how it compares with the data size.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

RATE = 100.0


def _rss_mb(who: int) -> float:
    kb = resource.getrusage(who).ru_maxrss  # kB on Linux, bytes on macOS
    return kb / 1024 / (1024 if sys.platform == "darwin" else 1)


# -- child modes (run in a fresh interpreter) ------------------------------------------------


def _child_write(directory: Path, seconds: float) -> None:
    import numpy as np

    from fusionlab.recording_io import save_recording
    from fusionlab.sources.synthetic.source import SyntheticArmSource

    src = SyntheticArmSource(motion="elevation", period=4.0, duration=seconds, rate=RATE)
    rec = next(iter(src.recordings([1])))
    save_recording(rec, directory / "hour.npz")
    cols, blocks = ["time"], [rec.time[:, None]]
    for name, imu in rec.sensors.items():
        for kind, arr in (("gyr", imu.gyr), ("acc", imu.acc), ("mag", imu.mag)):
            cols += [f"{name}.{kind}.{a}" for a in "xyz"]
            blocks.append(arr)
        cols += [f"{name}.quat.{a}" for a in "wxyz"]
        blocks.append(rec.truth.sensor_orientations[name])
    np.savetxt(directory / "hour.csv", np.hstack(blocks), delimiter=",", header=",".join(cols),
               comments="", fmt="%.10g")
    truth = rec.truth
    channels = sum(1 + 3 + 3 + (3 if imu.mag is not None else 0) for imu in rec.sensors.values())
    channels += sum(a.shape[1] for g in (truth.sensor_orientations, truth.segment_orientations,
                                         truth.joint_positions) for a in g.values())
    print(json.dumps({"n": rec.n_samples, "npz_channels": channels, "csv_channels": len(cols)}))


def _child_compare(argv: list[str]) -> None:
    import contextlib
    import io

    from fusionlab.cli.main import main

    with contextlib.redirect_stdout(io.StringIO()):
        code = main(["compare", *argv, "--quiet"])
    print(json.dumps({"code": code, "self": _rss_mb(resource.RUSAGE_SELF),
                      "children": _rss_mb(resource.RUSAGE_CHILDREN)}))


def _child_load(path: str) -> None:
    import fusionlab.analysis.results
    import fusionlab.cli.main
    import fusionlab.runner  # noqa: F401
    from fusionlab.sources.replay import ReplaySource

    before = _rss_mb(resource.RUSAGE_SELF)
    rec = ReplaySource(path=path, time_column="time" if path.endswith(".csv") else None).load(path)
    print(json.dumps({"code": 0, "self": _rss_mb(resource.RUSAGE_SELF), "children": 0.0,
                      "before": before, "n": rec.n_samples}))


# -- parent --------------------------------------------------------------------------------


def _run_child(*args: str) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", *args], check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _scenario(path: Path, source: str, extra: str = "") -> Path:
    path.write_text(
        '[scenario]\nname = "memory"\nrepetitions = 1\nseed = 1\n'
        f"[[sources]]\n{source}\n{extra}"
        '[[estimators]]\nname = "zhou-hu-kf"\n[[estimators]]\nname = "strapdown"\n'
        '[body_model]\nname = "upper-limb"\n'
    )
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/memory.py", description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=60.0, help="length of the long recording (default 60)")
    p.add_argument("--no-sweep", action="store_true", help="skip the sweeps of short runs")
    p.add_argument("--repetitions", type=int, nargs="+", default=[5, 20, 80],
                   help="sweep sizes R (default 5 20 80: 10, 40, 160 runs)")
    p.add_argument("--workers", type=int, default=None, help="also run the sweeps with N workers")
    p.add_argument("--dir", type=Path, help="keep the generated files here (default: a temporary directory)")
    p.add_argument("--child", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child is not None:
        mode, *rest = args.child
        if mode == "write":
            _child_write(Path(rest[0]), float(rest[1]))
        elif mode == "compare":
            _child_compare(rest)
        elif mode == "load":
            _child_load(rest[0])
        return 0

    with tempfile.TemporaryDirectory() as tmp:
        work = args.dir or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        tiny = _scenario(work / "tiny.toml", 'name = "synthetic-arm"\nparams = { motion = "elevation", duration = 4.0 }')
        base = _run_child("compare", str(tiny))
        print(f"interpreter + libraries (tiny scenario): peak {base['self']:.0f} MB\n")

        seconds = args.minutes * 60.0
        print(f"writing a {args.minutes:g}-minute, {RATE:g} Hz, two-sensor recording ...", flush=True)
        info = _run_child("write", str(work), str(seconds))
        n = info["n"]
        print(f"{'file':<6} {'run':<36} {'peak MB':>8} {'added':>8} {'data MB':>8} {'ratio':>6}")
        for kind, channels in (("npz", info["npz_channels"]), ("csv", info["csv_channels"])):
            data_mb = n * channels * 8 / 2**20
            path = work / f"hour.{kind}"
            params = f'name = "replay"\nparams = {{ path = "{path}"' + (', time_column = "time"' if kind == "csv" else "")
            params += ', segments = { upper_arm = "upper_arm", forearm = "forearm" } }' if kind == "csv" else " }"
            scen = _scenario(work / f"hour_{kind}.toml", params)
            for label, res in (("load only", _run_child("load", str(path))),
                               ("compare: KF + strapdown + upper-limb", _run_child("compare", str(scen)))):
                # load only: against the same process before loading; compare: the tiny scenario
                extra = res["self"] - res.get("before", base["self"])
                print(f"{kind:<6} {label:<36} {res['self']:8.0f} {extra:+8.0f} {data_mb:8.1f} "
                      f"{extra / data_mb:5.2f}x")
            print(f"{'':<6} ({n} samples x {channels} channels x 8 bytes; file {path.stat().st_size / 2**20:.0f} MB)")

        if not args.no_sweep:
            print("\nsweeps of short runs (20 s at 100 Hz, zhou-hu-kf + strapdown + upper-limb):")
            print(f"{'runs':>6} {'executor':<14} {'peak MB':>8} {'workers MB':>11}")
            for reps in args.repetitions:
                scen = work / f"sweep_{reps}.toml"
                _scenario(scen, 'name = "synthetic-arm"\nparams = { motion = "elevation", duration = 20.0, rate = 100.0 }')
                for ex in ([], ["--workers", str(args.workers)]) if args.workers else ([],):
                    res = _run_child("compare", str(scen), "--repetitions", str(reps), *ex)
                    label = "serial" if not ex else f"{args.workers} workers"
                    print(f"{2 * reps:6d} {label:<14} {res['self']:8.0f} {res['children']:11.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
