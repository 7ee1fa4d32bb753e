"""Choose and render the figures that fit a scenario, from its results and traces.

Nothing here knows a scenario by name: what is drawn follows from the data.

From the traces (:mod:`fusionlab.analysis.traces`, one re-run trial per source):

* Fig. 3 — :func:`~fusionlab.figures.orientation_over_time` per segment (with a
  body model: Euler angles from the segment's starting-pose orientation) or per
  sensor (orientation-only: absolute angles in ENU), truth against every estimator;
* Figs. 5/7/8 — :func:`~fusionlab.figures.joint_trajectories` with a body model;
* Fig. 4 — :func:`~fusionlab.figures.error_histograms` of the per-sample 3D joint
  position error of the baseline estimator, over the scored samples.

From the result rows:

* Figs. 6/9–13 — :func:`~fusionlab.figures.error_bars`, means with 95 % CIs over repetitions
  per source (position family: per-axis RMS, 3D RMS, drift, correlation, ΔD/D;
  angle family: per-axis RMS, inclination/heading/total, drift); a scenario whose
  paired tests compare sources also gets one figure per estimator across sources;
* Table I — :func:`~fusionlab.figures.metric_against_parameter` of
  ``relative_displacement`` (ΔD/D, %) against every numeric parameter swept over a
  source.

File stems are built from the figure kind and the labels, so they are stable from
run to run.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from itertools import chain
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import quaternion as quat
from ..analysis import metrics
from ..analysis.metrics import JOINT_TARGETS
from . import DEFAULT_DPI, FigureData
from .bars import error_bars
from .histograms import error_histograms
from .sweeps import metric_against_parameter
from .timeseries import orientation_over_time
from .trajectories import joint_trajectories

if TYPE_CHECKING:
    from ..analysis.traces import EstimatorTrace, Trace
    from ..executors import Executor
    from ..registry import Registry
    from ..runner import Plan
    from ..scenario.model import Scenario

#: Families of error-bar figures: file-stem tag -> (panel title -> metrics). A panel
#: is drawn when the rows have any of its metrics; a family when it has a panel.
BAR_FAMILIES: Mapping[str, Mapping[str, tuple[str, ...]]] = {
    "position": {
        "RMS position error per axis": ("rms_position_x", "rms_position_y", "rms_position_z"),
        "RMS position error (3D)": ("rms_position",),
        "position drift": ("drift_position",),
        "correlation with truth": ("correlation",),
        "ΔD/D": ("relative_displacement",),
    },
    "angle": {
        "RMS ZYX angle error per axis": ("rms_angle_x", "rms_angle_y", "rms_angle_z"),
        "RMS orientation error": ("rms_inclination", "rms_heading", "rms_total"),
        "angle drift": ("drift_angle",),
    },
}
#: The metric drawn against swept source parameters (Table I).
SWEPT_METRIC = "relative_displacement"


@dataclass(frozen=True, eq=False)
class ScenarioFigure:
    """One figure chosen for a scenario.

    Attributes
    ----------
    stem:
        File stem, stable across runs (``"orientation__elevation__upper_arm"``).
    kind:
        The figure function's name (``FigureData.name``).
    caption:
        One sentence for a report: what is shown, on which trial.
    figure:
        The rendered figure and its data.
    source:
        The source label it is about, or ``None`` for a figure across sources.
    """

    stem: str
    kind: str
    caption: str
    figure: FigureData
    source: str | None = None


#: A picklable call that builds some of a scenario's figures: the unit of work
#: :func:`render_scenario_figures` gives a worker.
FigureJob = Callable[[], list[ScenarioFigure]]


#: Estimators on one page of joint paths (one column each).
TRAJECTORY_COLUMNS = 6


def file_stem(*parts: str) -> str:
    """``parts`` joined by ``__``, each reduced to letters, digits, ``-``, ``_`` and ``.``."""
    clean = []
    for p in parts:
        s = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(p)).strip("_")
        clean.append(s or "_")
    return "__".join(clean)


def _pretty(name: str) -> str:
    return name.replace("_", " ")


def _rows(result: Any) -> list[Mapping[str, Any]]:
    rows = result.rows() if hasattr(result, "rows") and callable(result.rows) else result
    return list(rows or [])


def _trial(trace: Trace) -> str:
    seed = f", seed {trace.seed}" if trace.seed is not None else ""
    return f"trial {trace.recording.name} of source {trace.source} (repetition {trace.repetition}{seed})"


# -- from the traces ----------------------------------------------------------------------


def _same_reference(a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray], seg: str) -> bool:
    if seg not in a or seg not in b:
        return seg not in a and seg not in b
    return bool(quat.angle_between(np.asarray(a[seg]), np.asarray(b[seg])) < 1e-9)


def _segment_figures(trace: Trace, ok: Mapping[str, EstimatorTrace]) -> list[ScenarioFigure]:
    truth = trace.recording.truth
    out: list[ScenarioFigure] = []
    if truth is None:
        return out
    segments = [s for s in truth.segment_orientations if any(_has_segment(e, s) for e in ok.values())]
    for seg in segments:
        with_seg = {k: e for k, e in ok.items() if _has_segment(e, seg)}
        # estimators whose body models declare different starting poses cannot share
        # one set of axes: one figure per distinct reference
        groups: list[list[str]] = []
        for label, e in with_seg.items():
            for g in groups:
                if _same_reference(with_seg[g[0]].reference, e.reference, seg):
                    g.append(label)
                    break
            else:
                groups.append([label])
        for i, labels in enumerate(groups):
            ref = with_seg[labels[0]].reference.get(seg)
            est = {k: with_seg[k].pose.segment_orientations[seg] for k in labels}  # type: ignore[union-attr]
            q_true = truth.segment_orientations[seg]
            fd = orientation_over_time(trace.recording.time, q_true, est, ref,
                                       valid=_valid(truth, q_true), motion=f"{trace.source} ({trace.recording.name})",
                                       segment=_pretty(seg))
            stem = file_stem("orientation", trace.source, seg) + (f"__{i + 1}" if len(groups) > 1 else "")
            frame = "from the starting pose" if ref is not None else "absolute"
            out.append(ScenarioFigure(
                stem, fd.name,
                f"{_pretty(seg).capitalize()} orientation over time (Fig. 3 style), ZYX Euler angles "
                f"{frame}, truth vs {', '.join(labels)}; {_trial(trace)}.", fd, trace.source))
    return out


def _has_segment(e: EstimatorTrace, segment: str) -> bool:
    return e.pose is not None and segment in e.pose.segment_orientations


def _sensor_figures(trace: Trace, ok: Mapping[str, EstimatorTrace]) -> list[ScenarioFigure]:
    truth = trace.recording.truth
    out: list[ScenarioFigure] = []
    if truth is None:
        return out
    for sensor, q_ref in truth.sensor_orientations.items():
        est = {}
        for label, e in ok.items():
            if sensor not in e.sensor_orientations or e.truth is None:
                continue
            q = np.asarray(e.sensor_orientations[sensor])
            if e.truth is not truth:
                # the reference was aligned to this estimate (reference_alignment): draw the
                # error the estimate has against its aligned reference applied to the
                # reference itself, q_ref ⊗ conj(q_aligned) ⊗ q — the same error angle, on
                # axes shared by every estimator
                aligned = np.asarray(e.truth.sensor_orientations[sensor])
                with np.errstate(invalid="ignore"):
                    mapped = quat.multiply(np.asarray(q_ref), quat.multiply(quat.conjugate(aligned), q))
                finite = np.all(np.isfinite(mapped), axis=1)
                q = np.where(finite[:, None], mapped, q)  # invalid reference rows: not scored
            est[label] = q
        if not est:
            continue
        fd = orientation_over_time(trace.recording.time, q_ref, est, None, valid=_valid(truth, q_ref),
                                   motion=f"{trace.source} ({trace.recording.name})",
                                   segment=f"sensor {sensor}")
        out.append(ScenarioFigure(
            file_stem("orientation", trace.source, sensor), fd.name,
            f"Orientation of sensor {sensor} over time (Fig. 3 style), absolute ZYX Euler angles in "
            f"ENU, truth vs {', '.join(est)}; {_trial(trace)}.", fd, trace.source))
    return out


def _valid(truth: Any, q_ref: Any) -> np.ndarray:
    ok = np.all(np.isfinite(np.asarray(q_ref, dtype=float)), axis=1)
    if truth.valid is not None:
        ok &= np.asarray(truth.valid, dtype=bool)
    return ok


def _pose_figures(trace: Trace, ok: Mapping[str, EstimatorTrace], baseline: str) -> list[ScenarioFigure]:
    # the truth as the runs compared it (an optical reference's: relative to the shoulder)
    truth = next((e.truth for e in ok.values() if e.truth is not None), trace.recording.truth)
    poses = {k: e.pose for k, e in ok.items() if e.pose is not None}
    out: list[ScenarioFigure] = []
    if truth is None or not poses:
        return out
    joints = [j for j in JOINT_TARGETS
              if j in truth.joint_positions and all(j in p.joint_positions for p in poses.values())]
    if not joints:
        return out
    # small multiples stay readable up to TRAJECTORY_COLUMNS estimators a page; more go on further pages
    labels = list(poses)
    pages = [labels[i:i + TRAJECTORY_COLUMNS] for i in range(0, len(labels), TRAJECTORY_COLUMNS)]
    for number, page in enumerate(pages, start=1):
        first = (number - 1) * TRAJECTORY_COLUMNS + 1
        part = "" if len(pages) == 1 else f", estimators {first}–{first + len(page) - 1} of {len(labels)}"
        fd = joint_trajectories(trace.recording.time, truth, {k: poses[k] for k in page}, joints=joints,
                                motion=f"{trace.source} ({trace.recording.name}){part}")
        stem = file_stem("trajectories", trace.source) if len(pages) == 1 else \
            file_stem("trajectories", trace.source, f"{number}of{len(pages)}")
        out.append(ScenarioFigure(
            stem, fd.name,
            f"Estimated vs true {' and '.join(joints)} trajectories (Figs. 5/7/8 style): sagittal and "
            f"horizontal planes, world ENU, shoulder at the origin{part}; {_trial(trace)}.", fd, trace.source))

    label = baseline if baseline in poses else next(iter(poses))
    scored = trace.scored
    pose = poses[label]
    errors = {j: metrics.position_error_norm(pose.joint_positions[j], truth.joint_positions[j])[scored]
              for j in joints}
    errors = {j: e[np.isfinite(e)] for j, e in errors.items()}  # reference gaps are not errors
    if sum(e.size for e in errors.values()) == 0:
        return out
    fd = error_histograms(errors, bins=30, quantity="position error", unit="m",
                          title=f"3D joint position error of {label} during {trace.source} "
                                f"({trace.recording.name})\none trial; n = its scored samples, after the still "
                                "period")
    out.append(ScenarioFigure(
        file_stem("position_error_histogram", trace.source), fd.name,
        f"Histograms of the per-sample 3D position error of {label} (Fig. 4 style) over the "
        f"{int(scored.sum())} scored samples (after the still period); {_trial(trace)}.",
        fd, trace.source))
    return out


def trace_figures(trace: Trace, *, baseline: str | None = None) -> list[ScenarioFigure]:
    """The figures of one trace: orientations, and with a body model trajectories and histograms."""
    ok = trace.ok()
    if not ok:
        return []
    with_pose = {k: e for k, e in ok.items() if e.pose is not None}
    if with_pose:
        out = _segment_figures(trace, with_pose)
        out += _pose_figures(trace, with_pose, baseline or next(iter(with_pose)))
        return out
    return _sensor_figures(trace, ok)


# -- from the result rows ----------------------------------------------------------------


#: Second title line of each bar family: the frames the numbers are in.
_BAR_NOTES = {"position": "joint positions, world ENU, shoulder at the origin",
              "angle": "world ENU, ZYX Euler angles from the starting pose"}
_BAR_NOTE_ORIENTATION_ONLY = "sensor orientations, world ENU (BROAD error angles)"


def _bar_figures(rows: Sequence[Mapping[str, Any]], where: Mapping[str, Any], group_by: str,
                 groups: Sequence[str], tag: str, scope: str, *,
                 body_model: bool = True) -> list[ScenarioFigure]:
    present = {r["metric"] for r in rows if all(r.get(k) == v for k, v in where.items())}
    out = []
    for family, panels in BAR_FAMILIES.items():
        chosen = {title: [m for m in ms if m in present] for title, ms in panels.items()}
        chosen = {title: ms for title, ms in chosen.items() if ms}
        if not chosen:
            continue
        note = _BAR_NOTES[family] if body_model or family != "angle" else _BAR_NOTE_ORIENTATION_ONLY
        fd = error_bars(rows, chosen, group_by=group_by, groups=groups, where=where,
                        title=f"{family.capitalize()} errors — {scope}\n{note}")
        counts = np.concatenate([np.asarray(fd[f"{p}/n"]).ravel() for p in chosen])
        counts = counts[counts > 0]
        lo, hi = (int(counts.min()), int(counts.max())) if counts.size else (0, 0)
        reps = f"{lo}" if lo == hi else f"{lo}–{hi}"
        out.append(ScenarioFigure(
            file_stem(f"errors_{family}", *tag.split("/")), fd.name,
            f"{family.capitalize()} errors (Figs. 6/9–13 style), {scope}: bars are means over {reps} "
            f"repetition(s), error bars the 95 % bootstrap CI of the mean (BCa, as in summary_<source>_ci; "
            f"none with fewer than 3); panels: {', '.join(chosen)}.", fd,
            where.get("source")))
    return out


#: Names of the metrics drawn against swept parameters, on the y axis.
_SWEPT_QUANTITIES = {"relative_displacement": "ΔD/D", "rms_position": "RMS position error",
                     "rms_inclination": "RMS inclination error", "rms_heading": "RMS heading error"}


def _swept_metrics(present: set[str]) -> list[str]:
    """The metrics drawn against a sweep, those present of: ΔD/D (Table I), the position
    error (with a body model) and the inclination error; else the heading error."""
    out = [m for m in (SWEPT_METRIC, "rms_position", "rms_inclination") if m in present]
    return out or (["rms_heading"] if "rms_heading" in present else [])


def _parameter_unit(scenario: Scenario, sweep: Any) -> str:
    """The unit of a swept parameter, from its component's docstring (``fusionlab describe``)."""
    from ..registry import get_registry
    from ..scenario.schema import documented_parameters, unit_of

    if sweep.target == "body_model":
        spec = scenario.body_model
    else:
        group, _, label = sweep.target.partition(".")
        specs = scenario.sources if group == "sources" else scenario.estimators
        spec = next((s for s in specs if s.written_label == label), None)
    if spec is None:
        return ""
    try:
        cls = get_registry().load(spec.kind, spec.name)  # type: ignore[arg-type]
    except Exception:  # noqa: BLE001 - a label without a unit is still a figure
        return ""
    return unit_of(sweep.param, documented_parameters(cls).get(sweep.param, ""))


