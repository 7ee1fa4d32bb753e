"""Tables of results for papers: one data model, rendered to Markdown, LaTeX and CSV.

A :class:`DataTable` holds numbers, not strings: rows (labelled by one or more
index columns) × columns, each column with a name, a unit, a *style* saying what
its cells hold and how many decimals to print, plus free-text notes. Styles and the
numbers of a cell:

* ``"value"`` — ``(x,)``, ``1.23``; CSV field ``name``;
* ``"mean_sd"`` — ``(mean, sd)``, ``1.23 ± 0.45``; ``name mean``, ``name sd``;
* ``"median_iqr"`` — ``(median, q1, q3)``, ``1.20 [1.00, 1.50]``; ``name median``,
  ``name q1``, ``name q3``;
* ``"mean_ci"`` — ``(mean, low, high)``, ``1.23 [1.00, 1.50]``; ``name mean``,
  ``name ci_low``, ``name ci_high``;
* ``"p"`` — ``(p,)``, ``0.032`` or ``<0.001``; ``name``;
* ``"count"`` — ``(n,)``, ``12``; ``name``.

A cell may be ``None`` (no value: rendered ``–``); a NaN main value renders
``n/a``; a NaN spread (the SD of one value, the CI of fewer than three) is left
out of the text. A column's header reads ``name (unit)``.

Renderers: :func:`to_markdown` (GitHub pipe table), :func:`to_latex` (booktabs
``\\toprule`` / ``\\midrule`` / ``\\bottomrule``; ``_ % & # $ { } ~ ^ \\ < > |``
escaped, ``±`` as ``$\\pm$``, ``°`` as ``$^\\circ$``, ``Δ`` as ``$\\Delta$``, ``–`` as ``--``) and
:func:`to_csv` (plain numbers at full precision, one field per number, for
re-analysis; title and notes are not part of the CSV). Builders:
:func:`results_table` (estimators × metrics from per-trial values) and
:func:`pairwise_table` (from :func:`fusionlab.analysis.stats.pairwise_wilcoxon`).
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputDataError, ParameterError
from .stats import (
    BootstrapMethod,
    PairwiseResult,
    bootstrap_mean_ci,
    summarize,
)

__all__ = [
    "Column",
    "DataTable",
    "Row",
    "csv_header",
    "format_cell",
    "latex_escape",
    "pairwise_table",
    "results_table",
    "to_csv",
    "to_latex",
    "to_markdown",
    "write_table",
]

Style = Literal["value", "mean_sd", "median_iqr", "mean_ci", "p", "count"]

#: Numbers per cell and their CSV field suffixes, per style.
STYLE_FIELDS: dict[str, tuple[str, ...]] = {
    "value": ("",),
    "mean_sd": ("mean", "sd"),
    "median_iqr": ("median", "q1", "q3"),
    "mean_ci": ("mean", "ci_low", "ci_high"),
    "p": ("",),
    "count": ("",),
}

MISSING = "–"  # en dash: no value in this cell
NOT_AVAILABLE = "n/a"  # a value that could not be computed (NaN)

Cell = tuple[float, ...] | None


@dataclass(frozen=True)
class Column:
    """One data column.

    Attributes
    ----------
    name:
        Heading, for example ``"rms_inclination"``.
    unit:
        Unit shown after the name, ``"deg"``; empty for none.
    style:
        What the cells hold (see the module docstring); default ``"value"``.
    decimals:
        Decimals printed for every number of the column (not for ``"p"``, printed
        with three decimals, or ``"count"``); default 2.
    """

    name: str
    unit: str = ""
    style: Style = "value"
    decimals: int = 2

    @property
    def heading(self) -> str:
        """``name (unit)``, or ``name`` without a unit."""
        return f"{self.name} ({self.unit})" if self.unit else self.name


@dataclass(frozen=True)
class Row:
    """One row: its index labels and one cell per column (``None`` for no value)."""

    labels: tuple[str, ...]
    cells: tuple[Cell, ...]


@dataclass(frozen=True)
class DataTable:
    """A table of numbers with units and notes (see the module docstring).

    Attributes
    ----------
    index:
        Headings of the label columns, for example ``("estimator",)``.
    columns:
        The data columns.
    rows:
        The rows; each has ``len(index)`` labels and ``len(columns)`` cells, each
        cell a tuple with as many numbers as its column's style needs, or ``None``.
    title:
        Caption; empty for none.
    notes:
        Lines printed below the table.

    Raises
    ------
    InputDataError
        On construction, when a row or a cell does not fit the columns.
    """

    index: tuple[str, ...]
    columns: tuple[Column, ...]
    rows: tuple[Row, ...]
    title: str = ""
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for c in self.columns:
            if c.style not in STYLE_FIELDS:
                raise InputDataError(
                    f"column {c.name!r} has unknown style {c.style!r}",
                    hint="styles: " + ", ".join(STYLE_FIELDS),
                )
        for i, r in enumerate(self.rows):
            if len(r.labels) != len(self.index):
                raise InputDataError(
                    f"row {i} has {len(r.labels)} labels for {len(self.index)} index columns"
                )
            if len(r.cells) != len(self.columns):
                raise InputDataError(
                    f"row {i} has {len(r.cells)} cells for {len(self.columns)} columns"
                )
            for c, cell in zip(self.columns, r.cells):
                need = len(STYLE_FIELDS[c.style])
                if cell is not None and len(cell) != need:
                    raise InputDataError(
                        f"row {i}, column {c.name!r}: a {c.style!r} cell holds {need} "
                        f"number{'s' * (need != 1)}, got {len(cell)}"
                    )


# -- cell text --------------------------------------------------------------------------


def _num(x: float, decimals: int) -> str:
    if math.isnan(x):
        return NOT_AVAILABLE
    return f"{x:.{decimals}f}"


def format_cell(column: Column, cell: Cell) -> str:
    """Plain-text (Unicode) rendering of one cell of ``column``."""
    if cell is None:
        return MISSING
    v = [float(x) for x in cell]
    d = column.decimals
    if column.style == "p":
        p = v[0]
        if math.isnan(p):
            return NOT_AVAILABLE
        return "<0.001" if p < 0.001 else f"{p:.3f}"
    if column.style == "count":
        return NOT_AVAILABLE if math.isnan(v[0]) else str(round(v[0]))
    main = _num(v[0], d)
    if math.isnan(v[0]) or column.style == "value":
        return main
    if column.style == "mean_sd":
        return main if math.isnan(v[1]) else f"{main} ± {_num(v[1], d)}"
    # median [q1, q3] and mean [low, high]
    if math.isnan(v[1]) or math.isnan(v[2]):
        return main
    return f"{main} [{_num(v[1], d)}, {_num(v[2], d)}]"


# -- Markdown ---------------------------------------------------------------------------


def _md(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def to_markdown(table: DataTable) -> str:
    """GitHub-flavoured Markdown: ``### title``, a pipe table, then the notes.

    Label columns are left-aligned, data columns right-aligned; ``|`` in any text is
    escaped. Each note is its own paragraph. The text ends with one newline.
    """
    heads = [*table.index, *(c.heading for c in table.columns)]
    align = [":---"] * len(table.index) + ["---:"] * len(table.columns)
    lines = []
    if table.title:
        lines += [f"### {_md(table.title)}", ""]
    lines.append("| " + " | ".join(_md(h) for h in heads) + " |")
    lines.append("|" + "|".join(align) + "|")
    for r in table.rows:
        cells = [*r.labels, *(format_cell(c, v) for c, v in zip(table.columns, r.cells))]
        lines.append("| " + " | ".join(_md(x) for x in cells) + " |")
    for note in table.notes:
        lines += ["", _md(note)]
    return "\n".join(lines) + "\n"


# -- LaTeX ------------------------------------------------------------------------------

_LATEX = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "<": r"\textless{}",
    ">": r"\textgreater{}",
    "|": r"\textbar{}",
    "±": r"$\pm$",
    "°": r"$^\circ$",
    "µ": r"$\mu$",
    "μ": r"$\mu$",
    "×": r"$\times$",
    "Δ": r"$\Delta$",
    "≤": r"$\leq$",
    "≥": r"$\geq$",
    "−": r"$-$",
    "–": "--",
    "—": "---",
    "\n": " ",
}


def latex_escape(text: str) -> str:
    """Escape text for LaTeX text mode (characters listed in the module docstring)."""
    return "".join(_LATEX.get(ch, ch) for ch in text)


def to_latex(table: DataTable, *, label: str | None = None, float_env: bool = True) -> str:
    """A booktabs table (needs ``\\usepackage{booktabs}``).

    Parameters
    ----------
    table:
        The table.
    label:
        ``\\label{…}`` inside the float (inserted verbatim, not escaped); none by
        default.
    float_env:
        ``True`` (default): a ``table`` float with ``\\centering`` and the title as
        ``\\caption``. ``False``: the ``tabular`` alone (title not shown).

    Notes
    -----
    The table's notes are rows below ``\\bottomrule`` spanning the table, in ``\\footnotesize``.
    The text ends with one newline.
    """
    ncol = len(table.index) + len(table.columns)
    spec = "l" * len(table.index) + "r" * len(table.columns)
    heads = [*table.index, *(c.heading for c in table.columns)]
    body = [rf"\begin{{tabular}}{{{spec}}}", r"\toprule",
            " & ".join(latex_escape(h) for h in heads) + r" \\", r"\midrule"]
    for r in table.rows:
        cells = [*r.labels, *(format_cell(c, v) for c, v in zip(table.columns, r.cells))]
        body.append(" & ".join(latex_escape(x) for x in cells) + r" \\")
    body.append(r"\bottomrule")
    for note in table.notes:
        body.append(rf"\multicolumn{{{ncol}}}{{l}}{{\footnotesize {latex_escape(note)}}} \\")
    body.append(r"\end{tabular}")
    if not float_env:
        return "\n".join(body) + "\n"
    head = [r"\begin{table}[htbp]", r"\centering"]
    if table.title:
        head.append(rf"\caption{{{latex_escape(table.title)}}}")
    if label:
        head.append(rf"\label{{{label}}}")
    return "\n".join([*head, *body, r"\end{table}"]) + "\n"


# -- CSV --------------------------------------------------------------------------------


def csv_header(table: DataTable) -> list[str]:
    """The CSV header: the index headings, then one field per number of each column."""
    out = list(table.index)
    for c in table.columns:
        out += [c.heading if not f else f"{c.heading} {f}" for f in STYLE_FIELDS[c.style]]
    return out


def _csv_number(x: float, style: str) -> str:
    x = float(x)
    if math.isnan(x):
        return ""
    if style == "count":
        return str(round(x))
    return repr(x)


def to_csv(table: DataTable) -> str:
    """Comma-separated values: :func:`csv_header`, then one line per row.

    Numbers are written at full precision (``repr`` of the float, so that
    ``float(field)`` gives the value back exactly); a missing cell or a NaN is an
    empty field; counts are integers. Lines end with ``\\n``; the title and notes
    are not written.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(csv_header(table))
    for r in table.rows:
        fields = list(r.labels)
        for c, cell in zip(table.columns, r.cells):
            k = len(STYLE_FIELDS[c.style])
            fields += [""] * k if cell is None else [_csv_number(x, c.style) for x in cell]
        w.writerow(fields)
    return buf.getvalue()


