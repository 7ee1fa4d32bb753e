"""Figs. 6, 9–13 style: grouped bars of mean error with confidence-interval error bars, from tidy rows."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from ..analysis.metrics import METRICS
from ..errors import InputDataError
from . import (
    COLUMN_WIDTH,
    PAPER_STYLE,
    FigureData,
    Margins,
    color_for,
    legend_below,
    legend_columns,
    legend_height,
    mean_ci,
    new_figure,
    paper_style,
    suptitle_top,
    text_height,
    wrap_label,
)

_TARGET_NAMES = {"upper_arm": "upper arm", "forearm": "forearm", "elbow": "elbow",
                 "wrist": "wrist"}
_METRIC_NAMES = {
    "rms_angle_x": "angle x", "rms_angle_y": "angle y", "rms_angle_z": "angle z",
    "rms_inclination": "inclination", "rms_heading": "heading", "rms_total": "total",
    "drift_angle": "angle drift", "rms_position": "3D", "rms_position_x": "x",
    "rms_position_y": "y", "rms_position_z": "z", "drift_position": "drift",
    "correlation": "CC", "relative_displacement": "ΔD/D",
}
_UNIT_NAMES = {"deg": "°", "deg/s": "°/s", "1": "1"}

Rows = Iterable[Mapping[str, Any]]

#: Height of one panel's axes, inches.
PANEL_HEIGHT = 1.1


def _short(panel: str) -> str:
    """A panel title short enough for a y axis label at a column's width."""
    for long, short in (("RMS position error", "RMS error"), ("RMS ZYX angle error", "RMS error"),
                        ("RMS orientation error", "RMS error")):
        if panel.startswith(long):
            return short
    return {"correlation with truth": "correlation"}.get(panel, panel)


def _category_label(target: str, metric: str, room: float, points: float) -> str:
    """The x tick label of a (target, metric) category: the target's name over the
    metric's, the name broken into lines of at most ``room`` inches at ``points``."""
    name = wrap_label(_TARGET_NAMES.get(target, target.replace("_", " ")), room, points)
    return f"{name}\n{_METRIC_NAMES.get(metric, metric)}"


def _rows(rows: Any) -> list[Mapping[str, Any]]:
    if hasattr(rows, "rows") and callable(rows.rows):  # a ScenarioResult
        rows = rows.rows()
    out = list(rows)
    for i, r in enumerate(out):
        if not isinstance(r, Mapping):
            raise InputDataError(f"row {i} is a {type(r).__name__}, not a mapping")
        missing = [k for k in ("target", "metric", "value") if k not in r]
        if missing:
            raise InputDataError(f"row {i} has no {', '.join(missing)} (keys: {', '.join(r)})")
    return out


