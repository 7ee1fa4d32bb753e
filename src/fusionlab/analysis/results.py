"""Collect run outcomes into tidy results, summary tables and files.

The core builds plain data: tidy rows (one per estimator × trial × target ×
metric), summary tables (mean ± SD over repetitions, one column per estimator) and
paired tests. Rendering to a terminal lives in :mod:`fusionlab.cli`; Markdown, CSV
and JSON writers live here.

Paired tests follow ``Scenario.paired``: ``"estimators"`` tests every estimator
against the baseline estimator within each source; ``"sources"`` tests every source
(condition: a speed, a noise level, a placement) against the baseline source for
each estimator, with a Friedman test across all sources when there are three or
more, and shows per-estimator "conditions" tables (sources in columns, the way the
paper's Tables II and III read). A scenario whose results contain
``relative_displacement`` also gets the paper's Table I (:meth:`ScenarioResult.table1`).
"""

from __future__ import annotations

import csv
import json
import math
import platform
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from ..errors import FusionlabError, MissingDependencyError
from ..registry import Registry, get_registry
from ..runner import Plan, RunOutcome
from ..scenario.model import ComponentSpec, Scenario, SweepSpec
from .metrics import METRICS
from .stats import (
    friedman_smallest_p,
    friedman_test,
    holm_smallest_p,
    pairwise_wilcoxon,
    summarize,
    wilcoxon_pairs_needed,
    wilcoxon_smallest_p,
)

#: Rows of the printed table, in order (the paper's Table IV, then positions).
TABLE_ROWS: tuple[tuple[str, str], ...] = (
    ("trunk", "rms_inclination"),
    ("upper_arm", "rms_angle_x"), ("upper_arm", "rms_angle_y"), ("upper_arm", "rms_angle_z"),
    ("upper_arm", "rms_inclination"),
    ("forearm", "rms_angle_x"), ("forearm", "rms_angle_y"), ("forearm", "rms_angle_z"),
    ("forearm", "rms_inclination"),
    ("elbow", "rms_position"), ("elbow", "drift_position"),
    ("wrist", "rms_position"), ("wrist", "drift_position"),
    ("elbow_in_trunk", "rms_position"), ("elbow_in_trunk", "drift_position"),
    ("wrist_in_trunk", "rms_position"), ("wrist_in_trunk", "drift_position"),
    ("reference", "clock_offset"), ("reference", "sync_correlation"),
)
#: Targets in body order (proximal first), for tables whose rows the scenario chooses.
BODY_ORDER: tuple[str, ...] = ("trunk", "upper_arm", "forearm", "elbow", "wrist", "elbow_in_trunk",
                               "wrist_in_trunk", "reference")
#: Rows for orientation-only scenarios (no body model), per sensor target.
ORIENTATION_METRICS: tuple[str, ...] = ("rms_inclination", "rms_heading", "rms_total")

_DECIMALS = {"deg": 2, "deg/s": 3, "m": 3, "m/s": 4, "1": 3, "%": 2, "p": 3, "ms": 1, "mm": 2, "s": 1}
#: Decimals of the Table I cells (ΔD/D, %).
_TABLE1_DECIMALS = 3
_TOOL_DISTRIBUTIONS = ("numpy", "scipy", "numba", "filterpy", "ahrs", "pluggy", "h5py", "ezc3d")
#: The columns of :meth:`ScenarioResult.rows` that every row has.
_FIXED_COLUMNS = ("source", "estimator", "trial", "repetition", "seed", "target", "metric", "value", "unit")
#: Level of the paired tests' stars, and of "too few to test".
SIGNIFICANCE = 0.05


@dataclass(frozen=True)
class Table:
    """A summary table as plain data.

    ``rows`` are ``(target, metric, unit, cells)`` with one cell string per column;
    ``row_headers`` names those first three fields in a Markdown header.
    """

    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, str, str, tuple[str, ...]], ...]
    notes: tuple[str, ...] = ()
    row_headers: tuple[str, str, str] = ("target", "metric", "unit")


#: Columns of :meth:`ScenarioResult.table1`.
TABLE1_COLUMNS: tuple[str, ...] = ("type B mean", "type B SD", "type A SD", "n")
TABLE1_NOTE = (
    "per trial r: m_r = mean over the scored samples of ΔD/D, s_r = its SD over those samples; "
    "type B mean = mean over trials of m_r, type B SD = mean over trials of s_r (both against "
    "ground truth); type A SD = SD over trials (ddof=1) of m_r (spread of the repetitions); "
    "n = trials"
)


