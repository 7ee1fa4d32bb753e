"""Terminal rendering with rich: tables, progress, error messages."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import TypeVar

from rich import box
from rich.console import Console
from rich.markup import escape
from rich.measure import Measurement
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table as RichTable

from ..analysis.results import Table
from ..errors import FusionlabError
from ..registry import Component, Registry

T = TypeVar("T")

_UNITS = {"deg": "°", "deg/s": "°/s", "m": "m", "m/s": "m/s", "1": "", "p": "p"}
#: Short row labels for the terminal (files keep the metric names).
_LABELS = {
    "rms_angle_x": "angle x", "rms_angle_y": "angle y", "rms_angle_z": "angle z",
    "rms_inclination": "inclination", "rms_heading": "heading", "rms_total": "total angle",
    "drift_angle": "angle drift", "rms_position": "position", "rms_position_x": "position x",
    "rms_position_y": "position y", "rms_position_z": "position z", "drift_position": "drift",
    "correlation": "correlation r",
}


def progress(items: Iterable[T], total: int, console: Console, describe=None) -> Iterator[T]:  # noqa: ANN001
    """Wrap an iterator in a progress bar (plain, transient-free when not a terminal)."""
    columns = (TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=False, disable=not console.is_terminal) as bar:
        task = bar.add_task("running", total=total)
        for item in items:
            if describe is not None:
                bar.update(task, description=describe(item))
            bar.advance(task)
            yield item


@contextmanager
def progress_callback(console: Console, description: str, *, disable: bool = False):  # noqa: ANN201
    """A progress bar driven by ``on_progress(done, total)`` callbacks."""
    columns = (TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, console=console, disable=disable or not console.is_terminal) as bar:
        task = bar.add_task(escape(description), total=None)

        def on_progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield on_progress


def table(t: Table) -> RichTable:
    rt = RichTable(title=escape(t.title), title_justify="left", box=box.SIMPLE_HEAD,
                   header_style="bold", pad_edge=False)
    # numbers are never shortened: every column is at least as wide as its content
    labels = [_LABELS.get(m, m) for _, m, _, _ in t.rows]
    rt.add_column("", no_wrap=True, min_width=max((len(r[0]) for r in t.rows), default=0))
    rt.add_column("", no_wrap=True, min_width=max((len(x) for x in labels), default=0))
    rt.add_column("", no_wrap=True)
    for i, c in enumerate(t.columns):
        width = max([len(c)] + [len(r[3][i]) for r in t.rows])
        rt.add_column(escape(c), justify="right", no_wrap=True, min_width=width)
    previous = None
    for target, metric, unit, cells in t.rows:
        if previous is not None and target != previous:
            rt.add_section()
        rt.add_row(escape(target.replace("_", " ")) if target != previous else "", _LABELS.get(metric, metric),
                   _UNITS.get(unit, unit), *[f"[red]{c}[/red]" if c == "failed" else c for c in cells])
        previous = target
    return rt


def _fit(t: Table, console: Console) -> list[Table]:
    """Split a table's columns into pieces that each fit the console's width."""
    wide = console.options.update_width(100_000)

    def width(x: Table) -> int:
        return Measurement.get(console, wide, table(x)).maximum

    if len(t.columns) <= 1 or width(t) <= console.width:
        return [t]
    pieces: list[Table] = []
    start = 0
    while start < len(t.columns):
        end = start + 1
        while end < len(t.columns):
            if width(_columns(t, start, end + 1)) > console.width:
                break
            end += 1
        pieces.append(_columns(t, start, end))
        start = end
    return pieces


def _columns(t: Table, start: int, end: int) -> Table:
    rows = tuple((a, b, c, cells[start:end]) for a, b, c, cells in t.rows)
    part = f" (columns {start + 1}–{end} of {len(t.columns)})"
    return Table(t.title + part, t.columns[start:end], rows, t.notes)


def print_tables(tables: Iterable[Table], console: Console) -> None:
    for whole in tables:
        for t in _fit(whole, console):
            console.print(table(t))
        for note in whole.notes:
            warn = "failed" in note or note.startswith("warning")
            console.print(f"  [yellow]{escape(note)}[/yellow]" if warn else f"  {escape(note)}")
        console.print()


def print_plugins(registry: Registry, console: Console) -> None:
    rt = RichTable(title="fusionlab components", title_justify="left", header_style="bold")
    for col in ("kind", "name", "origin", "description"):
        rt.add_column(col)
    for c in registry.components():
        origin = f"{c.origin.distribution} {c.origin.version}"
        if c.origin.plugin != "fusionlab.builtin":
            origin += f" ({c.origin.plugin})"
        rt.add_row(c.kind.replace("_", " "), escape(c.name), escape(origin), escape(c.description))
    console.print(rt)
    for f in registry.failed:
        console.print(f"[red]plugin {escape(f.name)} ({escape(f.distribution)} {f.version}) failed to load:[/red] "
                      f"{escape(f.error)}")


def print_description(component: Component, console: Console, *, full: bool = False) -> None:
    """One component's parameters (``fusionlab describe``): one line each, the first
    sentence of each description cut to the width; ``full``: the whole descriptions, wrapped."""
    from ..scenario.schema import parameter_docs, plain_text

    cls = component.load()
    origin = f"{component.origin.distribution} {component.origin.version}"
    kind = component.kind.replace("_", " ")
    console.print(f"[bold]{escape(component.name)}[/bold] ({kind}, {escape(origin)}, "
                  f"{cls.__module__}.{cls.__qualname__})", highlight=False)
    if component.description:
        console.print(escape(component.description), highlight=False)
    docs = parameter_docs(cls)
    if not docs:
        console.print("no parameters\n")
        return
    rt = RichTable(box=box.SIMPLE_HEAD, header_style="bold", pad_edge=False)
    fixed = {"parameter": [p.name for p in docs], "default": [p.default_text for p in docs],
             "unit": [p.unit or "–" for p in docs], "type": [p.type for p in docs]}
    widths = {col: max(len(col), *map(len, texts)) for col, texts in fixed.items()}
    for col in fixed:  # never shortened: the description gives way
        rt.add_column(col, no_wrap=True, min_width=widths[col])
    rt.add_column("description", no_wrap=not full)
    room = max(20, console.width - sum(widths.values()) - 2 * len(widths) - 4)
    for p in docs:
        text = plain_text(p.description) if full else p.summary
        if not full and len(text) > room:
            text = text[: room - 1].rstrip() + "…"
        rt.add_row(escape(p.name), escape(p.default_text), escape(p.unit or "–"), escape(p.type),
                   escape(text) if text else "[red](undocumented)[/red]")
    console.print(rt)
    console.print(f"  set them in the component's params table, e.g. params = {{ {escape(docs[0].name)} = "
                  f"{escape(_example(docs[0]))} }}\n", highlight=False)


def _example(p) -> str:  # noqa: ANN001
    return p.default_text if not p.default_text.startswith("(") else "..."


def print_error(exc: FusionlabError, console: Console) -> None:
    where = f"[bold]{escape(exc.where)}[/bold]: " if exc.where else ""
    console.print(f"[red]error:[/red] {where}{escape(exc.message)}", highlight=False, soft_wrap=True)
    if exc.hint:
        console.print(f"  hint: {escape(exc.hint)}", highlight=False, soft_wrap=True)
