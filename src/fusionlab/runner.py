"""Run a scenario: every estimator on every recording of every source.

:func:`run_scenario` is a generator of :class:`RunOutcome` (one per estimator ×
recording) so that a caller can show progress however it likes; the core prints
nothing. An estimator or body model that raises is reported as a failed outcome
with its reason and the run goes on with the others; a source that fails while
producing a recording fails the runs that needed it.

Where the runs are computed is an executor's business (:mod:`fusionlab.executors`:
this process by default, a process pool, Dask); the outcomes are the same and
come in the same order whichever runs them.

Seeds: repetition ``i`` of a stochastic source gets
:func:`repetition_seed` ``(scenario.seed, i)``, the same for every source, so the
sources of one scenario are paired by repetition.

Diagnostics: an estimator that describes its own run (``diagnostics_`` and
``divergence_``, :mod:`fusionlab.estimators.base`) has those figures added to the
run's metrics, per sensor's target, whatever ``[metrics] include`` selects; and a run
is flagged (:attr:`RunOutcome.flags`) when the estimator says it looks diverged, when
its inclination error grows without bound (:func:`growth_flag`), or when a joint
constraint doubts what it did (its ``warnings``, such as declared axes that fit the
motion poorly). The tables mark flagged runs and give the reasons.
"""

from __future__ import annotations

import inspect
import time
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from . import calibration
from . import quaternion as quat
from .analysis.metrics import (
    METRICS,
    MetricValue,
    evaluate_arm,
    evaluate_orientations,
    inclination_error,
)
from .constraints.metrics import constraint_metrics
from .constraints.stage import constrain_sensors, constraint_flags, sensor_segments
from .errors import FusionlabError, InputDataError
from .recording import GroundTruth, Recording
from .registry import Registry, get_registry
from .scenario.data import check_data_paths
from .scenario.model import ComponentSpec, Scenario
from .sources.base import FailedTrial

if TYPE_CHECKING:
    from .analysis.results import ScenarioResult
    from .executors import Executor, Ready, Task
    from .optical.calibration import ReferenceCalibration

FloatArray = NDArray[np.float64]


def repetition_seed(root: int, repetition: int) -> int:
    """The integer seed of repetition ``repetition`` under root seed ``root``."""
    return int(np.random.SeedSequence([root, repetition]).generate_state(1, np.uint32)[0])


@dataclass(frozen=True)
class RunOutcome:
    """One estimator on one recording: its metrics, or why it failed."""

    source: str
    trial: str
    repetition: int
    seed: int | None
    estimator: str
    metrics: tuple[MetricValue, ...] = ()
    error: str | None = None
    seconds: float = 0.0
    #: Groups the trial belongs to (``Recording.meta["groups"]``, e.g. BROAD's).
    groups: tuple[str, ...] = ()
    #: Which implementation computed the orientations, from the estimator's
    #: ``backend_``: ``"kernel"`` (compiled) or ``"reference"``; ``None`` when the
    #: estimator does not say (it has no compiled kernel of fusionlab's).
    backend: str | None = None
    #: Why the run looks diverged or doubtful, one sentence each naming the target
    #: (empty: it does not).
    flags: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class Plan:
    """How many runs a scenario makes and with which seeds."""

    seeds: tuple[int, ...]
    runs_per_source: Mapping[str, int] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return sum(self.runs_per_source.values())


def _instantiate(registry: Registry, spec: ComponentSpec) -> object:
    cls = registry.load(spec.kind, spec.name)  # type: ignore[arg-type]
    return cls(**dict(spec.params))


def plan_scenario(scenario: Scenario, registry: Registry | None = None) -> Plan:
    reg = registry or get_registry()
    check_data_paths(scenario, reg)  # a missing or empty file, named with its scenario key
    seeds = tuple(repetition_seed(scenario.seed, i) for i in range(scenario.repetitions))
    per_source = {}
    for spec in scenario.sources:
        source = _instantiate(reg, spec)
        per_source[spec.label] = source.count(seeds) * len(scenario.estimators)  # type: ignore[attr-defined]
    return Plan(seeds=seeds, runs_per_source=per_source)