def error_bars(
    rows: Rows | Any,
    metric_groups: Mapping[str, Sequence[str]],
    *,
    targets: Sequence[str] | None = None,
    group_by: str = "estimator",
    groups: Sequence[str] | None = None,
    where: Mapping[str, Any] | None = None,
    title: str | None = None,
    width: float = COLUMN_WIDTH,
) -> FigureData:
    """Grouped bars: mean of each metric over the rows, its 95 % bootstrap CI as error bars.

    One panel per entry of ``metric_groups``; inside a panel one cluster of bars per
    (target, metric) — e.g. elbow x, y, z, then wrist x, y, z — and inside a cluster
    one bar per group (an estimator, or a condition such as a source label). The
    mean is taken over the matching rows with a finite value (the repetitions /
    trials); the error bar is the 95 % BCa bootstrap confidence interval of that
    mean (:func:`fusionlab.analysis.stats.bootstrap_mean_ci`, 9999 resamples, seed 0 — the
    interval of the ``summary_<source>_ci`` tables), which never crosses below zero
    for errors that cannot; with fewer than 3 values no error bar is drawn. The
    panels are stacked at a journal column's width (``width``, 3.5 in) in 7 pt type,
    and the title states n.

    Parameters
    ----------
    rows:
        Tidy rows (mappings with at least ``target``, ``metric``, ``value``, and the
        ``group_by`` key; ``unit`` is used when present), or a
        :class:`fusionlab.analysis.results.ScenarioResult` (its :meth:`rows`).
    metric_groups:
        panel title -> metric names drawn in it, e.g.
        ``{"RMS position error": ["rms_position_x", "rms_position_y",
        "rms_position_z"], "position drift": ["drift_position"]}``. The metrics of a
        panel must share one unit.
    targets:
        Targets (segments / joints) in cluster order; default: every target found
        for the panel's metrics, sorted upper arm, forearm, elbow, wrist, then others.
    group_by:
        Row key whose values form the bars of a cluster: ``"estimator"`` (default),
        ``"source"`` for conditions, or any other key.
    groups:
        Values of ``group_by`` to draw, in order; default: in order of appearance.
    where:
        key -> value that a row must match to be used (e.g. ``{"source":
        "elevation"}``).
    title:
        Replaces the first line of the generated title (the second says what the
        bars and error bars are, and n).
    width:
        Figure width, inches (default :data:`~fusionlab.figures.COLUMN_WIDTH`).

    Returns
    -------
    :class:`~fusionlab.figures.FigureData` named ``"error_bars"`` with ``groups``
    (G,) str and, per panel ``p`` (its title): ``p/targets`` (C,) str,
    ``p/metrics`` (C,) str, ``p/mean`` (C, G), ``p/ci_low`` and ``p/ci_high`` (C, G)
    — bar heights and error-bar ends —, ``p/sd`` (C, G, ddof = 1, for reference) and
    ``p/n`` (C, G) int value counts, in the panel's unit (``p/unit``, 0-d str).
    """
    all_rows = _rows(rows)
    if not metric_groups:
        raise InputDataError("metric_groups is empty: give panel title -> metric names")
    if where:
        all_rows = [r for r in all_rows if all(r.get(k) == v for k, v in where.items())]
    if not all_rows:
        raise InputDataError("no rows to plot" + (f" matching {dict(where)}" if where else ""))
    missing_key = [i for i, r in enumerate(all_rows) if group_by not in r]
    if missing_key:
        raise InputDataError(f"row {missing_key[0]} has no key {group_by!r} to group by")
    if groups is None:
        groups = list(dict.fromkeys(str(r[group_by]) for r in all_rows))
    groups = [str(g) for g in groups]

    values: dict[tuple[str, str, str], list[float]] = {}
    units: dict[str, set[str]] = {}
    for r in all_rows:
        key = (str(r[group_by]), str(r["target"]), str(r["metric"]))
        values.setdefault(key, []).append(float(r["value"]))
        if "unit" in r:
            units.setdefault(str(r["metric"]), set()).add(str(r["unit"]))

    order = {t: i for i, t in enumerate(("upper_arm", "forearm", "elbow", "wrist"))}
    data: dict[str, Any] = {"groups": np.array(groups, dtype=str)}
    panels = []
    for panel, metric_names in metric_groups.items():
        metric_names = list(metric_names)
        if not metric_names:
            raise InputDataError(f"metric group {panel!r} names no metric")
        present = {t for (g, t, m) in values if m in metric_names and g in groups}
        if targets is None:
            panel_targets = sorted(present, key=lambda t: (order.get(t, len(order)), t))
        else:
            panel_targets = [t for t in targets if t in present]
        if not panel_targets:
            raise InputDataError(
                f"metric group {panel!r}: no rows for metrics {', '.join(metric_names)}"
                + (f" of targets {', '.join(targets)}" if targets is not None else "")
            )
        panel_units = set().union(*(units.get(m, set()) for m in metric_names))
        if not panel_units:
            panel_units = {METRICS[m].unit for m in metric_names if m in METRICS}
        if len(panel_units) > 1:
            raise InputDataError(
                f"metric group {panel!r} mixes units {sorted(panel_units)}; put metrics "
                "of different units in separate groups"
            )
        unit = next(iter(panel_units)) if panel_units else ""
        cats = [(t, m) for t in panel_targets for m in metric_names
                if any((g, t, m) in values for g in groups)]
        mean = np.full((len(cats), len(groups)), np.nan)
        sd = np.full((len(cats), len(groups)), np.nan)
        low = np.full((len(cats), len(groups)), np.nan)
        high = np.full((len(cats), len(groups)), np.nan)
        count = np.zeros((len(cats), len(groups)), dtype=int)
        for c, (t, m) in enumerate(cats):
            for g_i, g in enumerate(groups):
                v = np.asarray(values.get((g, t, m), []), dtype=float)
                v = v[np.isfinite(v)]
                count[c, g_i] = v.size
                if v.size:
                    mean[c, g_i] = v.mean()
                    low[c, g_i], high[c, g_i] = mean_ci(v)
                if v.size > 1:
                    sd[c, g_i] = v.std(ddof=1)
        data[f"{panel}/targets"] = np.array([t for t, _ in cats], dtype=str)
        data[f"{panel}/metrics"] = np.array([m for _, m in cats], dtype=str)
        data[f"{panel}/mean"] = mean
        data[f"{panel}/sd"] = sd
        data[f"{panel}/ci_low"] = low
        data[f"{panel}/ci_high"] = high
        data[f"{panel}/n"] = count
        data[f"{panel}/unit"] = np.array(unit, dtype=str)
        panels.append((panel, cats, mean, low, high, unit))

    counts = np.concatenate([np.asarray(data[f"{p}/n"]).ravel() for p, *_ in panels])
    counts = counts[counts > 0]
    n_text = (f"n = {counts.min()}" if counts.min() == counts.max() else f"n = {counts.min()}–{counts.max()}"
              ) if counts.size else "n = 0"
    # one panel per row at a column's width, so that the figure prints legibly at 100 %
    if title is None:
        scope = (" — " + ", ".join(f"{k} {v}" for k, v in where.items())) if where else ""
        title = f"Mean per {group_by}{scope}"
    title = f"{title}\nmean of {n_text}; error bars: 95 % bootstrap CI"
    legend_cols = legend_columns(groups, width - 0.1, PAPER_STYLE["legend.fontsize"], most=3)
    tick_pt, label_pt = PAPER_STYLE["xtick.labelsize"], PAPER_STYLE["axes.labelsize"]
    # above each panel its title, below it the category names (two lines, or more where a
    # target's name is wrapped to fit its share of the width)
    tick_labels = {}
    for panel, cats, *_ in panels:
        room = 0.8 * (width - 0.85) / max(len(cats), 1)
        tick_labels[panel] = [_category_label(t, m, room, tick_pt) for t, m in cats]
    lines = max(label.count("\n") + 1 for names in tick_labels.values() for label in names)
    above, below = text_height(label_pt) + 0.06, text_height(tick_pt, lines) + 0.18
    # y tick labels up to seven characters ("0.0025", "−0.015")
    margins = Margins(left=0.75, right=0.1,
                      top=0.06 + text_height(PAPER_STYLE["figure.titlesize"], 1 + title.count("\n")) + 0.06 + above,
                      bottom=below + legend_height(PAPER_STYLE["legend.fontsize"], -(-len(groups) // legend_cols),
                                                   title=True),
                      hspace=below + above)
    with paper_style():
        # each panel's axes 1.1 in high, whatever the legend's length takes below them
        height = margins.top + margins.bottom + len(panels) * PANEL_HEIGHT + (len(panels) - 1) * margins.hspace
        fig = new_figure(width, height, margins, grid=(len(panels), 1))
        axes = np.atleast_1d(fig.subplots(len(panels), 1, squeeze=False)[:, 0])
        bar_w = 0.8 / len(groups)
        for ax, (panel, cats, mean, low, high, unit) in zip(axes, panels):
            x = np.arange(len(cats), dtype=float)
            for g_i, g in enumerate(groups):
                offs = x - 0.4 + bar_w * (g_i + 0.5)
                ok = np.isfinite(low[:, g_i]) & np.isfinite(high[:, g_i])
                # a BCa interval of near-identical values can miss the mean by round-off
                err = np.where(ok, np.maximum([mean[:, g_i] - low[:, g_i], high[:, g_i] - mean[:, g_i]], 0.0), 0.0)
                ax.bar(offs, mean[:, g_i], bar_w, yerr=err, capsize=1.5, color=color_for(g_i),
                       label=g, error_kw={"elinewidth": 0.6, "ecolor": "0.15", "capthick": 0.6})
            ax.set_xticks(x, tick_labels[panel])
            ax.axhline(0.0, color="0.3", lw=0.6)
            shown = _UNIT_NAMES.get(unit, unit)
            ax.set_ylabel(f"{_short(panel)} ({shown})" if unit and unit != "1" else _short(panel))
            ax.set_title(panel, loc="left")
            ax.grid(True, axis="y", alpha=0.3, lw=0.4)
            ax.margins(x=0.01)
        handles, labels = axes[0].get_legend_handles_labels()
        legend_below(fig, handles, labels, ncols=legend_cols, frameon=False, title=group_by)
        suptitle_top(fig, title)
    return FigureData("error_bars", fig, data)
