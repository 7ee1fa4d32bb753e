"""One Markdown report over many scenarios: every table and figure, seeds and versions.

:func:`build_report` takes scenario files (or directories of them), runs each one —
or reuses its earlier results in the output directory when they came from the same
file content and the same number of repetitions — and writes ``report.md`` with,
per scenario, its description, the command that reproduces it, the root and
per-repetition seeds, the run time, every summary table (as ``table.md`` has them)
and every figure (:mod:`fusionlab.figures.scenario`), plus whatever failed.

Layout of the output directory ``DIR``::

    DIR/report.md
    DIR/<scenario name>/results.csv, results.json, table.md, summary_*, paired_*
    DIR/<scenario name>/figures/*.png
    DIR/<scenario name>/run.json     # sha256 of the scenario file, seeds, run time, figures

``run.json`` is what reuse is decided on: it is removed before a run starts and
written last, so an interrupted run is never mistaken for a finished one.

The core prints nothing; a caller shows progress through the ``progress`` and
``on_status`` hooks (the ``fusionlab report`` command uses rich).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from urllib.parse import quote

from .. import __version__
from ..errors import FusionlabError, ParameterError, ScenarioError
from ..executors import Executor
from ..registry import Registry, get_registry
from ..runner import RunOutcome, describe_error, plan_scenario, run_scenario
from ..scenario import load_scenario
from ..scenario.model import Scenario
from .results import ScenarioResult, Table, to_markdown, versions

#: Name of the report file inside the output directory.
REPORT_FILE = "report.md"
#: Per-scenario provenance sidecar that reuse is decided on.
RUN_FILE = "run.json"
#: Version of the ``run.json`` layout.
RUN_FORMAT = 1

#: ``progress(outcomes, total, scenario_name)`` -> the same outcomes, shown somehow.
Progress = Callable[[Iterator[RunOutcome], int, str], Iterable[RunOutcome]]
#: ``tuning_progress(description)`` -> a context giving ``on_progress(done, total)``.
TuningProgress = Callable[[str], AbstractContextManager[Callable[[int, int], None]]]


@dataclass(frozen=True)
class FigureEntry:
    """A figure written for a scenario: path relative to the scenario folder, caption."""

    file: str
    caption: str
    kind: str = ""
    source: str | None = None


@dataclass
class ScenarioEntry:
    """What the report says about one scenario file."""

    file: Path
    name: str
    #: ``"ran"``, ``"reused"`` or ``"failed"`` (could not be loaded, run or written).
    status: str = "failed"
    error: str | None = None
    description: str = ""
    sha256: str = ""
    repetitions: int = 0
    file_repetitions: int = 0
    seed: int = 0
    seeds: tuple[int, ...] = ()
    deterministic_sources: tuple[str, ...] = ()
    seconds: float = 0.0
    finished: str = ""
    tables: list[Table] = field(default_factory=list)
    figures: list[FigureEntry] = field(default_factory=list)
    figures_error: str | None = None
    #: run failures as stored in ``results.json`` (source, trial, repetition, estimator, error)
    failures: list[dict[str, Any]] = field(default_factory=list)
    #: estimator labels that failed in every run
    failed_everywhere: tuple[str, ...] = ()
    runs: int = 0

    @property
    def directory(self) -> str:
        """Folder name of this scenario inside the output directory."""
        return folder_name(self.name)


@dataclass
class Report:
    """The result of :func:`build_report`."""

    path: Path
    entries: list[ScenarioEntry]
    repetitions: int | None = None

    @property
    def ok(self) -> bool:
        """No scenario failed and no estimator failed in every run of its scenario."""
        return all(e.status != "failed" and not e.failed_everywhere for e in self.entries)


def folder_name(name: str) -> str:
    """A scenario name as a folder name: letters, digits, ``-``, ``_`` and ``.`` kept."""
    s = "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("._")
    return s or "scenario"


def scenario_files(paths: Iterable[str | Path]) -> list[Path]:
    """The scenario files named by ``paths``: files as given, directories' ``*.toml`` sorted.

    A path that does not exist, or a directory without any ``.toml`` file, is a
    :class:`~fusionlab.errors.ScenarioError`. A file named twice is kept once.
    """
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(q for q in p.glob("*.toml") if q.is_file())
            if not found:
                raise ScenarioError("directory holds no scenario file (*.toml)", where=str(p))
            out += found
        elif p.is_file():
            out.append(p)
        else:
            raise ScenarioError("no such file or directory", where=str(p))
    unique: list[Path] = []
    seen = set()
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def stored_tables(results_json: Mapping[str, Any]) -> list[Table]:
    """The summary tables of a ``results.json`` (its ``summary``) as :class:`Table` objects."""
    return [Table(t["title"], tuple(t["columns"]),
                  tuple((r["target"], r["metric"], r["unit"], tuple(r["cells"])) for r in t["rows"]),
                  tuple(t.get("notes", ())),
                  tuple(t.get("row_headers", ("target", "metric", "unit"))))  # type: ignore[arg-type]
            for t in results_json.get("summary", [])]


@dataclass(frozen=True)
class StoredResult:
    """What a scenario run left in its folder, read back: enough to report it again.

    ``rows()`` returns the tidy rows of ``results.json`` as
    :meth:`fusionlab.analysis.results.ScenarioResult.rows` did, ``tables()`` the summary tables,
    so the figure selection and the report work on a stored result as on a fresh one.
    """

    directory: Path
    data: Mapping[str, Any]
    run: Mapping[str, Any]

    @classmethod
    def load(cls, directory: str | Path) -> StoredResult:
        """Read ``results.json`` and ``run.json`` from ``directory``.

        A missing or unreadable file is a :class:`~fusionlab.errors.ScenarioError`
        naming it.
        """
        d = Path(directory)
        docs = []
        for name in ("results.json", RUN_FILE):
            p = d / name
            try:
                docs.append(json.loads(p.read_text(encoding="utf-8")))
            except FileNotFoundError:
                raise ScenarioError("no stored result here", where=str(p)) from None
            except (OSError, ValueError) as exc:
                raise ScenarioError(f"cannot read the stored result: {exc}", where=str(p)) from None
        return cls(d, docs[0], docs[1])

    def rows(self) -> list[dict[str, Any]]:
        return [dict(r) for r in self.data.get("results", [])]

    def tables(self) -> list[Table]:
        return stored_tables(self.data)

    def failures(self) -> list[dict[str, Any]]:
        return [dict(f) for f in self.data.get("failures", [])]

    def reusable(self, sha256: str, repetitions: int) -> bool:
        """Whether this result came from a file with ``sha256`` at ``repetitions``, and
        every figure it lists is still there."""
        run = self.run
        if run.get("format") != RUN_FORMAT or run.get("source_sha256") != sha256:
            return False
        if run.get("repetitions") != repetitions:
            return False
        return all((self.directory / f["file"]).is_file() for f in run.get("figures", []))


# -- running ---------------------------------------------------------------------------


def _failed_everywhere(scenario: Scenario, outcomes: Sequence[RunOutcome]) -> tuple[str, ...]:
    return tuple(e.label for e in scenario.estimators
                 if any(o.estimator == e.label for o in outcomes)
                 and all(not o.ok for o in outcomes if o.estimator == e.label))


def _deterministic_sources(scenario: Scenario, registry: Registry) -> tuple[str, ...]:
    return tuple(s.label for s in scenario.sources
                 if not getattr(registry.load("source", s.name), "stochastic", False))


def run_and_store(scenario: Scenario, directory: str | Path, *, sha256: str = "",
                  file_repetitions: int | None = None, registry: Registry | None = None,
                  figures: bool = True, progress: Progress | None = None,
                  tuning_progress: TuningProgress | None = None,
                  **run_options: Any) -> ScenarioEntry:
    """Run ``scenario``, write its results, tables and figures into ``directory``.

    ``run_options`` go to :func:`fusionlab.runner.run_scenario` unchanged (e.g. an
    executor). A figure that cannot be drawn does not fail the scenario: the reason
    is kept in ``figures_error``. Returns the entry for the report (status ``"ran"``).
    """
    reg = registry or get_registry()
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    old_figures: list[str] = []
    run_path = d / RUN_FILE
    if run_path.is_file():
        try:
            old_figures = [f["file"] for f in json.loads(run_path.read_text(encoding="utf-8")).get("figures", [])]
        except (OSError, ValueError, KeyError, TypeError):
            old_figures = []
        run_path.unlink()

    plan = plan_scenario(scenario, reg)
    result = ScenarioResult(scenario, plan)
    start = time.perf_counter()
    outcomes: Iterable[RunOutcome] = run_scenario(scenario, registry=reg, plan=plan, **run_options)
    if progress is not None:
        outcomes = progress(iter(outcomes), plan.total, scenario.name)
    for outcome in outcomes:
        result.outcomes.append(outcome)
    if scenario.tuning is not None:
        from .tuning import tune_scenario

        result.tuning = tune_scenario(scenario, plan, registry=reg, progress=tuning_progress)
    seconds = time.perf_counter() - start
    result.write(d, registry=reg)

    written: list[FigureEntry] = []
    figures_error = None
    if figures:
        from ..figures.scenario import render_scenario_figures

        try:
            # the runs' executor, if it is a started one, also draws the figures
            ex = run_options.get("executor")
            ex = ex if isinstance(ex, Executor) and ex.started else None
            for fig in render_scenario_figures(scenario, result, d / "figures", registry=reg, plan=plan, executor=ex):
                written.append(FigureEntry(fig.path.relative_to(d).as_posix(), fig.caption, fig.kind, fig.source))
        except Exception as exc:  # noqa: BLE001 - the numbers stand without their pictures
            figures_error = describe_error(exc)
    for stale in set(old_figures) - {f.file for f in written}:
        p = d / stale
        if p.suffix == ".png" and p.is_file():
            p.unlink()

    entry = ScenarioEntry(
        file=Path(scenario.path or ""), name=scenario.name, status="ran", description=scenario.description,
        sha256=sha256, repetitions=scenario.repetitions,
        file_repetitions=file_repetitions if file_repetitions is not None else scenario.repetitions,
        seed=scenario.seed, seeds=tuple(plan.seeds), deterministic_sources=_deterministic_sources(scenario, reg),
        seconds=seconds, finished=datetime.now(UTC).isoformat(timespec="seconds"),
        figures=written, figures_error=figures_error,
        failed_everywhere=_failed_everywhere(scenario, result.outcomes), runs=len(result.outcomes),
    )
    stored = json.loads((d / "results.json").read_text(encoding="utf-8"))
    entry.tables = stored_tables(stored)
    entry.failures = [dict(f) for f in stored.get("failures", [])]
    run_path.write_text(json.dumps(_run_json(entry), indent=2), encoding="utf-8")
    return entry


def _run_json(e: ScenarioEntry) -> dict[str, Any]:
    return {
        "format": RUN_FORMAT, "scenario_file": str(e.file), "source_sha256": e.sha256,
        "name": e.name, "description": e.description, "repetitions": e.repetitions,
        "file_repetitions": e.file_repetitions, "seed": e.seed, "seeds": list(e.seeds),
        "deterministic_sources": list(e.deterministic_sources), "seconds": e.seconds,
        "finished": e.finished, "fusionlab": __version__, "runs": e.runs,
        "failed_everywhere": list(e.failed_everywhere),
        "figures": [{"file": f.file, "caption": f.caption, "kind": f.kind, "source": f.source}
                    for f in e.figures],
        "figures_error": e.figures_error,
    }


def _entry_from_stored(path: Path, stored: StoredResult) -> ScenarioEntry:
    run = stored.run
    return ScenarioEntry(
        file=path, name=str(run["name"]), status="reused", description=str(run.get("description", "")),
        sha256=str(run["source_sha256"]), repetitions=int(run["repetitions"]),
        file_repetitions=int(run.get("file_repetitions", run["repetitions"])), seed=int(run.get("seed", 0)),
        seeds=tuple(int(s) for s in run.get("seeds", [])),
        deterministic_sources=tuple(run.get("deterministic_sources", [])), seconds=float(run.get("seconds", 0.0)),
        finished=str(run.get("finished", "")), tables=stored.tables(),
        figures=[FigureEntry(f["file"], f.get("caption", ""), f.get("kind", ""), f.get("source"))
                 for f in run.get("figures", [])],
        figures_error=run.get("figures_error"), failures=stored.failures(),
        failed_everywhere=tuple(run.get("failed_everywhere", [])), runs=int(run.get("runs", 0)),
    )


def build_report(
    paths: Iterable[str | Path],
    out_dir: str | Path,
    *,
    repetitions: int | None = None,
    only: Sequence[str] = (),
    skip: Sequence[str] = (),
    rerun: bool = False,
    registry: Registry | None = None,
    progress: Progress | None = None,
    tuning_progress: TuningProgress | None = None,
    on_status: Callable[[str], None] | None = None,
    command: str | None = None,
    **run_options: Any,
) -> Report:
    """Run (or reuse) every scenario of ``paths`` and write ``out_dir/report.md``.

    Parameters
    ----------
    paths:
        Scenario files and directories (their ``*.toml``, sorted), see
        :func:`scenario_files`.
    out_dir:
        Output directory; each scenario gets ``out_dir/<name>/``.
    repetitions:
        Override every scenario's repetitions (a quick report; the report says so).
    only, skip:
        Scenario names (``[scenario] name``) or file stems to run exclusively / to
        leave out. A file that does not load is matched by its stem only. A name
        that matches no scenario is a :class:`~fusionlab.errors.ParameterError`.
    rerun:
        Run every scenario even when a stored result could be reused.
    registry:
        Component registry; default the global one.
    progress, tuning_progress, on_status:
        Display hooks: ``progress(outcomes, total, name)`` wraps each scenario's
        outcome iterator; ``tuning_progress(description)`` is a context giving an
        ``on_progress(done, total)`` callback; ``on_status(message)`` hears what
        happens to each scenario.
    command:
        The command line that made the report, quoted in it.
    run_options:
        Passed to :func:`fusionlab.runner.run_scenario` unchanged.

    Returns
    -------
    A :class:`Report`. A scenario that fails to load, run or write is an entry with
    status ``"failed"`` and its reason; the others go on.
    """
    if repetitions is not None and (isinstance(repetitions, bool) or repetitions < 1):
        raise ParameterError(f"repetitions must be at least 1, got {repetitions!r}")
    reg = registry or get_registry()
    out = Path(out_dir)
    say = on_status or (lambda message: None)
    files = scenario_files(paths)

    # first pass: load everything, so that --only/--skip can match names
    loaded: list[tuple[Path, Scenario | None, str | None]] = []
    for f in files:
        try:
            loaded.append((f, load_scenario(f, registry=reg), None))
        except FusionlabError as exc:
            loaded.append((f, None, describe_error(exc)))
        except Exception as exc:  # noqa: BLE001 - one broken file must not stop the report
            loaded.append((f, None, describe_error(exc)))
    known = {f.stem for f, _, _ in loaded} | {s.name for _, s, _ in loaded if s is not None}
    for flag, names in (("--only", only), ("--skip", skip)):
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ParameterError(f"{flag} {unknown[0]!r} matches no scenario",
                                 hint="scenarios: " + ", ".join(sorted(known)))

    def chosen(f: Path, s: Scenario | None) -> bool:
        ids = {f.stem} | ({s.name} if s is not None else set())
        return (not only or bool(ids & set(only))) and not (ids & set(skip))

    entries: list[ScenarioEntry] = []
    used: dict[str, Path] = {}
    out.mkdir(parents=True, exist_ok=True)
    for f, scenario, error in loaded:
        if not chosen(f, scenario):
            continue
        if scenario is None:
            entries.append(ScenarioEntry(file=f, name=f.stem, status="failed", error=f"could not load: {error}"))
            continue
        folder = folder_name(scenario.name)
        if folder in used:
            reason = (f"its scenario name {scenario.name!r} is also that of {used[folder]}; each scenario "
                      "needs its own name (its results folder)")
            entries.append(ScenarioEntry(file=f, name=scenario.name, status="failed", error=reason,
                                         description=scenario.description))
            continue
        used[folder] = f
        entries.append(_one(f, scenario, out / folder, repetitions=repetitions, rerun=rerun, registry=reg,
                            progress=progress, tuning_progress=tuning_progress, say=say, **run_options))

    report = Report(out / REPORT_FILE, entries, repetitions)
    report.path.write_text(render_markdown(report, command=command), encoding="utf-8")
    return report


def _one(f: Path, scenario: Scenario, directory: Path, *, repetitions: int | None, rerun: bool,
         registry: Registry, progress: Progress | None, tuning_progress: TuningProgress | None,
         say: Callable[[str], None], **run_options: Any) -> ScenarioEntry:
    try:
        sha = file_sha256(f)
        file_reps = scenario.repetitions
        if repetitions is not None:
            scenario = replace(scenario, repetitions=repetitions)
        if not rerun and (directory / "results.json").is_file() and (directory / RUN_FILE).is_file():
            try:
                stored = StoredResult.load(directory)
                if stored.reusable(sha, scenario.repetitions):
                    say(f"{scenario.name}: reusing {directory} (same scenario file, "
                        f"{scenario.repetitions} repetitions)")
                    entry = _entry_from_stored(f, stored)
                    entry.file = f
                    return entry
            except (ScenarioError, KeyError, TypeError, ValueError) as exc:
                say(f"{scenario.name}: stored results in {directory} are unreadable ({exc}); running again")
        say(f"{scenario.name}: running ({scenario.repetitions} repetitions)")
        entry = run_and_store(scenario, directory, sha256=sha, file_repetitions=file_reps, registry=registry,
                              progress=progress, tuning_progress=tuning_progress, **run_options)
        entry.file = f
        if entry.figures_error:
            say(f"{scenario.name}: figures failed: {entry.figures_error}")
        return entry
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - reported, the other scenarios go on
        say(f"{scenario.name}: failed: {describe_error(exc)}")
        return ScenarioEntry(file=f, name=scenario.name, status="failed", error=f"could not run: {describe_error(exc)}",
                             description=scenario.description)


# -- Markdown --------------------------------------------------------------------------


def _machine() -> str:
    cpus = os.cpu_count()
    parts = [platform.machine() or "unknown machine", f"{cpus} CPU{'s' * (cpus != 1)}" if cpus else "",
             platform.processor() or ""]
    return ", ".join(p for p in parts if p)


def _shell_quote(p: str | Path) -> str:
    s = str(p)
    return s if s and all(c.isalnum() or c in "-_./=:" for c in s) else "'" + s.replace("'", "'\\''") + "'"


def reproduce_command(entry: ScenarioEntry, out_dir: str | Path) -> str:
    """The ``fusionlab compare`` command that reruns ``entry`` into its results folder."""
    cmd = ["fusionlab", "compare", _shell_quote(entry.file)]
    if entry.repetitions != entry.file_repetitions:
        cmd += ["--repetitions", str(entry.repetitions)]
    cmd += ["--out", _shell_quote(Path(out_dir) / entry.directory), "--figures"]
    return " ".join(cmd)


def _anchor(name: str) -> str:
    return "scenario-" + folder_name(name).lower()


def _seeds_text(e: ScenarioEntry) -> str:
    listed = ", ".join(f"{i}: {s}" for i, s in enumerate(e.seeds))
    text = f"root seed {e.seed}; repetition seeds (`repetition_seed(root, i)`) {listed}"
    if e.deterministic_sources:
        text += (f". Deterministic source(s) {', '.join(e.deterministic_sources)} ignore the seeds "
                 "and yield their own trials")
    return text


def render_markdown(report: Report, *, command: str | None = None) -> str:
    """The text of ``report.md``."""
    out_dir = report.path.parent
    v = versions()
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = ["# fusionlab report", "",
             f"Generated {now} by fusionlab {v.get('fusionlab', __version__)}"
             + (f" with `{command}`." if command else "."), ""]
    if report.repetitions is not None:
        lines += [(f"> **Quick report:** every scenario ran with {report.repetitions} repetition(s) "
                  "(`--repetitions`) instead of the number its file sets; the numbers are not those of "
                  "the full runs."), ""]
    lines += ["## Environment", "", "| | |", "|---|---|", f"| machine | {_machine()} |"]
    lines += [f"| {k} | {val} |" for k, val in v.items()]
    lines += ["", "## Scenarios", "", "| scenario | file | status | runs | run time |", "|---|---|---|---|---|"]
    for e in report.entries:
        status = {"ran": "ran now", "reused": "reused", "failed": "**failed**"}[e.status]
        time_text = f"{e.seconds:.1f} s" if e.status != "failed" else "–"
        lines.append(f"| [{e.name}](#{_anchor(e.name)}) | `{e.file}` | {status} | "
                     f"{e.runs if e.status != 'failed' else '–'} | {time_text} |")
    failed = [e for e in report.entries if e.status == "failed"]
    if failed:
        lines += ["", "## Failures", ""]
        lines += [f"* **{e.name}** (`{e.file}`): {e.error}" for e in failed]
    for e in report.entries:
        lines += ["", f'<a id="{_anchor(e.name)}"></a>', "", f"## {e.name}", ""]
        if e.description:
            lines += [e.description, ""]
        lines.append(f"* file: `{e.file}`" + (f" (sha256 `{e.sha256[:16]}…`)" if e.sha256 else ""))
        if e.status == "failed":
            lines += [f"* **failed:** {e.error}"]
            continue
        lines += [f"* reproduce: `{reproduce_command(e, out_dir)}`",
                  f"* repetitions: {e.repetitions}"
                  + (f" (the file sets {e.file_repetitions}; overridden for this report)"
                     if e.repetitions != e.file_repetitions else ""),
                  f"* seeds: {_seeds_text(e)}",
                  f"* run time: {e.seconds:.1f} s for {e.runs} runs, finished {e.finished}"
                  + (" (reused: the stored result came from this same scenario file)"
                     if e.status == "reused" else ""),
                  (f"* results: [`{e.directory}/results.csv`]({quote(e.directory)}/results.csv), "
                  f"[`results.json`]({quote(e.directory)}/results.json)")]
        if e.failed_everywhere:
            lines.append(f"* **failed in every run:** {', '.join(e.failed_everywhere)}")
        if e.failures:
            lines += ["", f"Failed runs ({len(e.failures)}):", ""]
            for fl in e.failures[:20]:
                lines.append(f"* {fl.get('source')} / {fl.get('trial')} / {fl.get('estimator')}: {fl.get('error')}")
            if len(e.failures) > 20:
                lines.append(f"* … and {len(e.failures) - 20} more (results.json)")
        lines += ["", to_markdown(e.tables).rstrip("\n")]
        if e.figures_error:
            lines += ["", f"Figures could not be drawn: {e.figures_error}"]
        if e.figures:
            lines += ["", f"### {e.name}: figures", ""]
            for fig in e.figures:
                link = quote(f"{e.directory}/{fig.file}")
                lines += [f"![{fig.kind or 'figure'}]({link})", "", f"*{fig.caption}*", ""]
    return "\n".join(lines).rstrip("\n") + "\n"


__all__ = [
    "REPORT_FILE",
    "RUN_FILE",
    "FigureEntry",
    "Report",
    "ScenarioEntry",
    "StoredResult",
    "build_report",
    "file_sha256",
    "folder_name",
    "render_markdown",
    "reproduce_command",
    "run_and_store",
    "scenario_files",
    "stored_tables",
]
