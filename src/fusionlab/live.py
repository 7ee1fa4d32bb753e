"""The live pipeline: stream → estimators → constraints → body model, one sample at a time.

:class:`LivePipeline` consumes the :class:`~fusionlab.stream.StreamSample` objects a
live source yields (the MTx hardware, its emulator, a replayed file) and yields one
:class:`LiveFrame` per step: for every estimator the current orientation of every
sensor (quaternion and ZYX Euler angles in degrees) and, with a body model, the
joint positions (elbow and wrist for ``upper-limb``), plus the stream's rate,
sample counter, dropped samples and checksum errors. A renderer (the terminal
readout in :mod:`fusionlab.cli.live`) draws frames; this module does not import
rich.

The start of the stream is the still period in the declared starting pose
(``static_seconds``). Its samples are collected first; when it is complete

1. every sensor's initial orientation is computed once from the still samples with
   :func:`fusionlab.calibration.static_orientation` (mean accelerometer for
   inclination, mean magnetometer direction for heading whenever the stream has a
   magnetometer, in µT or in a device's normalised units alike: a live MTx and the
   replay of its recording start from the same heading) and every estimator is
   reset to it; a still period that was not still
   (:func:`fusionlab.calibration.check_still`) is warned about
   (:class:`~fusionlab.calibration.StillPeriodWarning`) or refused (``on_motion``);
2. the estimators run over the collected samples, and the body model is calibrated
   on their estimates over the still period (:meth:`BodyModel.calibrate`);
3. from then on each sample goes through the estimators and the body model online.

This is exactly the batch path (``Estimator.estimate`` with the same ``q0`` over the
whole stream, then ``BodyModel.calibrate`` on the still period and ``solve``), one
sample at a time.

Joint constraints (``constraints``, :mod:`fusionlab.constraints`): each chain of
constraint methods runs online on every estimator's orientations, between the
estimator and the body model, as an extra "estimator" labelled
``"<estimator> + <chain>"`` with its own body model — as the runner does in batch
(:func:`fusionlab.constraints.stage.constrain_sensors`). The methods are reset with
the body model's joints when the still period completes and see every sample from
the first. When the stream ends, what a chain doubts or could not do over the whole
run (its methods' ``warnings`` and ``failures``: declared axes that fit the motion
poorly, an axis never identified) is warned about (:class:`~fusionlab.errors.FusionlabWarning`,
naming the chain), so the summary lists it; a run stopped early does not get it.

Frames: while the still period is being collected, each sample yields a frame with
``phase == "calibrating"`` (no estimates yet, ``calibration_progress`` in [0, 1]).
When it completes, the collected samples yield their ``"running"`` frames in a
burst, and every later sample yields one. So every sample has exactly one
``"running"`` frame, in order.

An estimator (or its body model) that raises, or returns a non-finite orientation,
is marked failed with the reason from that sample on; the others go on.

Rates: ``LiveFrame.rate`` is measured from the stream itself (Δcounter / Δtime over
the last ``rate_window`` samples; the device's clock, so it shows the configured
rate and exposes a source whose time and counter disagree); ``arrival_rate`` is
samples per second of host time over the same window (whether the host keeps up;
large for an unpaced replay).
"""

from __future__ import annotations

import copy
import math
import time as _time
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from . import quaternion as quat
from .calibration import StillCheck, StillPeriodWarning, check_still, static_orientation
from .constraints.base import Constraint
from .errors import FusionlabError, FusionlabWarning, InputDataError, ParameterError
from .estimators.base import Estimator
from .kinematics.base import BodyModel
from .recording import ImuData
from .stream import StreamSample
from .validation import check_number

FloatArray = NDArray[np.float64]

__all__ = [
    "EstimatorState",
    "LiveFrame",
    "LivePipeline",
    "LiveSummary",
    "limit_duration",
    "paced",
]


def _frozen(mapping: Mapping) -> Mapping:
    return MappingProxyType(dict(mapping))


