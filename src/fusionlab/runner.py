"""Run a scenario: every estimator on every recording of every source.

:func:`run_scenario` is a generator of :class:`RunOutcome` (one per estimator ×
recording) so that a caller can show progress however it likes; the core prints
nothing. An estimator or body model that raises is reported as a failed outcome
with its reason and the run goes on with the others; a source that fails while
producing a recording fails the runs that needed it.

Seeds: repetition ``i`` of a stochastic source gets
:func:`repetition_seed` ``(scenario.seed, i)``, the same for every source, so the
sources of one scenario are paired by repetition.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from . import calibration
from . import quaternion as quat
from .errors import FusionlabError, InputDataError
from .metrics import MetricValue, evaluate_arm, evaluate_orientations
from .recording import GroundTruth, Recording
from .registry import Registry, get_registry
from .scenario.model import ComponentSpec, Scenario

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


def estimate_sensors(estimator: object, recording: Recording, mode: str) -> dict[str, FloatArray]:
    """Run one estimator over each sensor of a recording; sensor name -> (N, 4)."""
    out = {}
    for name, imu in recording.sensors.items():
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
    return out


def align_reference(truth: GroundTruth, sensor_q: Mapping[str, FloatArray], mode: str,
                    first: int) -> tuple[GroundTruth, list[MetricValue]]:
    """The truth with each sensor's reference aligned to its estimate, and what was found.

    ``mode`` is a :data:`~fusionlab.scenario.model.REFERENCE_ALIGNMENTS` value: the
    constant rotations of :func:`fusionlab.alignment.align_frames` are fitted by
    least squares over the scored samples (from ``first`` on, within
    ``truth.valid``) and applied to the whole reference. Reported per sensor:
    ``alignment_world`` and ``alignment_sensor`` (rotation angles, deg) and
    ``alignment_residual`` (RMS angle left after the fit, deg).
    """
    from .alignment import align_frames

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


def evaluate_run(recording: Recording, sensor_q: Mapping[str, FloatArray],
                 body_model: object | None, *, alignment: str = "none") -> list[MetricValue]:
    """Metrics of one estimator's sensor orientations on one recording.

    ``alignment`` (orientation-only runs) first aligns the reference with each
    estimate (:func:`align_reference`) and adds what it found to the metrics.
    """
    if recording.truth is None:
        raise InputDataError(f"recording {recording.name!r} has no ground truth to compare against")
    first = recording.static_samples
    if body_model is None:
        truth, found = recording.truth, []
        if alignment != "none":
            truth, found = align_reference(truth, sensor_q, alignment, first)
        return evaluate_orientations(truth, sensor_q, first=first, time=recording.time) + found
    by_segment = {}
    for name, q in sensor_q.items():
        placement = recording.sensors[name].placement
        by_segment[placement.segment if placement is not None else name] = q
    n_static = max(recording.static_samples, 1)
    body_model.calibrate({seg: q[:n_static] for seg, q in by_segment.items()})  # type: ignore[attr-defined]
    pose = body_model.solve(by_segment, rate=recording.rate)  # type: ignore[attr-defined]
    return evaluate_arm(
        recording.truth, pose, reference=body_model.starting_orientations(),  # type: ignore[attr-defined]
        time=recording.time, first=first,
    )


def run_scenario(scenario: Scenario, *, registry: Registry | None = None,
                 plan: Plan | None = None) -> Iterator[RunOutcome]:
    """Yield one :class:`RunOutcome` per estimator × recording, in a fixed order."""
    reg = registry or get_registry()
    plan = plan or plan_scenario(scenario, reg)
    for src_spec in scenario.sources:
        source = _instantiate(reg, src_spec)
        seeds = list(plan.seeds)
        stochastic = bool(getattr(source, "stochastic", False))
        n_expected = source.count(seeds)  # type: ignore[attr-defined]
        produced = 0
        recordings = iter(source.recordings(seeds))  # type: ignore[attr-defined]
        while produced < n_expected:
            seed = seeds[produced] if stochastic and produced < len(seeds) else None
            try:
                recording = next(recordings)
            except StopIteration:
                break
            except Exception as exc:  # noqa: BLE001 - a failing source fails its own runs only
                reason = f"source {src_spec.label!r} failed: {describe_error(exc)}"
                for rep in range(produced, n_expected):
                    for est_spec in scenario.estimators:
                        yield RunOutcome(src_spec.label, f"#{rep}", rep, None, est_spec.label, error=reason)
                break
            for est_spec in scenario.estimators:
                yield _run_one(reg, scenario, src_spec.label, recording, produced, seed, est_spec)
            produced += 1


def _run_one(reg: Registry, scenario: Scenario, source: str, recording: Recording, rep: int,
             seed: int | None, est_spec: ComponentSpec) -> RunOutcome:
    start = time.perf_counter()
    groups = tuple(str(g) for g in recording.meta.get("groups", ()))
    try:
        estimator = _instantiate(reg, est_spec)
        sensor_q = estimate_sensors(estimator, recording, scenario.initial_orientation)
        body_spec = scenario.body_model_for(est_spec)
        body = _instantiate(reg, body_spec) if body_spec is not None else None
        metrics = evaluate_run(recording, sensor_q, body, alignment=scenario.reference_alignment)
    except Exception as exc:  # noqa: BLE001 - reported in the table, never fatal
        return RunOutcome(source, recording.name, rep, seed, est_spec.label, error=describe_error(exc),
                          seconds=time.perf_counter() - start, groups=groups)
    if scenario.metrics:
        metrics = [m for m in metrics if m.metric in scenario.metrics]
    return RunOutcome(source, recording.name, rep, seed, est_spec.label, tuple(metrics),
                      seconds=time.perf_counter() - start, groups=groups)


def describe_error(exc: BaseException) -> str:
    """One-line reason for a failed run: the structured message, or type and text."""
    if isinstance(exc, FusionlabError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"