@dataclass
class ScenarioResult:
    """Everything a scenario run produced."""

    scenario: Scenario
    plan: Plan
    outcomes: list[RunOutcome] = field(default_factory=list)
    #: source label (or :data:`fusionlab.analysis.tuning.POOLED`) ->
    #: :class:`fusionlab.analysis.tuning.TuningResult`,
    #: when the scenario tunes
    tuning: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # run_scenario() is a generator: kept as given, a second look would find it empty
        self.outcomes = list(self.outcomes)

    # -- in Python and notebooks (fusionlab.compare) -------------------------------------

    def failed_everywhere(self) -> list[str]:
        """Labels of the estimators that ran and failed in every run."""
        return [e.label for e in self.scenario.estimators
                if any(o.estimator == e.label for o in self.outcomes)
                and all(not o.ok for o in self.outcomes if o.estimator == e.label)]

    def to_pandas(self) -> Any:
        """The tidy rows (:meth:`rows`) as a :class:`pandas.DataFrame`, one column per
        field (the swept parameters included), in the order of ``results.csv``.

        Raises
        ------
        MissingDependencyError
            pandas is not installed (``pip install "fusionlab[pandas]"``).
        FusionlabError
            The result holds no run at all (nothing was run into it).
        """
        try:
            import pandas as pd
        except ImportError:
            raise MissingDependencyError("to_pandas() needs pandas, which is not installed",
                                         hint='pip install "fusionlab[pandas]"') from None
        if not self.outcomes:
            raise FusionlabError(
                f"this result of {self.scenario.name!r} holds no runs (0 of {self.plan.total})",
                hint="ScenarioResult(scenario, plan) starts empty; fusionlab.compare(scenario) runs it")
        columns = [*_FIXED_COLUMNS[:5], *(c for c, _ in self.sweep_columns()), *_FIXED_COLUMNS[5:]]
        return pd.DataFrame(self.rows(), columns=columns)

    def __repr__(self) -> str:
        sc = self.scenario
        failed = len(self.failures())
        runs = f"{len(self.outcomes)} runs" if len(self.outcomes) == self.plan.total else (
            f"{len(self.outcomes)} of {self.plan.total} runs")
        return (f"<ScenarioResult {sc.name!r}: {len(sc.sources)} source(s) × {len(sc.estimators)} estimator(s), "
                f"{sc.repetitions} repetition(s), {runs}, {failed} failed>")

    def _repr_html_(self) -> str:
        """The summary tables as HTML, for Jupyter."""
        from html import escape

        parts = [f"<p><b>{escape(repr(self))}</b></p>"]
        if not self.outcomes:
            return parts[0]
        for t in self.tables():
            head = "".join(f"<th>{escape(h)}</th>" for h in (*t.row_headers, *t.columns))
            body = "".join("<tr>" + "".join(f"<td>{escape(str(c))}</td>" for c in (target, metric, unit))
                           + "".join(f'<td style="text-align:right">{escape(c)}</td>' for c in cells) + "</tr>"
                           for target, metric, unit, cells in t.rows)
            notes = "".join(f"<br><small>{escape(n)}</small>" for n in t.notes)
            parts.append(f"<p><b>{escape(t.title)}</b></p><table><thead><tr>{head}</tr></thead>"
                         f"<tbody>{body}</tbody></table>{notes}")
        return "\n".join(parts)

    # -- tidy data ----------------------------------------------------------------

    def rows(self) -> list[dict[str, Any]]:
        """Tidy (long) rows: source, estimator, trial, repetition, seed, one key per swept
        parameter (:meth:`sweep_columns`: its value in this run, ``None`` where the run's
        components were not swept), target, metric, value, unit."""
        swept = self._swept_per_run()
        out = []
        for o in self.outcomes:
            sweep = swept(o.source, o.estimator)
            for m in o.metrics:
                out.append({
                    "source": o.source, "estimator": o.estimator, "trial": o.trial,
                    "repetition": o.repetition, "seed": o.seed, **sweep, "target": m.target,
                    "metric": m.metric, "value": m.value, "unit": m.unit,
                })
        return out

    # -- sweeps: one column per swept parameter -------------------------------------

    def sweep_columns(self) -> list[tuple[str, SweepSpec]]:
        """(column, sweep) for every ``[[sweeps]]`` entry (:func:`sweep_columns`)."""
        return sweep_columns(self.scenario)

    def _swept_per_run(self):  # noqa: ANN202
        """(source label, estimator label) -> {column: the swept value of that run, or None}."""
        columns = self.sweep_columns()
        sources = {s.label: s for s in self.scenario.sources}
        estimators = {e.label: e for e in self.scenario.estimators}

        def value(sweep: SweepSpec, src: ComponentSpec | None, est: ComponentSpec | None) -> Any:
            if sweep.target == "body_model":
                spec = est.body_model if est is not None else None
            else:
                group, _, label = sweep.target.partition(".")
                spec = src if group == "sources" else est
                if spec is not None and spec.base_label != label:
                    return None
            return None if spec is None else spec.swept.get(sweep.param)

        def swept(source: str, estimator: str) -> dict[str, Any]:
            src, est = sources.get(source), estimators.get(estimator)
            return {name: value(sweep, src, est) for name, sweep in columns}

        return swept

    def failures(self) -> list[RunOutcome]:
        return [o for o in self.outcomes if not o.ok]

    def backends(self, estimator: str) -> dict[str, int]:
        """How many of ``estimator``'s finished runs each implementation computed:
        ``{"kernel": n}``, ``{"reference": n}`` (or both); ``"unspecified"`` counts the
        runs of an estimator that does not say (``RunOutcome.backend`` is None)."""
        counts: dict[str, int] = {}
        for o in self.outcomes:
            if o.estimator == estimator and o.ok:
                key = o.backend or "unspecified"
                counts[key] = counts.get(key, 0) + 1
        return dict(sorted(counts.items()))

    def _values(self) -> dict[tuple[str, str, str, str], dict[int, float]]:
        """(source, estimator, target, metric) -> repetition -> value."""
        values: dict[tuple[str, str, str, str], dict[int, float]] = defaultdict(dict)
        for o in self.outcomes:
            for m in o.metrics:
                values[(o.source, o.estimator, m.target, m.metric)][o.repetition] = m.value
        return values

    def _units(self) -> dict[str, str]:
        units = {name: info.unit for name, info in METRICS.items()}
        for o in self.outcomes:
            for m in o.metrics:
                units[m.metric] = m.unit
        return units

    def _row_keys(self, source: str) -> list[tuple[str, str]]:
        present = {(m.target, m.metric) for o in self.outcomes if o.source == source for m in o.metrics}
        if self.scenario.metrics:
            # the chosen metrics, grouped by target in body order, metrics in the
            # order the scenario lists them
            wanted = list(self.scenario.metrics)
            body = BODY_ORDER
            chosen = [k for k in present if k[1] in wanted]
            return sorted(chosen, key=lambda k: (body.index(k[0]) if k[0] in body else len(body), k[0],
                                                 wanted.index(k[1])))
        keys = [k for k in TABLE_ROWS if k in present]
        if not keys:  # orientation-only scenario
            targets = sorted({t for t, _ in present})
            keys = [(t, m) for t in targets for m in ORIENTATION_METRICS if (t, m) in present]
        return keys

    # -- summaries ----------------------------------------------------------------

    def tables(self) -> list[Table]:
        """The printed tables, in order.

        With ``paired = "estimators"`` (the default): one summary table per source
        (columns: estimators), then its paired-test table. A source whose trials
        carry groups (BROAD) in an orientation-only scenario gets a table of group
        means instead: rows are metric × group, each cell the mean over the trials of
        that group (the benchmark's aggregation rule).

        With ``paired = "sources"``: per estimator, a conditions table (columns:
        sources) and the paired tests of every source against the baseline source
        (:meth:`source_tests`).

        Then, when ``[metrics] include`` names ``relative_displacement``, Table I per source
        (:meth:`table1`).
        """
        out = []
        by_sources = self.scenario.paired == "sources"
        for src in (s.label for s in self.scenario.sources):
            runs = [o for o in self.outcomes if o.source == src]
            if self.scenario.body_model is None and any(o.groups for o in runs):
                out.append(self._group_table(src, runs))
                if not by_sources:
                    out.extend(self._tables_for(src, paired_only=True))
            elif not by_sources:
                out.extend(self._tables_for(src))
            if src in self.tuning:
                out.append(tuning_table(src, self.tuning[src]))
        sources = {s.label for s in self.scenario.sources}
        out += [tuning_table(key, t) for key, t in self.tuning.items() if key not in sources]
        if by_sources:
            for est in (e.label for e in self.scenario.estimators):
                out.append(self.conditions_table(est))
                paired = self._source_tests_table(est)
                if paired is not None:
                    out.append(paired)
        out.extend(self.table1())
        return out

    def _group_table(self, src: str, runs: list[RunOutcome]) -> Table:
        labels = tuple(e.label for e in self.scenario.estimators)
        groups: list[str] = []
        for o in sorted(runs, key=lambda o: o.repetition):
            groups += [g for g in o.groups if g not in groups]
        metrics = [m for m in ORIENTATION_METRICS
                   if any(v.metric == m for o in runs for v in o.metrics)]
        if self.scenario.metrics:
            metrics = [m for m in metrics if m in self.scenario.metrics]
        # per trial: mean over the sensors of the trial (BROAD has one)
        per_trial: dict[tuple[str, str, str], list[float]] = defaultdict(list)
        for o in runs:
            for v in o.metrics:
                per_trial[(o.estimator, o.trial, v.metric)].append(v.value)
        trial_groups = {o.trial: o.groups for o in runs}
        rows = []
        for metric in metrics:
            for g in groups:
                trials = [t for t, gs in trial_groups.items() if g in gs]
                cells = []
                for est in labels:
                    vals = [sum(per_trial[(est, t, metric)]) / len(per_trial[(est, t, metric)])
                            for t in trials if per_trial.get((est, t, metric))]
                    vals = [v for v in vals if not math.isnan(v)]  # no valid reference
                    if not vals:
                        cells.append("failed")
                        continue
                    mean = sum(vals) / len(vals)
                    flagged = sum(1 for o in runs if o.estimator == est and o.trial in trials and o.flags)
                    cells.append(f"{mean:.2f}" + ("" if len(vals) == len(trials) else f" (n={len(vals)})")
                                 + (f" {FLAG}{flagged}" if flagged else ""))
                rows.append((metric, f"{g} ({len(trials)})", "deg", tuple(cells)))
        notes = [f"{est}: failed in {n} of {sum(o.estimator == est for o in runs)} trials: "
                 + "; ".join(sorted({o.error or '' for o in runs if o.estimator == est and not o.ok})[:3])
                 for est in labels
                 if (n := sum(1 for o in runs if o.estimator == est and not o.ok))]
        notes.append("group (number of trials); each cell: mean over the group's trials of the "
                     "per-trial RMS error over the movement phases")
        notes += _flag_notes(runs, labels)
        notes += self._alignment_notes()
        title = f"{self.scenario.name} — {src}: orientation RMS errors per trial group"
        return Table(title, labels, tuple(rows), tuple(notes))

    def _alignment_notes(self) -> list[str]:
        mode = self.scenario.reference_alignment
        notes = []
        if mode != "none":
            notes.append(f"reference aligned to each estimate first ({mode}, least squares per trial); the "
                         "fitted rotations and residuals are the alignment_* metrics in results.csv")
        return notes + self._calibration_notes()

    def _calibration_notes(self) -> list[str]:
        """What the body model's mounts were fitted on, and how positions were scored."""
        windows = [m.value for o in self.outcomes for m in o.metrics
                   if m.target == "reference" and m.metric == "calibration_window"]
        notes = []
        if windows and self.scenario.segment_calibration == "reference-trial":
            notes.append("OPTIMISTIC: each sensor's mount and world heading were fitted to the reference over "
                         "the whole trial (segment_calibration = 'reference-trial'): the fit saw the reference "
                         "at every scored sample")
        elif windows:
            span = (f"{min(windows):.1f}" if f"{min(windows):.1f}" == f"{max(windows):.1f}"
                    else f"{min(windows):.1f}–{max(windows):.1f}")
            notes.append("each sensor's mount and world heading were fitted to the reference on the trial's "
                         f"calibration window only (the first {span} s) and held; errors are scored after it")
        if any(m.target == "reference" and m.metric == "clock_offset" for o in self.outcomes for m in o.metrics):
            notes.append("optical reference: elbow and wrist relative to the shoulder joint centre, in the lab "
                         "frame (elbow, wrist) and in the trunk's frame (… in trunk); clocks aligned by the "
                         "|ω| cross-correlation (reference clock_offset)")
        return notes

    def _tables_for(self, src: str, *, paired_only: bool = False) -> list[Table]:
        values = self._values()
        units = self._units()
        labels = tuple(e.label for e in self.scenario.estimators)
        out = []
        keys = self._row_keys(src)
        runs = [o for o in self.outcomes if o.source == src]
        unscored = _unscored_trials(runs, {m for _, m in keys})
        n = len({o.repetition for o in runs}) - len(unscored)
        notes = []
        if unscored:
            notes.append(f"warning: {len(unscored)} trial(s) without a valid reference sample, "
                         f"left out of every mean: {', '.join(unscored)}")
        rows = []
        for target, metric in keys:
            cells = []
            for est in labels:
                v = list(values.get((src, est, target, metric), {}).values())
                cell = _cell(v, units.get(metric, ""), n)
                flagged = sum(1 for o in runs if o.estimator == est and _flags_target(o, target))
                cells.append(cell + (f" {FLAG}{flagged}" if flagged else ""))
            rows.append((target, metric, units.get(metric, ""), tuple(cells)))
        for est in labels:
            failed = [o for o in runs if o.estimator == est and not o.ok]
            if failed:
                reasons = sorted({o.error or "" for o in failed})
                notes.append(f"{est}: failed in {len(failed)} of "
                             f"{sum(o.estimator == est for o in runs)} runs: " + "; ".join(reasons[:3]))
        notes += _flag_notes(runs, labels)
        notes += self._alignment_notes()
        if any("(n=" in c for row in rows for c in row[3]):
            notes.append("(n=k): a mean over the k trials with a value")
        title = f"{self.scenario.name} — {src}: RMS errors and drift, mean ± SD over {n} trial{'s' * (n != 1)}"
        if not paired_only:
            out.append(Table(title, labels, tuple(rows), tuple(notes)))
        tests = self.paired_tests(src)
        if tests:
            others = tuple(e for e in labels if e != self.scenario.baseline)
            n_common = max(t["n"] for t in tests)
            cells_by_key: dict[tuple[str, str], list[str]] = {}
            for t in tests:
                cells_by_key.setdefault((t["target"], t["metric"]), ["–"] * len(others))
                cells_by_key[(t["target"], t["metric"])][others.index(t["estimator"])] = _p_cell(
                    t, "p_holm", n_common)
            prow = tuple((tg, mt, "p", tuple(cells_by_key[(tg, mt)])) for tg, mt in keys
                         if (tg, mt) in cells_by_key)
            out.append(Table(
                f"{src}: paired Wilcoxon signed-rank test against {self.scenario.baseline} "
                f"(two-sided p, Holm-adjusted per row; {_pairs_text(tests)})",
                others, prow, (f"* adjusted p < {SIGNIFICANCE:g}; raw p, rank-biserial effect sizes and median "
                               "differences are in results.json and paired_<source>.csv",
                               *_too_few_notes(tests, len(others)))))
        return out

    def paired_tests(self, source: str) -> list[dict[str, Any]]:
        """Wilcoxon signed-rank tests of every estimator against the baseline, per metric.

        Pairs are matched by repetition (trial); p-values are Holm–Bonferroni adjusted
        within each (target, metric) row, over the comparisons against the baseline.
        """
        values = self._values()
        base = self.scenario.baseline
        labels = [e.label for e in self.scenario.estimators]
        out = []
        for target, metric in self._row_keys(source):
            if not _compared(metric):
                continue
            table = {est: {str(r): v for r, v in values.get((source, est, target, metric), {}).items()}
                     for est in labels}
            out += [{"kind": "estimators", "source": source, "target": target, "metric": metric,
                     "baseline": base, "estimator": name, **test}
                    for name, test in _against_baseline(table, base)]
        return out

    # -- conditions: sources compared for each estimator ------------------------------

    def _all_row_keys(self) -> list[tuple[str, str]]:
        """The (target, metric) rows of every source, in first-seen order."""
        keys: list[tuple[str, str]] = []
        for src in (s.label for s in self.scenario.sources):
            keys += [k for k in self._row_keys(src) if k not in keys]
        return keys

    def source_tests(self, estimator: str) -> list[dict[str, Any]]:
        """Tests between sources (conditions) for one estimator, per (target, metric) row.

        ``kind = "sources"`` entries: a two-sided Wilcoxon signed-rank test of every
        source against ``scenario.baseline_source``, pairs matched by repetition (the
        sources of a scenario share their seeds repetition by repetition), p-values
        Holm–Bonferroni adjusted within the row (over that estimator's comparisons
        against the baseline source for that target and metric). ``kind =
        "friedman"`` entries (three or more sources): a Friedman test across all
        sources on the repetitions every source has
        (:func:`fusionlab.analysis.stats.friedman_test`).
        """
        values = self._values()
        base = self.scenario.baseline_source
        sources = [s.label for s in self.scenario.sources]
        out: list[dict[str, Any]] = []
        for target, metric in self._all_row_keys():
            if not _compared(metric):
                continue
            table = {src: {str(r): v for r, v in values.get((src, estimator, target, metric), {}).items()}
                     for src in sources}
            if len(table[base]) < 2:
                continue
            out += [{"kind": "sources", "estimator": estimator, "target": target, "metric": metric,
                     "baseline": base, "source": name, **test}
                    for name, test in _against_baseline(table, base)]
            if len(sources) >= 3:
                fr = friedman_test(table)
                if fr.n >= 2:
                    out.append({"kind": "friedman", "estimator": estimator, "target": target, "metric": metric,
                                "sources": list(fr.conditions), "n": fr.n, "k": fr.k,
                                "statistic": _num(fr.statistic), "p_value": _num(fr.p_value),
                                "p_floor": friedman_smallest_p(fr.n, fr.k)})
        return out

    def conditions_table(self, estimator: str) -> Table:
        """One estimator's mean ± SD over repetitions, one column per source (condition)."""
        values = self._values()
        units = self._units()
        sources = tuple(s.label for s in self.scenario.sources)
        n_total = {src: len({o.repetition for o in self.outcomes if o.source == src}) for src in sources}
        rows = []
        for target, metric in self._all_row_keys():
            cells = tuple(_cell(list(values.get((src, estimator, target, metric), {}).values()),
                                units.get(metric, ""), n_total[src]) for src in sources)
            rows.append((target, metric, units.get(metric, ""), cells))
        notes = []
        for src in sources:
            runs = [o for o in self.outcomes if o.source == src and o.estimator == estimator]
            failed = [o for o in runs if not o.ok]
            if failed:
                reasons = sorted({o.error or "" for o in failed})
                notes.append(f"{src}: failed in {len(failed)} of {len(runs)} runs: " + "; ".join(reasons[:3]))
        n = max(n_total.values(), default=0)
        title = (f"{self.scenario.name} — {estimator}: mean ± SD over {n} trial{'s' * (n != 1)}, "
                 "one column per source")
        return Table(title, sources, tuple(rows), tuple(notes))

    def _source_tests_table(self, estimator: str) -> Table | None:
        tests = self.source_tests(estimator)
        if not tests:
            return None
        base = self.scenario.baseline_source
        others = [s.label for s in self.scenario.sources if s.label != base]
        friedman = len(self.scenario.sources) >= 3
        columns = tuple(others) + (("Friedman",) if friedman else ())
        pairs = [t for t in tests if t["kind"] == "sources"]
        n_common = max(t["n"] for t in tests)
        cells_by_key: dict[tuple[str, str], list[str]] = {}
        for t in tests:
            cells = cells_by_key.setdefault((t["target"], t["metric"]), ["–"] * len(columns))
            i = len(others) if t["kind"] == "friedman" else others.index(t["source"])
            cells[i] = _p_cell(t, "p_value" if t["kind"] == "friedman" else "p_holm", n_common)
        rows = tuple((tg, mt, "p", tuple(cells_by_key[(tg, mt)])) for tg, mt in self._all_row_keys()
                     if (tg, mt) in cells_by_key)
        notes = [f"* p < {SIGNIFICANCE:g}; pairs matched by repetition (the sources share seeds); raw p, "
                 "rank-biserial effect sizes and median differences are in results.json and "
                 f"paired_{_file_stem(estimator)}.csv"]
        if friedman:
            notes.append("Friedman: test across all sources on the repetitions every source has (raw p, "
                         f"one test per row); statistics in friedman_{_file_stem(estimator)}.csv")
        notes += _too_few_notes(pairs, len(others))
        if any(t["kind"] == "friedman" and t["p_floor"] >= SIGNIFICANCE for t in tests):
            notes.append(f"too few (Friedman): with so few repetitions even identical rankings in every "
                         f"one give p ≥ {SIGNIFICANCE:g} (chi-square with k − 1 degrees of freedom)")
        return Table(f"{estimator}: paired Wilcoxon signed-rank test of each source against {base} "
                     f"(two-sided p, Holm-adjusted per row; {_pairs_text(tests)})", columns, rows, tuple(notes))

    # -- Table I: relative displacement, type A and type B ------------------------------

    def table1_data(self, source: str) -> list[dict[str, Any]]:
        """The numbers of Table I for one source: one entry per estimator × joint.

        With ``m_r`` the per-trial mean ΔD/D (metric ``relative_displacement``, %) and
        ``s_r`` the per-trial SD over samples (``relative_displacement_sd``) of
        repetition ``r``:

        * ``type_b_mean`` = mean over repetitions of ``m_r`` (against ground truth);
        * ``type_b_sd`` = mean over repetitions of ``s_r`` (the typical spread of the
          error within one trial, against ground truth);
        * ``type_a_sd`` = SD (``ddof=1``) over repetitions of ``m_r`` (the spread of
          the repeated trials).

        NaN values are left out; ``n`` counts the repetitions with a mean.
        """
        values = self._values()
        out = []
        for est in (e.label for e in self.scenario.estimators):
            for joint in ("elbow", "wrist"):
                means = list(values.get((source, est, joint, "relative_displacement"), {}).values())
                if not means:
                    continue
                sds = list(values.get((source, est, joint, "relative_displacement_sd"), {}).values())
                sm, ss = summarize(means), summarize(sds) if sds else None
                out.append({"source": source, "estimator": est, "joint": joint, "n": sm.n,
                            "type_b_mean": _num(sm.mean), "type_b_sd": None if ss is None else _num(ss.mean),
                            "type_a_sd": _num(sm.sd)})
        return out

    def _wants_table1(self) -> bool:
        # a Table I only where the scenario asks for ΔD/D, not in every arm scenario
        return "relative_displacement" in self.scenario.metrics

    def table1(self) -> list[Table]:
        """Zhou & Hu's Table I per source, when ``[metrics] include`` names ``relative_displacement``.

        Rows: estimator label (the ``angle-noise`` variance sweep, or any estimator)
        × joint; columns type-B mean, type-B SD and type-A SD of ΔD/D, % (defined in
        :meth:`table1_data` and in the table's note).
        """
        out = []
        if not self._wants_table1():
            return out
        for src in (s.label for s in self.scenario.sources):
            data = self.table1_data(src)
            if not data:
                continue

            def fmt(x: float | None) -> str:
                return "n/a" if x is None else f"{x:.{_TABLE1_DECIMALS}f}"

            rows = tuple((d["estimator"], d["joint"], "%",
                          (fmt(d["type_b_mean"]), fmt(d["type_b_sd"]), fmt(d["type_a_sd"]), str(d["n"])))
                         for d in data)
            notes = (TABLE1_NOTE,)
            out.append(Table(f"{self.scenario.name} — {src}: Table I, ΔD/D = |p_est − p_true| / "
                             "|p_true − p_shoulder| (%)", TABLE1_COLUMNS, rows, notes,
                             row_headers=("estimator", "joint", "unit")))
        return out

    # -- files --------------------------------------------------------------------

    def write(self, out_dir: str | Path, *, registry: Registry | None = None) -> list[Path]:
        """Write ``results.csv``, ``results.json`` and ``table.md`` into ``out_dir``."""
        d = Path(out_dir)
        d.mkdir(parents=True, exist_ok=True)
        paths = [d / "results.csv", d / "results.json", d / "table.md"]
        swept = [name for name, _ in self.sweep_columns()]
        fields = ["source", "estimator", "trial", "repetition", "seed", *swept, "target", "metric", "value",
                  "unit"]
        with open(paths[0], "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            for row in self.rows():
                w.writerow({**row, "value": repr(row["value"]), **{c: _csv_value(row[c]) for c in swept}})
        paths[1].write_text(json.dumps(self.to_json(registry=registry), indent=2, allow_nan=False,
                                       default=str), encoding="utf-8")
        paths[2].write_text(to_markdown(self.tables()), encoding="utf-8")
        paths += self._write_exports(d)
        return paths

    def _write_exports(self, d: Path) -> list[Path]:
        """Per source: summary tables (mean ± SD; mean [bootstrap 95 % CI]) and the
        paired tests, each as LaTeX (booktabs) and CSV."""
        from .export import pairwise_table, results_table, write_table

        units = self._units()
        written = []
        for src in (s.label for s in self.scenario.sources):
            keys = self._row_keys(src)
            if not keys:
                continue
            values: dict[str, dict[str, list[float]]] = {}
            for est in (e.label for e in self.scenario.estimators):
                per = {f"{t}.{m}": [o_m.value for o in self.outcomes if o.source == src and o.estimator == est
                                    for o_m in o.metrics if o_m.target == t and o_m.metric == m]
                       for t, m in keys}
                values[est] = {k: v for k, v in per.items() if v}
            col_units = {f"{t}.{m}": units.get(m, "") for t, m in keys}
            decimals = {f"{t}.{m}": _DECIMALS.get(units.get(m, ""), 3) for t, m in keys}
            stem = _file_stem(src)
            for statistic, suffix in (("mean_sd", ""), ("mean_ci", "_ci")):
                table = results_table(values, statistic=statistic, units=col_units, decimals=decimals,
                                      title=f"{self.scenario.name}: {src}")
                for ext in (".tex", ".csv"):
                    written.append(write_table(table, d / f"summary_{stem}{suffix}{ext}"))
            tests = self.paired_tests(src) if self.scenario.paired == "estimators" else []
            if tests:
                table = pairwise_table(_pairwise_blocks(tests, "estimator"),
                                       title=f"{self.scenario.name}: {src}, paired tests",
                                       notes=_too_few_notes(tests, len(self.scenario.estimators) - 1))
                for ext in (".tex", ".csv"):
                    written.append(write_table(table, d / f"paired_{stem}{ext}"))
        if self.scenario.paired == "sources":
            written += self._write_condition_exports(d)
        written += self._write_table1_exports(d)
        return written

    def _write_condition_exports(self, d: Path) -> list[Path]:
        """Per estimator: the conditions summary (rows: sources), the paired tests
        against the baseline source, and the Friedman tests, as LaTeX and CSV."""
        from .export import Column, DataTable, Row, pairwise_table, results_table, write_table

        units = self._units()
        keys = self._all_row_keys()
        col_units = {f"{t}.{m}": units.get(m, "") for t, m in keys}
        decimals = {f"{t}.{m}": _DECIMALS.get(units.get(m, ""), 3) for t, m in keys}
        values = self._values()
        written = []
        for est in (e.label for e in self.scenario.estimators):
            stem = _file_stem(est)
            per_source = {}
            for src in (s.label for s in self.scenario.sources):
                per = {f"{t}.{m}": list(values.get((src, est, t, m), {}).values()) for t, m in keys}
                per_source[src] = {k: v for k, v in per.items() if v}
            table = results_table(per_source, statistic="mean_sd", units=col_units, decimals=decimals,
                                  title=f"{self.scenario.name}: {est}, by source", row_header="source")
            for ext in (".tex", ".csv"):
                written.append(write_table(table, d / f"conditions_{stem}{ext}"))
            tests = self.source_tests(est)
            pairs = [t for t in tests if t["kind"] == "sources"]
            if pairs:
                table = pairwise_table(_pairwise_blocks(pairs, "source"),
                                       title=f"{self.scenario.name}: {est}, sources against "
                                             f"{self.scenario.baseline_source}",
                                       notes=_too_few_notes(pairs, len(self.scenario.sources) - 1))
                for ext in (".tex", ".csv"):
                    written.append(write_table(table, d / f"paired_{stem}{ext}"))
            friedman = [t for t in tests if t["kind"] == "friedman"]
            if friedman:
                rows = tuple(Row((f"{t['target']}.{t['metric']}",),
                                 ((float(t["n"]),), (float(t["k"]),), (_nan(t["statistic"]),), (_nan(t["p_value"]),)))
                             for t in friedman)
                table = DataTable(("metric",), (Column("n", style="count"), Column("k", style="count"),
                                                Column("chi2", decimals=3), Column("p", style="p")), rows,
                                  f"{self.scenario.name}: {est}, Friedman test across sources",
                                  ("n: repetitions every source has; k: sources; "
                                   "scipy.stats.friedmanchisquare, raw p",))
                for ext in (".tex", ".csv"):
                    written.append(write_table(table, d / f"friedman_{stem}{ext}"))
        return written

    def _write_table1_exports(self, d: Path) -> list[Path]:
        """Table I per source with ``relative_displacement`` results, as LaTeX and CSV."""
        from .export import Column, DataTable, Row, write_table

        written: list[Path] = []
        if not self._wants_table1():
            return written
        for src in (s.label for s in self.scenario.sources):
            data = self.table1_data(src)
            if not data:
                continue
            columns = tuple(Column(c, "%", decimals=_TABLE1_DECIMALS) for c in TABLE1_COLUMNS[:3]) + (
                Column("n", style="count"),)
            rows = tuple(Row((e["estimator"], e["joint"]),
                             ((_nan(e["type_b_mean"]),), (_nan(e["type_b_sd"]),), (_nan(e["type_a_sd"]),),
                              (float(e["n"]),)))
                         for e in data)
            table = DataTable(("estimator", "joint"), columns, rows,
                              f"{self.scenario.name}: {src}, Table I (ΔD/D, %)", (TABLE1_NOTE,))
            for ext in (".tex", ".csv"):
                written.append(write_table(table, d / f"table1_{_file_stem(src)}{ext}"))
        return written

    def to_json(self, *, registry: Registry | None = None) -> dict[str, Any]:
        reg = registry or get_registry()
        sc = self.scenario
        components = []
        for spec in (*sc.sources, *sc.estimators, *sc.constraints, *([sc.body_model] if sc.body_model else [])):
            origin = reg.get(spec.kind, spec.name).origin  # type: ignore[arg-type]
            entry = {"kind": spec.kind, "name": spec.name, "label": spec.label,
                     "params": _jsonable(dict(spec.params)), "plugin": origin.plugin,
                     "distribution": origin.distribution, "version": origin.version}
            if spec.body_model is not None:
                entry["body_model"] = {"name": spec.body_model.name, "params": _jsonable(dict(spec.body_model.params))}
            if spec.kind == "estimator":
                entry["backend"] = self.backends(spec.label)
            if spec.constraints:
                entry["constraints"] = [{"name": c.name, "label": c.label, "params": _jsonable(dict(c.params))}
                                        for c in spec.constraints]
            components.append(entry)
        return {
            "scenario": {"name": sc.name, "description": sc.description, "file": sc.path,
                         "repetitions": sc.repetitions, "seed": sc.seed,
                         "initial_orientation": sc.initial_orientation, "baseline": sc.baseline,
                         "paired": sc.paired, "baseline_source": sc.baseline_source,
                         "as_loaded": _jsonable(sc.raw)},
            "seeds": list(self.plan.seeds),
            "components": components,
            "versions": versions(c["distribution"] for c in components),
            "kernels": _kernel_status(),
            "results": [{**r, "value": _num(r["value"])} for r in self.rows()],
            "failures": [{"source": o.source, "trial": o.trial, "repetition": o.repetition,
                          "estimator": o.estimator, "error": o.error} for o in self.failures()],
            "flags": [{"source": o.source, "trial": o.trial, "repetition": o.repetition,
                       "estimator": o.estimator, "reasons": list(o.flags)}
                      for o in self.outcomes if o.flags],
            "paired_tests": ([t for e in sc.estimators for t in self.source_tests(e.label)]
                             if sc.paired == "sources" else
                             [t for s in sc.sources for t in self.paired_tests(s.label)]),
            "table1": [e for s in sc.sources for e in self.table1_data(s.label)],
            "tuning": {src: _tuning_json(t) for src, t in self.tuning.items()},
            "summary": [{"title": t.title, "columns": list(t.columns),
                         "rows": [{"target": r[0], "metric": r[1], "unit": r[2], "cells": list(r[3])}
                                  for r in t.rows], "notes": list(t.notes),
                         "row_headers": list(t.row_headers)} for t in self.tables()],
        }


def sweep_columns(scenario: Scenario) -> list[tuple[str, SweepSpec]]:
    """(column, sweep) for every ``[[sweeps]]`` entry of ``scenario``, in file order.

    The column of :meth:`ScenarioResult.rows` and ``results.csv`` is the parameter's
    name (``gain``), or ``<target>.<param>`` (``estimators.madgwick.gain``) when two
    sweeps share the name or it is one of the fixed columns.
    """
    sweeps = list(scenario.sweeps)
    names = [s.param for s in sweeps]
    return [(s.param if names.count(s.param) == 1 and s.param not in _FIXED_COLUMNS
             else f"{s.target}.{s.param}", s) for s in sweeps]


#: Marks a cell that averages flagged runs (diverged or doubtful; followed by their number).
FLAG = "†"
#: Up to this many flagged runs of an estimator, a table's note gives every reason …
_FLAGS_LISTED = 3
#: … beyond, it names this many and gives the first one's reasons.
_NAMES_LISTED = 5


def _flags_target(outcome: RunOutcome, target: str) -> bool:
    """Whether a flag of the run concerns ``target`` (a joint depends on every segment)."""
    if target in ("elbow", "wrist"):
        return bool(outcome.flags)
    return any(f.startswith(f"{target}: ") for f in outcome.flags)


def _flag_notes(runs: Sequence[RunOutcome], labels: Sequence[str]) -> list[str]:
    """One note per estimator with flagged runs (diverged or doubtful): how many, which, and why
    (every reason of a few runs; of many, their names and the first one's reasons)."""
    notes = []
    for est in labels:
        flagged = [o for o in runs if o.estimator == est and o.flags]
        if not flagged:
            continue
        total = sum(1 for o in runs if o.estimator == est)
        head = f"{FLAG} {est}: {len(flagged)} of {total} runs are flagged and are in the mean"
        if len(flagged) <= _FLAGS_LISTED:
            notes.append(f"{head}: " + "; ".join(f"{o.trial}: {'; '.join(o.flags)}" for o in flagged))
            continue
        names = ", ".join(o.trial for o in flagged[:_NAMES_LISTED])
        more = f" and {len(flagged) - _NAMES_LISTED} more" if len(flagged) > _NAMES_LISTED else ""
        notes.append(f"{head} ({names}{more}); e.g. {flagged[0].trial}: {'; '.join(flagged[0].flags)}; "
                     "every reason in results.json 'flags'")
    return notes


def tuning_table(source: str, result: Any) -> Table:
    """Default, tuned in-sample and tuned held-out errors side by side, per estimator."""
    objective = result.objective
    unit = METRICS[objective.metric].unit if objective.metric in METRICS else ""
    d = _DECIMALS.get(unit, 3)
    rows = []
    for e in result.estimators:
        chosen = ", ".join(f"{k}={v}" for k, v in e.in_sample_params.items()) or "(defaults)"
        rows.append((e.label, objective.metric, unit,
                     (f"{e.default_error:.{d}f}", f"{e.in_sample_error:.{d}f}",
                      f"{e.held_out_error:.{d}f}", chosen)))
    scheme = result.validation.scheme
    folds = len(result.folds)
    notes = (
        f"mean over {len(result.trials)} trials; in-sample: one common parameter set (TAGP) chosen and "
        "scored on the same trials — optimistic",
        f"held-out: {scheme}, {folds} folds; each fold's parameters chosen on its training trials only "
        "and scored on its held-out trials",
    )
    return Table(f"{source}: parameter tuning ({objective.metric})",
                 ("default", "tuned in-sample", "tuned held-out", "chosen (in-sample)"), tuple(rows), notes)


def _tuning_json(result: Any) -> dict[str, Any]:
    return {
        "objective": {"metric": result.objective.metric, "targets": list(result.objective.targets)},
        "validation": {"scheme": result.validation.scheme, "folds": len(result.folds)},
        "trials": list(result.trials),
        "estimators": [{
            "label": e.label, "name": e.name, "default_params": _jsonable(dict(e.default_params)),
            "default_error": _num(e.default_error), "in_sample_params": _jsonable(dict(e.in_sample_params)),
            "in_sample_error": _num(e.in_sample_error), "held_out_error": _num(e.held_out_error),
            "folds": [{"held_out": list(f.fold.held_out), "params": _jsonable(dict(f.params)),
                       "train_error": _num(f.train_error), "held_out_error": _num(f.held_out_error)}
                      for f in e.folds],
            "candidates": [{"params": _jsonable(dict(c)), "error": _num(v)}
                           for c, v in zip(e.candidates, e.candidate_errors, strict=True)],
            "failures": [list(f) for f in e.failures],
        } for e in result.estimators],
    }


def _kernel_status() -> str:
    """Whether this process uses the compiled kernels, and why not (the runs' own
    choice is each estimator's ``backend``)."""
    from ..estimators import kernels

    return kernels.status()


def versions(plugins: Iterable[str] = ()) -> dict[str, str]:
    """Versions of everything that can change a number of a run.

    Python, the platform, fusionlab and its numerical libraries (numpy, scipy,
    numba — the compiled kernels when installed —, filterpy, ahrs, pluggy, h5py),
    and for each plugin distribution in ``plugins`` (those whose components a
    scenario used) the plugin and the libraries it requires (e.g. ``vqf``,
    ``imufusion``). A library that is not installed reads ``"not installed"``.
    """
    out = {"python": platform.python_version(), "platform": platform.platform()}
    names = ["fusionlab", *_TOOL_DISTRIBUTIONS]
    for plugin in plugins:
        if plugin != "fusionlab":
            names += [plugin, *_requirements(plugin)]
    for dist in dict.fromkeys(names):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _requirements(distribution: str) -> list[str]:
    """The distributions ``distribution`` requires to run (not its extras), by name."""
    import re

    try:
        requires = metadata.requires(distribution) or []
    except metadata.PackageNotFoundError:
        return []
    names = []
    for req in requires:
        if "extra==" in req.replace(" ", ""):
            continue
        match = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", req)
        if match and match.group(1).lower() != "fusionlab":
            names.append(match.group(1))
    return names


def to_markdown(tables: Sequence[Table]) -> str:
    """Markdown version of the summary tables."""
    parts = []
    for t in tables:
        parts.append(f"### {t.title}\n")
        parts.append("| " + " | ".join(t.row_headers) + " | " + " | ".join(t.columns) + " |")
        parts.append("|---|---|---|" + "---|" * len(t.columns))
        for target, metric, unit, cells in t.rows:
            parts.append(f"| {target} | {metric} | {unit} | " + " | ".join(cells) + " |")
        for n in t.notes:
            parts.append(f"\n{n}")
        parts.append("")
    return "\n".join(parts) + "\n"


def _cell(values: Iterable[float], unit: str, n_total: int) -> str:
    vals = list(values)
    if not vals:
        return "failed"
    s = summarize(vals)
    d = _DECIMALS.get(unit, 3)
    if s.n == 0:
        return "n/a"
    form = ".3g" if unit == "p" else f".{d}f"  # p-values span many decades
    text = f"{s.mean:{form}}" if s.n == 1 or math.isnan(s.sd) else f"{s.mean:{form}}±{s.sd:{form}}"
    if s.n < n_total:  # NaN values (nothing to score) do not count
        text += f" (n={s.n})"
    return text


def _unscored_trials(runs: Sequence[RunOutcome], metrics: set[str]) -> list[str]:
    """Trials in which every successful run has only NaN values of ``metrics`` (a reference
    that is invalid for the whole trial), in order."""
    by_trial: dict[int, list[RunOutcome]] = defaultdict(list)
    for o in runs:
        by_trial[o.repetition].append(o)
    out = []
    for rep, trial in sorted(by_trial.items()):
        values = [m.value for o in trial if o.ok for m in o.metrics if m.metric in metrics]
        if values and all(math.isnan(v) for v in values):
            out.append(trial[0].trial)
    return out


def _pairwise_blocks(tests: Sequence[dict[str, Any]], compared: str) -> dict[str, list[Any]]:
    """Paired-test entries as :class:`~fusionlab.analysis.stats.PairwiseResult` blocks per
    metric row; ``compared`` names the entry field holding side ``a`` (``"estimator"`` or
    ``"source"``)."""
    from .stats import PairwiseResult

    by_metric: dict[str, list[PairwiseResult]] = defaultdict(list)
    for t in tests:
        by_metric[f"{t['target']}.{t['metric']}"].append(PairwiseResult(
            a=t[compared], b=t["baseline"], n=t["n"], statistic=_nan(t["statistic"]),
            p_value=_nan(t["p_value"]), p_adjusted=_nan(t["p_holm"]),
            rank_biserial=_nan(t["rank_biserial"]), median_difference=_nan(t["median_difference"]),
            correction="holm"))
    return dict(by_metric)


def _against_baseline(table: Mapping[str, Mapping[str, float]], base: str) -> list[tuple[str, dict[str, Any]]]:
    """Wilcoxon signed-rank tests of every column of ``table`` against ``base``
    (pairs matched by key, Holm-adjusted over the comparisons): (column, numbers),
    for the comparisons with at least 2 pairs; none if ``base`` has fewer than 2 values."""
    if len(table[base]) < 2:
        return []
    results = pairwise_wilcoxon(table, baseline=base, correction="holm")
    # the smallest Holm-adjusted p any comparison of this row could reach with its pairs
    floor = holm_smallest_p([wilcoxon_smallest_p(r.n) for r in results if not math.isnan(r.p_value)])
    return [(res.a, {"n": res.n, "statistic": _num(res.statistic), "p_value": _num(res.p_value),
                     "p_holm": _num(res.p_adjusted), "rank_biserial": _num(res.rank_biserial),
                     "median_difference": _num(res.median_difference), "p_floor": floor})
            for res in results if res.n >= 2]


def _p_cell(test: Mapping[str, Any], key: str, n_common: int) -> str:
    """A p-value cell: the p (``*`` below the level), its n when it is not the table's,
    or "too few" when no result with that many trials could reach the level."""
    if test["p_floor"] >= SIGNIFICANCE:
        return f"too few (n={test['n']})"
    p = test[key]
    if p is None or math.isnan(p):
        return "n/a"
    text = f"{p:.3g}" + (" *" if p < SIGNIFICANCE else "")
    return text if test["n"] == n_common else f"{text} (n={test['n']})"


def _pairs_text(tests: Sequence[Mapping[str, Any]]) -> str:
    ns = sorted({int(t["n"]) for t in tests})
    return f"n = {ns[0]} pairs" if len(ns) == 1 else f"n = {ns[0]}–{ns[-1]} pairs"


def _too_few_notes(tests: Sequence[Mapping[str, Any]], comparisons: int) -> list[str]:
    """What "too few" means, when a Wilcoxon cell of the table says it."""
    few = sorted({int(t["n"]) for t in tests if t["p_floor"] >= SIGNIFICANCE})
    if not few:
        return []
    n = few[-1]
    holm = (f", and Holm's adjustment over {comparisons} comparisons multiplies the smallest p by "
            f"{comparisons}" if comparisons > 1 else "")
    return [f"too few: with n = {n} pairs the exact two-sided Wilcoxon signed-rank test cannot give "
            f"p below 2/2^n = {wilcoxon_smallest_p(n):.3g}{holm}, so no result could reach p < "
            f"{SIGNIFICANCE:g}; that takes at least {wilcoxon_pairs_needed(SIGNIFICANCE, comparisons)} "
            "pairs (repetitions or trials)"]


def _compared(metric: str) -> bool:
    """Whether paired tests apply to ``metric`` (not to reference properties or p-values)."""
    info = METRICS.get(metric)
    return info is None or info.compared


def _csv_value(x: Any) -> str:
    """A swept value as a CSV field: numbers at full precision, ``true``/``false``, empty for none."""
    if x is None:
        return ""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return repr(x)
    if isinstance(x, (list, tuple)):
        return json.dumps(list(x))
    return str(x)


def _nan(x: Any) -> float:
    return float("nan") if x is None else float(x)


def _file_stem(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


def _num(x: Any) -> Any:
    if x is None:
        return None
    try:
        f = float(x)
    except (TypeError, ValueError):
        return x
    return None if math.isnan(f) or math.isinf(f) else f


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float):
        return _num(obj)
    if isinstance(obj, (str, int, bool)) or obj is None:
        return obj
    return str(obj)