@dataclass(frozen=True, eq=False)
class EstimatorState:
    """One estimator's output at one sample.

    Attributes
    ----------
    orientations:
        sensor name -> (4,) quaternion (w, x, y, z), sensor→ENU. Empty while the
        still period is collected and after a failure.
    euler_deg:
        sensor name -> (3,) aerospace ZYX Euler angles of ``orientations``, degrees,
        ordered (about x = roll, about y = pitch, about z = yaw).
    joints:
        joint name -> (3,) position, metres, world frame (ENU, shoulder at the
        origin for ``upper-limb``); empty without a body model.
    failure:
        Why the estimator stopped (``"sensor 'forearm', counter 57: RuntimeError:
        …"``), or ``None`` while it runs.
    """

    orientations: Mapping[str, FloatArray] = field(default_factory=dict)
    euler_deg: Mapping[str, FloatArray] = field(default_factory=dict)
    joints: Mapping[str, FloatArray] = field(default_factory=dict)
    failure: str | None = None

    @property
    def failed(self) -> bool:
        return self.failure is not None


@dataclass(frozen=True, eq=False)
class LiveFrame:
    """What the pipeline knows after one sample.

    Attributes
    ----------
    phase:
        ``"calibrating"`` while the still period is collected, then ``"running"``.
    calibration_progress:
        Fraction of the still period collected, [0, 1] (1 once running).
    time:
        The sample's stream time, s (from the source: counter × period).
    elapsed:
        ``time`` minus the first sample's time, s.
    counter:
        The sample's (unwrapped) counter.
    samples:
        Number of samples this frame accounts for (1-based index of the sample).
    sensors:
        Sensor names in stream order.
    segments:
        sensor name -> body segment it is mapped to (empty without a body model).
    estimators:
        estimator label -> :class:`EstimatorState`, in the order given.
    device_orientations:
        sensor name -> (4,) orientation the device itself sent, for sensors that
        send one.
    rate:
        Measured sample rate, Hz (Δcounter / Δtime over the recent window; the
        nominal rate until two samples have arrived).
    nominal_rate:
        The rate the source reports in its status, Hz (NaN if unknown).
    arrival_rate:
        Samples per second of host time over the recent window (NaN until known).
    dropped_samples, checksum_errors, bytes_skipped:
        The source's running totals (:class:`~fusionlab.stream.StreamStatus`).
    missing_counters:
        Counter values skipped between consecutive samples, as seen by the pipeline.
    magnetometer_unit:
        Unit of the stream's magnetometer samples (``"uT"`` or the device's own).
    """

    phase: Literal["calibrating", "running"]
    calibration_progress: float
    time: float
    elapsed: float
    counter: int
    samples: int
    sensors: tuple[str, ...]
    segments: Mapping[str, str]
    estimators: Mapping[str, EstimatorState]
    device_orientations: Mapping[str, FloatArray]
    rate: float
    nominal_rate: float
    arrival_rate: float
    dropped_samples: int
    checksum_errors: int
    bytes_skipped: int
    missing_counters: int
    magnetometer_unit: str

    @property
    def lost_samples(self) -> int:
        """Samples lost as far as anyone can tell: the larger of the source's
        ``dropped_samples`` and the pipeline's ``missing_counters``."""
        return max(self.dropped_samples, self.missing_counters)


