"""A fixed-gain first-order complementary tilt filter.

Frames and units follow fusionlab: the orientation ``q`` is a unit quaternion
(w, x, y, z), Hamilton, from the sensor frame to the ENU world frame (x east,
y north, z up); the gyroscope reads the sensor's angular rate in its own frame,
rad/s; the accelerometer reads specific force in the sensor frame, m/s² (at rest it
points up: +9.81 on z for a level sensor). The magnetometer is not used (6D), so
heading is gyro-integrated only and drifts with the gyro bias.

Each step ``k`` (interval ``dt = 1 / rate``):

1. Propagate with the gyroscope, the exact exponential for a rate constant over
   the step: ``q⁻ = q_{k-1} ⊗ exp(ω_k dt / 2)`` (``fusionlab.quaternion.from_rotvec``).
2. Express the measured up direction in the world with the prediction,
   ``u = q⁻ ⊗ (a_k / |a_k|) ⊗ q⁻*``. Were the prediction right (and the sensor not
   accelerating) ``u`` would be ``e_z``. The smallest world rotation taking ``u`` to
   ``e_z`` has the horizontal axis ``u × e_z`` and the angle ``φ = ∠(u, e_z)``; it
   changes the inclination only.
3. Apply the fraction ``α = 1 − exp(−gain · dt)`` of it:
   ``q_k = exp(α φ n / 2) ⊗ q⁻`` with ``n = (u × e_z) / |u × e_z|``.

For a still sensor the tilt error therefore shrinks by ``1 − α`` per step, that
is as ``exp(−gain · t)`` in time whatever the sample rate: ``gain`` is the
inverse of the correction time constant, in 1/s. Large ``gain`` trusts the
accelerometer (fast convergence, but linear acceleration leaks into the tilt);
small ``gain`` trusts the gyroscope (smooth, but gyro bias drifts the tilt for
longer); ``gain = 0`` is pure gyro integration.

The first sample is not propagated (its rate covers the time before the start):
the output is ``q0`` if given, else the accelerometer's inclination with zero yaw.
"""

from __future__ import annotations

import math

import numpy as np

from fusionlab.errors import InputDataError, ParameterError
from fusionlab.estimators import Estimator
from fusionlab.quaternion import from_rotvec, from_two_vectors, multiply, normalize, rotate

FloatArray = np.ndarray

_UP = np.array([0.0, 0.0, 1.0])
_EAST = np.array([1.0, 0.0, 0.0])


class TiltComplementary(Estimator):
    """Fixed-gain complementary tilt filter (gyroscope + accelerometer, 6D).

    See the module docstring for the equations, frames and units.

    Parameters
    ----------
    gain:
        Correction rate towards the accelerometer's inclination, 1/s (default
        1.0, a time constant of 1 s). Per sample, the fraction
        ``1 - exp(-gain / rate)`` of the remaining tilt error is removed. ``0``
        disables the correction (pure gyro integration).
    """

    requires_magnetometer = False
    uses_magnetometer = False

    def __init__(self, gain: float = 1.0) -> None:
        self.gain = gain
        if (
            isinstance(gain, bool)
            or not isinstance(gain, (int, float))
            or not (math.isfinite(gain) and gain >= 0)
        ):
            raise ParameterError(f"gain must be a finite number >= 0 (1/s), got {gain!r}")

    def _reset(self, rate: float, q0: FloatArray | None) -> None:
        self.dt_ = 1.0 / rate
        self.alpha_ = -math.expm1(-float(self.gain) * self.dt_)
        self.q0_ = q0
        self.quaternion_ = np.array([1.0, 0.0, 0.0, 0.0]) if q0 is None else q0.copy()

    def _update(
        self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None, first: bool
    ) -> FloatArray:
        if first:
            if self.q0_ is not None:
                self.quaternion_ = self.q0_.copy()
            else:
                if not np.any(acc):
                    raise InputDataError(
                        "cannot initialise the inclination from a zero accelerometer sample; "
                        "pass q0"
                    )
                self.quaternion_ = normalize(from_two_vectors(acc))
            return self.quaternion_
        q = multiply(self.quaternion_, from_rotvec(gyr * self.dt_))
        norm = float(np.linalg.norm(acc))
        if self.alpha_ > 0.0 and norm > 0.0:
            u = rotate(q, acc / norm)
            axis = np.cross(u, _UP)
            s = float(np.linalg.norm(axis))
            angle = math.atan2(s, float(u @ _UP))
            if s > 1e-12:
                q = multiply(from_rotvec(axis * (self.alpha_ * angle / s)), q)
            elif angle > 1.0:  # upside down: any horizontal axis is a shortest rotation
                q = multiply(from_rotvec(_EAST * (self.alpha_ * angle)), q)
        self.quaternion_ = normalize(q)
        return self.quaternion_