def initial_orientation(recording: Recording, sensor: str, mode: str) -> FloatArray:
    """The (4,) orientation every estimator starts from (see ``Scenario.initial_orientation``)."""
    imu = recording.sensors[sensor]
    if mode == "static":
        return calibration.static_orientation(imu, max(recording.static_samples, 1))
    if mode == "accelerometer":
        return calibration.accelerometer_orientation(imu)
    if mode == "truth":
        truth = recording.truth
        if truth is None or sensor not in truth.sensor_orientations:
            raise InputDataError(
                f"initial_orientation = 'truth' needs the true orientation of sensor {sensor!r}, "
                f"which recording {recording.name!r} does not have"
            )
        q = np.asarray(truth.sensor_orientations[sensor], dtype=float)
        ok = np.all(np.isfinite(q), axis=1)
        if truth.valid is not None:
            # invalid reference samples (optical dropouts) carry placeholders
            ok &= np.asarray(truth.valid, dtype=bool)
        if not ok.any():
            raise InputDataError(f"recording {recording.name!r} has no valid true orientation of "
                                 f"sensor {sensor!r} to start from")
        # the first valid reference sample; a recording's reference may start late
        # (BROAD's begins seconds in, while the IMU still rests)
        return q[int(np.argmax(ok))]
    raise ValueError(f"unknown initial orientation mode {mode!r}")


#: What an estimator reported about its run on one sensor: its ``diagnostics_``
#: (name -> :class:`~fusionlab.estimators.base.Diagnostic`) and ``divergence_`` reasons.
SensorDiagnostics = tuple[Mapping[str, Any], tuple[str, ...]]


def estimate_sensors(estimator: object, recording: Recording, mode: str,
                     diagnostics: dict[str, SensorDiagnostics] | None = None) -> dict[str, FloatArray]:
    """Run one estimator over each sensor of a recording; sensor name -> (N, 4).

    A pseudo-estimator that works on ground truth (class attribute
    ``needs_truth = True``, such as ``angle-noise``) is given the whole recording
    through its ``estimate_recording(recording)`` method instead, and ``mode`` (the
    initial orientation) does not apply to it; its output is checked the same way.

    ``diagnostics``, when given, receives per sensor what the estimator reported
    about that sensor's run (``diagnostics_``, ``divergence_``), if it reports
    anything.
    """
    from_truth: Mapping[str, FloatArray] | None = None
    if getattr(estimator, "needs_truth", False):
        if recording.truth is None:
            raise InputDataError(f"{type(estimator).__name__} needs ground truth, and recording "
                                 f"{recording.name!r} has none")
        from_truth = estimator.estimate_recording(recording)  # type: ignore[attr-defined]
        missing = [name for name in recording.sensors if name not in from_truth]
        if missing:
            raise FusionlabError(f"returned no orientations for sensor(s) {', '.join(map(repr, missing))}")
    out = {}
    for name, imu in recording.sensors.items():
        if from_truth is not None:
            q = from_truth[name]
        else:
            q0 = initial_orientation(recording, name, mode)
            mag = imu.mag if getattr(estimator, "uses_magnetometer", False) else None
            q = estimator.estimate(imu.gyr, imu.acc, mag, rate=recording.rate, q0=q0)  # type: ignore[attr-defined]
        q = np.asarray(q, dtype=float)
        if q.shape != (len(imu), 4):
            raise FusionlabError(f"returned an array of shape {q.shape} for sensor {name!r}, "
                                 f"expected ({len(imu)}, 4)")
        if not np.all(np.isfinite(q)):
            first = int(np.argmax(~np.all(np.isfinite(q), axis=1)))
            raise FusionlabError(f"returned a non-finite quaternion for sensor {name!r} at sample {first}")
        out[name] = q
        if diagnostics is not None and from_truth is None:
            reported = getattr(estimator, "diagnostics_", None)
            reasons = tuple(getattr(estimator, "divergence_", ()) or ())
            if reported or reasons:
                diagnostics[name] = (dict(reported or {}), reasons)
    return out


def sensor_target(recording: Recording, sensor: str, body_model: object | None) -> str:
    """The metrics target of a sensor: its segment with a body model, else its name."""
    placement = recording.sensors[sensor].placement
    if body_model is not None and placement is not None:
        return placement.segment
    return sensor


def diagnostic_metrics(recording: Recording, reported: Mapping[str, SensorDiagnostics],
                       body_model: object | None) -> tuple[list[MetricValue], list[str]]:
    """The estimator's diagnostics as metrics, and its divergence reasons as flags.

    Diagnostics whose name is a metric of :data:`fusionlab.analysis.metrics.METRICS` are left
    out (a diagnostic must not pass for an error against the truth).
    """
    values, flags = [], []
    for sensor, (diag, reasons) in reported.items():
        target = sensor_target(recording, sensor, body_model)
        for name, d in diag.items():
            if name in METRICS:
                continue
            values.append(MetricValue(target, name, float(d.value), str(d.unit)))
        flags += [f"{target}: {r}" for r in reasons]
    return values, flags