@dataclass(frozen=True, eq=False)
class LiveSummary:
    """The end of a live run.

    Attributes
    ----------
    samples:
        Samples processed.
    duration:
        Stream time from the first to the last sample, s.
    counter:
        Last sample counter (``None`` if no sample arrived).
    rate:
        Last measured rate, Hz.
    dropped_samples, checksum_errors, bytes_skipped, missing_counters:
        Final totals (see :class:`LiveFrame`).
    final_orientations:
        estimator label -> sensor name -> (4,) last orientation (running estimators).
    final_joints:
        estimator label -> joint name -> (3,) last position, m.
    failures:
        estimator label -> reason, for the estimators that failed.
    estimators:
        All estimator labels, in order.
    interrupted:
        True if the run was stopped (Ctrl-C) before the stream ended.
    calibrated:
        True if the still period completed and estimation started.
    warnings:
        What the stream and the pipeline warned about during the run (a truncated
        file, motion in the still period, …), one line each, in order.
    error:
        The error that ended the run (a pulled cable, a timeout), or ``None``.
    """

    samples: int
    duration: float
    counter: int | None
    rate: float
    dropped_samples: int
    checksum_errors: int
    bytes_skipped: int
    missing_counters: int
    final_orientations: Mapping[str, Mapping[str, FloatArray]]
    final_joints: Mapping[str, Mapping[str, FloatArray]]
    failures: Mapping[str, str]
    estimators: tuple[str, ...]
    interrupted: bool = False
    calibrated: bool = False
    warnings: tuple[str, ...] = ()
    error: str | None = None

    @property
    def lost_samples(self) -> int:
        return max(self.dropped_samples, self.missing_counters)

    @property
    def ending(self) -> str:
        """How the run ended: ``"stream ended"``, ``"interrupted"`` or ``"stopped by an error"``."""
        if self.error is not None:
            return "stopped by an error"
        return "interrupted" if self.interrupted else "stream ended"

    @classmethod
    def from_frame(
        cls,
        frame: LiveFrame | None,
        *,
        estimators: Iterable[str] = (),
        interrupted: bool = False,
        warnings: Iterable[str] = (),
        error: str | None = None,
    ) -> LiveSummary:
        """The summary a run ending with ``frame`` (``None``: no sample) gives."""
        if frame is None:
            return cls(0, 0.0, None, float("nan"), 0, 0, 0, 0, {}, {}, {}, tuple(estimators),
                       interrupted, False, tuple(warnings), error)
        return cls(
            samples=frame.samples,
            duration=frame.elapsed,
            counter=frame.counter,
            rate=frame.rate,
            dropped_samples=frame.dropped_samples,
            checksum_errors=frame.checksum_errors,
            bytes_skipped=frame.bytes_skipped,
            missing_counters=frame.missing_counters,
            final_orientations=_frozen({k: s.orientations for k, s in frame.estimators.items()
                                        if not s.failed and s.orientations}),
            final_joints=_frozen({k: s.joints for k, s in frame.estimators.items()
                                  if not s.failed and s.joints}),
            failures=_frozen({k: s.failure for k, s in frame.estimators.items() if s.failed}),
            estimators=tuple(frame.estimators),
            interrupted=interrupted,
            calibrated=frame.phase == "running",
            warnings=tuple(warnings),
            error=error,
        )