@dataclass(frozen=True)
class _Sweep:
    """What a sweep figure needs of its scenario: the swept column, whose parameter
    (``target`` as in ``[[sweeps]]``), the parameter's unit."""

    column: str
    target: str
    param: str
    unit: str


@dataclass(frozen=True)
class _Sweeps:
    sweeps: tuple[_Sweep, ...]
    written_labels: Mapping[str, str]   # estimator label -> the label as written in the file


def _sweeps(scenario: Scenario, rows: Sequence[Mapping[str, Any]]) -> _Sweeps | None:
    """The scenario's sweeps for :func:`_sweep_figures`, or ``None`` if it has none to draw."""
    from ..analysis.results import sweep_columns

    columns = sweep_columns(scenario)
    if not columns or not _swept_metrics({r["metric"] for r in rows}):
        return None
    return _Sweeps(tuple(_Sweep(c, sw.target, sw.param, _parameter_unit(scenario, sw)) for c, sw in columns),
                   {e.label: e.written_label for e in scenario.estimators})


def _sweep_figures(rows: Sequence[Mapping[str, Any]], info: _Sweeps) -> list[ScenarioFigure]:
    """A metric against every numeric swept parameter (its ``results.csv`` column), one
    line per estimator (a source sweep) or per source (an estimator or body-model sweep),
    the other swept parameters of the same component in the line's label."""
    columns = info.sweeps
    metrics = _swept_metrics({r["metric"] for r in rows})
    several_sources = len({r.get("source") for r in rows}) > 1
    out = []
    for sweep in columns:
        column = sweep.column
        values = {r[column] for r in rows if r.get(column) is not None}
        if len(values) < 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            continue
        over_sources = sweep.target.startswith("sources.")
        target_label = "body model" if sweep.target == "body_model" else sweep.target.split(".", 1)[1]
        others = [sw.column for sw in columns if sw.target == sweep.target and sw.column != column]
        for metric in metrics:
            lines = []
            for r in rows:
                if r["metric"] != metric or r.get(column) is None:
                    continue
                if over_sources:
                    line = str(r["estimator"])
                elif sweep.target != "body_model":
                    line = str(r["source"])
                else:  # every estimator once per body-model variant
                    line = info.written_labels.get(r["estimator"], str(r["estimator"]))
                    line += f", {r['source']}" if several_sources else ""
                line += "".join(f", {c}={r[c]}" for c in others if r.get(c) is not None)
                lines.append({**r, "line": line})
            if not lines:
                continue
            unit = sweep.unit
            what = {"body_model": "the body model"}.get(sweep.target, f"{'source' if over_sources else 'estimator'} "
                                                                      f"{target_label}")
            x_label = f"{sweep.param}" + (f" ({unit})" if unit else "")
            quantity = _SWEPT_QUANTITIES.get(metric, metric)
            legend = "source" if not over_sources and sweep.target != "body_model" else "estimator"
            fd = metric_against_parameter(
                lines, metric, {str(v): v for v in values}, x_key=column, x_label=x_label, group_by="line",
                quantity=quantity, legend_title=legend + "".join(f", {c}" for c in others),
                title=f"{quantity} against {sweep.param} — {what}")
            n = np.asarray([fd[f"{t}/n"] for t in fd["targets"]]).ravel()
            n = n[n > 0]
            reps = f"{n.min()}" if n.size and n.min() == n.max() else f"{n.min()}–{n.max()}" if n.size else "0"
            out.append(ScenarioFigure(
                file_stem(metric, target_label if sweep.target != "body_model" else "body_model", sweep.param),
                fd.name,
                f"{quantity} against {sweep.param} swept over {what}: mean over {reps} repetition(s) "
                f"per point, error bars the 95 % bootstrap CI of the mean (results.csv column {column!r}).",
                fd, None))
    return out


