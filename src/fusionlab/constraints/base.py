"""The :class:`Constraint` interface: joint constraints correct the per-sensor estimates.

Every estimator works on one sensor alone; a 6D filter's heading then drifts freely
and differently on every segment. A joint constraint looks at *all* sensors at once
— their samples, the orientations the estimator found for each (sensor→world,
w-first) and the body model's joints (:class:`~fusionlab.kinematics.joints.Joint`,
translated to sensors as :class:`SensorJoint`) — and returns corrected
orientations, plus what it estimated on the way: joint axes and joint centres in
sensor frames, segment lengths, and diagnostics. It is the pipeline stage between
the estimators and the body model::

    Source → per-sensor Estimators → Constraints → BodyModel

A method works online, one sample at a time (:meth:`Constraint.reset` then
:meth:`Constraint.update`, as a live readout needs), and in batch over a whole
recording (:meth:`Constraint.apply`), with the same results; it must be causal in
both (output sample ``k`` depends on samples ``0 … k`` only), since the online
path cannot look ahead. An offline method (a smoother) sets ``online = False``.

Conventions every implementation follows (as for estimators):

* Parameters are the explicit keyword arguments of ``__init__``; ``__init__`` only
  stores and validates them. State learned from data lives in attributes ending in
  ``_`` and is rebuilt by ``reset``.
* ``joint_types`` says which joints the method acts on (``"hinge"``, ``"2dof"``,
  ``"spherical"``); it acts on every declared joint of those types that has a sensor
  on both segments, proximal first, and passes every other sensor's orientation
  through unchanged. A method that finds no such joint refuses to start
  (:class:`~fusionlab.errors.InputDataError`, naming the joints declared).
* Heading corrections rotate about the world vertical, ``q ← Rz(δ) ⊗ q``, so the
  inclination the estimator found is kept.
* A correction carries the segments below (:func:`carry_descendants`): the output of
  a joint's child is the method's estimate relative to the parent's *corrected*
  orientation, and every joint the method does not act on keeps the relative
  orientation its estimates had, ``q_c ← C_p ⊗ q_c`` with ``C_p = q_p,out ⊗ q_p,in^*``
  the parent's correction. A shoulder-only method turns the forearm with the upper
  arm, so the elbow is left as the estimators had it (and an elbow method after it
  finds the offset it would have found alone). The base class applies the rule to
  whatever :meth:`_update` returns; a method acting on a chain of joints turns each
  child's input by its parent's correction before it estimates (:func:`carried`),
  so that its own offsets are the joint's alone. The rule follows the joints given
  to :meth:`Constraint.reset` (the body model's declared joints with a sensor on
  both segments); a segment below an undeclared joint is not carried. Results must not depend on the world's
  heading: turning every input orientation by the same ``Rz(ψ)`` turns every output
  by it (a conformance check).
* What could not be done (a joint axis that the motion never made observable) is
  reported in ``failures_``, one line each; the runner then fails the run with those
  lines rather than scoring an uncorrected estimate as if it were corrected.
* What was done but is doubtful (declared axes that fit the motion poorly) is
  reported in ``warnings_``, one line each; the run is scored, and flagged with
  those lines (:attr:`~fusionlab.runner.RunOutcome.flags`).

Subclasses implement ``_reset`` and ``_update`` and fill the ``_`` attributes the
result is built from (``joint_axes_``, ``joint_centers_``, ``segment_lengths_``,
``diagnostics_``, ``failures_``, ``warnings_``); a subclass with a fast batch path overrides
``_apply_batch`` and must give the same numbers as the per-sample path.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Container, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import quaternion as quat
from ..errors import FusionlabError, InputDataError
from ..estimators.base import _check_sample, _check_samples
from ..kinematics.joints import JOINT_TYPES, Joint
from ..quaternion import normalize
from ..recording import ImuData
from ..stream import SensorReading

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class SensorJoint:
    """A body model's :class:`~fusionlab.kinematics.joints.Joint` with the sensors on
    its two segments.

    Attributes
    ----------
    joint:
        The definition (type, axes and centres in the sensors' frames).
    parent, child:
        Names of the sensors on the parent (proximal) and the child segment.
    """

    joint: Joint
    parent: str
    child: str

    @property
    def name(self) -> str:
        return self.joint.name

    @property
    def type(self) -> str:
        return self.joint.type

    @property
    def axes(self) -> tuple[Vec3, Vec3] | None:
        """(parent-sensor axis, child-sensor axis), unit, or ``None`` (to be estimated)."""
        return self.joint.axes

    @property
    def centers(self) -> tuple[Vec3, Vec3] | None:
        """(centre in the parent sensor's frame, in the child's), metres, or ``None``."""
        return self.joint.centers

    def describe(self) -> str:
        """``"elbow (2dof, upper_arm–forearm)"``."""
        return f"{self.name} ({self.type}, {self.parent}–{self.child})"


def _frozen(mapping: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(mapping))


@dataclass(frozen=True, eq=False)
class ConstraintResult:
    """What a constraint method returns over N samples.

    Attributes
    ----------
    orientations:
        sensor name -> (N, 4) corrected orientation (w, x, y, z), sensor→world, for
        every sensor given (unchanged where the method did not act). Empty from
        :meth:`Constraint.result` after an online run (the caller has them).
    joint_axes:
        joint name -> (parent-sensor axis, child-sensor axis), (3,) unit vectors,
        for the joints whose axes the method *estimated* (sign convention of
        :mod:`fusionlab.kinematics.joints`).
    joint_centers:
        joint name -> (centre in the parent sensor's frame, in the child's), (3,)
        metres, for the joint centres the method estimated.
    segment_lengths:
        segment name -> length, metres, for the lengths the method estimated.
    diagnostics:
        Flat ``"joint.quantity"`` keys -> a number or a short text, for example
        ``"elbow.axis_condition"``; each method documents its keys and units.
    series:
        ``"joint.quantity"`` -> (N,) per-sample values (the heading offset applied,
        the rating of the window), as documented by the method.
    failures:
        What the method could not do, one line each (empty when all went well).
    warnings:
        What the method did but doubts, one line each, starting with the joint's
        name (``"elbow: …"``); the corrected orientations are still given.
    """

    orientations: Mapping[str, FloatArray] = field(default_factory=dict)
    joint_axes: Mapping[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict)
    joint_centers: Mapping[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict)
    segment_lengths: Mapping[str, float] = field(default_factory=dict)
    diagnostics: Mapping[str, float | str] = field(default_factory=dict)
    series: Mapping[str, FloatArray] = field(default_factory=dict)
    failures: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("orientations", "joint_axes", "joint_centers", "segment_lengths", "diagnostics",
                     "series"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        object.__setattr__(self, "failures", tuple(self.failures))
        object.__setattr__(self, "warnings", tuple(self.warnings))

    @property
    def ok(self) -> bool:
        return not self.failures


class Constraint(ABC):
    """Base class of joint-constraint methods (see the module docstring)."""

    #: False for a non-causal (offline) method; its online :meth:`update` raises.
    online: ClassVar[bool] = True
    #: The joint types the method acts on (a subset of :data:`~fusionlab.kinematics.joints.JOINT_TYPES`).
    joint_types: ClassVar[tuple[str, ...]] = ()

    rate_: float
    sensors_: tuple[str, ...]
    joints_: tuple[SensorJoint, ...]
    joint_axes_: dict[str, tuple[FloatArray, FloatArray]]
    joint_centers_: dict[str, tuple[FloatArray, FloatArray]]
    segment_lengths_: dict[str, float]
    diagnostics_: dict[str, float | str]
    failures_: list[str]
    warnings_: list[str]

    # -- parameters ---------------------------------------------------------------

    @classmethod
    def param_names(cls) -> list[str]:
        """Names of the constructor's keyword parameters."""
        return [p for p in inspect.signature(cls.__init__).parameters if p != "self"]

    def get_params(self) -> dict[str, Any]:
        """The parameters as passed to ``__init__`` (read back from attributes)."""
        return {name: getattr(self, name) for name in self.param_names()}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    # -- online -------------------------------------------------------------------

    def applicable(self, joints: Sequence[SensorJoint]) -> tuple[SensorJoint, ...]:
        """The joints of ``joints`` this method acts on, in the order given."""
        return tuple(j for j in joints if j.type in self.joint_types)

    def reset(self, rate: float, joints: Sequence[SensorJoint], sensors: Sequence[str]) -> None:
        """Start a new run.

        Parameters
        ----------
        rate:
            Sample rate, Hz.
        joints:
            The body model's joints with their sensors, proximal first; the method
            keeps those of its :attr:`joint_types`.
        sensors:
            The names of every sensor whose orientation :meth:`update` receives (and
            returns), in order.

        Raises
        ------
        InputDataError
            A rate that is not positive, a joint whose sensor is not in ``sensors``,
            or no joint of this method's types.
        """
        if isinstance(rate, bool) or not isinstance(rate, (int, float, np.floating, np.integer)) \
                or not (np.isfinite(rate) and rate > 0):
            raise InputDataError(f"rate must be a positive number of Hz, got {rate!r}")
        names = tuple(sensors)
        if not names or not all(isinstance(s, str) for s in names) or len(set(names)) != len(names):
            raise InputDataError(f"sensors must be distinct sensor names, got {sensors!r}")
        for j in joints:
            if not isinstance(j, SensorJoint):
                raise InputDataError(f"joints must be SensorJoint objects, got {j!r}")
            for side in (j.parent, j.child):
                if side not in names:
                    raise InputDataError(f"joint {j.describe()}: no sensor {side!r} among "
                                         f"{', '.join(map(repr, names))}")
        mine = self.applicable(joints)
        if not mine:
            declared = ", ".join(j.describe() for j in joints) or "none"
            raise InputDataError(
                f"{type(self).__name__} acts on {' and '.join(self.joint_types)} joints, and none is "
                f"declared with a sensor on both segments (joints: {declared})",
                hint="declare the joint in the body model's joints table, e.g. joints = { elbow = "
                     f"{{ type = \"{self.joint_types[0] if self.joint_types else 'hinge'}\" }} }}")
        self.rate_ = float(rate)
        self.sensors_ = names
        self.joints_ = mine
        self.joint_axes_ = {}
        self.joint_centers_ = {}
        self.segment_lengths_ = {}
        self.diagnostics_ = {}
        self.failures_ = []
        self.warnings_ = []
        self._series: dict[str, list[float]] = {}
        self._all_joints = tuple(joints)  # every joint, not only the method's: for carry_descendants
        self._acted = frozenset(j.name for j in mine)
        self._reset(self.rate_, self.joints_)

    def update(self, readings: Mapping[str, SensorReading | ImuSample],
               orientations: Mapping[str, ArrayLike]) -> dict[str, FloatArray]:
        """Process one sample of every sensor and return the corrected orientations.

        Parameters
        ----------
        readings:
            sensor name -> that sensor's sample: an object with ``gyr`` (3,) rad/s,
            ``acc`` (3,) m/s² and ``mag`` ((3,) µT or ``None``), sensor frame (a
            :class:`~fusionlab.stream.SensorReading`).
        orientations:
            sensor name -> (4,) estimated orientation (w, x, y, z), sensor→world, at
            this sample, for every sensor of :meth:`reset`.

        Returns
        -------
        sensor name -> (4,) corrected orientation, every sensor, new arrays.
        """
        if not self.online:
            raise RuntimeError(f"{type(self).__name__} is non-causal (offline) and has no per-sample "
                               "update; use apply() on the whole recording")
        if not hasattr(self, "sensors_"):
            raise RuntimeError(f"{type(self).__name__}.update called before reset(rate, joints, sensors)")
        samples = {}
        quats = {}
        for s in self.sensors_:
            if s not in readings or s not in orientations:
                what = "readings" if s not in readings else "orientations"
                raise InputDataError(f"{what} has no sensor {s!r}")
            r = readings[s]
            mag = getattr(r, "mag", None)
            samples[s] = ImuSample(_check_sample(f"{s}.gyr", r.gyr), _check_sample(f"{s}.acc", r.acc),
                                   None if mag is None else _check_sample(f"{s}.mag", mag))
            quats[s] = _check_quaternion(f"orientations[{s!r}]", orientations[s])
        out, values = self._update(samples, quats)
        out = carry_descendants(self._all_joints, self._acted, quats, out)
        for key, value in values.items():
            self._series.setdefault(key, []).append(float(value))
        return {s: self._checked_output(s, out, single=True) for s in self.sensors_}

    def result(self) -> ConstraintResult:
        """What the run has found so far: estimated axes, centres, lengths, diagnostics,
        the per-sample series and the failures (no orientations)."""
        if not hasattr(self, "sensors_"):
            raise RuntimeError(f"{type(self).__name__}.result called before reset(rate, joints, sensors)")
        return self._result({})

    # -- batch --------------------------------------------------------------------

    def apply(self, imu: Mapping[str, ImuData], orientations: Mapping[str, ArrayLike], *, rate: float,
              joints: Sequence[SensorJoint]) -> ConstraintResult:
        """Run over a whole recording from a fresh state.

        Parameters
        ----------
        imu:
            sensor name -> :class:`~fusionlab.recording.ImuData` ((N, 3) ``gyr`` rad/s,
            ``acc`` m/s², optional ``mag`` µT, sensor frames), for every sensor in
            ``orientations``. Not modified.
        orientations:
            sensor name -> (N, 4) estimated orientations (w, x, y, z), sensor→world.
            Not modified.
        rate:
            Sample rate, Hz.
        joints:
            The body model's joints with their sensors (see :meth:`reset`).

        Returns
        -------
        ConstraintResult
            With ``orientations`` (N, 4) for every sensor given.
        """
        names = tuple(orientations)
        quats: dict[str, FloatArray] = {}
        samples: dict[str, ImuSample] = {}
        n: int | None = None
        for s in names:
            if s not in imu:
                raise InputDataError(f"imu has no samples of sensor {s!r}")
            q = np.asarray(orientations[s], dtype=float)
            if q.ndim != 2 or q.shape[1] != 4:
                raise InputDataError(f"orientations[{s!r}] must have shape (N, 4), got {q.shape}")
            if n is None:
                n = q.shape[0]
            if q.shape[0] != n:
                raise InputDataError(f"orientations[{s!r}] has {q.shape[0]} samples, "
                                     f"orientations[{names[0]!r}] {n}")
            if not np.all(np.isfinite(q)) or np.any(np.linalg.norm(q, axis=1) == 0):
                bad = int(np.argmax(~np.all(np.isfinite(q), axis=1) | (np.linalg.norm(q, axis=1) == 0)))
                raise InputDataError(f"orientations[{s!r}] has a non-finite or zero quaternion at sample {bad}")
            quats[s] = _unit(q)
            data = imu[s]
            mag = getattr(data, "mag", None)
            samples[s] = ImuSample(_check_samples(f"{s}.gyr", data.gyr, n), _check_samples(f"{s}.acc", data.acc, n),
                                   None if mag is None else _check_samples(f"{s}.mag", mag, n))
        if n == 0:
            raise InputDataError("cannot apply a constraint to zero samples")
        self.reset(rate, joints, names)
        out, series = self._apply_batch(samples, quats)
        out = carry_descendants(self._all_joints, self._acted, quats, out)
        assert n is not None
        checked = {s: self._checked_output(s, out, single=False, n=n) for s in names}
        self._series = {k: list(np.asarray(v, dtype=float)) for k, v in series.items()}
        return self._result(checked)

    def _apply_batch(self, samples: Mapping[str, ImuSample], orientations: Mapping[str, FloatArray]
                     ) -> tuple[dict[str, FloatArray], dict[str, FloatArray]]:
        """Default batch path: :meth:`_update` sample by sample.

        Returns (sensor -> (N, 4) orientations, series key -> (N,) values).
        """
        n = next(iter(orientations.values())).shape[0]
        out = {s: np.empty((n, 4)) for s in orientations}
        series: dict[str, list[float]] = {}
        for k in range(n):
            sample = {s: ImuSample(d.gyr[k], d.acc[k], None if d.mag is None else d.mag[k])
                      for s, d in samples.items()}
            step, values = self._update(sample, {s: q[k] for s, q in orientations.items()})
            for s, row in out.items():
                row[k] = step[s]
            for key, value in values.items():
                series.setdefault(key, []).append(float(value))
        return out, {k: np.asarray(v) for k, v in series.items()}

    # -- helpers ------------------------------------------------------------------

    def _checked_output(self, sensor: str, out: Mapping[str, ArrayLike], *, single: bool,
                        n: int | None = None) -> FloatArray:
        if sensor not in out:
            raise FusionlabError(f"{type(self).__name__} returned no orientation for sensor {sensor!r}")
        q = np.array(out[sensor], dtype=float)
        shape = (4,) if single else (n, 4)
        if q.shape != shape:
            raise FusionlabError(f"{type(self).__name__} returned shape {q.shape} for sensor {sensor!r}, "
                                 f"expected {shape}")
        if not np.all(np.isfinite(q)):
            raise FusionlabError(f"{type(self).__name__} returned a non-finite orientation for sensor {sensor!r}")
        return q

    def _result(self, orientations: Mapping[str, FloatArray]) -> ConstraintResult:
        return ConstraintResult(
            orientations=orientations,
            joint_axes={k: (np.array(a, dtype=float), np.array(b, dtype=float))
                        for k, (a, b) in self.joint_axes_.items()},
            joint_centers={k: (np.array(a, dtype=float), np.array(b, dtype=float))
                           for k, (a, b) in self.joint_centers_.items()},
            segment_lengths=dict(self.segment_lengths_),
            diagnostics=dict(self.diagnostics_),
            series={k: np.asarray(v, dtype=float) for k, v in self._series.items()},
            failures=tuple(self.failures_),
            warnings=tuple(self.warnings_),
        )

    # -- for subclasses -----------------------------------------------------------

    @abstractmethod
    def _reset(self, rate: float, joints: tuple[SensorJoint, ...]) -> None:
        """Build the run state for validated ``rate`` (Hz) and the method's ``joints``."""

    @abstractmethod
    def _update(self, samples: Mapping[str, ImuSample], orientations: Mapping[str, FloatArray]
                ) -> tuple[Mapping[str, FloatArray], Mapping[str, float]]:
        """One step on validated samples and unit (4,) orientations of every sensor.

        Returns (sensor -> (4,) corrected orientation for every sensor, series key ->
        this sample's value; the same keys at every sample).
        """


@dataclass(frozen=True, eq=False)
class ImuSample:
    """One sensor's validated sample (or, in batch, its (N, 3) arrays): ``gyr`` rad/s,
    ``acc`` m/s², ``mag`` µT or ``None``, sensor frame."""

    gyr: FloatArray
    acc: FloatArray
    mag: FloatArray | None = None


def carried(q_parent_out: FloatArray, q_parent_in: FloatArray, q_child_in: FloatArray) -> FloatArray:
    """The child's orientation turned with its parent's correction,
    ``q_p,out ⊗ q_p,in^* ⊗ q_c,in``: the relative orientation of the inputs on the
    corrected parent. ``q_child_in`` itself (the same array) when the parent is unchanged.

    Parameters
    ----------
    q_parent_out, q_parent_in, q_child_in:
        (4,) or (N, 4) unit orientations (w, x, y, z), sensor→world.
    """
    if q_parent_out is q_parent_in or np.array_equal(q_parent_out, q_parent_in):
        return q_child_in
    return normalize(quat.multiply(quat.multiply(q_parent_out, quat.conjugate(q_parent_in)), q_child_in))


def carry_descendants(joints: Sequence[SensorJoint], acted: Container[str], inputs: Mapping[str, FloatArray],
                      outputs: Mapping[str, FloatArray]) -> dict[str, FloatArray]:
    """A method's outputs with every correction carried to the segments below (the
    module docstring's rule).

    Walking ``joints`` proximal first, the child of a joint in ``acted`` keeps its
    orientation relative to the parent as the method output it, the child of any
    other joint the relative orientation of the inputs; a root keeps its output.
    Outputs whose parent the walk did not change are returned as they are (the same
    arrays), so a method's pass-through stays bit for bit.

    Parameters
    ----------
    joints:
        Every joint with a sensor on both segments, proximal first.
    acted:
        Names of the joints the method acts on.
    inputs, outputs:
        sensor name -> (4,) or (N, 4) unit orientations (w, x, y, z), sensor→world,
        before and after the method, for every sensor.
    """
    final = dict(outputs)
    for j in joints:
        parent, child = j.parent, j.child
        if parent not in outputs or child not in outputs:  # left to the output checks to report
            continue
        if j.name in acted:
            final[child] = carried(final[parent], outputs[parent], outputs[child])
        else:
            final[child] = carried(final[parent], inputs[parent], inputs[child])
    return final


def _check_quaternion(name: str, q: ArrayLike) -> FloatArray:
    arr = np.asarray(q, dtype=float)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)) or not np.linalg.norm(arr) > 0:
        raise InputDataError(f"{name} must be a finite non-zero (4,) quaternion, got {q!r}")
    return _unit(arr)


def _unit(q: FloatArray) -> FloatArray:
    """``q`` normalised, or ``q`` itself when it is unit already (so that an orientation
    a method passes through comes out bit for bit as it went in)."""
    if np.all(np.abs(np.linalg.norm(q, axis=-1) - 1.0) < 1e-12):
        return q
    return normalize(q)


__all__ = ["JOINT_TYPES", "Constraint", "ConstraintResult", "ImuSample", "SensorJoint", "carried",
           "carry_descendants"]