class LivePipeline:
    """Online estimators (and a body model) over a live stream; see the module docstring.

    Parameters
    ----------
    estimators:
        label -> :class:`~fusionlab.estimators.base.Estimator` (online ones). Each
        is copied per sensor (``copy.deepcopy``), so one instance serves every
        sensor; the instances given are not modified.
    body_model:
        A :class:`~fusionlab.kinematics.base.BodyModel`, copied per estimator, or
        ``None`` for orientations only.
    static_seconds:
        Length of the still period in the starting pose at the start of the
        stream, s (>= 0; at least one sample is always used). Default 2.0. With
        a known nominal rate the still period is the first
        ``max(1, round(static_seconds · rate))`` counter values; otherwise the
        samples whose stream time is below ``static_seconds``.
    segments:
        sensor name -> body segment, or ``None``: sensors named after the body
        model's segments map to them; otherwise, with as many sensors as segments,
        the stream's sensor order gives the segments proximal first (on an Xbus
        Master the first MTx on the bus is the upper arm).
    rate_window:
        Samples over which ``rate`` and ``arrival_rate`` are measured (>= 2).
        Default 50.
    clock:
        Host clock for ``arrival_rate``, s. Default :func:`time.monotonic`.
    on_motion:
        A still period in which a sensor moves (:func:`~fusionlab.calibration.check_still`):
        ``"warn"`` (default: a :class:`~fusionlab.calibration.StillPeriodWarning`,
        the run goes on) or ``"refuse"`` (an :class:`~fusionlab.errors.InputDataError`
        ends the run). :attr:`still_checks` holds each sensor's measures after calibration.
    constraints:
        chain label -> sequence of online :class:`~fusionlab.constraints.Constraint`
        methods applied in order (copied per estimator; the instances given are not
        modified), or ``None``. Needs a body model that declares the joints.
    """

    def __init__(
        self,
        estimators: Mapping[str, Estimator],
        body_model: BodyModel | None = None,
        *,
        static_seconds: float = 2.0,
        segments: Mapping[str, str] | None = None,
        rate_window: int = 50,
        clock: Callable[[], float] = _time.monotonic,
        on_motion: Literal["warn", "refuse"] = "warn",
        constraints: Mapping[str, Sequence[Constraint]] | None = None,
    ):
        if not isinstance(estimators, Mapping) or not estimators:
            raise ParameterError("estimators must be a non-empty mapping of label -> Estimator")
        for label, est in estimators.items():
            if not isinstance(est, Estimator):
                raise ParameterError(f"estimator {label!r} is not an Estimator: {est!r}")
            if not est.online:
                raise ParameterError(
                    f"estimator {label!r} ({type(est).__name__}) is offline (non-causal) and "
                    "cannot run live", hint="pick an online estimator")
        if body_model is not None and not isinstance(body_model, BodyModel):
            raise ParameterError(f"body_model is not a BodyModel: {body_model!r}")
        check_number("static_seconds", static_seconds, low=0.0)
        if isinstance(rate_window, bool) or not isinstance(rate_window, int) or rate_window < 2:
            raise ParameterError(f"rate_window must be an integer >= 2, got {rate_window!r}")
        if on_motion not in ("warn", "refuse"):
            raise ParameterError(f"on_motion must be 'warn' or 'refuse', got {on_motion!r}")
        chains = dict(constraints or {})
        for label, chain in chains.items():
            if isinstance(chain, Constraint) or not chain or not all(isinstance(c, Constraint) for c in chain):
                raise ParameterError(f"constraints[{label!r}] must be a non-empty sequence of Constraint "
                                     f"methods, got {chain!r}")
            offline = [c for c in chain if not c.online]
            if offline:
                raise ParameterError(f"constraint {type(offline[0]).__name__} in {label!r} is offline "
                                     "(non-causal) and cannot run live")
        if chains and body_model is None:
            raise ParameterError("constraints need a body model that declares the joints")
        self.estimators = dict(estimators)
        self.constraints = {label: tuple(chain) for label, chain in chains.items()}
        #: Every label a frame reports: each estimator, followed by it with each constraint chain.
        self.labels: tuple[str, ...] = tuple(
            x for e in self.estimators for x in (e, *(f"{e} + {c}" for c in self.constraints)))
        self.body_model = body_model
        self.static_seconds = static_seconds
        self.segments = None if segments is None else dict(segments)
        self.rate_window = rate_window
        self.clock = clock
        self.on_motion = on_motion
        self.last_frame: LiveFrame | None = None
        self.still_checks: dict[str, StillCheck] = {}

    # -- public ---------------------------------------------------------------------

    def run(self, samples: Iterable[StreamSample]) -> Iterator[LiveFrame]:
        """Consume ``samples`` and yield :class:`LiveFrame` objects (see the module docstring).

        If the stream ends during the still period, the samples collected so far
        are the still period.
        """
        self._start()
        buffer: list[StreamSample] = []
        calibrated = False
        for sample in samples:
            self._observe(sample)
            if not calibrated:
                if not self._in_still_period(sample):
                    yield from self._calibrate(buffer)
                    calibrated = True
                else:
                    buffer.append(sample)
                    yield self._calibrating_frame(sample, len(buffer))
                    continue
            yield self._running_frame(sample, self._estimate(sample))
        if not calibrated and buffer:
            yield from self._calibrate(buffer)
        self._report_constraints()

    __call__ = run

    def summary(self, *, interrupted: bool = False) -> LiveSummary:
        """Summary of the run so far (from the last frame yielded)."""
        return LiveSummary.from_frame(self.last_frame, estimators=self.labels,
                                      interrupted=interrupted)

    # -- state ----------------------------------------------------------------------

    def _start(self) -> None:
        self._sensors: tuple[str, ...] = ()
        self._segment_of: dict[str, str] = {}
        self._first: StreamSample | None = None
        self._n_static: int | None = None
        self._window: deque[tuple[int, float, float]] = deque(maxlen=self.rate_window)
        self._missing = 0
        self._prev_counter: int | None = None
        self._received = 0
        self._emitted = 0
        self._run_rate = float("nan")
        self._instances: dict[str, dict[str, Estimator]] = {}
        self._chains: dict[str, tuple[str, tuple[Constraint, ...]]] = {}  # label -> (estimator, methods)
        self._bodies: dict[str, BodyModel] = {}
        self._failures: dict[str, tuple[int, str]] = {}
        self._current: dict[str, dict[str, FloatArray]] = {}
        self.last_frame = None
        self.still_checks = {}

    def _observe(self, sample: StreamSample) -> None:
        """Bookkeeping every sample gets on arrival: sensors, counters, rates."""
        self._received += 1
        if self._first is None:
            self._first = sample
            self._sensors = tuple(sample.sensors)
            if not self._sensors:
                raise InputDataError("the stream's first sample has no sensors", where="counter "
                                     f"{sample.counter}")
            if self.body_model is not None:
                self._segment_of = self._map_segments(self._sensors)
            nominal = sample.status.rate
            if _valid_rate(nominal):
                self._n_static = max(1, round(self.static_seconds * nominal))
        missing = [s for s in self._sensors if s not in sample.sensors]
        if missing:
            raise InputDataError(f"sample has no reading of sensor {missing[0]!r}",
                                 where=f"counter {sample.counter}")
        if self._prev_counter is not None and sample.counter > self._prev_counter + 1:
            self._missing += sample.counter - self._prev_counter - 1
        self._prev_counter = sample.counter
        self._window.append((sample.counter, float(sample.time), float(self.clock())))

    def _map_segments(self, sensors: tuple[str, ...]) -> dict[str, str]:
        # a model's own segments (an optional trunk is one); a trunk without a sensor is held
        segments = tuple(self.body_model.segments)  # type: ignore[union-attr]
        wanted = tuple(s for s in segments if s != "trunk" or s in sensors)
        if self.segments is not None:
            unknown = [s for s in self.segments if s not in sensors]
            if unknown:
                raise InputDataError(f"segments names sensor {unknown[0]!r}, which the stream does "
                                     f"not have (it has {', '.join(map(repr, sensors))})")
            mapping = dict(self.segments)
        elif all(seg in sensors for seg in wanted):
            mapping = {seg: seg for seg in wanted}
        elif len(sensors) == len(wanted):
            mapping = dict(zip(sensors, wanted, strict=True))
        else:
            raise InputDataError(
                f"the body model needs sensors on {', '.join(wanted)}, but the stream has "
                f"{len(sensors)} sensor(s): {', '.join(map(repr, sensors))}",
                hint="map sensors to segments explicitly (segments = {sensor: segment})")
        lacking = [seg for seg in wanted if seg not in mapping.values()]
        if lacking:
            raise InputDataError(f"no sensor is mapped to segment {lacking[0]!r}")
        return mapping

    def _in_still_period(self, sample: StreamSample) -> bool:
        assert self._first is not None
        if self._n_static is not None:
            return sample.counter - self._first.counter < self._n_static
        if sample is self._first:
            return True
        return sample.time - self._first.time < self.static_seconds - 1e-9

    def _measured_rate(self) -> float:
        if len(self._window) >= 2:
            (c0, t0, _), (c1, t1, _) = self._window[0], self._window[-1]
            if t1 > t0 and c1 > c0:
                return (c1 - c0) / (t1 - t0)
        assert self._first is not None
        return float(self._first.status.rate)

    def _arrival_rate(self) -> float:
        if len(self._window) >= 2:
            h0, h1 = self._window[0][2], self._window[-1][2]
            if h1 > h0:
                return (len(self._window) - 1) / (h1 - h0)
        return float("nan")

    # -- calibration ----------------------------------------------------------------

    def _calibrate(self, buffer: list[StreamSample]) -> Iterator[LiveFrame]:
        """End of the still period: initial orientations, estimators over the buffer,
        body model calibration, then the buffered samples' running frames."""
        nominal = buffer[0].status.rate
        if _valid_rate(nominal):
            rate = float(nominal)
        else:
            dc, dt = buffer[-1].counter - buffer[0].counter, buffer[-1].time - buffer[0].time
            if len(buffer) < 2 or dt <= 0 or dc <= 0:
                raise InputDataError("the stream reports no sample rate and its still period is "
                                     "too short to measure one", where=f"counter {buffer[-1].counter}")
            rate = dc / dt
        self._run_rate = rate
        q0 = {}
        for name in self._sensors:
            readings = [s.sensors[name] for s in buffer]
            has_mag = all(r.mag is not None for r in readings)
            imu = ImuData(
                time=np.arange(len(readings)) / rate,
                gyr=np.array([r.gyr for r in readings], dtype=float),
                acc=np.array([r.acc for r in readings], dtype=float),
                mag=np.array([r.mag for r in readings], dtype=float) if has_mag else None,
            )
            q0[name] = static_orientation(imu, len(readings))
            self._check_still(name, imu, buffer[-1].counter)
        for label, est in self.estimators.items():
            per_sensor = {}
            try:
                for name in self._sensors:
                    inst = copy.deepcopy(est)
                    inst.reset(rate, q0[name])
                    per_sensor[name] = inst
            except Exception as exc:  # noqa: BLE001 - isolate the estimator
                self._fail(label, 0, f"reset: {_reason(exc)}")
                continue
            self._instances[label] = per_sensor
        self._start_constraints(rate)
        estimates = [self._estimate_orientations(s, k) for k, s in enumerate(buffer, 1)]
        if self.body_model is not None:
            for label in self.labels:
                if label in self._failures:
                    continue
                body = copy.deepcopy(self.body_model)
                try:
                    static = {self._segment_of[name]: np.array([e[label][name] for e in estimates])
                              for name in self._segment_of}
                    body.calibrate(static)
                    body.start(rate)
                except Exception as exc:  # noqa: BLE001
                    self._fail(label, 1, f"body model calibration: {_reason(exc)}")
                    continue
                self._bodies[label] = body
        for k, (sample, est) in enumerate(zip(buffer, estimates, strict=True), 1):
            self._emitted = k
            yield self._running_frame(sample, (est, self._solve(est, sample, k)))

    def _start_constraints(self, rate: float) -> None:
        """Reset a copy of every constraint chain per estimator with the body model's joints."""
        if not self.constraints:
            return
        assert self.body_model is not None
        from .constraints.stage import sensor_joints

        joints = sensor_joints(self.body_model.joint_definitions(), self._segment_of)
        for est_label in self._instances:
            for chain_label, chain in self.constraints.items():
                label = f"{est_label} + {chain_label}"
                methods = tuple(copy.deepcopy(c) for c in chain)
                try:
                    for m in methods:
                        m.reset(rate, joints, self._sensors)
                except Exception as exc:  # noqa: BLE001 - isolate the chain
                    self._fail(label, 0, f"constraint reset: {_reason(exc)}")
                    continue
                self._chains[label] = (est_label, methods)

    def _report_constraints(self) -> None:
        """At the end of the stream: what each constraint chain doubts or could not do
        over the whole run (:attr:`~fusionlab.constraints.ConstraintResult.warnings` and
        ``failures``, such as declared axes that fit the motion poorly), as warnings
        naming the chain, so that the summary lists them."""
        for label, (_, methods) in self._chains.items():
            for m in methods:
                result = m.result()
                for line in result.warnings:
                    warnings.warn(f"{label}: {line}", FusionlabWarning, stacklevel=2)
                for line in result.failures:
                    warnings.warn(f"{label}: not corrected: {line}", FusionlabWarning, stacklevel=2)

    def _check_still(self, sensor: str, imu: ImuData, counter: int) -> None:
        check = self.still_checks[sensor] = check_still(imu.gyr, imu.acc)
        if not check.moving:
            return
        seconds = check.samples / self._run_rate
        message = (f"sensor {sensor!r} moved during the {seconds:.2f} s still period the starting "
                   f"orientation is computed from ({check.describe()}): the start is an average "
                   "over the motion, possibly degrees off")
        if self.on_motion == "refuse":
            raise InputDataError(message, where=f"counter {counter}",
                                 hint="hold the starting pose still at the start, or set the "
                                      "still period to a part that is still")
        warnings.warn(message, StillPeriodWarning, stacklevel=2)

    # -- per sample -----------------------------------------------------------------

    def _fail(self, label: str, sample_number: int, reason: str) -> None:
        if label not in self._failures:
            self._failures[label] = (sample_number, reason)
        self._instances.pop(label, None)
        self._chains.pop(label, None)
        self._bodies.pop(label, None)
        for chained, (est_label, _) in list(self._chains.items()):
            if est_label == label:
                self._fail(chained, sample_number, f"its estimator failed: {reason}")

    def _estimate_orientations(self, sample: StreamSample, k: int) -> dict[str, dict[str, FloatArray]]:
        out: dict[str, dict[str, FloatArray]] = {}
        for label, per_sensor in list(self._instances.items()):
            qs = {}
            name = ""
            try:
                for name, inst in per_sensor.items():
                    r = sample.sensors[name]
                    q = np.asarray(inst.update(r.gyr, r.acc, r.mag), dtype=float)
                    if q.shape != (4,) or not np.all(np.isfinite(q)):
                        raise FusionlabError(f"returned {q!r}, not a finite (4,) quaternion")
                    qs[name] = q
            except Exception as exc:  # noqa: BLE001 - isolate the estimator
                self._fail(label, k, f"sensor {name!r}, counter {sample.counter}: {_reason(exc)}")
                continue
            out[label] = qs
        for label, (est_label, methods) in list(self._chains.items()):
            if est_label not in out:
                continue
            qs = out[est_label]
            try:
                for m in methods:
                    qs = m.update(sample.sensors, qs)
            except Exception as exc:  # noqa: BLE001 - isolate the chain
                self._fail(label, k, f"constraint {type(m).__name__}, counter {sample.counter}: {_reason(exc)}")
                continue
            out[label] = qs
        return out

    def _solve(self, est: dict[str, dict[str, FloatArray]], sample: StreamSample,
               k: int) -> dict[str, dict[str, FloatArray]]:
        joints: dict[str, dict[str, FloatArray]] = {}
        for label, body in list(self._bodies.items()):
            if label not in est:
                continue
            try:
                pose = body.update({self._segment_of[n]: est[label][n] for n in self._segment_of})
                joints[label] = {j: np.asarray(p, dtype=float) for j, p in pose.joint_positions.items()}
            except Exception as exc:  # noqa: BLE001
                self._fail(label, k, f"body model, counter {sample.counter}: {_reason(exc)}")
        return joints

    def _estimate(self, sample: StreamSample):
        k = self._emitted + 1
        self._emitted = k
        est = self._estimate_orientations(sample, k)
        return est, self._solve(est, sample, k)

    # -- frames ---------------------------------------------------------------------

    def _frame(self, sample: StreamSample, phase: str, progress: float, samples: int,
               states: Mapping[str, EstimatorState]) -> LiveFrame:
        assert self._first is not None
        status = sample.status
        device = {n: np.asarray(r.orientation, dtype=float) for n, r in sample.sensors.items()
                  if r.orientation is not None}
        frame = LiveFrame(
            phase=phase,  # type: ignore[arg-type]
            calibration_progress=progress,
            time=float(sample.time),
            elapsed=float(sample.time - self._first.time),
            counter=int(sample.counter),
            samples=samples,
            sensors=self._sensors,
            segments=_frozen(self._segment_of),
            estimators=_frozen(states),
            device_orientations=_frozen(device),
            rate=self._measured_rate(),
            nominal_rate=float(status.rate),
            arrival_rate=self._arrival_rate(),
            dropped_samples=int(status.dropped_samples),
            checksum_errors=int(status.checksum_errors),
            bytes_skipped=int(status.bytes_skipped),
            missing_counters=self._missing,
            magnetometer_unit=status.magnetometer_unit,
        )
        self.last_frame = frame
        return frame

    def _calibrating_frame(self, sample: StreamSample, collected: int) -> LiveFrame:
        assert self._first is not None
        if self._n_static is not None:
            progress = min(1.0, (sample.counter - self._first.counter + 1) / self._n_static)
        elif self.static_seconds > 0:
            progress = min(1.0, (sample.time - self._first.time) / self.static_seconds)
        else:
            progress = 1.0
        states = {label: EstimatorState(failure=self._failures.get(label, (0, None))[1])
                  for label in self.labels}
        return self._frame(sample, "calibrating", progress, collected, states)

    def _running_frame(self, sample: StreamSample, outputs) -> LiveFrame:
        est, joints = outputs
        states = {}
        k = self._emitted
        for label in self.labels:
            failed = self._failures.get(label)
            if failed is not None and failed[0] <= k:
                states[label] = EstimatorState(failure=failed[1])
                continue
            qs = est.get(label, {})
            states[label] = EstimatorState(
                orientations=_frozen(qs),
                euler_deg=_frozen({n: np.degrees(quat.to_euler_zyx(q)) for n, q in qs.items()}),
                joints=_frozen(joints.get(label, {})),
            )
        return self._frame(sample, "running", 1.0, k, states)


