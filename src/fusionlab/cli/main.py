"""``fusionlab`` entry point: argument parsing and the one place errors become exit codes.

Exit codes: 0 success, 1 a run finished but some estimator failed everywhere,
2 bad input (scenario, data, plugin, an output location that cannot be written),
130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console

from .. import __version__
from ..errors import FusionlabError

_COMPARE_DESCRIPTION = """\
Run every estimator of a scenario file on every recording of its sources and print
one table per source (mean ± SD over the repetitions) with the paired tests against
the baseline.

With --out DIR it also writes, into DIR:
  results.csv             tidy rows: source, estimator, trial, repetition, seed, one
                          column per swept parameter, target, metric, value, unit
  results.json            the same numbers, the scenario as loaded, seeds, failures,
                          paired tests and the versions of every numerical library
  table.md                the printed tables as Markdown
  summary_<source>.tex/.csv, summary_<source>_ci.tex/.csv, paired_<source>.tex/.csv
                          (and conditions_/friedman_/table1_ files where they apply)
  figures/*.png           with --figures
The output directory is checked before anything runs; if writing fails after the
run, the results are saved to a fallback directory and the message says where."""

_EXIT_CODES = ("exit status: 0 success, 1 a run finished but some estimator failed in every run,\n"
               "2 bad input (scenario, data, plugin, output location), 130 interrupted")


class _MotionNames:
    """The synthetic-arm motion names as argparse ``choices``, looked up only when needed
    (importing the simulator costs most of a second that no other command should pay)."""

    def _names(self) -> list[str]:
        from ..sources.synthetic.motion import MOTIONS

        return sorted(MOTIONS)

    def __contains__(self, name: object) -> bool:
        return name in self._names()

    def __iter__(self):  # noqa: ANN204
        return iter(self._names())


if TYPE_CHECKING:
    from ..xbus.emulator import Emulator


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fusionlab",
        description="Compare orientation estimators and arm models on simulated, recorded and live IMU data.",
        epilog="fusionlab COMMAND --help describes each command. " + _EXIT_CODES,
    )
    p.add_argument("--version", action="version", version=f"fusionlab {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("compare", help="run a scenario file and print its comparison table",
                       description=_COMPARE_DESCRIPTION, epilog=_EXIT_CODES,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("scenario", type=Path, help="scenario TOML file (fusionlab validate checks one)")
    c.add_argument("--out", type=Path, metavar="DIR",
                   help="write the results into this directory (created if missing; checked before "
                        "anything runs): see the list above")
    c.add_argument("--repetitions", type=int, metavar="N", help="override the scenario's repetitions")
    c.add_argument("--data", type=Path, nargs="+", metavar="DIR",
                   help="read recorded sources from this directory (sets every source's 'path'); "
                        "several directories are read together by sources that take a list "
                        "(broad)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    # -- executors (issue 6) --
    _executor_options(c)
    # -- end executors --
    # -- figures (issue 5) --
    c.add_argument("--figures", action="store_true",
                   help="with --out: also write the figures (PNG) into OUT/figures/")
    # -- end figures --

    # -- report (issue 5) --
    rep = sub.add_parser("report", help="run scenarios (or reuse their results) and write one Markdown "
                                        "report with every table and figure",
                         description="Run every scenario named (or reuse results stored in DIR from the same "
                                     "scenario file) and write DIR/report.md with every table and figure, "
                                     "the seeds and the versions; each scenario's files go to "
                                     "DIR/<scenario name>/ as with compare --out --figures.",
                         epilog=_EXIT_CODES)
    rep.add_argument("paths", nargs="+", type=Path, metavar="PATH",
                     help="scenario file, or directory of them (*.toml, sorted)")
    rep.add_argument("--out", type=Path, required=True, metavar="DIR",
                     help="output directory: report.md and one folder per scenario")
    rep.add_argument("--repetitions", type=int, metavar="N",
                     help="override every scenario's repetitions (a quick report; the report says so)")
    rep.add_argument("--only", action="append", default=[], metavar="NAME",
                     help="run only this scenario (name or file stem; repeatable)")
    rep.add_argument("--skip", action="append", default=[], metavar="NAME",
                     help="leave this scenario out (name or file stem; repeatable)")
    rep.add_argument("--rerun", action="store_true",
                     help="run every scenario even if results from the same file are stored")
    rep.add_argument("--quiet", action="store_true", help="no progress bars or status lines")
    _executor_options(rep)
    # -- end report --

    v = sub.add_parser("validate", help="load and check a scenario file without running it",
                       description="Load a scenario file and check everything a run would check first "
                                   "(keys, component names, parameters and their types and ranges, "
                                   "sweeps) without running anything. Exit 0 when it is valid, 2 with "
                                   "a message naming the file and the key otherwise.")
    v.add_argument("scenario", type=Path, help="scenario TOML file")

    sub.add_parser("plugins", help="list every registered component",
                   description="List every registered source, estimator and body model with the "
                               "distribution and version it comes from, and every plugin that "
                               "failed to load with its error.")

    _describe_parser(sub)

    e = sub.add_parser("emulate", help="run a software MTx (or Xbus Master) on a pseudo-terminal",
                       description="Run a software Xsens MTx (or an Xbus Master with several MTx) that "
                                   "speaks the Xbus protocol on a pseudo-terminal, with the simulated "
                                   "arm as its motion, optionally with injected faults; point fusionlab "
                                   "live --port at the path it prints. Faults count from the start of "
                                   "the first client session (its GoToMeasurement): @SAMPLE is the "
                                   "session's sample index (0 = its first sample); without it the fault "
                                   "applies when the session starts.")
    e.add_argument("device", choices=["mtx"], help="the device to emulate: %(choices)s")
    e.add_argument("--sensors", type=int, default=1, metavar="N",
                   help="1: a stand-alone MTx; N >= 2: an Xbus Master with N MTx (default 1)")
    e.add_argument("--motion", default="elevation", metavar="NAME", choices=_MotionNames(),
                   help="synthetic-arm motion the device feels, one of %(choices)s (default %(default)s)")
    e.add_argument("--seed", type=int, default=0,
                   help="seed of the simulated sensor errors and of --garbage bytes (default 0)")
    e.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="stop after this many seconds (default: until Ctrl-C)")
    faults = e.add_argument_group("faults (each repeatable)")
    faults.add_argument("--drop", action="append", default=[], metavar="N[@SAMPLE]",
                        help="do not send N samples (their counters are skipped, as lost samples)")
    faults.add_argument("--corrupt-checksums", action="append", default=[], metavar="N[@SAMPLE]",
                        help="send N data messages with a wrong checksum")
    faults.add_argument("--garbage", action="append", default=[], metavar="BYTES[@SAMPLE]",
                        help="write BYTES random bytes (seeded) onto the line")
    faults.add_argument("--stall", action="append", default=[], metavar="SECONDS[@SAMPLE]",
                        help="neither send nor answer for SECONDS (sampling goes on: counters skip)")
    faults.add_argument("--pull-cable", type=int, metavar="SAMPLE",
                        help="close the line at this sample, as an unplugged cable")

    s = sub.add_parser("simulate", help="save the recordings a scenario's sources produce (.npz)",
                       description="Save every recording the scenario's sources produce (each repetition's "
                                   "seed) as a fusionlab .npz recording, which the replay source reads "
                                   "back: OUT/<source label>__<recording name>.npz.")
    s.add_argument("scenario", type=Path, help="scenario TOML file")
    s.add_argument("--out", type=Path, required=True, metavar="DIR", help="directory for the .npz recordings")
    s.add_argument("--repetitions", type=int, metavar="N", help="override the scenario's repetitions")

    lv = sub.add_parser("live", help="live readout of an Xsens MTx (or Xbus Master) on a serial port",
                        description="Configure an Xsens MTx (or an Xbus Master and its MTx) on a serial "
                                    "port, hold the first seconds as the still period, then show every "
                                    "estimator's orientation (and with --body-model the elbow and wrist) "
                                    "live until Ctrl-C, which prints a summary.")
    lv.add_argument("--port", required=True, help="serial port or pyserial URL (e.g. /dev/ttyUSB0)")
    lv.add_argument("--baudrate", type=int, help="serial baud rate (default: the source's)")
    lv.add_argument("--rate", type=float, help="sample rate to configure, Hz (default: the source's)")
    lv.add_argument("--record", type=Path, help="keep every message received in this .mtb file")
    lv.add_argument("--data-timeout", type=float, metavar="SECONDS",
                    help="end the session after this long without data (default: the larger of "
                         "1 s and five sample periods); raise it to ride out a stalling device")
    _live_options(lv)

    rp = sub.add_parser("replay", help="replay a recorded file (.mtb, .npz, …) through the live readout",
                        description="Replay a recorded file through the live readout: an .mtb log "
                                    "of `fusionlab live --record` (the same samples live showed), or "
                                    "any file the replay source reads (.npz, CSV/TSV, BROAD, Xsens "
                                    "exports). A CSV needs a column mapping and a time column or "
                                    "rate: --mapping FILE.toml, or the flags below.")
    rp.add_argument("file", type=Path, help="an .mtb log or any file the replay source reads")
    rp.add_argument("--pace", action="store_true", help="replay at the recording's pace (real time)")
    rp.add_argument("--speed", type=float, default=1.0, help="with --pace: this many times real time")
    table = rp.add_argument_group("tables (CSV/TSV; the replay source's parameters)")
    table.add_argument("--mapping", type=Path, metavar="FILE.toml",
                       help="a TOML file with the table's layout: columns, time_column or rate, "
                            "units, delimiter, header_rows, header_lines, ... (as in a scenario)")
    table.add_argument("--columns", action="append", default=[], metavar="SENSOR.KIND=COLS",
                       help="one channel's columns, names or numbers (1 = the first), comma-"
                            "separated: imu.gyr=2,3,4 or 'imu.acc=Acc X,Acc Y,Acc Z' (repeatable; "
                            "KIND: gyr, acc, mag, quat)")
    table.add_argument("--time-column", metavar="NAME|N", help="column with the time stamps")
    table.add_argument("--rate", type=float, metavar="HZ",
                       help="sample rate of a table without time stamps")
    table.add_argument("--time-unit", choices=["s", "ms", "us"],
                       help="unit of --time-column, one of %(choices)s (default s)")
    table.add_argument("--units", action="append", default=[], metavar="KIND=UNIT",
                       help="a channel's unit: gyr=deg/s, acc=g, mag=nT, ... (repeatable)")
    table.add_argument("--delimiter", help="auto (default), a character, comma, semicolon, tab "
                                           "or whitespace")
    table.add_argument("--header-rows", type=int, metavar="N", help="lines to skip before the header")
    table.add_argument("--header-lines", type=int, metavar="N",
                       help="lines naming the columns (2 for a grouped header, 0 for none)")
    table.add_argument("--format", choices=["auto", "npz", "csv", "broad-hdf5", "broad-mat",
                                            "xsens-ascii"],
                       help="the file's format, one of %(choices)s (default auto: by its suffix and content)")
    _live_options(rp)
    return p


def _live_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--estimator", action="append", metavar="NAME",
                   help="registered estimator to run (fusionlab plugins lists them); repeat for several "
                        "side by side (default zhou-hu-kf)")
    p.add_argument("--body-model", metavar="NAME",
                   help="registered body model, e.g. upper-limb (elbow and wrist); default none")
    p.add_argument("--duration", type=float, metavar="SECONDS", help="stop after this many seconds of data")
    p.add_argument("--static-seconds", type=float, metavar="SECONDS",
                   help="still period at the start, s (default 2; a recording's own for replay)")
    p.add_argument("--refresh", type=float, default=4.0, metavar="HZ",
                   help="redraws per second at most (default 4)")
    p.add_argument("--plain", action="store_true", help="plain log lines instead of the live tables")
    p.add_argument("--every", type=float, default=1.0, metavar="SECONDS",
                   help="with --plain: seconds between lines (default 1)")

    p.add_argument("--on-motion", choices=["warn", "refuse"], default="warn",
                   help="what to do when a sensor moves during the still period, one of "
                        "%(choices)s (default %(default)s)")


def _describe_parser(sub: argparse._SubParsersAction) -> None:
    d = sub.add_parser("describe", help="list a component's parameters: defaults, units, one line each",
                       description="Describe a registered source, estimator, constraint or body model: each "
                                   "parameter a scenario's params table accepts, with its type, default, "
                                   "unit and a one-line description from the component's docstring.")
    d.add_argument("name", metavar="NAME", help="component name, as fusionlab plugins lists it")
    d.add_argument("--kind", choices=["source", "estimator", "constraint", "body_model"],
                   help="only this kind of component, one of %(choices)s (default: every kind with NAME)")
    d.add_argument("--full", action="store_true",
                   help="the whole description of each parameter, wrapped (default: its first sentence "
                        "on one line)")


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    # wide enough for a comparison table when writing to a file or a pipe
    console = Console(stderr=False)
    if not console.is_terminal:
        console = Console(stderr=False, width=200)
    err = Console(stderr=True)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _warning_printer(err)
            return _dispatch(args, console, err)
    except FusionlabError as exc:
        if args.debug:
            raise
        from .render import print_error

        print_error(exc, err)
        return 2
    except KeyboardInterrupt:
        err.print("interrupted")
        return 130


def _warning_printer(err: Console) -> Callable[..., None]:
    """``warnings.showwarning`` for the command line: one ``warning:`` line, no source line."""
    from rich.markup import escape

    def show(message: Warning | str, *args: object, **kwargs: object) -> None:
        err.print(f"[yellow]warning:[/yellow] {escape(str(message))}", highlight=False,
                  soft_wrap=True)

    return show


def _load(args: argparse.Namespace):  # noqa: ANN202
    from dataclasses import replace

    from ..errors import ScenarioError
    from ..scenario import load_scenario

    scenario = load_scenario(args.scenario)
    data = getattr(args, "data", None)
    if data is not None:
        scenario = _with_data(scenario, data)
    reps = getattr(args, "repetitions", None)
    if reps is not None:
        if reps < 1:
            raise ScenarioError("--repetitions must be at least 1")
        scenario = replace(scenario, repetitions=reps)
    return scenario


def _with_data(scenario, data: list[Path]):  # noqa: ANN001, ANN202
    """The scenario with every source that reads files pointed at ``data`` (one or more directories)."""
    from ..scenario import with_data

    return with_data(scenario, data)


def _dispatch(args: argparse.Namespace, console: Console, err: Console) -> int:
    if args.command == "plugins":
        from ..registry import get_registry
        from .render import print_plugins

        print_plugins(get_registry(), console)
        return 0
    if args.command == "describe":
        return _describe(args, console)
    if args.command == "validate":
        from ..scenario.data import check_data_paths

        scenario = _load(args)
        files = check_data_paths(scenario)
        data = f", {sum(map(len, files.values()))} data file(s)" if files else ""
        console.print(f"{args.scenario}: ok — {len(scenario.sources)} source(s), "
                      f"{len(scenario.estimators)} estimator(s), {scenario.repetitions} repetition(s)"
                      + data)
        return 0
    if args.command == "simulate":
        return _simulate(args, console)
    if args.command == "emulate":
        return _emulate(args, console)
    if args.command == "compare":
        return _compare(args, console, err)
    if args.command in ("live", "replay"):
        return _live(args, console, err)
    if args.command == "report":
        return _report(args, console, err, executor=_executor(args))
    raise AssertionError(args.command)


def _describe(args: argparse.Namespace, console: Console) -> int:
    """``fusionlab describe NAME``: the parameters of every component called NAME."""
    from ..errors import UnknownComponentError
    from ..registry import KINDS, get_registry
    from .render import print_description

    reg = get_registry()
    kinds = [args.kind] if args.kind else list(KINDS)
    found = [c for kind in kinds for c in reg.components(kind) if c.name == args.name]
    if not found:
        from difflib import get_close_matches

        names = sorted({c.name for kind in kinds for c in reg.components(kind)})
        close = get_close_matches(args.name, names, n=3, cutoff=0.5)
        what = args.kind.replace("_", " ") if args.kind else "component"
        raise UnknownComponentError(
            f"no {what} is registered as {args.name!r}",
            hint=(f"did you mean {', '.join(repr(c) for c in close)}?" if close
                  else "fusionlab plugins lists every component"))
    for component in found:
        print_description(component, console, full=args.full)
    return 0


def _live_source(args: argparse.Namespace):  # noqa: ANN202
    """(samples, title, static seconds of the source or None, warnings while reading) for
    ``live`` / ``replay``."""
    from ..errors import InputDataError, ParameterError
    from ..registry import get_registry
    from ..scenario.params import signature_params
    from ..stream import stream_from_recording

    if args.command == "live":
        cls = get_registry().load("source", "mtx")
        accepted = signature_params(cls)
        kwargs = {"port": args.port}
        for name in ("baudrate", "rate", "record", "data_timeout"):
            value = getattr(args, name)
            if value is None:
                continue
            if name not in accepted:
                raise ParameterError(f"the mtx source has no {name!r} parameter",
                                     hint=f"it accepts: {', '.join(accepted)}")
            kwargs[name] = str(value) if name == "record" else value
        return cls(**kwargs).stream(), args.port, None, []
    path = args.file
    if not path.is_file():
        raise InputDataError("no such file", where=str(path))
    table = _table_options(args)
    notes: list[str] = []
    if path.suffix.lower() == ".mtb":
        from ..sources.mtx import stream_mtb

        if table:
            raise ParameterError(f"--{next(iter(table)).replace('_', '-')} is for tables; an .mtb "
                                 "log carries its own layout", where=str(path))
        samples = stream_mtb(path)
        static = None
    else:
        from ..sources.replay import ReplaySource

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            rec = ReplaySource(path=str(path), **table).load(path)
        notes = list(dict.fromkeys(str(w.message) for w in caught))
        samples = stream_from_recording(rec)
        static = rec.static_samples / rec.rate if rec.static_samples > 0 else None
    if args.pace:
        from ..live import paced

        samples = paced(samples, speed=args.speed)
    return samples, str(path), static, notes


def _table_options(args: argparse.Namespace) -> dict:
    """The replay source's table parameters the ``replay`` flags give."""
    from ..errors import ParameterError

    out: dict = {}
    for name in ("mapping", "time_column", "rate", "time_unit", "delimiter", "header_rows",
                 "header_lines", "format"):
        value = getattr(args, name)
        if value is not None:
            out[name] = str(value) if name == "mapping" else value
    if "time_column" in out and out["time_column"].isdigit():
        out["time_column"] = int(out["time_column"])

    def pairs(flag: str, items: list[str]) -> dict[str, str]:
        found = {}
        for item in items:
            key, sep, value = item.partition("=")
            if not sep or not key.strip() or not value.strip():
                raise ParameterError(f"--{flag} {item!r}: expected KEY=VALUE",
                                     hint=f"e.g. --{flag} " + ("imu.gyr=2,3,4" if flag == "columns"
                                                                else "gyr=deg/s"))
            found[key.strip()] = value.strip()
        return found

    columns = pairs("columns", args.columns)
    if columns:
        out["columns"] = {k: [int(c) if c.strip().isdigit() else c.strip() for c in v.split(",")]
                          for k, v in columns.items()}
    units = pairs("units", args.units)
    if units:
        out["units"] = units
    return out


def _live(args: argparse.Namespace, console: Console, err: Console) -> int:
    from ..live import LivePipeline, limit_duration
    from ..registry import get_registry
    from .live import run_live

    reg = get_registry()
    names = args.estimator or ["zhou-hu-kf"]
    estimators = {}
    for name in names:
        label, i = name, 2
        while label in estimators:
            label, i = f"{name} ({i})", i + 1
        estimators[label] = reg.load("estimator", name)()
    body = reg.load("body_model", args.body_model)() if args.body_model else None
    samples, title, static, notes = _live_source(args)
    if args.static_seconds is not None:
        static = args.static_seconds
    pipeline = LivePipeline(estimators, body, static_seconds=2.0 if static is None else static,
                            on_motion=args.on_motion)
    frames = pipeline.run(limit_duration(samples, args.duration))
    summary = run_live(frames, console, refresh_per_second=args.refresh,
                       plain=True if args.plain else None, every_seconds=args.every, title=title,
                       notes=notes)
    if summary.interrupted:
        return 130
    if summary.failures:
        err.print(f"[yellow]failed: {', '.join(sorted(summary.failures))}[/yellow]")
        return 1
    return 0


def _workers(text: str) -> int | str:
    """``--workers``: a positive integer or ``auto``."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of workers or 'auto', got {text!r}") from None


def _executor_options(p: argparse.ArgumentParser) -> None:
    """``--workers`` and ``--executor`` (where the runs are computed; default: this process)."""
    p.add_argument("--workers", type=_workers, metavar="N|auto",
                   help="run the independent runs on N worker processes of this machine, or on "
                        "every core with 'auto' (default: one process, serial); with --executor, "
                        "its worker count")
    p.add_argument("--executor", metavar="SPEC",
                   help="serial (default), process (a pool of all cores, or --workers), "
                        "dask://HOST:PORT (a running Dask scheduler) or dask-local[:N] "
                        "(a local Dask cluster; needs the 'dask' extra); results do not "
                        "depend on it")


def _executor(args: argparse.Namespace):  # noqa: ANN202
    """The executor ``--workers`` / ``--executor`` ask for (serial if neither)."""
    from ..executors import parse_executor

    return parse_executor(getattr(args, "executor", None), getattr(args, "workers", None))


def _describe_executor(args: argparse.Namespace, executor) -> str | None:  # noqa: ANN001
    """The line that says where the runs are computed (None: serial, as by default)."""
    auto = getattr(args, "workers", None) == "auto"
    if executor.in_process:
        return "--workers auto: this process may use 1 core; running serially" if auto else None
    if auto:
        from ..executors import cpu_count

        return f"running on {executor.describe()}: --workers auto, every core ({cpu_count()})"
    return f"running on {executor.describe()}"


def _compare(args: argparse.Namespace, console: Console, err: Console) -> int:
    from ..analysis.results import ScenarioResult
    from ..runner import plan_scenario, run_scenario
    from .render import print_tables, progress

    _check_figures_option(args)
    scenario = _load(args)
    if args.out:
        _prepare_out(args)
    executor = _executor(args)
    plan = plan_scenario(scenario)
    result = ScenarioResult(scenario, plan)
    where = _describe_executor(args, executor)
    if not args.quiet and where is not None:
        err.print(where, highlight=False)
    # started before the progress bar runs a thread, so that process workers can fork
    executor.start()
    interrupted = False
    try:
        outcomes = run_scenario(scenario, plan=plan, executor=executor)
        if not args.quiet:
            outcomes = progress(outcomes, plan.total, err, describe=lambda o: f"{o.trial} {o.estimator}")
        try:
            for outcome in outcomes:
                result.outcomes.append(outcome)
        except KeyboardInterrupt:
            # keep what has been computed: print and write the finished runs
            interrupted = True
            outcomes.close()
            err.print(f"interrupted after {len(result.outcomes)} of {plan.total} runs; "
                      "reporting the finished ones")
    finally:
        executor.shutdown(cancel=interrupted)  # an interrupt also stops the running runs
    if scenario.tuning is not None and not interrupted:
        result.tuning = _tune(scenario, plan, err, quiet=args.quiet)
    print_tables(result.tables(), console)
    out, problem = _write_results(result, args.out, console, err) if args.out else (None, None)
    if args.figures and not interrupted and out is not None:
        problem = _compare_figures(scenario, result, out, console, err) or problem
    if interrupted:
        return 130
    if problem:
        return 2
    everywhere = {e.label for e in scenario.estimators
                  if all(not o.ok for o in result.outcomes if o.estimator == e.label)}
    if everywhere:
        err.print(f"[yellow]failed in every run: {', '.join(sorted(everywhere))}[/yellow]")
        return 1
    return 0


# -- figures and report (issue 5) -------------------------------------------------------


def _check_figures_option(args: argparse.Namespace) -> None:
    from ..errors import ParameterError

    if getattr(args, "figures", False) and not args.out:
        raise ParameterError("--figures writes into the --out directory; give --out too",
                             hint="fusionlab compare SCENARIO --out DIR --figures")


def _compare_figures(scenario, result, out: Path, console: Console, err: Console) -> str | None:  # noqa: ANN001
    """Trace one trial per source and write the scenario's figures into ``out/figures``;
    why they could not be written, or ``None``."""
    from ..figures.scenario import render_scenario_figures

    try:
        written = render_scenario_figures(scenario, result, out / "figures", plan=result.plan)
    except OSError as exc:
        problem = f"could not write the figures into {out / 'figures'}: {exc.strerror or exc}"
    except Exception as exc:  # noqa: BLE001 - the numbers are written; say why the pictures are not
        from ..runner import describe_error

        problem = f"could not draw the figures: {describe_error(exc)}"
    else:
        problem = None
    if problem is not None:
        from rich.markup import escape

        err.print(f"[red]error:[/red] {escape(problem)} (the results are saved)", highlight=False)
        return problem
    console.print(f"wrote {len(written)} figure(s) into {out / 'figures'}", highlight=False)
    return None


# -- output locations (issue 14) -------------------------------------------------------------


def _prepare_out(args: argparse.Namespace) -> None:
    """Refuse, before anything runs, an ``--out`` that cannot be a writable directory."""
    from .output import prepare_output_dir

    prepare_output_dir(args.out)


def _write_results(result, out: Path, console: Console, err: Console) -> tuple[Path, str | None]:  # noqa: ANN001
    """Write a finished run into ``out``, or into a fallback directory that the message names."""
    from rich.markup import escape

    from .output import save_results

    directory, paths, problem = save_results(result, out)
    if problem:
        # soft wrap: a path broken over two lines cannot be copied
        err.print(f"[red]error:[/red] {escape(problem)}", highlight=False, soft_wrap=True)
        err.print(f"  the results are saved in {escape(str(directory))} instead", highlight=False, soft_wrap=True)
    console.print("wrote " + ", ".join(str(p) for p in paths), highlight=False)
    return directory, problem


def _report(args: argparse.Namespace, console: Console, err: Console, **run_options) -> int:  # noqa: ANN003
    """``fusionlab report``: run or reuse every scenario, write DIR/report.md."""
    import shlex

    from rich.markup import escape

    from ..analysis.report import build_report
    from .render import progress, progress_callback

    def show(outcomes, total, name):  # noqa: ANN001, ANN202
        return progress(outcomes, total, err, describe=lambda o: f"{name}: {o.trial} {o.estimator}")

    def tuning(description):  # noqa: ANN001, ANN202
        return progress_callback(err, description, disable=args.quiet)

    def status(message: str) -> None:
        err.print(message, highlight=False, markup=False)

    _prepare_out(args)
    command = ["fusionlab", "report", *map(str, args.paths), "--out", str(args.out)]
    if args.repetitions is not None:
        command += ["--repetitions", str(args.repetitions)]
    for flag in ("only", "skip"):
        for name in getattr(args, flag):
            command += [f"--{flag}", name]
    if args.rerun:
        command.append("--rerun")
    for flag in ("workers", "executor"):
        if getattr(args, flag, None) is not None:
            command += [f"--{flag}", str(getattr(args, flag))]
    executor = run_options.get("executor")
    if executor is not None:
        where = _describe_executor(args, executor)
        if not args.quiet and where is not None:
            status(where)
        # started before the progress bars run a thread, so that process workers can fork
        executor.start()

    try:
        report = build_report(
            args.paths, args.out, repetitions=args.repetitions, only=args.only, skip=args.skip,
            rerun=args.rerun, progress=None if args.quiet else show, tuning_progress=tuning,
            on_status=None if args.quiet else status,
            command=shlex.join(command),
            **run_options,
        )
    finally:
        if executor is not None:
            executor.shutdown()
    for e in report.entries:
        if e.status == "failed":
            err.print(f"[red]{escape(e.name)}: failed[/red] — {escape(e.error or '')}", highlight=False)
        elif e.failed_everywhere:
            err.print(f"[yellow]{escape(e.name)}: failed in every run: "
                      f"{escape(', '.join(e.failed_everywhere))}[/yellow]", highlight=False)
    console.print(f"wrote {report.path}", highlight=False)
    return 0 if report.ok else 1


# -- end figures and report ----------------------------------------------------------------


def _tune(scenario, plan, err: Console, *, quiet: bool) -> dict:  # noqa: ANN001
    """Run the scenario's [tuning] on each source's trials (or on all of them pooled)."""
    from ..analysis.tuning import tune_scenario
    from .render import progress_callback

    return tune_scenario(scenario, plan,
                         progress=lambda description: progress_callback(err, description, disable=quiet))


def _fault(flag: str, spec: str, kind: type) -> tuple[float | int, int | None]:
    """``N[@SAMPLE]`` of a fault flag: (N, SAMPLE or None)."""
    from ..errors import ParameterError

    value, sep, at = spec.partition("@")
    try:
        amount = kind(value)
        sample = int(at) if sep else None
    except ValueError:
        raise ParameterError(f"--{flag} {spec!r}: expected a {kind.__name__} and optionally "
                             "@SAMPLE", hint=f"e.g. --{flag} {kind(3)}@100") from None
    if amount <= 0 or (sample is not None and sample < 0):
        raise ParameterError(f"--{flag} {spec!r}: the amount must be positive and SAMPLE >= 0")
    return amount, sample


def _fault_plan(args: argparse.Namespace) -> list[tuple[Callable[[Emulator, int], None], str]]:
    """The fault flags, checked: (register it with an emulator, counting SAMPLE from a
    given sample index; what it does) per fault."""
    import numpy as np

    def at(sample: int | None) -> str:
        return "at the session's start" if sample is None else f"at sample {sample} of the session"

    plan: list[tuple[Callable[[Emulator, int], None], str]] = []
    for spec in args.drop:
        n, k = _fault("drop", spec, int)
        plan.append((lambda e, base, n=n, k=k or 0: e.drop_samples(n, at_sample=base + k),
                     f"drop {n} samples {at(k)}"))
    for spec in args.corrupt_checksums:
        n, k = _fault("corrupt-checksums", spec, int)
        plan.append((lambda e, base, n=n, k=k or 0: e.corrupt_checksums(n, at_sample=base + k),
                     f"corrupt the checksums of {n} data messages {at(k)}"))
    rng = np.random.default_rng(args.seed)
    for spec in args.garbage:
        n, k = _fault("garbage", spec, int)
        data = rng.integers(0, 256, int(n), dtype=np.uint8).tobytes()
        plan.append((lambda e, base, d=data, k=k or 0: e.send_garbage(d, at_sample=base + k),
                     f"send {n} random bytes {at(k)}"))
    for spec in args.stall:
        seconds, k = _fault("stall", spec, float)
        plan.append((lambda e, base, s=seconds, k=k or 0: e.stall(s, at_sample=base + k),
                     f"stall for {seconds:g} s {at(k)}"))
    if args.pull_cable is not None:
        _fault("pull-cable", f"1@{args.pull_cable}", int)
        plan.append((lambda e, base, k=args.pull_cable: e.pull_cable(at_sample=base + k),
                     f"pull the cable {at(args.pull_cable)}"))
    return plan


def _emulate(args: argparse.Namespace, console: Console) -> int:
    import time

    from ..errors import ParameterError
    from ..xbus.emulator import Emulator

    if args.sensors < 1:
        raise ParameterError(f"--sensors must be at least 1, got {args.sensors}")
    plan = _fault_plan(args)  # bad flags are refused before the device exists
    emulator = Emulator(sensors=args.sensors, motion=args.motion, seed=args.seed)
    path = emulator.open_pty()
    kind = "an MTx" if args.sensors == 1 else f"an Xbus Master with {args.sensors} MTx"
    console.print(f"emulating {kind} on {path}", highlight=False)
    for _, line in plan:
        console.print(f"  fault: {line}", highlight=False)
    console.print(f"  in another terminal: fusionlab live --port {path}"
                  + (" --body-model upper-limb" if args.sensors == 2 else ""), highlight=False)
    console.print("  Ctrl-C stops the device", highlight=False)
    console.file.flush()  # the path is needed now, also by whoever reads a pipe
    start = time.monotonic()
    armed = not plan
    with emulator:
        try:
            while args.duration is None or time.monotonic() - start < args.duration:
                if emulator.exception is not None:
                    raise emulator.exception
                if emulator.closed:
                    console.print("the cable was pulled: the device is gone", highlight=False)
                    break
                if not armed and emulator.session_start is not None:
                    # a session's samples count from its GoToMeasurement, whenever it comes
                    for register, _ in plan:
                        register(emulator, emulator.session_start)
                    armed = True
                    console.print(f"  a client started measuring at sample "
                                  f"{emulator.session_start}: faults armed", highlight=False)
                    console.file.flush()
                time.sleep(0.2 if armed else 0.01)
        except KeyboardInterrupt:
            pass
    console.print(f"emulator stopped after {len(emulator.sent_samples)} samples", highlight=False)
    return 0


def _simulate(args: argparse.Namespace, console: Console) -> int:
    from ..recording_io import save_recording
    from ..registry import get_registry
    from ..runner import plan_scenario

    scenario = _load(args)
    _prepare_out(args)
    plan = plan_scenario(scenario)
    reg = get_registry()
    for spec in scenario.sources:
        source = reg.load("source", spec.name)(**dict(spec.params))
        for rec in source.recordings(list(plan.seeds)):
            path = args.out / (spec.label + "__" + rec.name.replace("/", "_") + ".npz")
            save_recording(rec, path)
            console.print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
