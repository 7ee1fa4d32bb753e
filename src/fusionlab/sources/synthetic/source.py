"""The ``synthetic-arm`` source: simulated upper-arm and forearm IMUs with ground truth."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from ...errors import ParameterError
from ...recording import Recording
from ...validation import check_bool
from ..base import Source
from .motion import MOTIONS, Motion, make_motion
from .sensor_model import PRESETS, SensorModel, get_preset
from .simulator import (
    FOREARM_DESCRIPTION,
    FOREARM_ROTATION_DEG,
    TRUNK_DESCRIPTION,
    TRUNK_ROTATION_DEG,
    TRUNK_SENSOR_POSITION,
    UPPER_ARM_DESCRIPTION,
    UPPER_ARM_ROTATION_DEG,
    SensorMount,
    apply_sensor_model,
    default_positions,
    simulate_ideal,
    true_joints,
    validate_simulation,
    vector3,
)
from .subjects import Subject, get_subject

Vec3 = tuple[float, float, float]

#: Segment lengths used when neither the lengths nor ``subjects`` are given, metres.
DEFAULT_UPPER_ARM_LENGTH = 0.30
DEFAULT_FOREARM_LENGTH = 0.25
# Last entropy word of the random stream of the held starting-pose errors (non-zero,
# so it can never coincide with a sensor-error stream's entropy).
_POSE_STREAM = 0x504F5345

# source parameter -> (motion field(s), motions that take it); the desk-path geometry
_PATH_PARAMS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "desk_height": (("desk_height",), ("circle", "rectangle")),
    "shoulder_height": (("shoulder_height",), ("circle", "rectangle")),
    "path_center": (("center_forward", "center_lateral"), ("circle", "rectangle")),
    "swivel_deg": (("swivel_deg",), ("circle", "rectangle")),
    "circle_radius": (("radius",), ("circle",)),
    "rectangle_size": (("width", "depth"), ("rectangle",)),
    "corner_radius": (("corner_radius",), ("rectangle",)),
}


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class SyntheticArmSource(Source):
    """Physics-based simulation of two IMUs on a two-segment arm (right arm, shoulder
    at the origin unless it sways, frames and starting pose of
    :mod:`fusionlab.kinematics.arm`).

    Each recording has the sensors ``"upper_arm"`` and ``"forearm"`` (and
    ``"trunk"`` with ``trunk_sensor``; gyroscope rad/s, accelerometer m/s² specific
    force, magnetometer µT, sensor frames), a
    still period of ``static_duration`` seconds in the starting pose, and ground
    truth (sensor and segment orientations, shoulder/elbow/wrist positions, and the
    designed wrist path ``"wrist_path"`` for the desk paths). The motion is
    deterministic; each seed draws a new realisation of the sensor errors (and of
    the held starting-pose error, if any), and the same seed gives bit-identical
    data. Physics and gyro sampling: :mod:`fusionlab.sources.synthetic.simulator`;
    error model and presets: :mod:`fusionlab.sources.synthetic.sensor_model`;
    subjects: :mod:`fusionlab.sources.synthetic.subjects`.

    The recording carries the segment lengths *as an experimenter measured them* in
    ``meta["segment_lengths"]`` (``{"upper_arm": L_u, "forearm": L_f}``, metres): the
    simulated lengths times ``1 + length_measurement_error``. The ``upper-limb``
    body model uses them when the scenario does not set its lengths
    (:meth:`fusionlab.kinematics.upper_limb.UpperLimb.adopt_recording`). The true
    lengths are in ``meta["true_segment_lengths"]``.

    When the elbow moves as a true 2-DoF joint (flexion about the upper arm's y axis,
    pronation about the forearm's x axis: every motion but ``"sinusoid"``, the desk
    paths and a forearm ``"constant_rate"``), the recording also carries the true
    joint axes and joint centres in the sensors' frames, ``meta["joint_axes"]`` and
    ``meta["joint_centers"]`` (:func:`.simulator.true_joints`), against which the
    joint constraints' estimates are scored.

    With a moving trunk (``trunk_motion_deg > 0``) the shoulder travels with it, and
    ``meta["position_origin"] = "shoulder"`` has the elbow and wrist scored relative
    to the shoulder (in world axes): the arm model places them from the segment
    orientations with the shoulder at its origin, and the trunk's own travel is not
    what it estimates.

    Parameters
    ----------
    motion:
        Motion name: ``"sinusoid"`` (the paper's test: every ZYX Euler angle of each
        segment follows ``A sin(2π τ/T + 0.5)``), ``"elevation"`` (shoulder flexion
        forward and back, elbow at 90°), ``"flexion_extension"`` (elbow about 90°,
        upper arm hanging), ``"static"``, ``"constant_rate"`` (the whole arm turning
        about world y); the daily activities ``"reach"``, ``"hand_to_mouth"``,
        ``"drink"`` (:mod:`.activities`); the desk paths ``"circle"`` and
        ``"rectangle"`` (:mod:`.paths`, wrist on the path by inverse kinematics
        with the simulated segment lengths).
    period:
        Motion period T, s; ``None`` = the motion's default (sinusoid 1, elevation
        4, flexion_extension 2, constant_rate 4 s per revolution, reach and
        hand_to_mouth 4, drink 8, circle and rectangle 6 s per lap). Not used by
        ``"static"``.
    amplitude_deg:
        Motion amplitude A, degrees; ``None`` = the motion's default (sinusoid 60,
        elevation 90, flexion_extension 50). Only for those three motions.
    motion_params:
        Other fields of the motion, by name (for example ``{ pronation_deg = 0 }``
        for a hinge elbow in ``"joint_exercise"``, ``{ elbow_amplitude_deg = 30 }``
        for ``"elevation"``); ``None`` = the motion's defaults.
    duration:
        Trial length including the still period, s.
    static_duration:
        Initial still period in the starting pose, s (``static_samples`` =
        ``round(static_duration · rate)``).
    ramp_duration:
        Smooth (C^∞) blend from stillness into the motion, s.
    rate:
        Sample rate, Hz (the paper's is 25).
    sensor_model:
        Error-model preset: ``"mtx"`` (Xsens MTx data sheet) or ``"ideal"`` (none).
    upper_arm_length, forearm_length:
        Simulated shoulder–elbow and elbow–wrist-centre lengths, metres; ``None`` =
        0.30 and 0.25 m, or the subject's when ``subjects`` is set (giving both
        ``subjects`` and a length is an error).
    upper_arm_sensor_position:
        Upper-arm sensor in the upper-arm frame, metres; ``None`` = lateral surface
        halfway down, ``(upper_arm_length / 2, -0.045, 0)``.
    forearm_sensor_position:
        Forearm sensor in the forearm frame, metres; ``None`` = dorsal side 1 cm from
        the wrist centre, ``(forearm_length - 0.01, 0, 0.02)``.
    upper_arm_sensor_rotation_deg:
        Sensor→segment rotation of the upper-arm sensor, ZYX Euler angles ordered
        (about x, y, z), degrees. Default ``(90, 0, 0)``: sensor x along the
        segment, sensor z pointing laterally outward.
    forearm_sensor_rotation_deg:
        The same for the forearm sensor. Default ``(0, 0, 0)``: sensor axes = forearm
        axes, z out of the dorsal side.
    field_ut:
        Earth magnetic field strength, µT.
    dip_deg:
        Magnetic dip below the horizon, degrees (the horizontal part points north, +y).
    gyro_sampling:
        ``"interval"``: mean body rate over the interval ending at each sample (exact
        strapdown integration reproduces the truth); ``"instantaneous"``: rate at the
        sample time.
    noise_scale:
        Factor (≥ 0) on the white-noise terms (``noise_density`` and ``noise_std``)
        of every channel of the preset: 0 = no white noise, 2 = twice the per-sample
        noise std; every other error term (biases, bias walk, misalignment, range,
        quantisation) is kept, with the same realisation for the same seed.
    subjects:
        Names of built-in simulated subjects (:data:`.subjects.SUBJECTS`, ``"S1"``
        1.55 m … ``"S8"`` 1.90 m, segment lengths after Winter's proportions), or
        ``None`` for one arm of ``upper_arm_length`` / ``forearm_length``. With
        subjects the source yields every seed for each subject in turn:
        ``count = len(seeds) · len(subjects)``, recordings named
        ``f"{motion}/{subject}/rep{i:02d}"`` with ``meta["subject"]``; the subject's
        sensor errors come from the seed and the subject together, so two subjects
        never share a noise realisation.
    length_measurement_error:
        Relative error of the measured segment lengths that go into
        ``meta["segment_lengths"]``: one number for both segments or
        ``(upper arm, forearm)``; measured = true · (1 + error). 0.05 = measured
        5 % too long. Must be > −1.
    start_pose_error_deg:
        Sensor-to-segment misalignment through an imperfectly held starting pose,
        degrees in [0, 180): in every repetition each segment is held rotated by
        this angle about its own random axis (uniform on the sphere, drawn from the
        seed) away from the declared starting pose during the still period, and the
        error goes while the movement ramps in (:mod:`.simulator`). A body model that
        calibrates its mounts from the declared pose is then off by exactly this
        angle per segment for the whole trial. (A constant mount rotation alone
        would be calibrated away exactly, so it is not a misalignment for the
        body model; sensor slip on soft tissue is not modelled.)
    shoulder_motion_m:
        Amplitude of a slow shoulder sway, metres (0 = fixed shoulder): forward–back
        with this amplitude, up–down with half of it at twice the frequency
        (:class:`~.motion.Motion`). Both accelerometers feel the shoulder's
        acceleration and the true joints (``"shoulder"`` included) move with it;
        the desk paths stay on the desk.
    shoulder_period:
        Period of the shoulder sway, s.
    trunk_motion_deg:
        Amplitude of a moving trunk's forward lean, degrees in [0, 45] (0 = trunk
        still); it also bends sideways and twists, carries the shoulder and the arm
        (:class:`~.motion.Motion`). Not for the desk paths.
    trunk_period:
        Period of the trunk's lean, s.
    trunk_sensor:
        Add a third sensor, ``"trunk"``, on the trunk segment (the truth then has
        the trunk's orientation).
    trunk_sensor_position:
        Trunk sensor in the trunk frame (origin at the shoulder, x forward, y left,
        z up in the starting pose), metres; ``None`` = on the sternum,
        ``(0.08, 0.17, −0.15)``.
    trunk_sensor_rotation_deg:
        Sensor→trunk rotation, ZYX degrees ordered (about x, y, z). Default
        ``(0, 90, 0)``: sensor z out of the chest.
    desk_height, shoulder_height:
        Desk paths only: desk surface and seated shoulder (acromion) above the floor,
        metres; ``None`` = 0.75 and 1.05 (the path plane 0.30 m below the shoulder,
        :mod:`.paths`).
    path_center:
        Desk paths only: path centre (forward, lateral-left) of the shoulder, metres;
        ``None`` = (0.27, 0).
    swivel_deg:
        Desk paths only: swivel angle of the elbow in the inverse kinematics,
        degrees from the lowest elbow position, positive outward; ``None`` = 20.
    circle_radius:
        ``"circle"`` only: radius, metres; ``None`` = 0.1 (the paper's).
    rectangle_size:
        ``"rectangle"`` only: (width along the desk edge, depth away from the
        subject), metres; ``None`` = (0.2, 0.14) (the paper's).
    corner_radius:
        ``"rectangle"`` only: radius of the rounded corners, metres; ``None`` = 0.02.
    """

    stochastic: ClassVar[bool] = True

    def __init__(
        self,
        motion: str = "sinusoid",
        period: float | None = None,
        amplitude_deg: float | None = None,
        motion_params: Mapping[str, float] | None = None,
        duration: float = 60.0,
        static_duration: float = 2.0,
        ramp_duration: float = 1.0,
        rate: float = 25.0,
        sensor_model: str = "mtx",
        upper_arm_length: float | None = None,
        forearm_length: float | None = None,
        upper_arm_sensor_position: Vec3 | None = None,
        forearm_sensor_position: Vec3 | None = None,
        upper_arm_sensor_rotation_deg: Vec3 = UPPER_ARM_ROTATION_DEG,
        forearm_sensor_rotation_deg: Vec3 = FOREARM_ROTATION_DEG,
        field_ut: float = 49.0,
        dip_deg: float = 64.0,
        gyro_sampling: str = "interval",
        noise_scale: float = 1.0,
        subjects: tuple[str, ...] | None = None,
        length_measurement_error: float | tuple[float, float] = 0.0,
        start_pose_error_deg: float = 0.0,
        shoulder_motion_m: float = 0.0,
        shoulder_period: float = 5.0,
        trunk_motion_deg: float = 0.0,
        trunk_period: float = 6.0,
        trunk_sensor: bool = False,
        trunk_sensor_position: Vec3 | None = None,
        trunk_sensor_rotation_deg: Vec3 = TRUNK_ROTATION_DEG,
        desk_height: float | None = None,
        shoulder_height: float | None = None,
        path_center: tuple[float, float] | None = None,
        swivel_deg: float | None = None,
        circle_radius: float | None = None,
        rectangle_size: tuple[float, float] | None = None,
        corner_radius: float | None = None,
    ) -> None:
        self.motion = motion
        self.period = period
        self.amplitude_deg = amplitude_deg
        self.motion_params = motion_params
        self.duration = duration
        self.static_duration = static_duration
        self.ramp_duration = ramp_duration
        self.rate = rate
        self.sensor_model = sensor_model
        self.upper_arm_length = upper_arm_length
        self.forearm_length = forearm_length
        self.upper_arm_sensor_position = upper_arm_sensor_position
        self.forearm_sensor_position = forearm_sensor_position
        self.upper_arm_sensor_rotation_deg = upper_arm_sensor_rotation_deg
        self.forearm_sensor_rotation_deg = forearm_sensor_rotation_deg
        self.field_ut = field_ut
        self.dip_deg = dip_deg
        self.gyro_sampling = gyro_sampling
        self.noise_scale = noise_scale
        self.subjects = subjects
        self.length_measurement_error = length_measurement_error
        self.start_pose_error_deg = start_pose_error_deg
        self.shoulder_motion_m = shoulder_motion_m
        self.shoulder_period = shoulder_period
        self.trunk_motion_deg = trunk_motion_deg
        self.trunk_period = trunk_period
        self.trunk_sensor = trunk_sensor
        self.trunk_sensor_position = trunk_sensor_position
        self.trunk_sensor_rotation_deg = trunk_sensor_rotation_deg
        self.desk_height = desk_height
        self.shoulder_height = shoulder_height
        self.path_center = path_center
        self.swivel_deg = swivel_deg
        self.circle_radius = circle_radius
        self.rectangle_size = rectangle_size
        self.corner_radius = corner_radius
        self._validate()

    # -- validation -------------------------------------------------------------------

    def _validate(self) -> None:
        for name in (
            "duration",
            "static_duration",
            "ramp_duration",
            "rate",
            "field_ut",
            "dip_deg",
            "noise_scale",
            "start_pose_error_deg",
            "shoulder_motion_m",
            "shoulder_period",
            "trunk_motion_deg",
            "trunk_period",
        ):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value)):
                raise ParameterError(f"{name} must be a finite number, got {value!r}")
        for name in ("period", "amplitude_deg", "upper_arm_length", "forearm_length"):
            value = getattr(self, name)
            if value is not None and not _is_number(value):
                raise ParameterError(f"{name} must be a number, got {value!r}")
        if not isinstance(self.motion, str) or self.motion not in MOTIONS:
            raise ParameterError(f"motion must be one of {sorted(MOTIONS)}, got {self.motion!r}")
        if not isinstance(self.sensor_model, str) or self.sensor_model not in PRESETS:
            raise ParameterError(
                f"sensor_model must be one of {sorted(PRESETS)}, got {self.sensor_model!r}"
            )
        if self.noise_scale < 0:
            raise ParameterError(f"noise_scale must be >= 0, got {self.noise_scale!r}")
        if not 0.0 <= self.start_pose_error_deg < 180.0:
            raise ParameterError(
                f"start_pose_error_deg must be in [0, 180) degrees, got {self.start_pose_error_deg!r}"
            )
        if self.shoulder_motion_m < 0:
            raise ParameterError(
                f"shoulder_motion_m must be >= 0 metres, got {self.shoulder_motion_m!r}"
            )
        if self.shoulder_period <= 0:
            raise ParameterError(f"shoulder_period must be > 0 s, got {self.shoulder_period!r}")
        if not 0.0 <= self.trunk_motion_deg <= 45.0:
            raise ParameterError(
                f"trunk_motion_deg must be in [0, 45] degrees, got {self.trunk_motion_deg!r}"
            )
        if self.trunk_period <= 0:
            raise ParameterError(f"trunk_period must be > 0 s, got {self.trunk_period!r}")
        check_bool("trunk_sensor", self.trunk_sensor)
        if self.trunk_sensor_position is not None:
            vector3("trunk_sensor_position", self.trunk_sensor_position)
        vector3("trunk_sensor_rotation_deg", self.trunk_sensor_rotation_deg)
        self._length_errors()
        subjects = self._subjects()
        if self.subjects is not None:
            for name in ("upper_arm_length", "forearm_length"):
                if getattr(self, name) is not None:
                    raise ParameterError(
                        f"{name} cannot be combined with subjects (each subject has its own "
                        f"segment lengths), got {name} = {getattr(self, name)!r}",
                        hint=f"remove {name} or subjects",
                    )
        for subject in subjects:
            lu, lf = self._true_lengths(subject)
            validate_simulation(
                self.rate, self.duration, lu, lf, self.field_ut, self.dip_deg, self.gyro_sampling
            )
        if not 0.0 <= self.static_duration < self.duration:
            raise ParameterError(
                f"static_duration must be >= 0 and shorter than duration ({self.duration!r} s), "
                f"got {self.static_duration!r}"
            )
        for name in ("upper_arm_sensor_position", "forearm_sensor_position"):
            if getattr(self, name) is not None:
                vector3(name, getattr(self, name))
        for name in ("upper_arm_sensor_rotation_deg", "forearm_sensor_rotation_deg"):
            vector3(name, getattr(self, name))
        self._path_geometry()
        for subject in subjects:
            # checks the motion-specific ranges (period, amplitude_deg) and, for the
            # desk paths, that every subject's arm reaches the path
            self._build_motion(*self._true_lengths(subject))

    def _length_errors(self) -> tuple[float, float]:
        """(upper arm, forearm) relative length-measurement errors."""
        e = self.length_measurement_error
        values = (e, e) if _is_number(e) else e
        if (
            not isinstance(values, (tuple, list))
            or len(values) != 2
            or not all(_is_number(v) and math.isfinite(v) and v > -1.0 for v in values)
        ):
            raise ParameterError(
                "length_measurement_error must be a finite number > -1 or two of them "
                f"(upper arm, forearm), got {e!r}"
            )
        return float(values[0]), float(values[1])

    def _subjects(self) -> list[Subject | None]:
        if self.subjects is None:
            return [None]
        names = self.subjects
        if isinstance(names, str) or not isinstance(names, (tuple, list)) or not names:
            raise ParameterError(
                f"subjects must be a non-empty list of subject names, got {names!r}"
            )
        if len(set(names)) != len(names):
            raise ParameterError(f"subjects must not repeat a name, got {list(names)!r}")
        return [get_subject(n) for n in names]

    def _path_geometry(self) -> dict[str, Any]:
        """Motion fields of the desk-path parameters that are set."""
        out: dict[str, Any] = {}
        for param, (fields, motions) in _PATH_PARAMS.items():
            value = getattr(self, param)
            if value is None:
                continue
            if self.motion not in motions:
                raise ParameterError(
                    f"{param} is only used by motion {' and '.join(map(repr, motions))}, "
                    f"not {self.motion!r}"
                )
            values = (value,) if len(fields) == 1 else value
            if (
                not isinstance(values, (tuple, list))
                or len(values) != len(fields)
                or not all(_is_number(v) and math.isfinite(v) for v in values)
            ):
                raise ParameterError(
                    f"{param} must be {len(fields)} finite number(s), got {value!r}"
                )
            out.update({f: float(v) for f, v in zip(fields, values, strict=True)})
        return out

    # -- building ---------------------------------------------------------------------

    def _true_lengths(self, subject: Subject | None) -> tuple[float, float]:
        if subject is not None:
            return subject.upper_arm_length, subject.forearm_length
        lu = DEFAULT_UPPER_ARM_LENGTH if self.upper_arm_length is None else self.upper_arm_length
        lf = DEFAULT_FOREARM_LENGTH if self.forearm_length is None else self.forearm_length
        return float(lu), float(lf)

    def _build_motion(self, upper_arm_length: float, forearm_length: float) -> Motion:
        # motions that need the arm's geometry (the inverse-kinematics paths) declare
        # the segment lengths as fields; they get the simulated ones
        fields = {f.name for f in dataclasses.fields(MOTIONS[self.motion])}
        lengths = {"upper_arm_length": upper_arm_length, "forearm_length": forearm_length}
        geometry = {k: v for k, v in lengths.items() if k in fields}
        extra = dict(self.motion_params or {})
        for key in ("period", "amplitude_deg", "name", "static_duration", "ramp_duration", "shoulder_motion_m",
                    "shoulder_period", "trunk_motion_deg", "trunk_period"):
            if key in extra:
                raise ParameterError(f"motion_params.{key}: set it as the source's own parameter {key}")
        return make_motion(
            self.motion,
            **extra,
            period=self.period,
            amplitude_deg=self.amplitude_deg,
            static_duration=self.static_duration,
            ramp_duration=self.ramp_duration,
            shoulder_motion_m=self.shoulder_motion_m,
            shoulder_period=self.shoulder_period,
            trunk_motion_deg=self.trunk_motion_deg,
            trunk_period=self.trunk_period,
            **geometry,
            **self._path_geometry(),
        )

    def _mounts(self, upper_arm_length: float, forearm_length: float) -> dict[str, SensorMount]:
        pos = default_positions(upper_arm_length, forearm_length)
        if self.upper_arm_sensor_position is not None:
            pos["upper_arm"] = vector3("upper_arm_sensor_position", self.upper_arm_sensor_position)
        if self.forearm_sensor_position is not None:
            pos["forearm"] = vector3("forearm_sensor_position", self.forearm_sensor_position)
        mounts = {
            "upper_arm": SensorMount.from_euler_deg(
                "upper_arm",
                pos["upper_arm"],
                self.upper_arm_sensor_rotation_deg,
                UPPER_ARM_DESCRIPTION,
            ),
            "forearm": SensorMount.from_euler_deg(
                "forearm",
                pos["forearm"],
                self.forearm_sensor_rotation_deg,
                FOREARM_DESCRIPTION,
            ),
        }
        if self.trunk_sensor:  # last, so the arm sensors keep their error streams
            position = (TRUNK_SENSOR_POSITION if self.trunk_sensor_position is None
                        else vector3("trunk_sensor_position", self.trunk_sensor_position))
            mounts["trunk"] = SensorMount.from_euler_deg(
                "trunk", position, self.trunk_sensor_rotation_deg, TRUNK_DESCRIPTION
            )
        return mounts

    def _error_model(self) -> SensorModel:
        return get_preset(self.sensor_model).with_noise_scale(self.noise_scale)

    def start_pose_errors(self, seed: int, subject: str | None = None) -> dict[str, list[float]]:
        """segment -> (3,) rotation vector (world frame, rad) of the held starting-pose
        error for ``seed`` (and ``subject``): angle ``start_pose_error_deg``, axis
        uniform on the sphere. Empty when ``start_pose_error_deg`` is 0."""
        if self.start_pose_error_deg == 0.0:
            return {}
        number = 0 if subject is None else get_subject(subject).number
        rng = np.random.default_rng([int(seed), number, _POSE_STREAM])
        angle = math.radians(self.start_pose_error_deg)
        out = {}
        for seg in ("upper_arm", "forearm"):
            axis = rng.standard_normal(3)
            out[seg] = [float(v) for v in angle * axis / np.linalg.norm(axis)]
        return out

    def _jsonable_params(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.get_params().items()}

    # -- the Source interface ---------------------------------------------------------

    def count(self, seeds: Sequence[int]) -> int:
        return len(seeds) * len(self._subjects())

    def recordings(self, seeds: Sequence[int]) -> Iterator[Recording]:
        """One recording per seed (per subject, subject after subject).

        Named ``f"{motion}/rep{i:02d}"`` (``f"{motion}/{subject}/rep{i:02d}"`` with
        subjects; i = index in ``seeds``). ``meta`` holds ``source``, ``params``
        (this source's parameters), ``motion`` (the motion's resolved parameters),
        ``sensor_positions``, ``segment_lengths`` (measured), ``true_segment_lengths``,
        ``seed`` and ``repetition`` (= i), and with subjects ``subject`` and
        ``stature``; with ``start_pose_error_deg > 0`` also ``start_pose_error``
        (segment -> rotation vector, degrees, world frame). The error-free simulation
        is computed once per subject and shared by the seeds, unless the starting-pose
        error makes every repetition's motion different.
        """
        model = self._error_model()
        e_u, e_f = self._length_errors()
        for subject in self._subjects():
            lu, lf = self._true_lengths(subject)
            motion = self._build_motion(lu, lf)
            mounts = self._mounts(lu, lf)
            simulation = {
                "rate": self.rate,
                "duration": self.duration,
                "upper_arm_length": lu,
                "forearm_length": lf,
                "field_ut": self.field_ut,
                "dip_deg": self.dip_deg,
                "gyro_sampling": self.gyro_sampling,
            }
            shared = None if self.start_pose_error_deg > 0 else simulate_ideal(
                motion, mounts, **simulation
            )
            base_meta: dict[str, Any] = {
                "source": "synthetic-arm",
                "params": self._jsonable_params(),
                "motion": motion.params(),
                "sensor_positions": {k: list(m.position) for k, m in mounts.items()},
                "segment_lengths": {"upper_arm": lu * (1.0 + e_u), "forearm": lf * (1.0 + e_f)},
                "true_segment_lengths": {"upper_arm": lu, "forearm": lf},
                **true_joints(motion, mounts, np.arange(round(self.duration * self.rate)) / self.rate,
                              upper_arm_length=lu),
            }
            if self.trunk_motion_deg > 0:
                # the trunk carries the shoulder through the world; the arm model places
                # the joints relative to the shoulder, so they are scored that way
                base_meta["position_origin"] = "shoulder"
            prefix = self.motion
            if subject is not None:
                base_meta.update(subject=subject.name, stature=subject.stature)
                prefix = f"{self.motion}/{subject.name}"
            for i, seed in enumerate(seeds):
                meta = dict(base_meta, seed=int(seed), repetition=i)
                ideal = shared
                if ideal is None:
                    errors = self.start_pose_errors(
                        int(seed), None if subject is None else subject.name
                    )
                    meta["start_pose_error"] = {
                        k: [math.degrees(v) for v in rv] for k, rv in errors.items()
                    }
                    ideal = simulate_ideal(motion, mounts, start_pose_error=errors, **simulation)
                # the subject is part of the sensor-error stream; without subjects the
                # stream is the seed alone
                entropy: int | list[int] = (
                    int(seed) if subject is None else [int(seed), subject.number]
                )
                yield apply_sensor_model(
                    ideal,
                    model,
                    np.random.default_rng(entropy),
                    name=f"{prefix}/rep{i:02d}",
                    meta=meta,
                )