def write_table(
    table: DataTable, path: str | os.PathLike[str], *, label: str | None = None
) -> Path:
    """Write ``table`` in the format of the file suffix: ``.md``, ``.tex`` or ``.csv``.

    ``label`` is passed to :func:`to_latex`. Returns the path written (UTF-8).
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".md":
        text = to_markdown(table)
    elif suffix == ".tex":
        text = to_latex(table, label=label)
    elif suffix == ".csv":
        text = to_csv(table)
    else:
        raise ParameterError(
            f"cannot tell the table format from the suffix {p.suffix!r}", where=str(p),
            hint="use .md, .tex or .csv",
        )
    with open(p, "w", encoding="utf-8", newline="") as f:
        f.write(text)
    return p


# -- builders ---------------------------------------------------------------------------

_STATISTICS = ("mean_sd", "median_iqr", "mean_ci")


def results_table(
    values: Mapping[str, Mapping[str, ArrayLike]],
    *,
    statistic: Literal["mean_sd", "median_iqr", "mean_ci"] = "mean_sd",
    units: Mapping[str, str] | None = None,
    decimals: int | Mapping[str, int] = 2,
    title: str = "",
    row_header: str = "estimator",
    notes: Sequence[str] = (),
    confidence: float = 0.95,
    n_resamples: int = 9999,
    ci_method: BootstrapMethod = "BCa",
    rng: int | np.random.Generator = 0,
) -> DataTable:
    """Estimators × metrics, each cell a summary of the per-trial values.

    Parameters
    ----------
    values:
        Estimator → metric → (n,) values, one per trial (NaN = missing, left out and
        noted). Rows follow the estimators' order, columns the metrics' order of
        first appearance; an estimator without a metric gets an empty cell.
    statistic:
        ``"mean_sd"`` (default, mean ± sample SD), ``"median_iqr"`` (median [Q1,
        Q3]) or ``"mean_ci"`` (mean [bootstrap CI],
        :func:`fusionlab.analysis.stats.bootstrap_mean_ci` with ``confidence``,
        ``n_resamples``, ``ci_method`` and ``rng``; each cell seeded with ``rng``
        when it is an int).
    units:
        Metric → unit (for example ``{"rms_inclination": "deg"}``); none by default.
    decimals:
        Decimals for every metric, or metric → decimals (default 2).
    title, row_header, notes:
        Caption, heading of the estimator column, and notes placed after the one
        this function writes (what the cells are, over how many trials, and which
        values were missing).
    """
    if statistic not in _STATISTICS:
        raise ParameterError(
            f"statistic must be one of {', '.join(map(repr, _STATISTICS))}, got {statistic!r}"
        )
    units = units or {}
    metrics: list[str] = []
    for per_metric in values.values():
        metrics.extend(m for m in per_metric if m not in metrics)

    def dec(m: str) -> int:
        return decimals.get(m, 2) if isinstance(decimals, Mapping) else int(decimals)

    columns = tuple(Column(m, units.get(m, ""), statistic, dec(m)) for m in metrics)
    rows = []
    counts: set[int] = set()
    missing: list[str] = []
    for est, per_metric in values.items():
        cells: list[Cell] = []
        for m in metrics:
            if m not in per_metric:
                cells.append(None)
                continue
            s = summarize(per_metric[m])
            counts.add(s.n)
            if s.n_nan:
                missing.append(f"{est}, {m}: {s.n_nan} of {s.n + s.n_nan}")
            if statistic == "mean_sd":
                cells.append((s.mean, s.sd))
            elif statistic == "median_iqr":
                cells.append((s.median, s.q1, s.q3))
            else:
                ci = bootstrap_mean_ci(per_metric[m], confidence=confidence,
                                       n_resamples=n_resamples, method=ci_method, rng=rng)
                cells.append((s.mean, ci.low, ci.high))
        rows.append(Row((str(est),), tuple(cells)))

    if not counts:
        over = ""
    elif len(counts) == 1:
        n = counts.pop()
        over = f" over {n} trial{'s' * (n != 1)}"
    else:
        over = f" over {min(counts)} to {max(counts)} trials per cell"
    if statistic == "mean_sd":
        what = f"mean ± SD{over}"
    elif statistic == "median_iqr":
        what = f"median [Q1, Q3]{over}"
    else:
        what = (f"mean [{confidence * 100:g} % CI, {ci_method} bootstrap, {n_resamples} "
                f"resamples]{over}; no interval with fewer than 3 trials")
    auto = [what]
    if missing:
        auto.append("missing (NaN) values left out: " + "; ".join(missing))
    return DataTable((row_header,), columns, tuple(rows), title, (*auto, *notes))


_CORRECTION_NAMES = {
    "holm": "Holm–Bonferroni",
    "bh": "Benjamini–Hochberg",
    "bonferroni": "Bonferroni",
    "none": "no correction",
}


def pairwise_table(
    results: Sequence[PairwiseResult] | Mapping[str, Sequence[PairwiseResult]],
    *,
    title: str = "",
    unit: str = "",
    decimals: int = 2,
    notes: Sequence[str] = (),
) -> DataTable:
    """The paired tests of :func:`fusionlab.analysis.stats.pairwise_wilcoxon` as a table.

    Parameters
    ----------
    results:
        The comparisons of one metric, or metric → comparisons (one row block per
        metric, with a ``metric`` index column first).
    unit:
        Unit of the compared values, shown on the median-difference column.
    decimals:
        Decimals of the median difference and of the effect size.
    title, notes:
        Caption, and notes placed after the ones this function writes (the
        correction per metric family, and what the effect size means).

    Notes
    -----
    Columns: ``n`` (pairs), ``W`` (signed-rank statistic), ``p`` (raw, two-sided),
    ``p adj.``, ``r`` (matched-pairs rank-biserial correlation of a − b) and
    ``median Δ`` (median of a − b). Index: ``a`` and ``b``.
    """
    blocks: dict[str | None, Sequence[PairwiseResult]]
    if isinstance(results, Mapping):
        blocks = dict(results)
    else:
        blocks = {None: list(results)}
    by_metric = not (len(blocks) == 1 and None in blocks)
    index = ("metric", "a", "b") if by_metric else ("a", "b")
    columns = (
        Column("n", style="count"),
        Column("W", decimals=1),
        Column("p", style="p"),
        Column("p adj.", style="p"),
        Column("r", decimals=decimals),
        Column("median Δ", unit, decimals=decimals),
    )
    rows = []
    families = []
    for metric, res in blocks.items():
        corrections = sorted({r.correction for r in res})
        if corrections:
            name = " / ".join(_CORRECTION_NAMES.get(c, c) for c in corrections)
            m = sum(1 for r in res if not math.isnan(r.p_value))
            families.append(f"{metric}: {name} over {m}" if by_metric else f"{name} over {m}")
        for r in res:
            labels = (str(metric), r.a, r.b) if by_metric else (r.a, r.b)
            rows.append(Row(labels, (
                (float(r.n),), (r.statistic,), (r.p_value,), (r.p_adjusted,),
                (r.rank_biserial,), (r.median_difference,),
            )))
    auto = ["Wilcoxon signed-rank test of a − b across trials, two-sided"]
    if families:
        auto.append("p adj.: " + "; ".join(families) + " comparisons")
    auto.append("r: matched-pairs rank-biserial correlation of a − b (negative: a smaller)")
    return DataTable(index, columns, tuple(rows), title, (*auto, *notes))
