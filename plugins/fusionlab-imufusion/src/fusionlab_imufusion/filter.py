"""The x-io Fusion AHRS (``imufusion`` 1.3.3) as a fusionlab estimator.

Fusion is Madgwick's revised complementary AHRS: each sample the quaternion is
propagated with the gyroscope rate plus a feedback term, ``gain`` times the cross
product between the measured and the predicted gravity direction (and, in 9D, the
measured and predicted west direction); optional rejection ignores the accelerometer
or magnetometer while its error exceeds a threshold angle, with a timeout after which
it is trusted again. x-io Technologies, https://github.com/xioTechnologies/Fusion
(MIT). Only a per-sample API exists; the batch path here loops in Python over
pre-converted arrays.

What ``imufusion`` 1.3.3 expects, and what the adapter converts at the edge:

* **Units**: gyroscope **°/s** and accelerometer **g**; the adapter passes
  ``degrees(gyr)`` and ``acc / 9.80665``. The magnetometer may be in any calibrated
  unit (µT pass unchanged). Fusion normalises the accelerometer before using it, so
  the *orientation* does not depend on the accelerometer's unit; Fusion's linear and
  earth accelerations do (it subtracts 1 g), and the adapter converts them back to
  m/s² (:attr:`ImuFusion.linear_acceleration_`,
  :attr:`ImuFusion.earth_acceleration_`).
* **Frame**: Fusion's default earth frame is NWU (x north). The adapter asks for ENU.
  In 1.3.3, ``AhrsSettings(convention=CONVENTION_ENU, ...)`` is silently ignored
  (the field reads back NWU); only assigning the attribute,
  ``settings.convention = CONVENTION_ENU``, works. The adapter assigns every setting
  by attribute, reads each back, and raises :class:`fusionlab.errors.PluginError` if
  one did not take.
* **Quaternions**: (w, x, y, z), sensor -> earth, as fusionlab's. Internally Fusion
  computes in float32 (about 1e-7 relative).
* **Sample period**: ``settings.sample_rate = rate`` (it also sets the rejection
  timeout in samples, ``int(rate * rejection_timeout)``).

Start and ``q0``. Fusion starts from the identity quaternion in a *startup* phase:
for 3 s its gain ramps linearly from 10 down to ``gain``, rejection is off, and
without a magnetometer the heading is forced to zero after every update. 1.3.3 has
``set_quaternion`` and ``skip_startup`` ("intended to be called before the first
algorithm update when the initial orientation is already known"), so the adapter
starts every run from a known orientation: at the first sample it sets the
quaternion to ``q0`` — or, with ``q0=None``, to the orientation of the first
accelerometer (and, in 9D, magnetometer) sample, as fusionlab's other estimators do
— skips the startup phase, and returns that orientation without updating (the first
gyroscope sample covers the time before the start). From the second sample on, each
output is Fusion's quaternion after ``update`` / ``update_no_magnetometer``. The
filter thus runs with the steady-state ``gain`` from the start: its out-of-the-box
behaviour from an unknown orientation (the ramp) is not what is compared here.
"""

from __future__ import annotations

import math
from typing import Any

import imufusion
import numpy as np

from fusionlab import quaternion as quat
from fusionlab.errors import InputDataError, PluginError
from fusionlab.estimators import Estimator
from fusionlab.validation import check_bool, check_number, check_positive

__all__ = ["STANDARD_GRAVITY", "ImuFusion"]

FloatArray = np.ndarray

#: m/s² per g, for the accelerometer conversion (Fusion wants g).
STANDARD_GRAVITY = 9.80665


def _settings(rate: float, values: dict[str, float]) -> Any:
    """Fusion settings with ENU and ``values``, each assigned by attribute and checked."""
    s = imufusion.AhrsSettings()
    wanted = {"sample_rate": rate, **values}
    for name, value in wanted.items():
        setattr(s, name, value)
    s.convention = imufusion.CONVENTION_ENU
    if s.convention != imufusion.CONVENTION_ENU:
        raise PluginError(
            f"imufusion {getattr(imufusion, '__version__', '?')} did not accept the ENU "
            f"convention (reads back {s.convention})",
            hint="this adapter is written for imufusion 1.3.3",
        )
    for name, value in wanted.items():
        got = float(getattr(s, name))
        if not math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-30):  # float32 inside
            raise PluginError(f"imufusion setting {name} = {value!r} did not take (reads {got!r})")
    return s


