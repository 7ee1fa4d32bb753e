"""Table I style: a metric against a swept parameter (e.g. ΔD/D against noise level), with CIs."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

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
)
from .bars import _TARGET_NAMES, _UNIT_NAMES, Rows, _rows


def metric_against_parameter(
    rows: Rows | Any,
    metric: str,
    x: Mapping[str, float],
    *,
    x_key: str = "source",
    x_label: str = "parameter",
    targets: Sequence[str] | None = None,
    group_by: str = "estimator",
    groups: Sequence[str] | None = None,
    where: Mapping[str, Any] | None = None,
    quantity: str | None = None,
    legend_title: str | None = None,
    title: str | None = None,
) -> FigureData:
    """The mean of one metric at each value of a swept parameter, with its 95 % CI.

    One panel per target (e.g. elbow, wrist); in each, one line per group (an
    estimator) through the mean over the matching rows at each parameter value,
    with the 95 % BCa bootstrap CI of that mean as error bars (none with fewer than
    3 values; :func:`fusionlab.figures.mean_ci`). Drawn at a column's width in 7 pt
    type; the title states n. Rows whose ``x_key`` value is not in ``x`` are left out;
    several ``x_key`` values mapping to the same parameter value are pooled.

    Parameters
    ----------
    rows:
        Tidy rows (``target``, ``metric``, ``value``, ``unit``, the ``x_key`` and
        ``group_by`` keys), or a :class:`fusionlab.analysis.results.ScenarioResult`.
    metric:
        The metric drawn (e.g. ``"relative_displacement"``, unit ``%``).
    x:
        ``x_key`` value -> parameter value, e.g. source label -> noise level.
    x_key:
        Row key that tells the parameter value (default ``"source"``).
    x_label:
        Axis label of the parameter, with its unit.
    targets:
        Targets in panel order; default every target with rows, body order first.
    group_by:
        Row key whose values form the lines (default ``"estimator"``).
    groups:
        Values of ``group_by`` to draw, in order; default in order of appearance.
    where:
        key -> value a row must match.
    quantity:
        Name of the metric on the y axis (default the metric name).
    legend_title:
        Title of the legend (default ``group_by``).
    title:
        Replaces the generated title.

    Returns
    -------
    :class:`~fusionlab.figures.FigureData` named ``"metric_against_parameter"`` with
    ``x`` (K,) the sorted parameter values, ``groups`` (G,) str, ``targets`` (T,)
    str, ``unit`` (0-d str) and per target ``t``: ``t/mean``, ``t/ci_low``,
    ``t/ci_high`` (K, G) in ``unit`` — the points and error-bar ends drawn —,
    ``t/sd`` (K, G, ddof = 1, for reference) and ``t/n`` (K, G) int.
    """
    all_rows = _rows(rows)
    if not x:
        raise InputDataError("x is empty: give the parameter value of each condition")
    values_x = {str(k): float(v) for k, v in x.items()}
    sel = [r for r in all_rows if r["metric"] == metric and str(r.get(x_key)) in values_x]
    if where:
        sel = [r for r in sel if all(r.get(k) == v for k, v in where.items())]
    if not sel:
        raise InputDataError(f"no rows of metric {metric!r} for the {x_key} values "
                             + ", ".join(sorted(values_x)))
    if any(group_by not in r for r in sel):
        raise InputDataError(f"a row of metric {metric!r} has no key {group_by!r} to group by")
    units = {str(r["unit"]) for r in sel if "unit" in r}
    if len(units) > 1:
        raise InputDataError(f"metric {metric!r} comes in several units {sorted(units)}")
    unit = next(iter(units)) if units else ""
    if groups is None:
        groups = list(dict.fromkeys(str(r[group_by]) for r in sel))
    groups = [str(g) for g in groups]
    order = {t: i for i, t in enumerate(_TARGET_NAMES)}
    present = {str(r["target"]) for r in sel}
    if targets is None:
        panel_targets = sorted(present, key=lambda t: (order.get(t, len(order)), t))
    else:
        panel_targets = [t for t in targets if t in present]
        if not panel_targets:
            raise InputDataError(f"no rows of metric {metric!r} for targets {', '.join(targets)}")
    xs = np.array(sorted({values_x[str(r[x_key])] for r in sel}), dtype=float)

    pooled: dict[tuple[str, str, float], list[float]] = {}
    for r in sel:
        key = (str(r["target"]), str(r[group_by]), values_x[str(r[x_key])])
        pooled.setdefault(key, []).append(float(r["value"]))
    data: dict[str, Any] = {"x": xs, "groups": np.array(groups, dtype=str),
                            "targets": np.array(panel_targets, dtype=str),
                            "unit": np.array(unit, dtype=str)}
    for t in panel_targets:
        mean = np.full((xs.size, len(groups)), np.nan)
        sd = np.full((xs.size, len(groups)), np.nan)
        low = np.full((xs.size, len(groups)), np.nan)
        high = np.full((xs.size, len(groups)), np.nan)
        count = np.zeros((xs.size, len(groups)), dtype=int)
        for k, xv in enumerate(xs):
            for g_i, g in enumerate(groups):
                v = np.asarray(pooled.get((t, g, float(xv)), []), dtype=float)
                v = v[np.isfinite(v)]
                count[k, g_i] = v.size
                if v.size:
                    mean[k, g_i] = v.mean()
                    low[k, g_i], high[k, g_i] = mean_ci(v)
                if v.size > 1:
                    sd[k, g_i] = v.std(ddof=1)
        data[f"{t}/mean"], data[f"{t}/sd"], data[f"{t}/n"] = mean, sd, count
        data[f"{t}/ci_low"], data[f"{t}/ci_high"] = low, high

    name = quantity or metric
    shown_unit = _UNIT_NAMES.get(unit, unit)
    counts = np.concatenate([data[f"{t}/n"].ravel() for t in panel_targets])
    counts = counts[counts > 0]
    n_text = (f"n = {counts.min()}" if counts.min() == counts.max() else f"n = {counts.min()}–{counts.max()}"
              ) if counts.size else "n = 0"
    if title is None:
        title = f"{name} against {x_label}"
    title = f"{title}\nmean of {n_text} per point; error bars: 95 % bootstrap CI"
    legend_cols = legend_columns(groups, COLUMN_WIDTH - 0.1, PAPER_STYLE["legend.fontsize"], most=3)
    tick_pt, label_pt = PAPER_STYLE["xtick.labelsize"], PAPER_STYLE["axes.labelsize"]
    margins = Margins(left=0.75, right=0.12,
                      top=0.06 + text_height(PAPER_STYLE["figure.titlesize"], 1 + title.count("\n")) + 0.06
                      + text_height(label_pt) + 0.06,
                      bottom=text_height(tick_pt) + text_height(label_pt) + 0.15
                      + legend_height(PAPER_STYLE["legend.fontsize"], -(-len(groups) // legend_cols), title=True),
                      wspace=0.1)
    with paper_style():
        # the axes 1.25 in high, whatever the legend's length takes below them
        fig = new_figure(COLUMN_WIDTH, margins.top + margins.bottom + 1.25, margins, grid=(1, len(panel_targets)))
        axes = np.atleast_1d(fig.subplots(1, len(panel_targets), sharey=True, squeeze=False)[0])
        for ax, t in zip(axes, panel_targets):
            for g_i, g in enumerate(groups):
                m, lo, hi = data[f"{t}/mean"][:, g_i], data[f"{t}/ci_low"][:, g_i], data[f"{t}/ci_high"][:, g_i]
                ok = np.isfinite(lo) & np.isfinite(hi)
                # a BCa interval of near-identical values can miss the mean by round-off
                err = np.where(ok, np.maximum([m - lo, hi - m], 0.0), 0.0)
                ax.errorbar(xs, m, yerr=err, color=color_for(g_i), marker="o", capsize=1.5, elinewidth=0.6,
                            label=g)
            ax.set_xlabel(x_label)
            ax.set_title(_TARGET_NAMES.get(t, t), loc="left")
            ax.grid(True, alpha=0.3, lw=0.4)
        axes[0].set_ylabel(f"{name} ({shown_unit})" if shown_unit and shown_unit != "1" else name)
        handles, labels = axes[0].get_legend_handles_labels()
        legend_below(fig, handles, labels, ncols=legend_cols, frameon=False, title=legend_title or group_by)
        suptitle_top(fig, title)
    return FigureData("metric_against_parameter", fig, data)
