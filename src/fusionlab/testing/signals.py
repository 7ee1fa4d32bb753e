"""Small synthetic signals with exact sensor readings, for the conformance checks.

Every signal comes from a true orientation trajectory ``truth`` (N, 4), w-first,
sensor→ENU, sampled at ``rate`` Hz, and the readings a perfect sensor that only
rotates about its own origin (no linear acceleration) would give:

* gyroscope sample ``k`` (rad/s, sensor frame) is the mean rate over the interval
  from ``k-1`` to ``k``: the body-frame rotation vector of
  ``conj(truth[k-1]) ⊗ truth[k]`` times ``rate``, so that exact strapdown
  integration reproduces ``truth`` (for a constant rate this *is* the rate). Sample
  0 covers the time before the start; it repeats sample 1 (0 for one sample);
* accelerometer: specific force ``Rᵀ [0, 0, g]`` (m/s²; +g on z when level);
* magnetometer: ``Rᵀ h`` with the earth field ``h`` in ENU (µT): north is +y and
  the field dips below the horizon, ``h = F [0, cos δ, −sin δ]``.

Here ``R`` is the rotation matrix of ``truth`` (``v_world = R v_sensor``).
Everything is deterministic; :func:`add_noise` adds seeded white noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import quaternion as quat

FloatArray = NDArray[np.float64]

#: Magnitude of gravity used by the signals, m/s².
GRAVITY = 9.81
#: Default earth field strength, µT, and dip below the horizon, degrees.
FIELD_UT = 49.0
DIP_DEG = 64.0


def earth_field(field_ut: float = FIELD_UT, dip_deg: float = DIP_DEG) -> FloatArray:
    """The earth magnetic field in ENU, µT: ``field_ut · [0, cos δ, −sin δ]``.

    Parameters
    ----------
    field_ut:
        Field strength, µT.
    dip_deg:
        Dip below the horizon δ, degrees (positive: the field points down, as in
        the northern hemisphere).

    Returns
    -------
    (3,) field vector, µT, ENU (north = +y).
    """
    d = math.radians(dip_deg)
    return field_ut * np.array([0.0, math.cos(d), -math.sin(d)])


@dataclass(frozen=True, eq=False)
class Signal:
    """One synthetic sensor run (see the module docstring).

    Attributes
    ----------
    name:
        Short description, used in check messages.
    rate:
        Sample rate, Hz.
    truth:
        (N, 4) true orientation (w, x, y, z), sensor→ENU.
    gyr:
        (N, 3) angular rate, rad/s, sensor frame.
    acc:
        (N, 3) specific force, m/s², sensor frame.
    mag:
        (N, 3) magnetic field, µT, sensor frame.
    """

    name: str
    rate: float
    truth: FloatArray
    gyr: FloatArray
    acc: FloatArray
    mag: FloatArray

    @property
    def n_samples(self) -> int:
        return int(self.truth.shape[0])

    @property
    def time(self) -> FloatArray:
        """(N,) seconds from the first sample."""
        return np.arange(self.n_samples) / self.rate

    def inputs(self, with_mag: bool) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """Fresh copies of ``(gyr, acc, mag or None)``."""
        return self.gyr.copy(), self.acc.copy(), (self.mag.copy() if with_mag else None)


def _n_samples(duration: float, rate: float) -> int:
    if not (duration > 0 and rate > 0):
        raise ValueError(f"duration and rate must be positive, got {duration!r}, {rate!r}")
    return round(duration * rate) + 1


def interval_rates(truth: ArrayLike, rate: float) -> FloatArray:
    """Mean body rates (N, 3), rad/s, over the intervals ending at each sample.

    ``rates[k] = rate · rotvec(conj(truth[k-1]) ⊗ truth[k])`` for ``k ≥ 1``;
    ``rates[0] = rates[1]`` (zero for a single sample).
    """
    q = quat.normalize(truth)
    out = np.zeros((q.shape[0], 3))
    if q.shape[0] > 1:
        out[1:] = quat.to_rotvec(quat.multiply(quat.conjugate(q[:-1]), q[1:])) * rate
        out[0] = out[1]
    return out


def from_orientations(
    truth: ArrayLike,
    rate: float,
    *,
    name: str,
    gravity: float = GRAVITY,
    field: ArrayLike | None = None,
) -> Signal:
    """Exact readings for an orientation trajectory (module docstring).

    Parameters
    ----------
    truth:
        (N, 4) orientations (w, x, y, z), sensor→ENU.
    rate:
        Sample rate, Hz.
    name:
        Description for messages.
    gravity:
        m/s².
    field:
        (3,) earth field in ENU, µT; default :func:`earth_field`.
    """
    q = quat.normalize(np.atleast_2d(np.asarray(truth, dtype=float)))
    h = earth_field() if field is None else np.asarray(field, dtype=float)
    back = quat.conjugate(q)
    acc = quat.rotate(back, np.array([0.0, 0.0, float(gravity)]))
    mag = quat.rotate(back, h)
    return Signal(name, float(rate), q, interval_rates(q, rate), acc, mag)


def at_rest(
    q: ArrayLike, *, duration: float, rate: float, name: str | None = None, **kwargs: object
) -> Signal:
    """A sensor held still in orientation ``q`` (4,) for ``duration`` s (exact zero gyro)."""
    q = quat.normalize(np.asarray(q, dtype=float))
    n = _n_samples(duration, rate)
    label = name or f"at rest in q={np.round(q, 4).tolist()}"
    sig = from_orientations(np.tile(q, (n, 1)), rate, name=label, **kwargs)  # type: ignore[arg-type]
    return replace(sig, gyr=np.zeros((n, 3)))


def level_at_rest(*, duration: float, rate: float, yaw_deg: float = 0.0) -> Signal:
    """A level sensor (z up) at rest, its x axis ``yaw_deg`` anticlockwise from east."""
    q = quat.from_euler_zyx([0.0, 0.0, math.radians(yaw_deg)])
    return at_rest(q, duration=duration, rate=rate, name=f"level at rest, yaw {yaw_deg:g}°")


def upside_down_at_rest(*, duration: float, rate: float) -> Signal:
    """A sensor at rest turned 180° about x: z points down, acc = −g on z."""
    q = quat.from_rotvec([math.pi, 0.0, 0.0])
    return at_rest(q, duration=duration, rate=rate, name="upside down at rest")


def constant_rotation(
    axis: ArrayLike,
    angle_deg: float,
    *,
    duration: float,
    rate: float,
    q_start: ArrayLike = quat.IDENTITY,
) -> Signal:
    """A constant-rate turn by ``angle_deg`` about the sensor-frame ``axis`` over ``duration`` s.

    ``truth[k] = q_start ⊗ exp(ω t_k / 2)`` with the body rate
    ``ω = axis/|axis| · angle/duration``; the gyroscope reads ``ω`` at every sample.
    """
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    n = _n_samples(duration, rate)
    t = np.arange(n) / rate
    w = a * math.radians(angle_deg) / duration
    truth = quat.multiply(np.asarray(q_start, dtype=float), quat.from_rotvec(t[:, None] * w))
    sig = from_orientations(
        truth, rate, name=f"{angle_deg:+g}° about sensor axis {np.round(a, 3).tolist()} in {duration:g} s"
    )
    return replace(sig, gyr=np.tile(w, (n, 1)))


def tilted(q: ArrayLike, angle_deg: float, axis: ArrayLike = (1.0, 1.0, 0.0)) -> FloatArray:
    """``q`` rotated by ``angle_deg`` about a horizontal world axis (default NE).

    The result's inclination differs from ``q``'s by exactly ``angle_deg``.
    """
    a = np.asarray(axis, dtype=float)
    if abs(a[2]) > 0:
        raise ValueError("the tilt axis must be horizontal (z = 0)")
    a = a / np.linalg.norm(a)
    return quat.normalize(quat.multiply(quat.from_rotvec(a * math.radians(angle_deg)), q))


def wobble(*, duration: float, rate: float, seed: int = 0) -> Signal:
    """A smooth multi-axis motion: each rotation-vector component a sum of two sines.

    Amplitudes up to about 40°, frequencies 0.2-1.2 Hz, phases from ``seed``.
    """
    rng = np.random.default_rng(seed)
    n = _n_samples(duration, rate)
    t = np.arange(n) / rate
    amp = np.radians(rng.uniform(10.0, 20.0, size=(2, 3)))
    freq = rng.uniform(0.2, 1.2, size=(2, 3))
    phase = rng.uniform(0.0, 2.0 * math.pi, size=(2, 3))
    rv = sum(amp[i] * np.sin(2 * math.pi * freq[i] * t[:, None] + phase[i]) for i in range(2))
    base = quat.from_euler_zyx([0.1, -0.2, 0.7])
    truth = quat.multiply(quat.from_rotvec(rv), base)
    return from_orientations(truth, rate, name=f"wobble (seed {seed})")


def add_noise(
    signal: Signal,
    *,
    seed: int,
    gyr_std: float = 0.01,
    acc_std: float = 0.05,
    mag_std: float = 0.5,
) -> Signal:
    """``signal`` with seeded white Gaussian noise (rad/s, m/s², µT standard deviations)."""
    rng = np.random.default_rng(seed)
    n = signal.n_samples
    return replace(
        signal,
        name=f"{signal.name} + noise (seed {seed})",
        gyr=signal.gyr + rng.normal(0.0, gyr_std, (n, 3)),
        acc=signal.acc + rng.normal(0.0, acc_std, (n, 3)),
        mag=signal.mag + rng.normal(0.0, mag_std, (n, 3)),
    )