#: Error-growth rule of :func:`growth_flag`: the mean inclination error over the last
#: tenth of the scored samples above this (deg) …
GROWTH_MIN_DEG = 10.0
#: … and above this many times the RMS inclination error over their first half.
GROWTH_FACTOR = 2.0


def growth_flag(recording: Recording, sensor_q: Mapping[str, FloatArray],
                body_model: object | None) -> list[str]:
    """Sensors whose inclination error grows without bound, as flags naming the target.

    The scored samples are those of the metrics (from the end of the still period,
    where the reference is valid). A sensor is flagged when the mean inclination
    error over the last tenth of them exceeds :data:`GROWTH_MIN_DEG` and
    :data:`GROWTH_FACTOR` times the RMS over their first half: the error ends far
    above where it started, which a filter that corrects the inclination does not
    do (strapdown integration does, by design). Sensors without a reference are
    skipped.
    """
    truth = recording.truth
    if truth is None:
        return []
    flags = []
    for name, q in sensor_q.items():
        ref = truth.sensor_orientations.get(name)
        if ref is None:
            continue
        mask = np.arange(len(q)) >= recording.static_samples
        if truth.valid is not None:
            mask &= np.asarray(truth.valid, dtype=bool)
        idx = np.flatnonzero(mask)
        if idx.size < 20:
            continue
        err = np.degrees(inclination_error(q[idx], np.asarray(ref, dtype=float)[idx]))
        late = float(np.mean(err[-max(1, idx.size // 10):]))
        early = float(np.sqrt(np.mean(err[: idx.size // 2] ** 2)))
        if late > GROWTH_MIN_DEG and late > GROWTH_FACTOR * early:
            flags.append(f"{sensor_target(recording, name, body_model)}: inclination error "
                         f"grows without bound ({late:.1f}° over the last tenth of the run, "
                         f"{early:.1f}° RMS over the first half)")
    return flags


def align_reference(truth: GroundTruth, sensor_q: Mapping[str, FloatArray], mode: str,
                    first: int) -> tuple[GroundTruth, list[MetricValue]]:
    """The truth with each sensor's reference aligned to its estimate, and what was found.

    ``mode`` is a :data:`~fusionlab.scenario.model.REFERENCE_ALIGNMENTS` value: the
    constant rotations of :func:`fusionlab.analysis.alignment.align_frames` are fitted by
    least squares over the scored samples (from ``first`` on, within
    ``truth.valid``) and applied to the whole reference. Reported per sensor:
    ``alignment_world`` and ``alignment_sensor`` (rotation angles, deg) and
    ``alignment_residual`` (RMS angle left after the fit, deg).
    """
    from .analysis.alignment import align_frames

    world = {"heading": "heading", "heading+sensor": "heading", "world": "full",
             "world+sensor": "full"}[mode]
    with_sensor = mode.endswith("+sensor")
    aligned = dict(truth.sensor_orientations)
    found = []
    for name, q in sensor_q.items():
        if name not in aligned:
            continue
        ref = aligned[name]
        mask = np.zeros(len(ref), dtype=bool)
        mask[first:] = True
        if truth.valid is not None:
            mask &= np.asarray(truth.valid, dtype=bool)
        fit = align_frames(q, ref, mask, world=world, sensor=with_sensor)
        aligned[name] = fit.apply(ref)
        found += [
            MetricValue(name, "alignment_world", float(np.degrees(quat.angle_between(fit.q_w, quat.IDENTITY))), "deg"),
            MetricValue(name, "alignment_sensor", float(np.degrees(quat.angle_between(fit.q_s, quat.IDENTITY))), "deg"),
            MetricValue(name, "alignment_residual", float(np.degrees(fit.residual_rms)), "deg"),
        ]
    return replace(truth, sensor_orientations=aligned), found


def solve_pose(recording: Recording, sensor_q: Mapping[str, FloatArray], body_model: object,
               calibration: ReferenceCalibration | None = None) -> Any:
    """Calibrate ``body_model`` and solve it over the recording.

    Sensors map to segments by their placement (else by name); the body model first
    adopts what it needs from the recording (e.g. measured segment lengths), then
    calibrates — on the first ``max(static_samples, 1)`` samples of each estimate in
    the declared starting pose, or, with a ``calibration`` against the reference
    (:func:`fusionlab.optical.calibration.calibrate_to_reference`), on its samples
    against the measured segment orientations, with the estimates turned into the
    reference's world. Returns the model's :class:`fusionlab.kinematics.Pose`.
    """
    segment_of = sensor_segments(recording)
    by_segment = {segment_of[name]: q for name, q in sensor_q.items()}
    adopt = getattr(body_model, "adopt_recording", None)
    if adopt is not None:
        adopt(recording)
    if calibration is None:
        n_static = max(recording.static_samples, 1)
        body_model.calibrate({seg: q[:n_static] for seg, q in by_segment.items()})  # type: ignore[attr-defined]
        return body_model.solve(by_segment, rate=recording.rate)  # type: ignore[attr-defined]
    calibrate = body_model.calibrate  # type: ignore[attr-defined]
    if "segment_orientations" not in inspect.signature(calibrate).parameters:
        raise FusionlabError(f"body model {type(body_model).__name__} cannot calibrate against a measured "
                             "reference (its calibrate() takes no segment_orientations)",
                             hint="use segment_calibration = 'starting-pose'")
    rows = calibration.samples
    truth = recording.truth
    assert truth is not None
    measured = {seg: np.asarray(q, dtype=float)[rows] for seg, q in truth.segment_orientations.items()
                if seg in getattr(body_model, "segments", ())}
    calibrate({seg: q[rows] for seg, q in calibration.by_segment.items()}, segment_orientations=measured)
    return body_model.solve(dict(calibration.by_segment), rate=recording.rate)  # type: ignore[attr-defined]


def _reference_metrics(recording: Recording) -> list[MetricValue]:
    """What the recording says about its own reference (an optical trial's clock
    offset, |ω| correlation and cluster residuals), as metrics of every run on it."""
    ref = recording.meta.get("reference")
    if not isinstance(ref, Mapping):
        return []
    out = []
    if isinstance(ref.get("clock_offset_s"), (int, float)):
        out.append(MetricValue("reference", "clock_offset", 1e3 * float(ref["clock_offset_s"]), "ms"))
    if isinstance(ref.get("sync_correlation"), (int, float)):
        out.append(MetricValue("reference", "sync_correlation", float(ref["sync_correlation"]), "1"))
    for seg, c in (ref.get("clusters") or {}).items():
        if isinstance(c, Mapping) and isinstance(c.get("residual_rms_m"), (int, float)):
            out.append(MetricValue(seg, "cluster_residual", 1e3 * float(c["residual_rms_m"]), "mm"))
    return out


@dataclass(frozen=True, eq=False)
class ArmScore:
    """One body-model run scored (:func:`score_arm`).

    Attributes
    ----------
    pose:
        The body model's :class:`~fusionlab.kinematics.Pose`.
    reference:
        segment -> (4,) the Euler-angle reference (the model's starting orientations).
    truth:
        The truth as compared: the recording's, with the joint positions relative to
        the shoulder when the recording says positions are scored so.
    first:
        First scored sample.
    metrics:
        The metrics (arm metrics, then the calibration's and the reference's).
    """

    pose: Any
    reference: Mapping[str, FloatArray]
    truth: GroundTruth
    first: int
    metrics: list[MetricValue]


def score_arm(recording: Recording, sensor_q: Mapping[str, FloatArray], body_model: object, *,
              segment_calibration: str = "auto") -> ArmScore:
    """Calibrate and solve ``body_model`` on one estimator's sensor orientations and score it.

    ``segment_calibration`` (:data:`fusionlab.scenario.model.SEGMENT_CALIBRATIONS`) says
    how the body model finds the sensors' mounts: from the declared starting pose,
    or against the reference on the recording's calibration window or over the whole
    trial (:mod:`fusionlab.optical.calibration`); the latter two add the fitted
    rotations per sensor (``alignment_world``: the world heading, deg;
    ``alignment_sensor``: the mount, deg; ``alignment_residual``: RMS angle left on the
    fit samples, deg; ``alignment_excitation``) and ``calibration_window`` (s), and
    scoring starts after the window. Positions are scored relative to
    ``recording.meta["position_origin"]`` when it names a joint.
    """
    from .optical.calibration import calibrate_to_reference, resolve

    truth = recording.truth
    if truth is None:
        raise InputDataError(f"recording {recording.name!r} has no ground truth to compare against")
    mode = resolve(segment_calibration, recording)
    calibration = None
    first = recording.static_samples
    found: list[MetricValue] = []
    if mode != "starting-pose":
        calibration = calibrate_to_reference(recording, sensor_q, mode)
        first = calibration.first
        for name, fit in calibration.fits.items():
            found += [
                MetricValue(name, "alignment_world", float(np.degrees(quat.angle_between(fit.q_w, quat.IDENTITY))), "deg"),
                MetricValue(name, "alignment_sensor", float(np.degrees(quat.angle_between(fit.q_s, quat.IDENTITY))), "deg"),
                MetricValue(name, "alignment_residual", float(np.degrees(fit.residual_rms)), "deg"),
                MetricValue(name, "alignment_excitation", float(fit.excitation), "1"),
            ]
        found.append(MetricValue("reference", "calibration_window", calibration.seconds, "s"))
    pose = solve_pose(recording, sensor_q, body_model, calibration)
    origin = recording.meta.get("position_origin")
    origin = origin if isinstance(origin, str) else None
    reference = {k: np.asarray(v, dtype=float)
                 for k, v in body_model.starting_orientations().items()}  # type: ignore[attr-defined]
    metrics = evaluate_arm(truth, pose, reference=reference, time=recording.time, first=first, origin=origin)
    compared = truth
    if origin is not None and origin in truth.joint_positions:
        at = np.asarray(truth.joint_positions[origin], dtype=float)
        compared = replace(truth, joint_positions={j: np.asarray(p, dtype=float) - at
                                                   for j, p in truth.joint_positions.items()})
    return ArmScore(pose, reference, compared, first, metrics + found + _reference_metrics(recording))


def evaluate_run(recording: Recording, sensor_q: Mapping[str, FloatArray],
                 body_model: object | None, *, alignment: str = "none",
                 segment_calibration: str = "auto") -> list[MetricValue]:
    """Metrics of one estimator's sensor orientations on one recording.

    ``alignment`` (orientation-only runs) first aligns the reference with each
    estimate (:func:`align_reference`) and adds what it found to the metrics.
    With a body model the run is :func:`score_arm` (``segment_calibration``).
    """
    if recording.truth is None:
        raise InputDataError(f"recording {recording.name!r} has no ground truth to compare against")
    if body_model is not None:
        return score_arm(recording, sensor_q, body_model, segment_calibration=segment_calibration).metrics
    first = recording.static_samples
    truth, found = recording.truth, []
    if alignment != "none":
        truth, found = align_reference(truth, sensor_q, alignment, first)
    return evaluate_orientations(truth, sensor_q, first=first, time=recording.time) + found


def run_scenario(scenario: Scenario, *, registry: Registry | None = None,
                 plan: Plan | None = None,
                 executor: Executor | str | None = None) -> Iterator[RunOutcome]:
    """Yield one :class:`RunOutcome` per estimator × recording, in a fixed order.

    The order is the serial one — source by source, recording by recording, the
    estimators in scenario order — whatever ``executor`` runs the runs, so the
    outcomes (every field but ``seconds``) do not depend on the executor or its
    number of workers.

    Parameters
    ----------
    scenario:
        What to run.
    registry:
        Component registry (default: the process-wide one). With a non-serial
        executor the components it resolves travel to the workers by pickling
        (by reference: their classes must be importable there); one that cannot
        is refused with a :class:`~fusionlab.errors.ParameterError` before
        anything runs.
    plan:
        Its plan (default: :func:`plan_scenario`).
    executor:
        A :class:`~fusionlab.executors.Executor`, an ``--executor`` spelling
        (:func:`~fusionlab.executors.parse_executor`) or ``None`` for the serial
        executor. One that is not started yet is started here and shut down when
        the generator finishes or is closed.

    Notes
    -----
    Recordings are produced by the sources in this process, lazily: at most
    :attr:`~fusionlab.executors.Executor.default_in_flight` runs (two per worker)
    are submitted and unfinished at a time, so a sweep keeps only a few
    recordings alive. A run that raises in a worker is a failed outcome with the
    reason, as in this process; so is a run whose worker died. On
    :class:`KeyboardInterrupt` queued runs are cancelled and the finished ones are
    still yielded before the interrupt propagates.
    """
    from .executors import SerialExecutor, ordered_map, parse_executor

    reg = registry or get_registry()
    plan = plan or plan_scenario(scenario, reg)
    if executor is None:
        ex: Executor = SerialExecutor()
    elif isinstance(executor, str):
        ex = parse_executor(executor)
    else:
        ex = executor
    jobs = tuple(_job(reg, scenario, spec) for spec in scenario.estimators)
    owned = not ex.started
    if not ex.in_process:
        ex.check_portable(jobs, "the scenario's estimators and body model (as resolved by the registry)")
    if owned:
        ex.start()
    clean = False
    try:
        if not ex.in_process:
            _check_workers(ex, jobs)
        for outcomes in ordered_map(ex, _tasks(reg, scenario, plan, jobs, ex)):
            yield from outcomes
        clean = True
    finally:
        if owned:
            ex.shutdown(cancel=not clean)


@dataclass(frozen=True)
class _Job:
    """Everything needed to run one estimator of a scenario on a recording (picklable)."""

    label: str
    estimator: type | None
    params: Mapping[str, Any]
    body: type | None
    body_params: Mapping[str, Any] | None  # None: no body model
    error: str | None  # why the estimator or its body model could not be loaded
    initial_orientation: str
    alignment: str
    metrics: tuple[str, ...]
    segment_calibration: str = "auto"
    #: (label, class, params) of each constraint method, applied in order.
    constraints: tuple[tuple[str, type, Mapping[str, Any]], ...] = ()


def _job(reg: Registry, scenario: Scenario, spec: ComponentSpec) -> _Job:
    body_spec = scenario.body_model_for(spec)
    est_cls = body_cls = None
    constraints: list[tuple[str, type, Mapping[str, Any]]] = []
    error = None
    try:
        est_cls = reg.load(spec.kind, spec.name)  # type: ignore[arg-type]
        if body_spec is not None:
            body_cls = reg.load(body_spec.kind, body_spec.name)  # type: ignore[arg-type]
        for c in spec.constraints:
            constraints.append((c.label, reg.load("constraint", c.name), dict(c.params)))
    except Exception as exc:  # noqa: BLE001 - the estimator's runs fail with this reason
        error = describe_error(exc)
    return _Job(spec.label, est_cls, dict(spec.params), body_cls,
                dict(body_spec.params) if body_spec is not None else None, error,
                scenario.initial_orientation, scenario.reference_alignment,
                tuple(scenario.metrics), scenario.segment_calibration, tuple(constraints))


def _accept(jobs: tuple[_Job, ...]) -> int:
    return len(jobs)


def _check_workers(ex: Executor, jobs: tuple[_Job, ...]) -> None:
    """Refuse, before the sweep, workers that cannot load the scenario's components."""
    try:
        ex.submit(_accept, jobs).result()
    except Exception as exc:
        raise FusionlabError(
            f"the workers of the {ex.describe()} executor cannot load the scenario's "
            f"components: {describe_error(exc)}",
            where="executor",
            hint="install fusionlab and the plugins the scenario uses where the workers run, "
            "or use the serial executor",
        ) from exc


class ReferenceWarning(UserWarning):
    """A recording whose reference is invalid for the whole trial (nothing to score)."""


def _check_reference(source: str, recording: Recording) -> None:
    """Warn if no scored sample of ``recording`` has a valid reference (its metrics are NaN)."""
    truth = recording.truth
    if truth is None or truth.valid is None:
        return
    if not np.any(np.asarray(truth.valid, dtype=bool)[recording.static_samples:]):
        warnings.warn(f"source {source!r}, trial {recording.name!r}: the reference is invalid for "
                      "every scored sample; the trial's metrics are NaN and the means leave it out",
                      ReferenceWarning, stacklevel=2)


def _tasks(reg: Registry, scenario: Scenario, plan: Plan, jobs: tuple[_Job, ...],
           ex: Executor) -> Iterator[Task | Ready]:
    """The runs as executor tasks, in the fixed order; recordings pulled one at a time."""
    from .executors import Ready, Task

    mode = ex.task_granularity
    if mode == "auto":  # whole recordings once they are plenty to keep every worker busy
        recordings = plan.total // max(1, len(jobs))
        mode = "recording" if recordings >= 4 * ex.workers else "run"
    if ex.in_process or mode == "run":
        chunks = [(j,) for j in jobs]
    else:
        chunks = [jobs]
    for src_spec in scenario.sources:
        source = _instantiate(reg, src_spec)
        seeds = list(plan.seeds)
        stochastic = bool(getattr(source, "stochastic", False))
        n_expected = source.count(seeds)  # type: ignore[attr-defined]
        produced = 0
        recordings = iter(source.trials(seeds))  # type: ignore[attr-defined]
        while produced < n_expected:
            seed = seeds[produced] if stochastic and produced < len(seeds) else None
            try:
                recording = next(recordings)
            except StopIteration:
                break
            except Exception as exc:  # noqa: BLE001 - a failing source fails its own runs only
                reason = f"source {src_spec.label!r} failed: {describe_error(exc)}"
                yield Ready([RunOutcome(src_spec.label, f"#{rep}", rep, None, j.label, error=reason)
                             for rep in range(produced, n_expected) for j in jobs])
                break
            if isinstance(recording, FailedTrial):  # one bad trial; the source goes on
                yield Ready([RunOutcome(src_spec.label, recording.name, produced, seed, j.label,
                                        error=recording.reason) for j in jobs])
                produced += 1
                continue
            _check_reference(src_spec.label, recording)
            if stochastic and isinstance(recording.meta.get("seed"), int):
                # a source that makes several recordings per seed (simulated subjects) says which
                seed = int(recording.meta["seed"])
            run = _RunKey(src_spec.label, recording.name, produced, seed,
                          tuple(str(g) for g in recording.meta.get("groups", ())))
            shared = recording if ex.in_process else ex.put(recording)
            del recording  # from here on only the tasks hold it
            for chunk in chunks:
                yield Task(_run_jobs, (chunk, run, shared), fallback=partial(_lost, chunk, run))
            del shared
            produced += 1


@dataclass(frozen=True)
class _RunKey:
    """The identity of one recording's runs (what an outcome reports besides metrics)."""

    source: str
    trial: str
    repetition: int
    seed: int | None
    groups: tuple[str, ...]


def _run_jobs(jobs: tuple[_Job, ...], run: _RunKey, recording: Recording) -> list[RunOutcome]:
    """The task a worker runs: each job on the recording, in order."""
    return [_run_one(job, run, recording) for job in jobs]


def _lost(jobs: tuple[_Job, ...], run: _RunKey, exc: BaseException) -> list[RunOutcome]:
    """Failed outcomes for a task that did not return (its worker died, its data did not arrive)."""
    reason = f"worker failed: {describe_error(exc)}"
    return [RunOutcome(run.source, run.trial, run.repetition, run.seed, job.label, error=reason,
                       groups=run.groups) for job in jobs]


def _run_one(job: _Job, run: _RunKey, recording: Recording) -> RunOutcome:
    start = time.perf_counter()

    def failed(reason: str) -> RunOutcome:
        return RunOutcome(run.source, run.trial, run.repetition, run.seed, job.label, error=reason,
                          seconds=time.perf_counter() - start, groups=run.groups)

    if job.error is not None:
        return failed(job.error)
    backend = None
    try:
        estimator = job.estimator(**job.params)  # type: ignore[misc]
        body = job.body(**job.body_params) if job.body is not None else None  # type: ignore[arg-type]
        constraints = [(label, cls(**params)) for label, cls, params in job.constraints]
        reported: dict[str, SensorDiagnostics] = {}
        sensor_q = estimate_sensors(estimator, recording, job.initial_orientation, reported)
        backend = getattr(estimator, "backend_", None)
        sensor_q, corrections = constrain_sensors(constraints, recording, sensor_q, body)
        metrics = evaluate_run(recording, sensor_q, body, alignment=job.alignment,
                               segment_calibration=job.segment_calibration)
        diag, flags = diagnostic_metrics(recording, reported, body)
        flags += growth_flag(recording, sensor_q, body)
        if corrections:
            definitions = body.joint_definitions()  # type: ignore[union-attr]
            metrics += constraint_metrics(recording, corrections, definitions)
            flags += constraint_flags(corrections, definitions)
    except Exception as exc:  # noqa: BLE001 - reported in the table, never fatal
        return failed(describe_error(exc))
    metrics = included(metrics, job.metrics)
    return RunOutcome(run.source, run.trial, run.repetition, run.seed, job.label,
                      tuple(metrics) + tuple(diag), seconds=time.perf_counter() - start,
                      groups=run.groups, backend=backend, flags=tuple(flags))


def included(metrics: list[MetricValue], include: tuple[str, ...]) -> list[MetricValue]:
    """The metrics a scenario's ``[metrics] include`` keeps (all when empty); what the
    reference and its alignment were (``applies_to == "reference"``) is kept always."""
    if not include:
        return metrics
    return [m for m in metrics if m.metric in include
            or (m.metric in METRICS and METRICS[m.metric].applies_to == "reference")]


def describe_error(exc: BaseException) -> str:
    """One-line reason for a failed run: the structured message, or type and text."""
    if isinstance(exc, FusionlabError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


#: Keys of :func:`compare`'s overrides: the ``[scenario]`` table's, and ``data``.
OVERRIDES: tuple[str, ...] = ("name", "description", "repetitions", "seed", "initial_orientation", "baseline",
                              "reference_alignment", "paired", "baseline_source", "data")


def compare(scenario: Any, /, *, registry: Registry | None = None,
            executor: Executor | str | None = None, workers: int | None = None,
            progress: Any = None, **overrides: Any) -> ScenarioResult:
    """Run a scenario from Python, as ``fusionlab compare`` does, and return its result.

    Parameters
    ----------
    scenario:
        A scenario file (``str`` or path), its parsed TOML document (a mapping), or a
        :class:`~fusionlab.scenario.Scenario`.
    registry:
        Component registry (default: the process-wide one, with every plugin).
    executor:
        Where the runs are computed, as ``--executor``
        (:func:`fusionlab.executors.parse_executor`); default this process. A
        script using process workers needs the usual ``if __name__ == "__main__":``
        guard.
    workers:
        Worker processes, as ``--workers``.
    progress:
        ``progress(outcomes, total)`` wrapping the iterator of
        :class:`RunOutcome` (to show progress), or ``None``.
    **overrides:
        Keys of the file's ``[scenario]`` table (``repetitions=2``, ``seed=7``,
        ``baseline="kf"``, …), validated as if the file said so, and ``data=DIR``
        (every source that reads files reads DIR, as ``--data``). Any other key is
        an error naming the closest valid one.

    Returns
    -------
    ScenarioResult
        Every run's outcome (:class:`fusionlab.analysis.results.ScenarioResult`), with
        ``tables()``, ``rows()``, ``to_pandas()`` and
        ``write(DIR)``; a short ``repr`` and an HTML one for notebooks.

    Warns
    -----
    FusionlabWarning
        An estimator failed in every run (its reasons are in ``failures()``).

    Raises
    ------
    ScenarioError, ParameterError
        A scenario (or an override) that does not validate, before anything runs.
    """
    import warnings

    from .analysis.results import ScenarioResult
    from .errors import FusionlabWarning
    from .executors import parse_executor

    reg = registry or get_registry()
    loaded = _scenario_with_overrides(scenario, overrides, reg)
    ex = parse_executor(executor, workers) if not hasattr(executor, "submit") else executor
    plan = plan_scenario(loaded, reg)
    outcomes: Any = run_scenario(loaded, registry=reg, plan=plan, executor=ex)
    if progress is not None:
        outcomes = progress(outcomes, plan.total)
    result = ScenarioResult(loaded, plan, list(outcomes))
    if loaded.tuning is not None:
        from .analysis.tuning import tune_scenario

        result.tuning = tune_scenario(loaded, plan, registry=reg)
    everywhere = result.failed_everywhere()
    if everywhere:
        warnings.warn(f"{loaded.name}: failed in every run: {', '.join(everywhere)} (see failures())",
                      FusionlabWarning, stacklevel=2)
    return result


def _scenario_with_overrides(scenario: Any, overrides: Mapping[str, Any], reg: Registry) -> Scenario:
    """The scenario :func:`compare` runs: loaded, overridden and validated."""
    import os
    from difflib import get_close_matches

    from .errors import ParameterError
    from .scenario import load_scenario, parse_scenario, with_data

    for key in overrides:
        if key not in OVERRIDES:
            close = get_close_matches(key, OVERRIDES, n=1, cutoff=0.5)
            raise ParameterError(f"compare() has no override {key!r}",
                                 hint=f"did you mean {close[0]!r}?" if close else "overrides: " + ", ".join(OVERRIDES))
    head = {k: v for k, v in overrides.items() if k != "data"}
    if isinstance(scenario, Scenario):
        doc, file = scenario.raw, scenario.path or "<scenario>"
        if head and not doc:
            raise ParameterError("overrides need the scenario's document (Scenario.raw), and this one has none",
                                 hint="pass the scenario file or its parsed TOML instead")
        loaded = scenario
    elif isinstance(scenario, (str, os.PathLike)):
        loaded = load_scenario(scenario, registry=reg)
        doc, file = loaded.raw, str(scenario)
    elif isinstance(scenario, Mapping):
        doc, file = scenario, "<scenario>"
        loaded = parse_scenario(doc, registry=reg)
    else:
        raise ParameterError(f"compare() takes a scenario file, its parsed TOML (a mapping) or a Scenario, "
                             f"got {type(scenario).__name__}")
    if head:
        table = doc.get("scenario", {})
        loaded = parse_scenario({**doc, "scenario": {**(table if isinstance(table, Mapping) else {}), **head}},
                                file=file, registry=reg)
    if "data" in overrides:
        loaded = with_data(loaded, overrides["data"], registry=reg)
    return loaded
