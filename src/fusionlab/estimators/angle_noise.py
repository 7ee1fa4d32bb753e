"""The ``angle-noise`` pseudo-estimator: the truth with Gaussian noise on its Euler angles.

Zhou & Hu's synthetic test (Sec. III-A, Table I, Fig. 4) does not simulate sensor
signals: it adds zero-mean Gaussian noise of a given variance to the Euler angles of
each segment and feeds the noisy angles to the arm model. This module reproduces
that test inside the ordinary scenario machinery. It ignores the IMU samples
altogether and needs the recording's ground truth, so it is run by
:func:`fusionlab.runner.estimate_sensors` through :meth:`AngleNoise.estimate_recording`
(its ``needs_truth`` class attribute says so); the sample-based
:meth:`~fusionlab.estimators.base.Estimator.estimate` and the online path raise.

What is perturbed, for each sensor ``s`` on segment ``g`` (``ImuData.placement``),
at every sample ``k`` (the still period included):

1. the true segment orientation ``q_g(k)`` (``truth.segment_orientations[g]``,
   segment→world) is expressed relative to the declared starting-pose orientation
   ``q_g0`` (:data:`fusionlab.kinematics.arm.STARTING_POSES`): ``r(k) = q_g(k) ⊗
   conj(q_g0)``, the rotation in world axes whose ZYX Euler angles the paper's
   sinusoid prescribes (:class:`fusionlab.sources.synthetic.motion.Sinusoid`), and
   the angles the metrics' ``rms_angle_*`` compare;
2. its ZYX Euler angles (roll about x, pitch about y, yaw about z) each get an
   independent draw of ``N(0, variance_deg2)`` degrees²;
3. the noisy segment orientation ``q̃_g(k) = r̃(k) ⊗ q_g0`` is mapped back to the
   sensor with the true mount: ``q̃_s(k) = q̃_g(k) ⊗ conj(q_g(k)) ⊗ q_s(k)``, where
   ``q_s`` is ``truth.sensor_orientations[s]``. Because ``conj(q_g) ⊗ q_s`` is the
   true (constant) sensor→segment mount, this is the noisy segment composed with the
   true mount, so the body model's still-period calibration sees a sensor that is
   consistently mounted; at ``variance_deg2 = 0`` the output is the true sensor
   orientation (up to rounding) and the joint positions are exact.

Noise draws: one :class:`numpy.random.Generator` per sensor, seeded from the
recording's seed (``recording.meta["seed"]``; the CRC-32 of the recording name when
the recording has none), the ``seed`` parameter and the CRC-32 of the sensor name,
so sensors get independent noise and the same recording gives the same noise. The
variance does not enter the seed: a sweep over ``variance_deg2`` scales one set of
standard-normal draws per recording (common random numbers, which makes the
conditions of a sweep paired).
"""

from __future__ import annotations

import math
import zlib
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import quaternion as quat
from ..errors import InputDataError, ParameterError
from ..kinematics.arm import STARTING_POSES
from ..recording import Recording
from ..validation import check_number
from .base import Estimator

FloatArray = NDArray[np.float64]

_NEEDS_TRUTH_HINT = (
    "angle-noise perturbs the recording's true segment orientations; run it through a "
    "scenario (fusionlab.runner.estimate_sensors) or call estimate_recording(recording)"
)


def perturb_euler_zyx(
    q_segment: ArrayLike, q_reference: ArrayLike, noise_rad: ArrayLike
) -> FloatArray:
    """Add ``noise_rad`` to the ZYX Euler angles of ``q_segment`` relative to ``q_reference``.

    Parameters
    ----------
    q_segment:
        (N, 4) segment→world orientations (w, x, y, z).
    q_reference:
        (4,) segment→world reference orientation (the starting pose).
    noise_rad:
        (N, 3) angle perturbations, rad, ordered (about x, about y, about z).

    Returns
    -------
    (N, 4) unit quaternions ``from_euler_zyx(euler(q ⊗ conj(q_ref)) + noise) ⊗ q_ref``.
    """
    q = quat.normalize(np.asarray(q_segment, dtype=float))
    ref = quat.normalize(np.asarray(q_reference, dtype=float))
    rel = quat.multiply(q, quat.conjugate(ref))
    angles = quat.to_euler_zyx(rel) + np.asarray(noise_rad, dtype=float)
    return quat.normalize(quat.multiply(quat.from_euler_zyx(angles), ref))


