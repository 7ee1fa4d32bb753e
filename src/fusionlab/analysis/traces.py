"""Re-run one representative trial of a scenario and keep every time series.

:func:`fusionlab.runner.run_scenario` keeps only the metrics of each run; the
figures need what lies behind them: the recording, each estimator's sensor
orientations and, with a body model, the segment orientations and joint positions
(:class:`~fusionlab.kinematics.Pose`). :func:`trace_trial` recomputes one trial
(one source, one repetition, every estimator) with the runner's own pieces — the
same seed (:func:`~fusionlab.runner.plan_scenario`), the same initial orientation,
:func:`~fusionlab.runner.estimate_sensors`, the estimator's joint constraints
(:func:`~fusionlab.constraints.stage.constrain_sensors`), the body model calibrated on the still
period and solved exactly as :func:`~fusionlab.runner.evaluate_run` does — so the
metrics of a trace equal those the scenario run reported for that trial.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..constraints.metrics import constraint_metrics
from ..constraints.stage import constrain_sensors
from ..errors import FusionlabError, InputDataError, ParameterError
from ..kinematics.base import Pose
from ..recording import GroundTruth, Recording
from ..registry import Registry, get_registry
from ..runner import (
    Plan,
    SensorDiagnostics,
    align_reference,
    describe_error,
    diagnostic_metrics,
    estimate_sensors,
    included,
    plan_scenario,
    score_arm,
    solve_pose,
)
from ..scenario.model import ComponentSpec, Scenario
from .metrics import MetricValue, evaluate_orientations

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class EstimatorTrace:
    """One estimator on the traced recording.

    Attributes
    ----------
    label:
        The estimator's label in the scenario.
    sensor_orientations:
        sensor name -> (N, 4) estimated orientation (w, x, y, z), sensor → world
        (ENU); empty when the run failed.
    truth:
        The ground truth the metrics compared against: the recording's (its joint
        positions relative to the shoulder for an optical reference), or — for an
        orientation-only scenario with ``reference_alignment`` — the reference
        aligned to this estimator's estimate (:func:`fusionlab.runner.align_reference`).
        ``None`` when the run failed.
    pose:
        The body model's output (segment orientations, joint positions in metres,
        world frame, shoulder at the origin), or ``None`` without a body model or
        when the run failed.
    reference:
        segment name -> (4,) starting-pose orientation of the body model (the
        reference of the Euler-angle metrics); empty without a body model.
    body_model:
        Label of the body model used (``None`` without).
    metrics:
        The metrics of this run, filtered by the scenario's ``[metrics] include``
        as the runner filters them, then the estimator's diagnostics (as the runner
        adds them).
    error:
        Why the run failed (the runner's wording), or ``None``.
    """

    label: str
    sensor_orientations: Mapping[str, FloatArray] = field(default_factory=dict)
    truth: GroundTruth | None = None
    pose: Pose | None = None
    reference: Mapping[str, FloatArray] = field(default_factory=dict)
    body_model: str | None = None
    metrics: tuple[MetricValue, ...] = ()
    error: str | None = None
    #: First scored sample (the end of the still period, or of the calibration window).
    first: int = 0

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True, eq=False)
class Trace:
    """Every estimator of a scenario on one recording, with all time series.

    Attributes
    ----------
    scenario:
        Scenario name.
    source:
        Source label.
    repetition:
        Index of the recording among the source's recordings (0-based).
    seed:
        Seed of that repetition for a stochastic source, ``None`` for a
        deterministic one.
    recording:
        The recording (sensor data, ground truth, ``static_samples``, ``time`` s).
    estimators:
        estimator label -> :class:`EstimatorTrace`, in scenario order.
    """

    scenario: str
    source: str
    repetition: int
    seed: int | None
    recording: Recording
    estimators: Mapping[str, EstimatorTrace]

    def __post_init__(self) -> None:
        object.__setattr__(self, "estimators", MappingProxyType(dict(self.estimators)))

    def __reduce__(self) -> tuple[type[Trace], tuple[Any, ...]]:
        # a mapping proxy cannot be pickled: a trace travels to a figure worker as its fields
        return (Trace, (self.scenario, self.source, self.repetition, self.seed, self.recording,
                        dict(self.estimators)))

    @property
    def scored(self) -> BoolArray:
        """(N,) samples the metrics use: after the still period (or the calibration
        window the runs were calibrated on), where the truth is valid."""
        n = self.recording.n_samples
        first = max([self.recording.static_samples] + [e.first for e in self.ok().values()])
        mask = np.arange(n) >= first
        truth = self.recording.truth
        if truth is not None and truth.valid is not None:
            mask &= np.asarray(truth.valid, dtype=bool)
        return mask

    def ok(self) -> dict[str, EstimatorTrace]:
        """The estimators whose run succeeded, label -> trace, in scenario order."""
        return {k: v for k, v in self.estimators.items() if v.ok}


def _instantiate(registry: Registry, spec: ComponentSpec) -> object:
    cls = registry.load(spec.kind, spec.name)  # type: ignore[arg-type]
    return cls(**dict(spec.params))


def _recording(registry: Registry, spec: ComponentSpec, seeds: Sequence[int],
               repetition: int) -> tuple[Recording, int | None]:
    source = _instantiate(registry, spec)
    n = source.count(list(seeds))  # type: ignore[attr-defined]
    if not 0 <= repetition < n:
        raise ParameterError(f"source {spec.label!r} has {n} recording(s); repetition {repetition} "
                             f"is out of range", hint=f"use 0..{n - 1}" if n else None)
    stochastic = bool(getattr(source, "stochastic", False))
    for i, rec in enumerate(source.recordings(list(seeds))):  # type: ignore[attr-defined]
        if i == repetition:
            seed = int(seeds[i]) if stochastic and i < len(seeds) else None
            return rec, seed
    raise InputDataError(f"source {spec.label!r} stopped before recording {repetition}")


def _trace_one(registry: Registry, scenario: Scenario, recording: Recording,
               spec: ComponentSpec) -> EstimatorTrace:
    body_spec = scenario.body_model_for(spec)
    try:
        if recording.truth is None:
            raise InputDataError(f"recording {recording.name!r} has no ground truth to compare against")
        estimator = _instantiate(registry, spec)
        body = _instantiate(registry, body_spec) if body_spec is not None else None
        reported: dict[str, SensorDiagnostics] = {}
        sensor_q = estimate_sensors(estimator, recording, scenario.initial_orientation, reported)
        sensor_q, corrections = constrain_sensors([(c.label, _instantiate(registry, c)) for c in spec.constraints],
                                                  recording, sensor_q, body)
        first = recording.static_samples
        pose, reference = None, {}
        if body_spec is None:
            truth, found = recording.truth, []
            if scenario.reference_alignment != "none":
                truth, found = align_reference(truth, sensor_q, scenario.reference_alignment, first)
            metrics = evaluate_orientations(truth, sensor_q, first=first, time=recording.time) + found
        else:
            scored = score_arm(recording, sensor_q, body, segment_calibration=scenario.segment_calibration)
            pose, reference, truth, first, metrics = (scored.pose, scored.reference, scored.truth,
                                                      scored.first, scored.metrics)
            if corrections:
                metrics = metrics + constraint_metrics(recording, corrections, body.joint_definitions())  # type: ignore[union-attr]
        diagnostics, _ = diagnostic_metrics(recording, reported, body)
    except Exception as exc:  # noqa: BLE001 - a failed run is part of the trace, as in the runner
        return EstimatorTrace(spec.label, body_model=body_spec.label if body_spec else None,
                              error=describe_error(exc))
    metrics = included(list(metrics), tuple(scenario.metrics))
    return EstimatorTrace(spec.label, sensor_q, truth, pose, reference,
                          body_spec.label if body_spec else None, tuple(metrics) + tuple(diagnostics),
                          first=first)


def trace_trial(scenario: Scenario, source: str | None = None, repetition: int = 0, *,
                registry: Registry | None = None, plan: Plan | None = None,
                estimators: Sequence[str] | None = None) -> Trace:
    """Re-run one trial of ``scenario`` with every estimator and keep the time series.

    Parameters
    ----------
    scenario:
        A loaded scenario.
    source:
        Source label; default the scenario's first source.
    repetition:
        Which recording of that source (0-based: the repetition for a stochastic
        source, the trial index for a deterministic one); default 0.
    registry:
        Component registry; default the global one.
    plan:
        The scenario's plan (for its seeds); default :func:`~fusionlab.runner.plan_scenario`.
    estimators:
        Estimator labels to run, in scenario order; default all.

    Returns
    -------
    A :class:`Trace`. An estimator or body model that raises is kept as a failed
    :class:`EstimatorTrace` (its ``error``), as the runner reports it; an unknown
    source or estimator label, or a repetition out of range, is a
    :class:`~fusionlab.errors.ParameterError`.
    """
    reg = registry or get_registry()
    labels = [s.label for s in scenario.sources]
    if source is None:
        source = labels[0]
    if source not in labels:
        raise ParameterError(f"scenario {scenario.name!r} has no source labelled {source!r}",
                             hint="sources: " + ", ".join(labels))
    specs = list(scenario.estimators)
    if estimators is not None:
        known = [e.label for e in specs]
        unknown = [e for e in estimators if e not in known]
        if unknown:
            raise ParameterError(f"scenario {scenario.name!r} has no estimator labelled "
                                 f"{unknown[0]!r}", hint="estimators: " + ", ".join(known))
        specs = [e for e in specs if e.label in estimators]
    if isinstance(repetition, bool) or not isinstance(repetition, (int, np.integer)):
        raise ParameterError(f"repetition must be an integer, got {repetition!r}")
    plan = plan or plan_scenario(scenario, reg)
    spec = next(s for s in scenario.sources if s.label == source)
    try:
        recording, seed = _recording(reg, spec, plan.seeds, int(repetition))
    except FusionlabError:
        raise
    except Exception as exc:  # a source failing while producing the recording
        raise InputDataError(f"source {source!r} failed: {describe_error(exc)}") from exc
    traced = {e.label: _trace_one(reg, scenario, recording, e) for e in specs}
    return Trace(scenario.name, source, int(repetition), seed, recording, traced)


def representative_sources(scenario: Scenario) -> list[str]:
    """Source labels worth a trace: every source, but only the first variant of a sweep.

    A ``[[sweeps]]`` over ``sources.<label>`` expands into sources labelled
    ``"<label> [param=value, …]"``; their time series differ only by the swept
    parameter, so the first one stands for the group.
    """
    swept = [s.target.split(".", 1)[1] for s in scenario.sweeps if s.target.startswith("sources.")]
    out, seen = [], set()
    for spec in scenario.sources:
        group = next((b for b in swept if spec.label.startswith(f"{b} [")), None)
        if group is not None:
            if group in seen:
                continue
            seen.add(group)
        out.append(spec.label)
    return out


def trace_scenario(scenario: Scenario, *, sources: Sequence[str] | None = None, repetition: int = 0,
                   registry: Registry | None = None, plan: Plan | None = None) -> list[Trace]:
    """One :func:`trace_trial` per source (default :func:`representative_sources`)."""
    reg = registry or get_registry()
    plan = plan or plan_scenario(scenario, reg)
    chosen = representative_sources(scenario) if sources is None else list(sources)
    return [trace_trial(scenario, s, repetition, registry=reg, plan=plan) for s in chosen]


__all__ = [
    "EstimatorTrace",
    "Trace",
    "representative_sources",
    "solve_pose",
    "trace_scenario",
    "trace_trial",
]