def result_figure_jobs(scenario: Scenario, result: Any) -> list[FigureJob]:
    """The row figures of :func:`result_figures` as jobs, each a picklable call that
    builds some of them (the bars of one source, of one estimator across sources,
    the sweeps), in that order."""
    rows = [r for r in _rows(result) if r.get("value") is not None]
    if not rows:
        return []
    estimators = [e.label for e in scenario.estimators]
    sources = [s.label for s in scenario.sources]
    body = scenario.body_model is not None or any(getattr(e, "body_model", None) for e in scenario.estimators)
    jobs: list[FigureJob] = []
    for src in sources:
        mine = [r for r in rows if r.get("source") == src]
        if not mine:
            continue
        groups = [e for e in estimators if any(r.get("estimator") == e for r in mine)]
        jobs.append(partial(_bar_figures, mine, {"source": src}, "estimator", groups, src, f"source {src}",
                            body_model=body))
    if len(sources) > 1 and getattr(scenario, "paired", "estimators") == "sources":
        for est in estimators:
            mine = [r for r in rows if r.get("estimator") == est]
            groups = [s for s in sources if any(r.get("source") == s for r in mine)]
            if len(groups) > 1:
                jobs.append(partial(_bar_figures, mine, {"estimator": est}, "source", groups,
                                    f"by_source/{est}", f"estimator {est} across sources", body_model=body))
    sweeps = _sweeps(scenario, rows)
    if sweeps:
        jobs.append(partial(_sweep_figures, rows, sweeps))
    return jobs


