r"""Zhou & Hu's complementary (error-state) Kalman filter for the inclination.

The filter of H. Zhou and H. Hu, "Reducing drifts in the inertial measurements of
wrist and elbow positions", IEEE Trans. Instrum. Meas. 59(3), 2010,
doi:10.1109/TIM.2009.2025065, section II-B (eqs. 6-17), which follows the
inclination Kalman filter of H. J. Luinge and P. H. Veltink, "Measuring
orientation of human body segments using miniature gyroscopes and
accelerometers", Med. Biol. Eng. Comput. 43:273-282, 2005.

It is a 6D filter (gyroscope + accelerometer). It corrects the *inclination* only:
the heading (rotation about the vertical) is integrated from the gyroscope and
drifts, as the paper admits. The magnetometer is not used.

Conventions
-----------
``q`` (w, x, y, z) rotates sensor-frame vectors into ENU, ``R = R(q)``,
``v_world = R v_sensor``. The accelerometer reads specific force: at rest
``a = g z`` with ``z = R^T e_z`` the world's up direction in the sensor frame (the
"inclination"), ``g`` = ``gravity``. A linear (kinematic) acceleration ``l`` of the
sensor, in the world frame, adds ``R^T l``: ``a = R^T (l + g e_z)``. Signs in the
paper's eqs. 7, 11, 12 and 14 are garbled in print and partly follow another
accelerometer convention; everything below is derived afresh.

One step, sample ``k`` (rate ``1/dt``)
--------------------------------------
1. *Gyro prediction* with the bias-corrected rate ``ŵ = w_k - b̂``, the exact
   exponential update ``q⁻ = q_{k-1} ⊗ exp(dt ŵ / 2)`` (as :mod:`.strapdown`).
   The gyro inclination is the propagated one, ``z_G = R(q⁻)^T e_z``, rather than
   the paper's first-order eq. 10 ``z + dt (z × ŵ)`` (the same to first order in
   ``dt``; the exact one stays a unit vector and agrees with the orientation).
2. *Linear acceleration prediction* (eq. 7): the previous estimate decays,
   ``l⁻ = c_a l⁺_{k-1}`` (world frame; an AR(1) "decaying random walk"; ``c_a = 0``
   assumes no linear acceleration). In the sensor frame ``l_s = R(q⁻)^T l⁻``.
3. *Accelerometer inclination* (eq. 11): ``z_A = (a_k - l_s) / λ``,
   ``λ = ||a_k - l_s||``.
4. *Measurement* (eq. 9): ``z_ε = z_A - z_G``.
5. *Error state* (eq. 8): ``x = [θ; n]``, ``θ`` the orientation error (rad, sensor
   frame) and ``n`` the gyro offset error (rad/s, sensor frame): the true offset is
   ``b̂ + n``. With ``A = 0`` (errors are fed back every step) the prior is
   ``x⁻ = 0`` with ``P⁻ = Q = diag(σ_θ² I₃, σ_b² I₃)``,
   ``σ_θ² = gyr_noise² dt`` (the angle random walk of one step) and
   ``σ_b = gyr_bias_std`` (the uncertainty of the offset estimate).
6. *Measurement model.* The offset error makes the prediction over-rotate by
   ``dt n`` during the step, so the true orientation is ``R(q⁻) Exp(φ)`` with
   ``φ = θ - dt n`` (to first order). Define the residual left after correcting
   the prediction by a hypothetical ``x``,

   .. math::

      r(x) = z_A(x) - z_G(x),\quad
      z_G(x) = \mathrm{Exp}(-φ)\, z_G,\quad
      z_A(x) = \frac{a_k - \mathrm{Exp}(-φ)\, l_s}{\lVert a_k - \mathrm{Exp}(-φ)\, l_s\rVert}

   (:func:`inclination_residual`; ``l_s`` moves with the correction because ``l``
   is kept in the world frame). Then ``z_ε = r(0)``, and the true error is the one
   that removes the residual, ``0 ≈ r(x) ≈ z_ε - C x``, i.e. ``z_ε = C x + ν`` with
   ``C = -∂r/∂x |₀``. With ``Exp(-φ) v ≈ v + v × φ = v + [v×] φ`` and
   ``∂(u/|u|)/∂u = (I - ẑẑ^T)/|u|``:

   .. math::

      C_φ = [z_G ×] + (I - z_A z_A^T)\,[l_s ×] / λ,\qquad
      C = [\,C_φ,\; -dt\, C_φ\,]  \quad (3 × 6).

   Compare the paper's eq. 14, ``[(-z + â/λ)×], dt [z×]``: the same structure; the
   relative sign of the gravity and linear-acceleration terms differs because with
   specific force both are rotated by an orientation error in the same way, and
   the projection ``(I - z_A z_A^T)`` (the derivative of the normalisation in
   eq. 11) is kept. ``tests/test_zhou_hu.py`` checks ``C`` against central finite
   differences of ``r``.
7. *Measurement noise* ``R_ν = (σ_a / g)² I₃`` with
   ``σ_a² = acc_noise² + (acc_dynamic_gain · (||a_k|| - g))²``: an accelerometer
   sample's noise relative to ``g``, growing when the specific force's magnitude
   departs from ``g``, so fast movement trusts the accelerometer less (the two
   terms add in quadrature as independent errors). This sees linear acceleration
   along the vertical fully but a horizontal one only through ``||a|| - g ≈
   |l|²/2g``.
8. *Update* (eqs. 15-16) with :func:`filterpy.kalman.update`:
   ``K = Q C^T (C Q C^T + R_ν)^{-1}``, ``x⁺ = K z_ε``.
9. *Correction*: ``q ← q⁻ ⊗ exp(φ⁺/2)`` with ``φ⁺ = θ⁺ - dt n⁺`` (the
   orientation the model says is true), ``b̂ ← b̂ + n⁺``.
10. *Iteration* (eq. 17): while the angle between the corrected gyro inclination
    and the accelerometer inclination (recomputed with the corrected orientation)
    exceeds ``iteration_threshold_deg``, the measurement and update are repeated on
    the corrected state (prior again ``x⁻ = 0``, ``P⁻ = Q``), up to
    ``max_iterations`` updates per sample. Each repeat corrects the orientation
    only: the offset is updated once per sample, so that one sample does not count
    several times towards the slowly varying offset. (Repeating the update with the
    same prior raises the effective gain from ``k`` to ``1 - (1-k)^m`` after ``m``
    updates; it is the paper's device for fast convergence from large
    discrepancies, not an iterated EKF.) Eq. 17 also subtracts terms
    ``μ_A, μ_G`` built from a gradient of the noise covariance that the paper
    does not define operationally; they are left out.
11. *Linear acceleration* (for eq. 7 at the next sample): the accelerometer minus
    the corrected gravity, in the world frame, ``l⁺ = R(q) a_k - g e_z`` — the
    part of the specific force the corrected inclination does not explain.

On the first sample nothing is propagated (``q0``, or the accelerometer
inclination with yaw 0 when ``q0`` is ``None``), but the measurement update runs.
If ``λ`` is zero (free fall exactly predicted away) the sample is not corrected.

Tuning
------
With ``A = 0`` the per-step inclination gain is ``k ≈ σ_θ² / (σ_θ² + (σ_a/g)²)``
and, because ``σ_θ² ∝ dt``, the correction's time constant ``≈ (σ_a/g)² /
gyr_noise²`` does not depend on the sample rate: about 1.4 s with the defaults
for a quiet sensor at rest, about 2.7 s when the accelerometer's own noise is
0.02 m/s² (it then also moves ``||a||``). The offset estimate acts as the integral
term of the resulting PI loop, with natural frequency ``≈ gyr_bias_std · g / σ_a``
(about 1 rad/s by default, the offset settling within seconds), again
rate-independent. A wrong initial inclination also winds the offset estimate up
(by about ``gyr_bias_std² / (σ_a/g)² · ∫ error dt``); the iteration, which removes
a large error quickly, keeps that small. Only the offset's part perpendicular to
the vertical (in the sensor frame) is observable while the sensor keeps one
inclination; rotating about several axes makes all of it observable. Because
``A = 0`` never shrinks the prior, ``gyr_bias_std`` is a tuning figure for the
offset's adaptation speed, not the gyroscope's bias-stability specification.

The step functions below are pure functions on plain arrays (the reference
implementation); :class:`ZhouHuKF` holds the parameters and the state
``(q (4,), b̂ (3,), l⁺ (3,))``.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from filterpy.kalman import update as kf_update
from numpy.typing import NDArray

from .. import quaternion as quat
from ..errors import InputDataError, ParameterError
from ..validation import check_bool, check_number, check_positive
from . import kernels
from .base import Estimator
from .strapdown import exact_step, skew

FloatArray = NDArray[np.float64]

E_Z = np.array([0.0, 0.0, 1.0])


# -- pure step functions ------------------------------------------------------------


def gyro_inclination(q: FloatArray) -> FloatArray:
    """World up in the sensor frame, ``z = R(q)^T e_z`` (unit (3,))."""
    return quat.to_matrix(q)[2].copy()


def accelerometer_inclination(
    acc: FloatArray, lin_acc_sensor: FloatArray
) -> tuple[FloatArray, float]:
    """Eq. 11: ``z_A = (a - l_s)/λ`` and ``λ = ||a - l_s||``.

    Parameters
    ----------
    acc:
        (3,) specific force, m/s², sensor frame.
    lin_acc_sensor:
        (3,) predicted linear acceleration, m/s², sensor frame.

    Returns
    -------
    ``(z_A (3,), λ)``; ``z_A`` is all zeros when ``λ`` is 0.
    """
    u = acc - lin_acc_sensor
    lam = float(np.linalg.norm(u))
    if lam == 0.0:
        return np.zeros(3), 0.0
    return u / lam, lam


def correction_rotvec(x: FloatArray, dt: float) -> FloatArray:
    """Rotation vector ``φ = θ - dt n`` (rad, sensor frame) of an error state ``x`` (6,)."""
    return x[:3] - dt * x[3:]


def apply_correction(q: FloatArray, x: FloatArray, dt: float) -> FloatArray:
    """Orientation corrected by the error state ``x``: ``q ⊗ exp(φ/2)``, unit (4,)."""
    q_new = quat.multiply(q, quat.from_rotvec(correction_rotvec(x, dt)))
    return q_new / np.linalg.norm(q_new)


def inclination_residual(
    q_pred: FloatArray, acc: FloatArray, lin_acc_world: FloatArray, x: FloatArray, dt: float
) -> FloatArray:
    """The measurement function: ``r(x) = z_A(x) - z_G(x)`` (module docstring, step 6).

    Parameters
    ----------
    q_pred:
        (4,) gyro-predicted orientation, sensor→world.
    acc:
        (3,) specific force, m/s², sensor frame.
    lin_acc_world:
        (3,) predicted linear acceleration ``l⁻``, m/s², world frame.
    x:
        (6,) hypothetical error state ``[θ (rad), n (rad/s)]``.
    dt:
        Step, s.

    Returns
    -------
    (3,) residual inclination difference after correcting ``q_pred`` by ``x``;
    ``r(0)`` is the measurement ``z_ε``.
    """
    m = quat.to_matrix(apply_correction(q_pred, x, dt))
    z_a, _ = accelerometer_inclination(acc, m.T @ lin_acc_world)
    return z_a - m[2]


def measurement_matrix(
    z_g: FloatArray, z_a: FloatArray, lin_acc_sensor: FloatArray, lam: float, dt: float
) -> FloatArray:
    """``C = -∂r/∂x`` at ``x = 0`` (3, 6), module docstring step 6.

    Parameters
    ----------
    z_g, z_a:
        (3,) gyro and accelerometer inclinations (unit, sensor frame).
    lin_acc_sensor:
        (3,) predicted linear acceleration ``l_s``, m/s², sensor frame.
    lam:
        ``||a - l_s||``, m/s² (> 0).
    dt:
        Step, s.
    """
    proj = np.eye(3) - np.outer(z_a, z_a)
    c_phi = skew(z_g) + proj @ skew(lin_acc_sensor) / lam
    return np.hstack([c_phi, -dt * c_phi])


def process_covariance(dt: float, gyr_noise: float, gyr_bias_std: float) -> FloatArray:
    """Prior covariance of the error state, ``Q = diag(gyr_noise² dt I₃, gyr_bias_std² I₃)``.

    Parameters
    ----------
    dt:
        Step, s.
    gyr_noise:
        Gyroscope noise density, rad/s/√Hz.
    gyr_bias_std:
        A-priori standard deviation of the gyro offset error, rad/s.

    Returns
    -------
    (6, 6) covariance, rad² and (rad/s)².
    """
    return np.diag([gyr_noise**2 * dt] * 3 + [gyr_bias_std**2] * 3)


def measurement_covariance(
    acc: FloatArray, acc_noise: float, acc_dynamic_gain: float, gravity: float
) -> FloatArray:
    """Accelerometer-inclination noise ``R_ν = (σ_a/g)² I₃`` (3, 3), dimensionless.

    ``σ_a² = acc_noise² + (acc_dynamic_gain · (||acc|| - gravity))²`` in (m/s²)².
    """
    dev = acc_dynamic_gain * (float(np.linalg.norm(acc)) - gravity)
    return np.eye(3) * ((acc_noise**2 + dev**2) / gravity**2)


def error_update(z_eps: FloatArray, c: FloatArray, q: FloatArray, r: FloatArray) -> FloatArray:
    """Kalman update of the error state from the prior ``x⁻ = 0``, ``P⁻ = q`` (eqs. 15-16).

    Returns ``x⁺ = K z_ε`` (6,), ``K = q C^T (C q C^T + r)^{-1}`` (via filterpy).
    """
    x, _ = kf_update(np.zeros(6), q, z_eps, r, c)
    return np.asarray(x, dtype=float).reshape(6)


def kf_step(
    q: FloatArray,
    bias: FloatArray,
    lin_acc: FloatArray,
    gyr: FloatArray,
    acc: FloatArray,
    dt: float,
    proc_cov: FloatArray,
    *,
    first: bool,
    c_a: float,
    acc_noise: float,
    acc_dynamic_gain: float,
    gravity: float,
    max_updates: int,
    threshold_rad: float,
) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """One sample of the filter (module docstring, steps 1-11).

    Parameters
    ----------
    q:
        (4,) orientation at ``k-1`` (or the initial one when ``first``), sensor→world.
    bias:
        (3,) gyro offset estimate ``b̂``, rad/s, sensor frame.
    lin_acc:
        (3,) linear acceleration estimate ``l⁺_{k-1}``, m/s², world frame.
    gyr, acc:
        (3,) sample ``k``: rate (rad/s) and specific force (m/s²), sensor frame.
    dt:
        Step, s.
    proc_cov:
        (6, 6) prior covariance ``Q`` from :func:`process_covariance`.
    first:
        True on the first sample (no propagation).
    c_a, acc_noise, acc_dynamic_gain, gravity:
        As the :class:`ZhouHuKF` parameters.
    max_updates:
        Maximum number of measurement updates (1 without iteration).
    threshold_rad:
        Inclination discrepancy below which no further update is made, rad.

    Returns
    -------
    ``(q, bias, lin_acc, n_updates)``: the corrected orientation (4,), offset (3,)
    and world-frame linear acceleration (3,) at ``k``, and how many updates ran.
    New arrays; the inputs are not modified.
    """
    if not first:
        q = exact_step(q, gyr - bias, dt)
    lin_pred = c_a * lin_acc
    meas_cov = measurement_covariance(acc, acc_noise, acc_dynamic_gain, gravity)
    cos_threshold = math.cos(threshold_rad)
    n_updates = 0
    while n_updates < max_updates:
        m = quat.to_matrix(q)
        z_g = m[2]
        lin_s = m.T @ lin_pred
        z_a, lam = accelerometer_inclination(acc, lin_s)
        if lam == 0.0:
            break
        if n_updates > 0 and float(np.dot(z_a, z_g)) > cos_threshold:
            break
        c = measurement_matrix(z_g, z_a, lin_s, lam, dt)
        x = error_update(z_a - z_g, c, proc_cov, meas_cov)
        if n_updates == 0:
            bias = bias + x[3:]
        else:
            x[3:] = 0.0
        q = apply_correction(q, x, dt)
        n_updates += 1
    lin_acc = quat.to_matrix(q) @ acc - gravity * E_Z
    return q, bias, lin_acc, n_updates


# -- the estimator ------------------------------------------------------------------


def _initial_orientation(acc: FloatArray) -> FloatArray:
    """Inclination from one accelerometer sample, yaw 0 (for ``q0=None``)."""
    if not np.any(acc):
        raise InputDataError("the first accelerometer sample is zero; cannot initialise (pass q0)")
    return quat.from_two_vectors(acc, None)



class ZhouHuKF(Estimator):
    """Zhou & Hu 2010 complementary (error-state) Kalman filter, gyroscope + accelerometer.

    Estimates the inclination (roll and pitch) with the accelerometer, a gyroscope
    offset and a linear acceleration; the heading is only gyro-integrated (6D
    filter: it drifts, and the magnetometer is ignored). The derivation, the
    conventions and the tuning rules are in the module docstring
    (:mod:`fusionlab.estimators.zhou_hu`).

    H. Zhou and H. Hu, IEEE Trans. Instrum. Meas. 59(3), 2010,
    doi:10.1109/TIM.2009.2025065; H. J. Luinge and P. H. Veltink, Med. Biol. Eng.
    Comput. 43:273-282, 2005.

    :meth:`estimate` runs a compiled kernel when numba is installed
    (``fusionlab[fast]``; :mod:`fusionlab.estimators.kernels`), with the results
    of the per-sample reference to round-off; ``update`` is always the reference.

    Parameters
    ----------
    gyr_noise:
        Gyroscope noise density, rad/s/√Hz (> 0); the orientation-error prior is
        ``gyr_noise² dt`` per axis. Default 0.1 °/s/√Hz, the Xsens MTx figure.
    gyr_bias_std:
        A-priori standard deviation of the gyro offset error at each sample, rad/s
        (≥ 0; 0 disables offset estimation). Sets how fast the offset estimate
        adapts (natural frequency ≈ ``gyr_bias_std · gravity / acc_noise`` rad/s).
        Default 2e-3 rad/s (0.11 °/s): about 1 rad/s, offset settled within a few
        seconds. Chosen on the simulated arm with MTx-like sensors (turn-on bias
        σ 0.5 °/s): over 60 s of elevation, flexion-extension and the paper's
        sinusoid (T = 4 s), 25 Hz and 100 Hz, it gave mean inclination RMS errors of
        2.0-2.7° against 5.9-10.6° for 4e-4 and 2.3-4.3° for 5e-3 to 1e-2.
    acc_noise:
        Standard deviation of one accelerometer sample at rest, m/s² (> 0). Default
        0.02 m/s², about twice the MTx's 0.002 m/s²/√Hz over its 30 Hz bandwidth
        (margin for vibration and mounting). With ``gyr_noise`` it sets the
        correction time constant ``≈ (acc_noise/gravity)² / gyr_noise²`` (1.4 s).
    acc_dynamic_gain:
        Growth of the accelerometer noise with ``| ||a|| - gravity |``,
        dimensionless (≥ 0): ``σ_a² = acc_noise² + (acc_dynamic_gain (||a|| - g))²``.
        Default 1.0; 0 trusts the accelerometer equally at all times.
    c_a:
        Linear acceleration model weight (eq. 7), in [0, 1): the predicted linear
        acceleration is ``c_a`` times the previous estimate (per sample). Default
        0.0 (no linear acceleration model): in fusionlab's tests (sinusoidal
        translation of 2-3 m/s² at 0.5-1.5 Hz on a rotating sensor, 25 and 100 Hz)
        every ``c_a > 0`` gave a larger inclination error than 0, because the
        estimate "accelerometer minus corrected gravity" also carries the
        inclination error, and predicting ``c_a`` of it lowers the correction's loop
        gain by ``1 - c_a`` while slow linear acceleration still passes.
    gravity:
        Magnitude of gravity, m/s² (> 0). Default 9.81.
    iterate:
        Repeat the update while the inclination discrepancy exceeds the threshold
        (eq. 17). Default True; False is the paper's ablation.
    iteration_threshold_deg:
        Discrepancy between the corrected gyro inclination and the accelerometer
        inclination below which no further update runs, degrees (> 0). Default 1.0.
    max_iterations:
        Maximum number of updates per sample when iterating (integer ≥ 1). Default 5.

    Attributes
    ----------
    quaternion_:
        (4,) orientation at the last sample (w, x, y, z), sensor→ENU.
    bias_:
        (3,) gyro offset estimate after the last sample, rad/s, sensor frame.
    lin_acc_:
        (3,) linear acceleration estimate at the last sample, m/s², ENU.
    iterations_:
        Number of measurement updates at the last sample (0 if it was skipped).
    """

    def __init__(
        self,
        gyr_noise: float = math.radians(0.1),
        gyr_bias_std: float = 2e-3,
        acc_noise: float = 0.02,
        acc_dynamic_gain: float = 1.0,
        c_a: float = 0.0,
        gravity: float = 9.81,
        iterate: bool = True,
        iteration_threshold_deg: float = 1.0,
        max_iterations: int = 5,
    ) -> None:
        check_positive("gyr_noise", gyr_noise)
        check_positive("gyr_bias_std", gyr_bias_std, allow_zero=True)
        check_positive("acc_noise", acc_noise)
        check_positive("acc_dynamic_gain", acc_dynamic_gain, allow_zero=True)
        check_number("c_a", c_a, low=0.0, high=1.0, high_open=True)
        check_positive("gravity", gravity)
        check_bool("iterate", iterate)
        check_number("iteration_threshold_deg", iteration_threshold_deg, low=0.0, high=180.0,
                     low_open=True)
        if (
            isinstance(max_iterations, bool)
            or not isinstance(max_iterations, numbers.Integral)
            or max_iterations < 1
        ):
            raise ParameterError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
        self.gyr_noise = gyr_noise
        self.gyr_bias_std = gyr_bias_std
        self.acc_noise = acc_noise
        self.acc_dynamic_gain = acc_dynamic_gain
        self.c_a = c_a
        self.gravity = gravity
        self.iterate = iterate
        self.iteration_threshold_deg = iteration_threshold_deg
        self.max_iterations = max_iterations

    def _reset(self, rate: float, q0: FloatArray | None) -> None:
        self._dt = 1.0 / rate
        self._q0 = q0
        self._proc_cov = process_covariance(
            self._dt, float(self.gyr_noise), float(self.gyr_bias_std)
        )
        self._step_kwargs = dict(
            c_a=float(self.c_a),
            acc_noise=float(self.acc_noise),
            acc_dynamic_gain=float(self.acc_dynamic_gain),
            gravity=float(self.gravity),
            max_updates=int(self.max_iterations) if self.iterate else 1,
            threshold_rad=math.radians(float(self.iteration_threshold_deg)),
        )
        self.quaternion_ = quat.IDENTITY.copy() if q0 is None else q0.copy()
        self.bias_ = np.zeros(3)
        self.lin_acc_ = np.zeros(3)
        self.iterations_ = 0

    def _update(
        self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None, first: bool
    ) -> FloatArray:
        q = self.quaternion_
        if first:
            q = _initial_orientation(acc) if self._q0 is None else self._q0.copy()
        q, self.bias_, self.lin_acc_, self.iterations_ = kf_step(
            q, self.bias_, self.lin_acc_, gyr, acc, self._dt, self._proc_cov,
            first=first, **self._step_kwargs,
        )
        self.quaternion_ = q
        return q

    def _estimate_batch(
        self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None
    ) -> FloatArray:
        # the compiled kernel when numba is there (same numbers), else the reference loop
        kernel = kernels.load("zhou_hu_kernel")
        kw = self._step_kwargs
        if kernel is None or not kernel.supports(self._proc_cov, kw["max_updates"]):
            return super()._estimate_batch(gyr, acc, mag)
        q_first = _initial_orientation(acc[0]) if self._q0 is None else self._q0.copy()
        out, self.bias_, self.lin_acc_, self.iterations_ = kernel.filter_batch(
            gyr, acc, q_first, self.bias_, self.lin_acc_, dt=self._dt,
            proc_cov=self._proc_cov, **kw,
        )
        self.quaternion_ = out[-1].copy()
        return out
