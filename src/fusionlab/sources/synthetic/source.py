"""The ``synthetic-arm`` source: simulated upper-arm and forearm IMUs with ground truth."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from typing import Any, ClassVar

import numpy as np

from ...errors import ParameterError
from ...recording import Recording
from ..base import Source
from .motion import MOTIONS, Motion, make_motion
from .sensor_model import PRESETS
from .simulator import (
    FOREARM_DESCRIPTION,
    FOREARM_ROTATION_DEG,
    UPPER_ARM_DESCRIPTION,
    UPPER_ARM_ROTATION_DEG,
    SensorMount,
    apply_sensor_model,
    default_positions,
    simulate_ideal,
    validate_simulation,
    vector3,
)

Vec3 = tuple[float, float, float]


class SyntheticArmSource(Source):
    """Physics-based simulation of two IMUs on a two-segment arm (right arm, shoulder
    fixed at the origin, frames and starting pose of :mod:`fusionlab.kinematics.arm`).

    Each recording has the sensors ``"upper_arm"`` and ``"forearm"`` (gyroscope
    rad/s, accelerometer m/s² specific force, magnetometer µT, sensor frames), a
    still period of ``static_duration`` seconds in the starting pose, and ground
    truth (sensor and segment orientations, shoulder/elbow/wrist positions). The
    motion is deterministic; each seed draws a new realisation of the sensor errors,
    and the same seed gives bit-identical data. Physics and gyro sampling:
    :mod:`fusionlab.sources.synthetic.simulator`; error model and presets:
    :mod:`fusionlab.sources.synthetic.sensor_model`.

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
        with this source's segment lengths).
    period:
        Motion period T, s; ``None`` = the motion's default (sinusoid 1, elevation
        4, flexion_extension 2, constant_rate 4 s per revolution, reach and
        hand_to_mouth 4, drink 8, circle and rectangle 6 s per lap). Not used by
        ``"static"``.
    amplitude_deg:
        Motion amplitude A, degrees; ``None`` = the motion's default (sinusoid 60,
        elevation 90, flexion_extension 50). Only for those three motions.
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
        Shoulder–elbow and elbow–wrist-centre lengths, metres.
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
    """

    stochastic: ClassVar[bool] = True

    def __init__(
        self,
        motion: str = "sinusoid",
        period: float | None = None,
        amplitude_deg: float | None = None,
        duration: float = 60.0,
        static_duration: float = 2.0,
        ramp_duration: float = 1.0,
        rate: float = 25.0,
        sensor_model: str = "mtx",
        upper_arm_length: float = 0.30,
        forearm_length: float = 0.25,
        upper_arm_sensor_position: Vec3 | None = None,
        forearm_sensor_position: Vec3 | None = None,
        upper_arm_sensor_rotation_deg: Vec3 = UPPER_ARM_ROTATION_DEG,
        forearm_sensor_rotation_deg: Vec3 = FOREARM_ROTATION_DEG,
        field_ut: float = 49.0,
        dip_deg: float = 64.0,
        gyro_sampling: str = "interval",
    ) -> None:
        self.motion = motion
        self.period = period
        self.amplitude_deg = amplitude_deg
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
        self._validate()

    def _validate(self) -> None:
        for name in (
            "duration",
            "static_duration",
            "ramp_duration",
            "rate",
            "upper_arm_length",
            "forearm_length",
            "field_ut",
            "dip_deg",
        ):
            value = getattr(self, name)
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value)):
                raise ParameterError(f"{name} must be a finite number, got {value!r}")
        for name in ("period", "amplitude_deg"):
            value = getattr(self, name)
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if value is not None and not number:
                raise ParameterError(f"{name} must be a number, got {value!r}")
        if not isinstance(self.motion, str) or self.motion not in MOTIONS:
            raise ParameterError(f"motion must be one of {sorted(MOTIONS)}, got {self.motion!r}")
        if not isinstance(self.sensor_model, str) or self.sensor_model not in PRESETS:
            raise ParameterError(
                f"sensor_model must be one of {sorted(PRESETS)}, got {self.sensor_model!r}"
            )
        validate_simulation(
            self.rate,
            self.duration,
            self.upper_arm_length,
            self.forearm_length,
            self.field_ut,
            self.dip_deg,
            self.gyro_sampling,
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
        self._build_motion()  # checks the motion-specific ranges (period, amplitude_deg)

    def _build_motion(self) -> Motion:
        # motions that need the arm's geometry (the inverse-kinematics paths) declare
        # the segment lengths as fields; they get the source's
        fields = {f.name for f in dataclasses.fields(MOTIONS[self.motion])}
        geometry = {
            k: getattr(self, k) for k in ("upper_arm_length", "forearm_length") if k in fields
        }
        return make_motion(
            self.motion,
            period=self.period,
            amplitude_deg=self.amplitude_deg,
            static_duration=self.static_duration,
            ramp_duration=self.ramp_duration,
            **geometry,
        )

    def _mounts(self) -> dict[str, SensorMount]:
        pos = default_positions(self.upper_arm_length, self.forearm_length)
        if self.upper_arm_sensor_position is not None:
            pos["upper_arm"] = vector3("upper_arm_sensor_position", self.upper_arm_sensor_position)
        if self.forearm_sensor_position is not None:
            pos["forearm"] = vector3("forearm_sensor_position", self.forearm_sensor_position)
        return {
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

    def _jsonable_params(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.get_params().items()}

    def count(self, seeds: Sequence[int]) -> int:
        return len(seeds)

    def recordings(self, seeds: Sequence[int]) -> Iterator[Recording]:
        """One recording per seed, named ``f"{motion}/rep{i:02d}"`` (i = index in ``seeds``).

        ``meta`` holds ``source``, ``params`` (this source's parameters), ``motion``
        (the motion's resolved parameters), ``sensor_positions``, ``seed`` and
        ``repetition``. The error-free simulation is computed once and shared.
        """
        motion = self._build_motion()
        mounts = self._mounts()
        ideal = simulate_ideal(
            motion,
            mounts,
            rate=self.rate,
            duration=self.duration,
            upper_arm_length=self.upper_arm_length,
            forearm_length=self.forearm_length,
            field_ut=self.field_ut,
            dip_deg=self.dip_deg,
            gyro_sampling=self.gyro_sampling,
        )
        base_meta = {
            "source": "synthetic-arm",
            "params": self._jsonable_params(),
            "motion": motion.params(),
            "sensor_positions": {k: list(m.position) for k, m in mounts.items()},
        }
        for i, seed in enumerate(seeds):
            meta = dict(base_meta, seed=int(seed), repetition=i)
            yield apply_sensor_model(
                ideal,
                self.sensor_model,
                np.random.default_rng(int(seed)),
                name=f"{self.motion}/rep{i:02d}",
                meta=meta,
            )