def result_figures(scenario: Scenario, result: Any) -> list[ScenarioFigure]:
    """The figures built from the result rows: error bars per source, ΔD/D against sweeps.

    ``result`` is a :class:`fusionlab.analysis.results.ScenarioResult` or its tidy rows.
    """
    return [f for job in result_figure_jobs(scenario, result) for f in job()]


def scenario_figures(scenario: Scenario, result: Any, traces: Iterable[Trace] = ()) -> list[ScenarioFigure]:
    """Every figure that fits ``scenario``: from its traces first, then from its rows.

    Parameters
    ----------
    scenario:
        The scenario that was run.
    result:
        Its :class:`fusionlab.analysis.results.ScenarioResult` (or tidy rows).
    traces:
        :class:`fusionlab.analysis.traces.Trace` objects of that scenario (e.g.
        :func:`fusionlab.analysis.traces.trace_scenario`); none for row figures only.
    """
    out: list[ScenarioFigure] = []
    for trace in traces:
        out += trace_figures(trace, baseline=scenario.baseline)
    out += result_figures(scenario, result)
    stems = unique_stems([f.stem for f in out])
    return [f if f.stem == stem else ScenarioFigure(stem, f.kind, f.caption, f.figure, f.source)
            for f, stem in zip(out, stems, strict=True)]


