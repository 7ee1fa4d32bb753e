"""Two-segment arm with a fixed shoulder (Zhou & Hu 2010, eqs. 18-20, erratum fixed).

Each sensor is strapped to a segment with an unknown but fixed orientation
offset (the *mount*): ``q_sensor = q_seg ⊗ q_mount``, all quaternions (w, x, y, z),
frame→world (ENU). :meth:`UpperLimb.calibrate` finds ``q_mount`` from the still
samples in the declared starting pose (:data:`fusionlab.kinematics.arm.STARTING_POSES`),
where ``q_seg`` is known: ``q_mount = conj(q_seg0) ⊗ mean(q_sensor)``. Afterwards every
sample maps to ``q_seg = q_sensor ⊗ conj(q_mount)`` and the joints follow from
:func:`fusionlab.kinematics.arm.forward_kinematics` with the shoulder at the origin::

    p_elbow = R_u [L_upper, 0, 0]^T
    p_wrist = p_elbow + R_f [L_fore, 0, 0]^T

The paper writes the lower-arm length in the elbow equation; the shoulder-to-elbow
segment is the upper arm, so ``upper_arm_length`` places the elbow and
``forearm_length`` only the wrist.

Calibration against a measured pose (``calibrate(..., segment_orientations=...)``):
when the segments' orientations are *measured* over the calibration samples (an
optical reference) instead of declared, each mount is the chordal mean over those
samples of ``conj(q_seg,k) ⊗ q_sensor,k``, the least-squares mount given the
measurements; the mean measured orientation stands in for the starting pose as the
reference of the Euler-angle metrics.

Optional trunk (``trunk=True``): a third segment above the upper arm whose frame
has its origin at the shoulder (:data:`~fusionlab.kinematics.arm.STARTING_TRUNK`).
The joint positions do not depend on it; it gives the frame in which the elbow and
wrist can be read relative to the shoulder (the metrics do so when the truth has a
trunk too). With a trunk sensor its orientation follows that sensor; without one
the trunk keeps its calibration orientation (the measured mean, or the declared
pose): the trunk is then assumed still. The segments form a
:class:`~fusionlab.kinematics.chain.Chain` (:func:`~fusionlab.kinematics.chain.arm_chain`).

Segment lengths: the paper measured each subject's limbs before testing. A length
given as a parameter is used as is; a length left at ``None`` is the one a
joint-constraint method estimated from the IMUs, if any
(:meth:`UpperLimb.adopt_segment_lengths`), else the recording's
``meta["segment_lengths"]`` (what the experimenter measured, metres;
:meth:`UpperLimb.adopt_recording`, called by the runner before calibration), and
failing that 0.30 m (upper arm) or 0.25 m (forearm). The lengths in use are in
:attr:`UpperLimb.segment_lengths_`.

Joints (``joints``, for the joint constraints of :mod:`fusionlab.constraints`): the
elbow (upper arm–forearm) and, with the trunk, the shoulder (trunk–upper arm) may be
declared ``"hinge"``, ``"2dof"`` or ``"spherical"``, with their axes and centres in
the sensors' frames (:mod:`fusionlab.kinematics.joints`). They do not change the
positions: the model places the joints from the segment orientations alone.

Displacement limit (eq. 20, optional, ``limit_displacement=True``): between two
neighbouring samples a segment is assumed to turn by at most ``θ``. A rotation by
``θ`` moves a point at distance ``L`` from the rotation centre along a chord of
length ``2 sin(θ/2) L`` (the paper's ``||R - R Rot(θ)|| ||p_0||``), so

* the elbow step is limited to ``b_e = 2 sin(θ/2) L_upper``;
* the wrist step is limited to ``b_w = 2 sin(θ/2) L_fore + |Δp_elbow|``, where
  ``Δp_elbow`` is the elbow's *limited* step of the same sample.

A step longer than its bound is shortened to the bound along its own direction.
Steps are taken from the previous *limited* position, sample after sample, so once
a joint has been held back it catches up at no more than the bound per sample.
Only the joint positions are limited: the segment orientations in the output are
never altered, so after a clamp the joints are no longer exactly
``forward_kinematics`` of the output orientations (and the elbow–wrist distance can
differ from ``forearm_length``) until the limited positions have caught up.

The bound per sample is ``θ = max_step_angle_deg · reference_rate / rate`` (10° per
sample at 25 Hz with the defaults, 2.5° at 100 Hz: the same angular speed, 250 °/s),
capped at 180°, where the chord reaches the segment's diameter and the limit can no
longer bind.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .. import quaternion as quat
from ..errors import InputDataError, ParameterError
from ..validation import check_positive
from .arm import JOINTS, SEGMENTS, STARTING_POSES, STARTING_TRUNK, FloatArray
from .base import BodyModel, Pose
from .chain import Chain, arm_chain
from .joints import Joint, parse_joints

if TYPE_CHECKING:
    from ..recording import Recording

_Vec = tuple[float, float, float]

#: Lengths used when neither the scenario nor the recording gives one, metres.
DEFAULT_LENGTHS: dict[str, float] = {"upper_arm": 0.30, "forearm": 0.25}
#: Segments that may have no sensor: they keep their calibration orientation.
_HELD = ("trunk",)



def _limit_step(
    prev_elbow: _Vec, prev_wrist: _Vec, elbow: _Vec, wrist: _Vec, bound_e: float, bound_f: float
) -> tuple[_Vec, _Vec]:
    """One sample of the eq. 20 limit (pure Python floats, shared by batch and online)."""
    de = [elbow[i] - prev_elbow[i] for i in range(3)]
    ne = math.sqrt(de[0] * de[0] + de[1] * de[1] + de[2] * de[2])
    if ne > bound_e:
        s = bound_e / ne
        de = [d * s for d in de]
        ne = bound_e
    new_elbow = (prev_elbow[0] + de[0], prev_elbow[1] + de[1], prev_elbow[2] + de[2])
    bound_w = bound_f + ne
    dw = [wrist[i] - prev_wrist[i] for i in range(3)]
    nw = math.sqrt(dw[0] * dw[0] + dw[1] * dw[1] + dw[2] * dw[2])
    if nw > bound_w:
        s = bound_w / nw
        dw = [d * s for d in dw]
    new_wrist = (prev_wrist[0] + dw[0], prev_wrist[1] + dw[1], prev_wrist[2] + dw[2])
    return new_elbow, new_wrist


class UpperLimb(BodyModel):
    """Upper arm and forearm, shoulder fixed at the world origin.

    See the module docstring for the equations. Zhou & Hu, "Reducing drifts in the
    inertial measurements of wrist and elbow positions", IEEE Trans. Instrum. Meas.
    59(3), 2010.

    Parameters
    ----------
    upper_arm_length:
        Shoulder-to-elbow length, metres (> 0); ``None`` (default) = the recording's
        measured length (``meta["segment_lengths"]["upper_arm"]``), else 0.30.
    forearm_length:
        Elbow-to-wrist-centre length, metres (> 0); ``None`` (default) = the
        recording's ``meta["segment_lengths"]["forearm"]``, else 0.25.
    starting_pose:
        Key of :data:`fusionlab.kinematics.arm.STARTING_POSES`: the pose held during
        the still period that :meth:`calibrate` sees. Default ``"paper"`` (upper arm
        hanging, elbow at 90°, forearm forward).
    limit_displacement:
        Apply the eq. 20 per-sample displacement limit to the joint positions.
        Default ``False``.
    max_step_angle_deg:
        Largest turn of a segment between two samples at ``reference_rate``,
        degrees, in (0, 180]. Default 10.
    reference_rate:
        Sample rate, Hz, at which ``max_step_angle_deg`` applies; the bound scales
        as ``reference_rate / rate``. Default 25 (the paper's rate).
    trunk:
        Model the trunk above the upper arm (see the module docstring). Default
        ``False``.
    joints:
        Joint definitions for the joint constraints: joint name (``"elbow"``, and
        ``"shoulder"`` with the trunk) -> ``{ type = "hinge" | "2dof" | "spherical",
        axes = [[parent sensor], [child sensor]] or "estimate", angle_deg, centers }``
        (:mod:`fusionlab.kinematics.joints`); axes are unit vectors in the sensors'
        frames, centres metres. Default ``None``: no joint declared.

    Attributes
    ----------
    alignment_:
        segment name -> (4,) mount quaternion ``q_mount`` (sensor frame→segment
        frame, ``q_sensor = q_seg ⊗ q_mount``), set by :meth:`calibrate`, for the
        segments that have a sensor.
    held_:
        segment name -> (4,) orientation kept by a segment without a sensor (the
        trunk), set by :meth:`calibrate`.
    segment_lengths_:
        segment name -> length in use, metres: the parameter if given, else the
        recording's (after :meth:`adopt_recording`), else the default.
    """

    segments = SEGMENTS
    joints = JOINTS

    alignment_: dict[str, FloatArray]
    held_: dict[str, FloatArray]

    def __init__(
        self,
        upper_arm_length: float | None = None,
        forearm_length: float | None = None,
        starting_pose: str = "paper",
        limit_displacement: bool = False,
        max_step_angle_deg: float = 10.0,
        reference_rate: float = 25.0,
        trunk: bool = False,
        joints: Mapping[str, Mapping[str, Any]] | None = None,
    ):
        for name, value in (("upper_arm_length", upper_arm_length),
                            ("forearm_length", forearm_length)):
            if value is not None:
                check_positive(name, value)
        if starting_pose not in STARTING_POSES:
            known = ", ".join(repr(k) for k in STARTING_POSES)
            raise ParameterError(f"starting_pose must be one of {known}, got {starting_pose!r}")
        if not isinstance(limit_displacement, (bool, np.bool_)):
            raise ParameterError(
                f"limit_displacement must be true or false, got {limit_displacement!r}"
            )
        if check_positive("max_step_angle_deg", max_step_angle_deg) > 180.0:
            raise ParameterError(
                f"max_step_angle_deg must be in (0, 180], got {max_step_angle_deg!r}"
            )
        check_positive("reference_rate", reference_rate)
        if not isinstance(trunk, (bool, np.bool_)):
            raise ParameterError(f"trunk must be true or false, got {trunk!r}")
        self.trunk = bool(trunk)
        self.segments = ("trunk", *SEGMENTS) if self.trunk else SEGMENTS
        self.upper_arm_length = upper_arm_length
        self.forearm_length = forearm_length
        self.starting_pose = starting_pose
        self.limit_displacement = limit_displacement
        self.max_step_angle_deg = max_step_angle_deg
        self.reference_rate = reference_rate
        self.joints = joints
        if not self.trunk and isinstance(joints, Mapping) and "shoulder" in joints:
            raise ParameterError("joints.shoulder: the shoulder joins the trunk and the upper arm, and "
                                 "this model has no trunk", hint="set trunk = true")
        self._joints_declared = parse_joints(joints, self.chain().joint_segments())

    # -- segment lengths ----------------------------------------------------------

    def _explicit_lengths(self) -> dict[str, float | None]:
        return {"upper_arm": self.upper_arm_length, "forearm": self.forearm_length}

    @property
    def segment_lengths_(self) -> dict[str, float]:
        """segment name -> length in use, metres (see the class docstring)."""
        adopted = getattr(self, "_adopted_lengths", {})
        estimated = getattr(self, "_estimated_lengths", {})
        return {
            s: float(v) if v is not None else estimated.get(s, adopted.get(s, DEFAULT_LENGTHS[s]))
            for s, v in self._explicit_lengths().items()
        }

    def adopt_segment_lengths(self, lengths: Mapping[str, float]) -> None:
        """Use segment lengths a joint-constraint method estimated (segment -> metres)
        where no length parameter is set; they win over the recording's measured ones.

        Raises
        ------
        InputDataError
            If a length of the upper arm or the forearm is not a positive finite number.
        """
        estimated = dict(getattr(self, "_estimated_lengths", {}))
        for seg, value in lengths.items():
            if seg not in DEFAULT_LENGTHS:
                continue
            number = isinstance(value, (int, float, np.floating)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value > 0):
                raise InputDataError(f"estimated length of segment {seg!r} must be a positive number of "
                                     f"metres, got {value!r}")
            estimated[seg] = float(value)
        self._estimated_lengths = estimated

    def joint_definitions(self) -> tuple[Joint, ...]:
        """The declared joints (``joints``), proximal first."""
        return self._joints_declared

    def adopt_recording(self, recording: Recording) -> None:
        """Use the recording's measured segment lengths where no length parameter is set.

        Reads ``recording.meta["segment_lengths"]`` (``{"upper_arm": m, "forearm":
        m}``, either may be missing); a recording without it resets the unset
        lengths to the defaults (0.30, 0.25 m). Explicit parameters always win.

        Raises
        ------
        InputDataError
            If a needed entry is not a positive finite number of metres.
        """
        table = recording.meta.get("segment_lengths")
        adopted: dict[str, float] = {}
        if table is not None:
            where = f"recording {recording.name!r}: meta['segment_lengths']"
            if not isinstance(table, Mapping):
                raise InputDataError(f"{where} must be a table segment -> metres, got {table!r}")
            for seg, explicit in self._explicit_lengths().items():
                if explicit is not None or seg not in table:
                    continue
                value = table[seg]
                number = isinstance(value, (int, float)) and not isinstance(value, bool)
                if not (number and math.isfinite(value) and value > 0):
                    raise InputDataError(
                        f"{where}[{seg!r}] must be a positive number of metres, got {value!r}"
                    )
                adopted[seg] = float(value)
        self._adopted_lengths = adopted

    # -- helpers ------------------------------------------------------------------

    def step_angle(self, rate: float) -> float:
        """Per-sample turn bound θ at ``rate`` Hz, radians (capped at π)."""
        rate = self._check_rate(rate)
        deg = min(self.max_step_angle_deg * self.reference_rate / rate, 180.0)
        return math.radians(deg)

    def step_bounds(self, rate: float) -> tuple[float, float]:
        """Chord bounds ``(2 sin(θ/2) L_upper, 2 sin(θ/2) L_fore)``, metres per sample."""
        chord = 2.0 * math.sin(0.5 * self.step_angle(rate))
        lengths = self.segment_lengths_
        return chord * lengths["upper_arm"], chord * lengths["forearm"]

    def _declared_pose(self) -> dict[str, FloatArray]:
        pose = {s: np.array(q, dtype=float) for s, q in STARTING_POSES[self.starting_pose].items()}
        if self.trunk:
            pose["trunk"] = np.array(STARTING_TRUNK[self.starting_pose], dtype=float)
        return pose

    def starting_orientations(self) -> dict[str, FloatArray]:
        """segment name -> (4,) segment→world orientation in the declared starting pose,
        or, after a calibration against measured orientations, their mean over the
        calibration samples.

        The reference the Euler-angle metrics are taken from
        (:func:`fusionlab.analysis.metrics.evaluate_arm`).
        """
        measured = getattr(self, "_measured_pose", None)
        if measured is not None:
            return {s: q.copy() for s, q in measured.items()}
        return self._declared_pose()

    def chain(self) -> Chain:
        """The segments as a :class:`~fusionlab.kinematics.chain.Chain` with the lengths in use."""
        lengths = self.segment_lengths_
        return arm_chain(lengths["upper_arm"], lengths["forearm"], trunk=self.trunk)

    @staticmethod
    def _check_rate(rate: float) -> float:
        if isinstance(rate, bool) or not isinstance(rate, (int, float, np.floating, np.integer)):
            raise InputDataError(f"rate must be a positive number of Hz, got {rate!r}")
        if not (math.isfinite(rate) and rate > 0):
            raise InputDataError(f"rate must be a positive number of Hz, got {rate!r}")
        return float(rate)

    def _check_calibrated(self, method: str) -> None:
        if not hasattr(self, "alignment_"):
            raise RuntimeError(
                f"{type(self).__name__}.{method} called before calibrate(static_orientations)"
            )

    @staticmethod
    def _segment_array(
        orientations: Mapping[str, ArrayLike], segment: str, what: str, single: bool
    ) -> FloatArray:
        if segment not in orientations:
            have = ", ".join(repr(k) for k in orientations) or "none"
            raise InputDataError(
                f"{what} has no orientations for segment {segment!r} (got {have})",
                hint="key sensor orientations by segment name: 'upper_arm', 'forearm'",
            )
        arr = np.asarray(orientations[segment], dtype=float)
        ok = arr.shape == (4,) if single else (arr.ndim == 2 and arr.shape[1] == 4)
        if not ok:
            shape = "(4,)" if single else "(N, 4)"
            raise InputDataError(f"{what}[{segment!r}] must have shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InputDataError(f"{what}[{segment!r}] has non-finite values")
        if np.any(np.linalg.norm(arr, axis=-1) == 0.0):
            raise InputDataError(f"{what}[{segment!r}] has a zero quaternion")
        return quat.normalize(arr)

    def _segments_from_sensors(self, q_sensor: Mapping[str, FloatArray], n: int | None
                               ) -> dict[str, FloatArray]:
        """Segment orientations, (n, 4) each (``n=None``: one sample, (4,))."""
        out = {}
        for s in self.segments:
            if s in self.alignment_:
                out[s] = quat.multiply(q_sensor[s], quat.conjugate(self.alignment_[s]))
            else:
                held = self.held_[s]
                out[s] = held.copy() if n is None else np.tile(held, (n, 1))
        return out

    def _joints(self, q_seg: Mapping[str, FloatArray]) -> tuple[FloatArray, FloatArray]:
        p = self.chain().positions(q_seg)
        return p["elbow"], p["wrist"]

    # -- calibration --------------------------------------------------------------

    def calibrate(self, static_orientations: Mapping[str, ArrayLike], *,
                  segment_orientations: Mapping[str, ArrayLike] | None = None) -> None:
        """Find each sensor's mount from the calibration samples.

        Parameters
        ----------
        static_orientations:
            segment name -> (M, 4) estimated sensor orientations (sensor→world,
            w first) over the calibration samples, M ≥ 1: the still period in the
            declared starting pose, or any samples whose segment orientations are
            measured. A trunk without a sensor may be left out.
        segment_orientations:
            segment name -> (M, 4) measured segment→world orientations at the same
            samples (same M per segment), for every segment of the model; rows with
            a non-finite value in either are left out. Default ``None``: the declared
            starting pose.

        The mount is the chordal mean of ``conj(q_seg) ⊗ q_sensor`` over the samples
        (with the declared pose: ``conj(q_seg0) ⊗ mean(q_sensor)``, the same thing).
        """
        declared = self._declared_pose()
        alignment: dict[str, FloatArray] = {}
        held: dict[str, FloatArray] = {}
        measured_pose: dict[str, FloatArray] = {}
        for s in self.segments:
            measured = None
            if segment_orientations is not None:
                if s not in segment_orientations:
                    have = ", ".join(map(repr, segment_orientations)) or "none"
                    raise InputDataError(f"segment_orientations has no measured orientation for segment "
                                         f"{s!r} (got {have})")
                measured = np.asarray(segment_orientations[s], dtype=float)
                if measured.ndim != 2 or measured.shape[1] != 4:
                    raise InputDataError(f"segment_orientations[{s!r}] must have shape (M, 4), got {measured.shape}")
            if s not in static_orientations and s in _HELD:
                if measured is None:
                    held[s] = declared[s]
                else:
                    rows = np.all(np.isfinite(measured), axis=1)
                    if not rows.any():
                        raise InputDataError(f"segment_orientations[{s!r}] has no finite sample")
                    held[s] = quat.mean(measured[rows])
                    measured_pose[s] = held[s]
                continue
            if measured is None:
                q = self._segment_array(static_orientations, s, "static_orientations", single=False)
                if q.shape[0] == 0:
                    raise InputDataError(f"static_orientations[{s!r}] has no samples")
                alignment[s] = quat.canonical(quat.multiply(quat.conjugate(declared[s]), quat.mean(q)))
                continue
            if s not in static_orientations:
                have = ", ".join(map(repr, static_orientations)) or "none"
                raise InputDataError(f"static_orientations has no orientations for segment {s!r} (got {have})",
                                     hint="key sensor orientations by segment name: 'upper_arm', 'forearm'")
            q = np.asarray(static_orientations[s], dtype=float)
            if q.shape != measured.shape:
                raise InputDataError(f"static_orientations[{s!r}] has shape {q.shape} but "
                                     f"segment_orientations[{s!r}] {measured.shape}")
            rows = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(measured), axis=1)
            if not rows.any():
                raise InputDataError(f"segment {s!r}: no calibration sample has both a sensor and a "
                                     "measured segment orientation")
            q_seg = quat.normalize(measured[rows])
            alignment[s] = quat.mean(quat.multiply(quat.conjugate(q_seg), quat.normalize(q[rows])))
            measured_pose[s] = quat.mean(q_seg)
        self.alignment_ = alignment
        self.held_ = held
        self._measured_pose = measured_pose if segment_orientations is not None else None

    # -- batch --------------------------------------------------------------------

    def solve(self, sensor_orientations: Mapping[str, ArrayLike], *, rate: float) -> Pose:
        """Segment orientations and joint positions over N samples.

        Parameters
        ----------
        sensor_orientations:
            segment name (``"upper_arm"``, ``"forearm"``, ``"trunk"`` with a trunk
            sensor) -> (N, 4) sensor→world quaternions. Other keys are ignored.
        rate:
            Sample rate, Hz (sets the displacement limit).

        Returns
        -------
        :class:`Pose` with ``segment_orientations`` (N, 4) per segment (the trunk's
        too) and ``joint_positions`` ``"elbow"``, ``"wrist"`` (N, 3), metres, world
        frame, relative to the shoulder.
        """
        self._check_calibrated("solve")
        rate = self._check_rate(rate)
        q_sensor = {
            s: self._segment_array(sensor_orientations, s, "sensor_orientations", single=False)
            for s in self.alignment_
        }
        n = {s: q.shape[0] for s, q in q_sensor.items()}
        if len(set(n.values())) != 1:
            raise InputDataError(f"sensor_orientations have different sample counts {n}")
        q_seg = self._segments_from_sensors(q_sensor, next(iter(n.values())))
        elbow, wrist = self._joints(q_seg)
        if self.limit_displacement and elbow.shape[0] > 1:
            bound_e, bound_f = self.step_bounds(rate)
            e_raw = elbow.tolist()
            w_raw = wrist.tolist()
            e_prev, w_prev = tuple(e_raw[0]), tuple(w_raw[0])
            for k in range(1, len(e_raw)):
                e_prev, w_prev = _limit_step(
                    e_prev, w_prev, tuple(e_raw[k]), tuple(w_raw[k]), bound_e, bound_f
                )
                elbow[k] = e_prev
                wrist[k] = w_prev
        return Pose(segment_orientations=q_seg, joint_positions={"elbow": elbow, "wrist": wrist})

    # -- online -------------------------------------------------------------------

    def start(self, rate: float) -> None:
        """Begin an online run at ``rate`` Hz (after :meth:`calibrate`)."""
        self._check_calibrated("start")
        self.rate_ = self._check_rate(rate)
        self._bounds = self.step_bounds(self.rate_)
        self._prev: tuple[_Vec, _Vec] | None = None

    def update(self, sensor_orientations: Mapping[str, ArrayLike]) -> Pose:
        """One sample: segment name -> (4,) sensor→world quaternion.

        Returns a one-sample :class:`Pose` ((4,) orientations, (3,) positions), equal
        to the corresponding row of :meth:`solve` over the same samples.
        """
        self._check_calibrated("update")
        if not hasattr(self, "_bounds"):
            raise RuntimeError(f"{type(self).__name__}.update called before start(rate)")
        q_sensor = {
            s: self._segment_array(sensor_orientations, s, "sensor_orientations", single=True)
            for s in self.alignment_
        }
        q_seg = self._segments_from_sensors(q_sensor, None)
        elbow, wrist = self._joints(q_seg)
        e: _Vec = (float(elbow[0]), float(elbow[1]), float(elbow[2]))
        w: _Vec = (float(wrist[0]), float(wrist[1]), float(wrist[2]))
        if self.limit_displacement and self._prev is not None:
            e, w = _limit_step(self._prev[0], self._prev[1], e, w, *self._bounds)
        self._prev = (e, w)
        return Pose(
            segment_orientations=q_seg,
            joint_positions={"elbow": np.array(e), "wrist": np.array(w)},
        )