class ImuFusion(Estimator):
    """x-io Fusion AHRS from ``imufusion`` 1.3.3 (6D or 9D), ENU adapter.

    See the module docstring for units, frames and the start.

    Parameters
    ----------
    gain:
        Fusion's gain (default 0.5, the library's): the weight of the
        accelerometer/magnetometer feedback, in rad/s of correction per unit of the
        (half) cross-product error. 0 is gyroscope integration only.
    gyroscope_range:
        The gyroscope's measurement range, rad/s (converted to °/s for Fusion).
        A sample beyond 98 % of it soft-restarts the filter (it keeps the
        orientation and re-trusts the accelerometer). 0 (default) disables this.
    acceleration_rejection:
        Threshold, degrees, on the angle between measured and predicted gravity
        above which the accelerometer is ignored (default 0: off).
    magnetic_rejection:
        Threshold, degrees, on the heading error above which the magnetometer is
        ignored (default 0: off).
    rejection_timeout:
        Time, s, after which a rejected sensor is trusted again (Fusion's recovery).
        The library's default 0 **disables both rejections**, whatever their
        thresholds; x-io's examples use 5 s with thresholds of 10°.
    use_magnetometer:
        9D (``update`` with the magnetometer, heading referenced to magnetic north
        in ENU) if True; 6D (``update_no_magnetometer``) if False (default).
    """

    def __init__(
        self,
        gain: float = 0.5,
        gyroscope_range: float = 0.0,
        acceleration_rejection: float = 0.0,
        magnetic_rejection: float = 0.0,
        rejection_timeout: float = 0.0,
        use_magnetometer: bool = False,
    ) -> None:
        check_positive("gain", gain, allow_zero=True)
        check_positive("gyroscope_range", gyroscope_range, allow_zero=True)
        check_number("acceleration_rejection", acceleration_rejection, low=0.0, high=180.0)
        check_number("magnetic_rejection", magnetic_rejection, low=0.0, high=180.0)
        check_positive("rejection_timeout", rejection_timeout, allow_zero=True)
        check_bool("use_magnetometer", use_magnetometer)
        self.gain = gain
        self.gyroscope_range = gyroscope_range
        self.acceleration_rejection = acceleration_rejection
        self.magnetic_rejection = magnetic_rejection
        self.rejection_timeout = rejection_timeout
        self.use_magnetometer = use_magnetometer
        self.uses_magnetometer = use_magnetometer

    # -- run ----------------------------------------------------------------------

    def _reset(self, rate: float, q0: FloatArray | None) -> None:
        self.q0_ = q0
        self.settings_ = _settings(
            rate,
            {
                "gain": float(self.gain),
                "gyroscope_range": math.degrees(float(self.gyroscope_range)),
                "acceleration_rejection": float(self.acceleration_rejection),
                "magnetic_rejection": float(self.magnetic_rejection),
                "rejection_timeout": float(self.rejection_timeout),
            },
        )
        self.filter_ = imufusion.Ahrs()
        self.filter_.set_settings(self.settings_)

    def _start(self, acc: FloatArray, mag: FloatArray | None) -> FloatArray:
        if self.q0_ is not None:
            q = self.q0_
        else:
            try:
                q = quat.from_two_vectors(acc, mag)
            except ValueError as exc:
                raise InputDataError(f"cannot initialise from the first sample: {exc}") from exc
        self.filter_.set_quaternion(np.array(q, dtype=np.float64))
        self.filter_.skip_startup()
        return np.array(q, dtype=float)

    def _need_mag(self, mag: FloatArray | None) -> None:
        if self.use_magnetometer and mag is None:
            raise InputDataError(
                f"{type(self).__name__}(use_magnetometer=True) needs magnetometer samples (mag)"
            )

    def _step(self, gyr_dps: FloatArray, acc_g: FloatArray, mag: FloatArray | None) -> FloatArray:
        f = self.filter_
        if mag is None:
            f.update_no_magnetometer(gyr_dps, acc_g)
        else:
            f.update(gyr_dps, acc_g, mag)
        return np.asarray(f.get_quaternion(), dtype=float)

    def _update(
        self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None, first: bool
    ) -> FloatArray:
        self._need_mag(mag)
        if first:
            q = self._start(acc, mag)
        else:
            q = self._step(np.degrees(gyr), acc / STANDARD_GRAVITY, mag)
        self.quaternion_ = q
        return q

    def _estimate_batch(
        self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None
    ) -> FloatArray:
        self._need_mag(mag)
        n = gyr.shape[0]
        out = np.empty((n, 4))
        out[0] = self._start(acc[0], None if mag is None else mag[0])
        g = np.ascontiguousarray(np.degrees(gyr))
        a = np.ascontiguousarray(acc / STANDARD_GRAVITY)
        f = self.filter_
        if mag is None:
            step, get = f.update_no_magnetometer, f.get_quaternion
            for k in range(1, n):
                step(g[k], a[k])
                out[k] = get()
        else:
            m = np.ascontiguousarray(mag, dtype=np.float64)
            step, get = f.update, f.get_quaternion
            for k in range(1, n):
                step(g[k], a[k], m[k])
                out[k] = get()
        self.quaternion_ = out[-1].copy()
        return out

    # -- diagnostics --------------------------------------------------------------

    @property
    def linear_acceleration_(self) -> FloatArray:
        """Fusion's linear acceleration at the last sample: specific force minus
        gravity, m/s², sensor frame (zero for a sensor at rest)."""
        return np.asarray(self.filter_.get_linear_acceleration(), dtype=float) * STANDARD_GRAVITY

    @property
    def earth_acceleration_(self) -> FloatArray:
        """Fusion's acceleration at the last sample in the ENU world frame, gravity
        removed, m/s²."""
        return np.asarray(self.filter_.get_earth_acceleration(), dtype=float) * STANDARD_GRAVITY

    @property
    def flags_(self) -> dict[str, bool]:
        """Fusion's flags at the last sample: ``startup``, ``overrange_recovery``,
        ``acceleration_recovery``, ``magnetic_recovery``."""
        fl = self.filter_.get_flags()
        names = ("startup", "overrange_recovery", "acceleration_recovery", "magnetic_recovery")
        return {name: bool(getattr(fl, name)) for name in names}