def unique_stems(stems: Sequence[str]) -> list[str]:
    """``stems`` with every stem that occurs more than once numbered (``__1``, ``__2``, …
    in order): two labels reduced to the same stem keep their files apart."""
    dupes = {s for s in stems if stems.count(s) > 1}
    seen: dict[str, int] = {}
    out = []
    for stem in stems:
        if stem in dupes:
            seen[stem] = seen.get(stem, 0) + 1
            stem = f"{stem}__{seen[stem]}"
        out.append(stem)
    return out


def write_figures(figures: Iterable[ScenarioFigure], directory: str | Path, *,
                  dpi: float = DEFAULT_DPI) -> list[Path]:
    """Save each figure as ``directory/<stem>.png``; the paths, in order."""
    d = Path(directory)
    return [f.figure.save(d / f"{f.stem}.png", dpi=dpi) for f in figures]


@dataclass(frozen=True)
class FigureFile:
    """A figure written by :func:`render_scenario_figures`: a :class:`ScenarioFigure`'s
    description without its matplotlib objects, and where it is."""

    stem: str
    kind: str
    caption: str
    source: str | None
    path: Path


def _draw(job: FigureJob, directory: Path, dpi: float) -> list[tuple[str, str, str, str | None]]:
    """Build the figures of ``job`` and save them as ``directory/<stem>.png`` (a worker's
    task, or the in-process path); returns what :class:`FigureFile` needs but the path."""
    out = []
    for f in job():
        f.figure.save(directory / f"{f.stem}.png", dpi=dpi)
        out.append((f.stem, f.kind, f.caption, f.source))
    return out