def _valid_rate(rate: float) -> bool:
    try:
        return math.isfinite(rate) and rate > 0
    except TypeError:
        return False


def _reason(exc: BaseException) -> str:
    text = str(exc).strip() or "(no message)"
    return f"{type(exc).__name__}: {text.splitlines()[0]}"


# -- stream helpers -----------------------------------------------------------------


def paced(
    samples: Iterable[StreamSample],
    *,
    speed: float = 1.0,
    clock: Callable[[], float] = _time.monotonic,
    sleep: Callable[[float], None] = _time.sleep,
) -> Iterator[StreamSample]:
    """Yield each sample no earlier than its stream time (÷ ``speed``) after the first.

    Turns an unpaced replay into one that arrives like hardware (``speed = 1``) or
    ``speed`` times faster.
    """
    speed = check_number("speed", speed, low=0.0, low_open=True)
    start_host: float | None = None
    start_time = 0.0
    for s in samples:
        if start_host is None:
            start_host, start_time = clock(), float(s.time)
        else:
            wait = start_host + (float(s.time) - start_time) / speed - clock()
            if wait > 0:
                sleep(wait)
        yield s


def limit_duration(samples: Iterable[StreamSample], seconds: float | None) -> Iterator[StreamSample]:
    """The samples whose stream time is less than ``seconds`` after the first (all if ``None``)."""
    if seconds is not None:
        seconds = check_number("duration", seconds, low=0.0, low_open=True)
    start: float | None = None
    for s in samples:
        if start is None:
            start = float(s.time)
        if seconds is not None and float(s.time) - start >= seconds - 1e-9:
            return
        yield s