class AngleNoise(Estimator):
    """The true orientation with Gaussian noise on each segment's ZYX Euler angles.

    A pseudo-estimator for Zhou & Hu's synthetic test (Table I, Fig. 4); see the
    module docstring for exactly what is perturbed and how the noise is seeded. It
    needs ground truth (``needs_truth = True``): use :meth:`estimate_recording`.

    Parameters
    ----------
    variance_deg2:
        Variance of the zero-mean Gaussian noise added to each Euler angle, deg²
        (>= 0; the paper's 0, 2, …, 12). The standard deviation is
        ``sqrt(variance_deg2)`` degrees.
    seed:
        Extra seed (>= 0) combined with the recording's seed, so that several
        ``angle-noise`` entries on one recording can draw different noise.
    starting_pose:
        Key of :data:`fusionlab.kinematics.arm.STARTING_POSES`: the reference the
        Euler angles are taken from. Default ``"paper"``.
    """

    #: Runs on the recording's ground truth, not on its sensor samples.
    needs_truth: ClassVar[bool] = True
    online: ClassVar[bool] = False

    def __init__(self, variance_deg2: float = 0.0, seed: int = 0, starting_pose: str = "paper") -> None:
        check_number("variance_deg2", variance_deg2, low=0.0)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
        if starting_pose not in STARTING_POSES:
            known = ", ".join(repr(k) for k in STARTING_POSES)
            raise ParameterError(f"starting_pose must be one of {known}, got {starting_pose!r}")
        self.variance_deg2 = variance_deg2
        self.seed = seed
        self.starting_pose = starting_pose

    @property
    def sigma_rad(self) -> float:
        """Standard deviation of the angle noise, rad."""
        return math.radians(math.sqrt(float(self.variance_deg2)))

    # -- the truth-based path ---------------------------------------------------------

    def generator(self, recording: Recording, sensor: str) -> np.random.Generator:
        """The noise generator of one sensor of one recording (see the module docstring)."""
        rec_seed = recording.meta.get("seed")
        if rec_seed is None:
            rec_seed = zlib.crc32(recording.name.encode("utf-8"))
        entropy = [int(rec_seed), int(self.seed), zlib.crc32(sensor.encode("utf-8"))]
        return np.random.default_rng(np.random.SeedSequence(entropy))

    def estimate_recording(self, recording: Recording) -> dict[str, FloatArray]:
        """Noisy sensor orientations of every sensor of ``recording``.

        Parameters
        ----------
        recording:
            A recording whose ``truth`` has ``segment_orientations`` for the segment
            of each sensor (``ImuData.placement.segment``, or the sensor's name when
            it has no placement) and ``sensor_orientations`` for each sensor.

        Returns
        -------
        sensor name -> (N, 4) sensor→world quaternions (w, x, y, z).

        Raises
        ------
        InputDataError
            No ground truth, or a sensor whose true sensor or segment orientation
            is missing (the message names the recording, the sensor and the segment).
        """
        truth = recording.truth
        if truth is None:
            raise InputDataError(f"angle-noise needs ground truth, and recording {recording.name!r} has none",
                                 hint=_NEEDS_TRUTH_HINT)
        reference = STARTING_POSES[self.starting_pose]
        sigma = self.sigma_rad
        out: dict[str, FloatArray] = {}
        for name, imu in recording.sensors.items():
            segment = imu.placement.segment if imu.placement is not None else name
            if name not in truth.sensor_orientations:
                raise InputDataError(
                    f"angle-noise needs the true orientation of sensor {name!r}, which recording "
                    f"{recording.name!r} does not have")
            if segment not in truth.segment_orientations or segment not in reference:
                have = ", ".join(map(repr, truth.segment_orientations)) or "none"
                raise InputDataError(
                    f"angle-noise needs the true orientation of segment {segment!r} (sensor {name!r}) "
                    f"in recording {recording.name!r}; its truth has segments: {have}",
                    hint=f"the starting pose {self.starting_pose!r} declares "
                         + ", ".join(map(repr, reference)))
            q_seg = quat.normalize(np.asarray(truth.segment_orientations[segment], dtype=float))
            q_sensor = quat.normalize(np.asarray(truth.sensor_orientations[name], dtype=float))
            n = len(imu)
            if q_seg.shape[0] != n or q_sensor.shape[0] != n:
                raise InputDataError(
                    f"recording {recording.name!r}: the truth of sensor {name!r} has "
                    f"{q_sensor.shape[0]} samples and of segment {segment!r} {q_seg.shape[0]}, "
                    f"the sensor {n}")
            noise = sigma * self.generator(recording, name).standard_normal((n, 3))
            noisy_seg = perturb_euler_zyx(q_seg, reference[segment], noise)
            # the world-frame perturbation of the segment, carried to the sensor: the
            # noisy segment composed with the true mount conj(q_seg) ⊗ q_sensor
            delta = quat.multiply(noisy_seg, quat.conjugate(q_seg))
            out[name] = quat.normalize(quat.multiply(delta, q_sensor))
        return out

    # -- the sample-based paths cannot work ----------------------------------------------

    def estimate(
        self,
        gyr: ArrayLike,
        acc: ArrayLike,
        mag: ArrayLike | None = None,
        *,
        rate: float,
        q0: ArrayLike | None = None,
    ) -> FloatArray:
        """Always raises: the orientation comes from ground truth, not from samples."""
        raise InputDataError("angle-noise cannot estimate from IMU samples alone: it needs the "
                             "recording's ground truth", hint=_NEEDS_TRUTH_HINT)

    def reset(self, rate: float, q0: ArrayLike | None = None) -> None:
        """Always raises (see :meth:`estimate`)."""
        raise InputDataError("angle-noise has no online path: it needs the recording's ground truth",
                             hint=_NEEDS_TRUTH_HINT)

    def _reset(self, rate: float, q0: FloatArray | None) -> None:  # pragma: no cover - reset raises
        raise InputDataError("angle-noise has no online path", hint=_NEEDS_TRUTH_HINT)

    def _update(self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None,
                first: bool) -> FloatArray:  # pragma: no cover - reset raises first
        raise InputDataError("angle-noise has no online path", hint=_NEEDS_TRUTH_HINT)