def render_scenario_figures(scenario: Scenario, result: Any, directory: str | Path, *,
                            registry: Registry | None = None, plan: Plan | None = None,
                            dpi: float = DEFAULT_DPI, executor: Executor | None = None) -> list[FigureFile]:
    """Trace the scenario (one trial per source, :func:`fusionlab.analysis.traces.trace_trial`),
    choose its figures (:func:`scenario_figures`), save them as ``directory/<stem>.png``.

    With an ``executor`` whose workers are other processes (a process pool, Dask),
    the figures are built and drawn there, several at a time — the row figures
    first, each traced trial's as soon as it is traced here — and only their data
    (rows, traces) travels: the same files in less wall time. Otherwise, and on the
    serial executor, they are drawn here one after the other. Returns the figures
    in :func:`scenario_figures`'s order.
    """
    from ..analysis.traces import representative_sources, trace_trial

    d = Path(directory)
    plan = plan if plan is not None else getattr(result, "plan", None)
    row_jobs = result_figure_jobs(scenario, result)
    sources = representative_sources(scenario)

    def trace_job(source: str) -> FigureJob:
        trace = trace_trial(scenario, source, 0, registry=registry, plan=plan)
        return partial(trace_figures, trace, baseline=scenario.baseline)

    parts = d / ".parts"
    if executor is None or executor.in_process:
        jobs = [trace_job(s) for s in sources] + row_jobs
        drawn = [_draw(job, parts / str(i), dpi) for i, job in enumerate(jobs)]
    else:
        from ..executors import Task, ordered_map

        # the row figures need no tracing: submitted first, drawn while the trials are traced
        first = [Task(_draw, (job, parts / str(len(sources) + i), dpi)) for i, job in enumerate(row_jobs)]
        traced = (Task(_draw, (trace_job(s), parts / str(i), dpi)) for i, s in enumerate(sources))
        results = list(ordered_map(executor, chain(first, traced)))
        drawn = results[len(first):] + results[:len(first)]
    made = [(i, *meta) for i, metas in enumerate(drawn) for meta in metas]
    stems = unique_stems([stem for _, stem, *_ in made])
    out = []
    for (i, stem, kind, caption, source), final in zip(made, stems, strict=True):
        path = d / f"{final}.png"
        (parts / str(i) / f"{stem}.png").replace(path)
        out.append(FigureFile(final, kind, caption, source, path))
    shutil.rmtree(parts, ignore_errors=True)
    return out


__all__ = [
    "BAR_FAMILIES",
    "SWEPT_METRIC",
    "FigureFile",
    "ScenarioFigure",
    "file_stem",
    "render_scenario_figures",
    "result_figure_jobs",
    "result_figures",
    "scenario_figures",
    "trace_figures",
    "unique_stems",
    "write_figures",
]
