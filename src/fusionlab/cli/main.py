"""``fusionlab`` entry point: argument parsing and the one place errors become exit codes.

Exit codes: 0 success, 1 a run finished but some estimator failed everywhere,
2 bad input (scenario, data, plugin), 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from rich.console import Console

from .. import __version__
from ..errors import FusionlabError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fusionlab",
        description="Compare orientation estimators and arm models on simulated, recorded and live IMU data.",
    )
    p.add_argument("--version", action="version", version=f"fusionlab {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("compare", help="run a scenario file and print its comparison table")
    c.add_argument("scenario", type=Path, help="scenario TOML file")
    c.add_argument("--out", type=Path, help="write results.csv, results.json and table.md here")
    c.add_argument("--repetitions", type=int, help="override the scenario's repetitions")
    c.add_argument("--data", type=Path,
                   help="read recorded sources from this directory (sets every source's 'path')")
    c.add_argument("--quiet", action="store_true", help="no progress bar")

    v = sub.add_parser("validate", help="load and check a scenario file without running it")
    v.add_argument("scenario", type=Path)

    sub.add_parser("plugins", help="list every registered component")

    s = sub.add_parser("simulate", help="save the recordings a scenario's sources produce (.npz)")
    s.add_argument("scenario", type=Path)
    s.add_argument("--out", type=Path, required=True, help="directory for the .npz recordings")
    s.add_argument("--repetitions", type=int, help="override the scenario's repetitions")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    # wide enough for a comparison table when writing to a file or a pipe
    console = Console(stderr=False)
    if not console.is_terminal:
        console = Console(stderr=False, width=200)
    err = Console(stderr=True)
    try:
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


def _with_data(scenario, data: Path):  # noqa: ANN001, ANN202
    """The scenario with every source that reads files pointed at ``data``."""
    from dataclasses import replace

    from ..errors import ScenarioError
    from ..registry import get_registry
    from ..scenario.params import signature_params

    reg = get_registry()
    sources = []
    for spec in scenario.sources:
        if "path" in signature_params(reg.load("source", spec.name)):
            spec = replace(spec, params={**spec.params, "path": str(data)})
        sources.append(spec)
    if all(s is t for s, t in zip(sources, scenario.sources, strict=True)):
        raise ScenarioError("--data given, but no source of this scenario reads files", where=scenario.path)
    return replace(scenario, sources=tuple(sources))


def _dispatch(args: argparse.Namespace, console: Console, err: Console) -> int:
    if args.command == "plugins":
        from ..registry import get_registry
        from .render import print_plugins

        print_plugins(get_registry(), console)
        return 0
    if args.command == "validate":
        scenario = _load(args)
        console.print(f"{args.scenario}: ok — {len(scenario.sources)} source(s), "
                      f"{len(scenario.estimators)} estimator(s), {scenario.repetitions} repetition(s)")
        return 0
    if args.command == "simulate":
        return _simulate(args, console)
    if args.command == "compare":
        return _compare(args, console, err)
    raise AssertionError(args.command)


def _compare(args: argparse.Namespace, console: Console, err: Console) -> int:
    from ..results import ScenarioResult
    from ..runner import plan_scenario, run_scenario
    from .render import print_tables, progress

    scenario = _load(args)
    plan = plan_scenario(scenario)
    result = ScenarioResult(scenario, plan)
    outcomes = run_scenario(scenario, plan=plan)
    if not args.quiet:
        outcomes = progress(outcomes, plan.total, err, describe=lambda o: f"{o.trial} {o.estimator}")
    interrupted = False
    try:
        for outcome in outcomes:
            result.outcomes.append(outcome)
    except KeyboardInterrupt:
        # keep what has been computed: print and write the finished runs
        interrupted = True
        err.print(f"interrupted after {len(result.outcomes)} of {plan.total} runs; "
                  "reporting the finished ones")
    if scenario.tuning is not None and not interrupted:
        result.tuning = _tune(scenario, plan, err, quiet=args.quiet)
    print_tables(result.tables(), console)
    if args.out:
        paths = result.write(args.out)
        console.print("wrote " + ", ".join(str(p) for p in paths))
    if interrupted:
        return 130
    everywhere = {e.label for e in scenario.estimators
                  if all(not o.ok for o in result.outcomes if o.estimator == e.label)}
    if everywhere:
        err.print(f"[yellow]failed in every run: {', '.join(sorted(everywhere))}[/yellow]")
        return 1
    return 0


def _tune(scenario, plan, err: Console, *, quiet: bool) -> dict:  # noqa: ANN001
    """Run the scenario's [tuning] on each source's trials."""
    from ..registry import get_registry
    from ..tuning import SourceTrials, tune
    from .render import progress_callback

    reg = get_registry()
    out = {}
    for spec in scenario.sources:
        trials = SourceTrials.from_spec(spec, plan.seeds, reg)
        with progress_callback(err, f"tuning on {spec.label}", disable=quiet) as on_progress:
            out[spec.label] = tune(scenario.tuning, trials, initial_orientation=scenario.initial_orientation,
                                   body_model=scenario.body_model, registry=reg, on_progress=on_progress)
    return out


def _simulate(args: argparse.Namespace, console: Console) -> int:
    from ..recording_io import save_recording
    from ..registry import get_registry
    from ..runner import plan_scenario

    scenario = _load(args)
    plan = plan_scenario(scenario)
    reg = get_registry()
    args.out.mkdir(parents=True, exist_ok=True)
    for spec in scenario.sources:
        source = reg.load("source", spec.name)(**dict(spec.params))
        for rec in source.recordings(list(plan.seeds)):
            path = args.out / (spec.label + "__" + rec.name.replace("/", "_") + ".npz")
            save_recording(rec, path)
            console.print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
