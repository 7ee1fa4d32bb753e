r"""Relative heading across a ball joint from the joint centre's shared acceleration.

Method of M. Weygers and M. Kok, "Drift-free inertial sensor-based joint kinematics
for long-term arbitrary movements", IEEE Sensors Journal 20(14):7969-7979, 2020,
doi:10.1109/JSEN.2020.2982459: the centre of a joint is one point of both segments,
so its specific force ``f`` is the same vector in the world whichever sensor
measures it,

.. math::

    R_a f_a = R_b f_b,\qquad f_s = a_s + Γ_s(c_s),\quad Γ(c) = ω × (ω × c) + ω̇ × c

(parent sensor ``a``, child sensor ``b``; ``c_s`` the joint centre in sensor ``s``'s
frame, from the sensor to the centre; :mod:`.joint_center` for the physics and for
estimating ``c``). Gravity is in ``f`` on both sides and cancels; what is left
fixes the relative orientation ``R_a^T R_b`` except for a turn about ``f`` itself.
At rest ``f`` is vertical and the relative heading (the turn about the vertical) is
free; when the joint centre accelerates horizontally, ``f`` tilts away from the
vertical in changing directions and the relative heading becomes observable —
without a magnetometer, indoors or not. Registered as ``ball-joint-acc``; it acts
on spherical joints (the shoulder: trunk sensor → upper-arm sensor).

Why the relative orientation is estimated, not only the heading
-----------------------------------------------------------------
The heading information is the horizontal part of ``f``: for the simulated
shoulder carried by a leaning trunk about 0.1-0.5 m/s² RMS. A 6D filter's
inclination error ``ε`` moves gravity into the horizontal by ``g ε``: 0.17 m/s² per
degree, as large as the signal, and it varies with the motion. So the filter here
does not use the estimators' orientations to compare ``f_a`` and ``f_b``: it
tracks the relative orientation itself, from both gyroscopes, corrected by the
constraint in the parent sensor's frame (``f_a = R_r f_b``, no world frame
involved). Gravity fixes the relative *inclination* at once; the relative heading
follows from the horizontal acceleration over time. By default the whole relative
orientation is handed on, the child set to ``q_a ⊗ q̂_r`` on the parent's estimate
(``relative_inclination = True``): the estimators' inclination errors, about 0.8°
on each MTx-like sensor and independent, add up across the joint, while the
filter's relative inclination is fixed by gravity in both frames at once. With
``relative_inclination = False`` only the relative heading is handed on: the
child's orientation is turned about the world vertical so that its heading
relative to the parent's estimate matches (the estimators' inclinations kept, as
the heading methods do). On the training motions (trunk leaning 10° every 6 s /
12° every 4 s; ``python benchmarks/ball_joint.py --tune``) the RMS error of the
whole relative orientation across the shoulder is 2.25° / 1.08° handing on the
relative orientation, 2.86° / 2.06° the heading alone, 4.56° / 4.76° the 6D filter
alone; through ``compare`` (the same motions, trunk 10°/6 s, followed by
``2dof-heading``) the elbow in the trunk's frame is 8.4 mm against 11.7 mm.

State and conventions
---------------------
Per joint, at sample ``j``: ``q_r`` (w, x, y, z), the child sensor's orientation in
the parent sensor's frame, ``q_r = q_a^* ⊗ q_b`` (``R_r = R_a^T R_b`` maps child-frame
vectors into the parent frame); ``b̂_a``, ``b̂_b`` the gyroscope biases, rad/s, each
in its sensor's frame. The error state (multiplicative for the rotation) is
``x = [η, β_a, β_b]`` (9): ``R_r = Exp(η) R̂_r`` with ``η`` in the parent frame (rad),
``b_s = b̂_s + β_s``; covariance ``P`` (9, 9). Units: rad/s, m/s², metres, seconds.

1. *Start* (sample 0): ``q̂_r = q_a^* ⊗ q_b`` from the estimators' orientations,
   ``b̂ = 0``; ``P`` with ``initial_tilt_std_deg`` on ``η`` perpendicular to the
   vertical, ``initial_heading_std_deg`` about it (the vertical in the parent frame,
   ``u = R_a^T e_z``), ``gyr_bias_std`` on each bias axis.
2. *Propagation* ``j−1 → j`` with the gyroscope samples ``j`` (mean rates over the
   step, :mod:`fusionlab.estimators.base`), ``Δ_s = Exp((ω_{s,j} − b̂_s) dt)``:
   ``R̂_r ← Δ_a^T R̂_r Δ_b``. To first order ``η ← Δ_a^T η + dt β_a − dt R̂_r β_b``
   (the new ``R̂_r``), so ``F = [[Δ_a^T, dt I, −dt R̂_r], [0, I, 0], [0, 0, I]]`` and
   ``Q = diag(2 gyr_noise² dt I, gyr_bias_walk² dt I₆)`` (both gyroscopes' white
   noise; the bias random walk).
3. *Measurement* at ``j``, ``D`` samples late: ``ω``, ``ω̇`` and ``a`` at ``t_j`` from a
   local quadratic fit over ``j − D … j + D`` (:mod:`.joint_center`; ``ω̇`` from
   finite differences of the gyroscope, smoothed over ``smoothing_window``),
   ``ω ← ω − b̂``, ``f_s = a_s + Γ_s(c_s)``. Residual in the parent frame
   ``e = f_a − R̂_r f_b``; with ``R_r = Exp(η) R̂_r``, ``e ≈ η × v = −[v×] η`` for
   ``v = R̂_r f_b``, so ``H = [−[v×], 0, 0]`` (the bias's small effect on ``Γ``
   through ``ω`` is neglected), noise ``acc_noise² I₃``. The heading column
   ``H u`` (``u`` the vertical in the parent frame, from the parent's estimate) has
   the length of ``v``'s horizontal part ``v_⊥``, which is noise when the joint
   centre does not accelerate: ``E|v_⊥|² = |v_⊥,true|² + ≈acc_noise²``. Taken as
   it is, the filter would "observe" the heading from noise and report a small
   ``σ_ψ`` while drifting; so the heading column is shrunk by
   ``ρ = sqrt(max(0, 1 − acc_noise² / |v_⊥|²))`` (``H ← −[v×] (I − (1 − ρ) u uᵀ)``),
   the unbiased length.
   *Still samples* (:func:`bias_update`): while both gyroscopes read less than
   ``still_threshold_deg_s`` (bias removed) for ``still_time`` seconds, the joint is
   taken to be at rest and each gyroscope sample ``j`` measures its bias,
   ``ω_s = b_s + n`` (``H = [[0, I, 0], [0, 0, I]]``, noise ``gyr_noise² · rate``
   per axis). A recording's still start (the runner's static initial orientation
   needs one) then gives the biases to about 0.1 °/s instead of the 0.5 °/s prior;
   the bias about the vertical is what makes the relative heading drift between
   the moments the joint centre accelerates, and the acceleration alone learns it
   slowly (on the training motions with the trunk leaning 10° every 6 s, the
   relative heading is 2.23° RMS with the still update and 3.72° without;
   ``python benchmarks/ball_joint.py --tune``).
4. *Update*: ``K = P Hᵀ (H P Hᵀ + R)⁻¹``, ``x = K e``, ``R̂_r ← Exp(η) R̂_r``,
   ``b̂ ← b̂ + β``, ``P ← P − K H P`` (symmetrised).
5. *Output* at ``k = j + D``: ``R̂_r`` predicted from ``j`` to ``k`` with the gyroscopes
   ``j + 1 … k`` (no covariance, state unchanged), the target ``q_t = q_a ⊗ q̂_r`` of the
   child, and its heading offset ``δ = 2 atan2(e_z, e_w)`` of ``e = q_t ⊗ q_b^*`` (the
   turn about the world vertical, as :func:`fusionlab.analysis.metrics.signed_heading_error`);
   ``q_b ← q_t`` (``relative_inclination``) or ``q_b ← Rz(δ) ⊗ q_b``; ``δ`` is the series
   ``heading_offset`` either way. While the relative heading is unobservable (its 1σ
   above ``max_heading_std_deg``: the still start, a trunk that does not move) its
   estimate is the gyroscopes' integral from the prior, not information, and it is
   held: ``δ = 0``, the child keeps the estimators' relative heading (with
   ``relative_inclination`` the relative tilt is still handed on, ``q_b ← Rz(−δ) ⊗
   q_t``). It matters beyond those samples: the body model's starting-pose
   calibration takes the still start's orientations into the sensor mounts, and a
   heading wandering there by ±2° (the 30° prior met by noise) stays in the mounts
   for the whole run. On the training motions through ``compare`` (reach, hand to
   mouth, joint exercise, trunk 10°/6 s, 3 repetitions, ``zhou-hu-kf`` then
   ``ball-joint-acc`` then ``2dof-heading``) holding changes the shoulder's relative
   heading from 2.51° to 2.36° RMS, the elbow's from 0.81° to 0.72°, the wrist in the
   trunk's frame from 16.8 to 15.2 mm (the elbow 8.4 mm either way; ``python
   benchmarks/ball_joint.py --tune``). Turning every input by ``Rz(ψ)`` leaves ``q̂_r``
   and ``δ`` as they are, so the output turns by ``Rz(ψ)``: the world's heading is
   never used.
   The output at ``k`` depends on samples ``0 … k`` only (online = batch).

Observability, reported
-----------------------
The filter's 1σ of the relative heading, ``σ_ψ = sqrt(uᵀ P_η u)`` (``u`` the vertical
in the parent frame), grows while the joint centre does not accelerate
horizontally (the relative orientation is then held by the gyroscopes) and shrinks
when it does. It is the per-sample series ``"<joint>.heading_std"`` (degrees); a
sample with ``σ_ψ > max_heading_std_deg`` is *unobservable*. When more than
``max_unobservable_fraction`` of a run is, the method reports it as a failure
(``"shoulder: relative heading unobservable for 97 % of the run …"``, with the RMS
horizontal acceleration of the joint centre) instead of handing on a drifting
estimate as if corrected. Series (per joint, per sample): ``heading_offset`` (δ,
rad), ``heading_std`` (deg), ``horizontal_acc`` (``|f_a|`` perpendicular to the
vertical, m/s², 0 before the first measurement). Diagnostics: ``unobservable_fraction``,
``horizontal_acc_rms`` (m/s², about 0.08 with MTx-like sensors when the centre does
not move: noise and the errors of ``Γ`` while the arm moves),
``gyr_bias_parent`` / ``gyr_bias_child`` (the final bias estimates, °/s, text), and,
for estimated centres, ``center_rms_residual`` (m/s²) and ``center_std_parent`` /
``center_std_child`` (mm).

Joint centres
-------------
The centres come from the body model (``centers`` of the joint). Where it declares
none (or with ``estimate_centers = true``) the method estimates them from the first
``center_window`` seconds (Seel et al. 2014, :func:`.joint_center.estimate_joint_center`),
reports them in ``joint_centers`` (so that later methods and the body model use
them) and starts the filter then, running it over the window's samples first; the
window's own outputs are the inputs, uncorrected. When it estimates a centre it also
estimates those of the other joints with sensors on both segments that have none
declared, so that a segment between two joints gets its length
(``segment_lengths``; the upper arm between shoulder and elbow, to the elbow's axis
line when the elbow moved as a hinge). A fit that the motion does not support (the
joint hardly moved, or about one axis only) fails the run for a joint the method
acts on, with the reason; for another joint it is only noted (diagnostic
``"<joint>.center"``).

The pure step functions below are the reference; :class:`BallJointAcc` holds the
parameters and one :class:`JointFilter` per joint.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from .. import quaternion as quat
from ..estimators import kernels
from ..estimators.strapdown import skew
from ..validation import check_bool, check_number, check_positive
from .base import Constraint, ConstraintResult, ImuSample, SensorJoint, carried
from .joint_center import (
    JointCenterFit,
    estimate_joint_center,
    fit_weights,
    half_width,
    segment_length,
)

FloatArray = NDArray[np.float64]

E_Z = np.array([0.0, 0.0, 1.0])
_I3 = np.eye(3)
_I9 = np.eye(9)


# -- pure step functions ------------------------------------------------------------


def rotation(rotvec: FloatArray) -> FloatArray:
    """``Exp(v)``: the (3, 3) rotation by ``|v|`` rad about ``v`` (Rodrigues)."""
    angle = math.sqrt(float(rotvec @ rotvec))
    k = skew(rotvec)
    if angle < 1e-8:
        return _I3 + k + 0.5 * (k @ k)
    return _I3 + (math.sin(angle) / angle) * k + ((1.0 - math.cos(angle)) / angle ** 2) * (k @ k)


def initial_covariance(up_parent: FloatArray, tilt_std: float, heading_std: float, bias_std: float) -> FloatArray:
    """``P`` at the start (module docstring, step 1), (9, 9).

    Parameters
    ----------
    up_parent:
        (3,) unit vertical in the parent sensor's frame, ``R_a^T e_z``.
    tilt_std, heading_std:
        1σ of the relative orientation perpendicular to and about the vertical, rad.
    bias_std:
        1σ of each gyroscope bias axis, rad/s.
    """
    p = np.zeros((9, 9))
    uu = np.outer(up_parent, up_parent)
    p[:3, :3] = tilt_std ** 2 * (_I3 - uu) + heading_std ** 2 * uu
    p[3:, 3:] = bias_std ** 2 * np.eye(6)
    return p


def propagate(q_r: FloatArray, p: FloatArray, gyr_a: FloatArray, gyr_b: FloatArray, bias_a: FloatArray,
              bias_b: FloatArray, dt: float, q_diag: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Step 2: ``(q_r, P)`` from ``j−1`` to ``j``.

    Parameters
    ----------
    q_r:
        (4,) child sensor in the parent sensor's frame at ``j−1``.
    p:
        (9, 9) error covariance at ``j−1``.
    gyr_a, gyr_b:
        (3,) gyroscope samples ``j`` (rad/s), parent and child frame.
    bias_a, bias_b:
        (3,) bias estimates, rad/s.
    dt:
        Step, s.
    q_diag:
        (9,) process noise per step, ``[2 gyr_noise² dt]·3 + [gyr_bias_walk² dt]·6``.

    Returns
    -------
    New ``(q_r (4,), P (9, 9))``.
    """
    da = quat.from_rotvec((gyr_a - bias_a) * dt)
    db = quat.from_rotvec((gyr_b - bias_b) * dt)
    q_new = quat.multiply(quat.multiply(quat.conjugate(da), q_r), db)
    q_new = q_new / math.sqrt(float(q_new @ q_new))
    f = _I9.copy()
    f[:3, :3] = quat.to_matrix(da).T
    f[:3, 3:6] = dt * _I3
    f[:3, 6:9] = -dt * quat.to_matrix(q_new)
    p_new = f @ p @ f.T
    p_new[np.diag_indices(9)] += q_diag
    return q_new, p_new


def measurement_update(q_r: FloatArray, bias_a: FloatArray, bias_b: FloatArray, p: FloatArray,
                       f_a: FloatArray, f_b: FloatArray, up_parent: FloatArray, acc_var: float
                       ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Steps 3-4: correct the state with one joint-centre measurement.

    Parameters
    ----------
    q_r, bias_a, bias_b, p:
        The state at ``j`` (see :func:`propagate`).
    f_a, f_b:
        (3,) the joint centre's specific force seen by the parent and the child
        sensor, m/s², their frames.
    up_parent:
        (3,) unit vertical in the parent sensor's frame (from the parent's estimate).
    acc_var:
        ``acc_noise²``, (m/s²)².

    Returns
    -------
    New ``(q_r, bias_a, bias_b, P)``.
    """
    v = quat.to_matrix(q_r) @ f_b
    e = f_a - v
    h = measurement_matrix(v, up_parent, acc_var)   # H = [h, 0, 0]: only P's first three columns enter
    ph = p[:, :3] @ h.T                             # P Hᵀ (9, 3)
    s = h @ ph[:3] + acc_var * _I3                  # H P Hᵀ + R
    k = np.linalg.solve(s, ph.T).T
    x = k @ e
    q_new = quat.multiply(quat.from_rotvec(x[:3]), q_r)
    q_new = q_new / math.sqrt(float(q_new @ q_new))
    p_new = p - k @ ph.T
    return q_new, bias_a + x[3:6], bias_b + x[6:9], 0.5 * (p_new + p_new.T)


def bias_update(q_r: FloatArray, bias_a: FloatArray, bias_b: FloatArray, p: FloatArray, gyr_a: FloatArray,
                gyr_b: FloatArray, gyr_var: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Step 3b: correct the state with a still sample of both gyroscopes, which then
    measure their biases, ``ω_s = b_s + n`` (``H = [[0, I, 0], [0, 0, I]]``, noise
    ``gyr_var I₆``); the rotation error moves with its correlation to the biases.

    Parameters
    ----------
    q_r, bias_a, bias_b, p:
        The state at ``j`` (see :func:`propagate`).
    gyr_a, gyr_b:
        (3,) gyroscope samples ``j``, rad/s, of a joint that does not move.
    gyr_var:
        Variance of one gyroscope sample per axis, (rad/s)² (``gyr_noise² · rate``).

    Returns
    -------
    New ``(q_r, bias_a, bias_b, P)``.
    """
    e = np.concatenate([gyr_a - bias_a, gyr_b - bias_b])
    ph = p[:, 3:]                                   # P Hᵀ (9, 6)
    k = np.linalg.solve(ph[3:] + gyr_var * np.eye(6), ph.T).T
    x = k @ e
    q_new = quat.multiply(quat.from_rotvec(x[:3]), q_r)
    q_new = q_new / math.sqrt(float(q_new @ q_new))
    p_new = p - k @ ph.T
    return q_new, bias_a + x[3:6], bias_b + x[6:9], 0.5 * (p_new + p_new.T)


def measurement_matrix(v: FloatArray, up_parent: FloatArray, acc_var: float) -> FloatArray:
    """Step 3: the (3, 3) block of ``H`` on ``η``, ``−[v×] (I − (1 − ρ) u uᵀ)``.

    Parameters
    ----------
    v:
        (3,) ``R̂_r f_b``, the child's joint-centre specific force in the parent frame, m/s².
    up_parent:
        (3,) unit vertical ``u`` in the parent frame.
    acc_var:
        ``acc_noise²``, (m/s²)²; ``ρ = sqrt(max(0, 1 − acc_var / |v_⊥|²))`` with ``v_⊥``
        the part of ``v`` perpendicular to ``u``.
    """
    horizontal_sq = float(v @ v) - float(v @ up_parent) ** 2
    rho = math.sqrt(1.0 - acc_var / horizontal_sq) if horizontal_sq > acc_var else 0.0
    return -skew(v) @ (_I3 - (1.0 - rho) * np.outer(up_parent, up_parent))


def heading_offset(q_parent: FloatArray, q_child: FloatArray, q_r: FloatArray) -> FloatArray:
    """Step 5: the turn ``δ`` (rad) about the world vertical that brings the child's
    estimate ``q_child`` to the heading of ``q_parent ⊗ q_r``; (4,) or (N, 4) inputs,
    a 0-d or (N,) result."""
    e = quat.multiply(quat.multiply(q_parent, q_r), quat.conjugate(q_child))
    return 2.0 * np.arctan2(e[..., 3], e[..., 0])


def heading_std(p: FloatArray, up_parent: FloatArray) -> FloatArray:
    """``σ_ψ = sqrt(uᵀ P_η u)``, rad: the 1σ of the relative heading, for ``P`` (9, 9)
    or its rotation block (..., 3, 3) and the vertical ``u`` (..., 3) in the parent frame."""
    p_eta = p[..., :3, :3]
    return np.sqrt(np.maximum(np.einsum("...i,...ij,...j->...", up_parent, p_eta, up_parent), 0.0))


# -- one joint's filter -----------------------------------------------------------


@dataclass(frozen=True)
class FilterSettings:
    """The numbers a :class:`JointFilter` needs (from :class:`BallJointAcc`'s parameters)."""

    rate: float
    half: int
    q_diag: FloatArray
    acc_var: float
    tilt_std: float
    heading_std: float
    bias_std: float
    still_rate: float = 0.0
    still_samples: int = 1
    gyr_var: float = 0.0


class JointFilter:
    """The filter of one joint (module docstring): feed it one sample of both sensors
    at a time; it keeps the last ``2D + 1`` samples it needs for the late measurement.

    Parameters
    ----------
    settings:
        The filter's numbers.
    center_parent, center_child:
        (3,) joint centre in each sensor's frame, metres.
    q_parent0, q_child0:
        (4,) the estimators' orientations at sample 0 (sensor→world).
    """

    def __init__(self, settings: FilterSettings, center_parent: FloatArray, center_child: FloatArray,
                 q_parent0: FloatArray, q_child0: FloatArray) -> None:
        self.settings = settings
        self.center_parent = np.asarray(center_parent, dtype=float)
        self.center_child = np.asarray(center_child, dtype=float)
        self.q_r = quat.multiply(quat.conjugate(q_parent0), q_child0)
        self.bias_a = np.zeros(3)
        self.bias_b = np.zeros(3)
        self.p = initial_covariance(up_in_sensor(q_parent0), settings.tilt_std, settings.heading_std,
                                    settings.bias_std)
        self.k = -1                              # index of the last sample fed
        # the last 2D + 1 samples, oldest first: gyr_a, acc_a, gyr_b, acc_b, and the
        # vertical in the parent sensor's frame from the parent's estimate
        self._window = np.zeros((2 * settings.half + 1, 15))
        self._acc_w, self._gyr_w, self._slope_w = fit_weights(settings.half)
        self.f_parent: FloatArray | None = None  # the last measurement's joint-centre specific force
        self.still = 0                           # samples up to j that both gyroscopes were still

    def feed(self, sample_a: ImuSample, sample_b: ImuSample, q_parent: FloatArray) -> None:
        """Take sample ``k + 1`` of both sensors and the parent's estimated orientation
        (4,): propagate to ``j = k − D`` and, once ``j ≥ D``, correct with the
        measurement at ``j``."""
        s = self.settings
        d = s.half
        w = self._window
        w[:-1] = w[1:]
        w[-1, 0:3] = sample_a.gyr
        w[-1, 3:6] = sample_a.acc
        w[-1, 6:9] = sample_b.gyr
        w[-1, 9:12] = sample_b.acc
        w[-1, 12:15] = up_in_sensor(q_parent)
        self.k += 1
        j = self.k - d
        if j < 1:
            return
        self.q_r, self.p = propagate(self.q_r, self.p, w[d, 0:3], w[d, 6:9], self.bias_a, self.bias_b,
                                     1.0 / s.rate, s.q_diag)
        if s.still_rate > 0.0:
            ga, gb = w[d, 0:3] - self.bias_a, w[d, 6:9] - self.bias_b
            still = max(float(ga @ ga), float(gb @ gb)) < s.still_rate ** 2
            self.still = self.still + 1 if still else 0
            if self.still >= s.still_samples:
                self.q_r, self.bias_a, self.bias_b, self.p = bias_update(
                    self.q_r, self.bias_a, self.bias_b, self.p, w[d, 0:3], w[d, 6:9], s.gyr_var)
        if j < d:
            return
        acc = self._acc_w @ w
        gyr = self._gyr_w @ w[1:]
        slope = (self._slope_w @ w[1:]) * s.rate
        f_a = center_force(acc[3:6], gyr[0:3] - self.bias_a, slope[0:3], self.center_parent)
        f_b = center_force(acc[9:12], gyr[6:9] - self.bias_b, slope[6:9], self.center_child)
        self.q_r, self.bias_a, self.bias_b, self.p = measurement_update(
            self.q_r, self.bias_a, self.bias_b, self.p, f_a, f_b, w[d, 12:15], s.acc_var)
        self.f_parent = f_a

    def relative_now(self) -> FloatArray:
        """``q̂_r`` predicted to the last sample fed (module docstring, step 5)."""
        q = self.q_r
        d = self.settings.half
        dt = 1.0 / self.settings.rate
        w = self._window
        # gyroscope samples max(k - D, 0) + 1 … k are not in the state yet; sample i is row 2D - (k - i)
        for i in range(max(self.k - d, 0) + 1, self.k + 1):
            row = w[2 * d - (self.k - i)]
            q = quat.multiply(quat.multiply(quat.from_rotvec((self.bias_a - row[0:3]) * dt), q),
                              quat.from_rotvec((row[6:9] - self.bias_b) * dt))
        return q / math.sqrt(float(q @ q))

    def correct(self, q_parent: FloatArray, q_child: FloatArray, relative_inclination: bool = False,
                max_std: float = math.inf) -> tuple[FloatArray, float, float, float]:
        """The child's corrected orientation at the last sample fed (module docstring,
        step 5; :func:`correct_child` for one sample).

        Returns
        -------
        ``(q_child (4,), δ rad, σ_ψ rad, horizontal acceleration m/s²)``.
        """
        f = np.full(3, math.nan) if self.f_parent is None else self.f_parent
        q_out, delta, std, horizontal = correct_child(q_parent, q_child, self.relative_now(), self.p[:3, :3], f,
                                                      relative_inclination, max_std)
        return q_out, float(delta), float(std), float(horizontal)


def correct_child(q_parent: FloatArray, q_child: FloatArray, q_r: FloatArray, p_eta: FloatArray,
                  f_parent: FloatArray, relative_inclination: bool, max_std: float
                  ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Step 5: what the filter hands on, for one sample or (N,) samples at once.

    Parameters
    ----------
    q_parent, q_child:
        (4,) or (N, 4) the parent's corrected and the child's (carried) estimate,
        sensor→world.
    q_r:
        (4,) or (N, 4) the filter's ``q̂_r`` predicted to the sample.
    p_eta:
        (3, 3) or (N, 3, 3) the rotation block of the filter's ``P``, rad².
    f_parent:
        (3,) or (N, 3) the parent-side joint-centre specific force of the last
        measurement, m/s², NaN before the first.
    relative_inclination:
        Hand on ``q_parent ⊗ q̂_r`` (else only its heading: ``q_child`` turned about
        the vertical).
    max_std:
        While the relative heading's 1σ exceeds this (rad), the child keeps its
        heading relative to the parent (``δ = 0``; with ``relative_inclination`` the
        relative tilt is still handed on).

    Returns
    -------
    ``(q_child, δ rad, σ_ψ rad, horizontal acceleration m/s²)``: ``δ`` the turn about
    the vertical applied (0 while held); the last is ``f_parent`` perpendicular to the
    vertical (0 before the first measurement).
    """
    delta = heading_offset(q_parent, q_child, q_r)
    up = up_in_sensor(q_parent)
    std = heading_std(p_eta, up)
    along = np.sum(f_parent * up, axis=-1)[..., None]
    horizontal = np.nan_to_num(np.linalg.norm(f_parent - along * up, axis=-1), nan=0.0)
    held = std > max_std
    if relative_inclination:
        q_out = quat.multiply(q_parent, q_r)
        # held: the relative tilt, on the estimators' relative heading
        q_out = np.where(held[..., None], quat.multiply(_about_vertical(-delta), q_out), q_out)
    else:
        q_out = np.where(held[..., None], q_child, quat.multiply(_about_vertical(delta), q_child))
    return quat.normalize(q_out), np.where(held, 0.0, delta), std, horizontal


def _about_vertical(angle: FloatArray) -> FloatArray:
    """``Rz(angle)`` (..., 4) for angles (...,) in rad."""
    half = 0.5 * np.asarray(angle, dtype=float)
    zero = np.zeros_like(half)
    return np.stack([np.cos(half), zero, zero, np.sin(half)], axis=-1)


def up_in_sensor(q: FloatArray) -> FloatArray:
    """The world's vertical in the sensor frame, ``R(q)^T e_z``, (3,) or (N, 3), for unit
    (4,) or (N, 4) ``q``."""
    if q.ndim == 1:  # one sample (the per-sample path): plain floats
        w, x, y, z = (float(v) for v in q)
        return np.array([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)], axis=-1)


def center_force(acc: FloatArray, omega: FloatArray, omega_dot: FloatArray, center: FloatArray) -> FloatArray:
    """:func:`.joint_center.joint_center_specific_force` for one sample of (3,) vectors
    (plain-float arithmetic: numpy's ``cross`` costs more than the filter step)."""
    wx, wy, wz = (float(v) for v in omega)
    ax, ay, az = (float(v) for v in omega_dot)
    cx, cy, cz = (float(v) for v in center)
    # ω × c, then ω × (ω × c) + ω̇ × c
    ux, uy, uz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
    return np.array([
        float(acc[0]) + wy * uz - wz * uy + ay * cz - az * cy,
        float(acc[1]) + wz * ux - wx * uz + az * cx - ax * cz,
        float(acc[2]) + wx * uy - wy * ux + ax * cy - ay * cx,
    ])


# -- the constraint method ----------------------------------------------------------


class BallJointAcc(Constraint):
    """Relative heading across a ball joint from the joint centre's shared
    acceleration (Weygers & Kok 2020), an error-state Kalman filter; no magnetometer.

    The derivation, the conventions, the series and diagnostics are in the module
    docstring (:mod:`fusionlab.constraints.ball_joint`). Acts on spherical joints
    (the shoulder); needs a sensor on both segments and the joint centre in both
    sensors' frames (declared, or estimated from the first ``center_window`` s).

    M. Weygers and M. Kok, IEEE Sensors J. 20(14):7969-7979, 2020,
    doi:10.1109/JSEN.2020.2982459; T. Seel, J. Raisch, T. Schauer, Sensors
    14:6891-6909, 2014 (the joint centres).

    Parameters
    ----------
    gyr_noise:
        Gyroscope noise density, rad/s/√Hz (> 0). Default 0.1 °/s/√Hz, the Xsens MTx
        data sheet's.
    gyr_bias_std:
        1σ of each gyroscope's bias at the start, rad/s (≥ 0). Default 0.5 °/s, the
        MTx turn-on bias repeatability.
    gyr_bias_walk:
        Bias random walk, rad/s/√s (≥ 0). Default 1 °/s per hour (MTx bias stability).
    acc_noise:
        1σ of the joint-centre specific force per sample and axis, m/s² (> 0): the
        accelerometers' noise and bias plus what ``Γ`` gets wrong (smoothed ``ω̇``, the
        centres). Default 0.1 m/s², chosen on the training motions
        (``python benchmarks/ball_joint.py --tune``; docs/joint-constraints.md).
    smoothing_window:
        Length of the local fit for ``ω``, ``ω̇`` and ``a``, s (> 0); the measurement
        runs ``D = ⌊window · rate / 2 + ½⌋`` samples late (2 at 25 Hz) and is predicted
        forward by the gyroscopes. Default 0.16 s, chosen with ``acc_noise``.
    initial_heading_std_deg, initial_tilt_std_deg:
        1σ of the estimators' relative heading and relative inclination at the start,
        degrees (> 0). Defaults 30° and 5°.
    max_heading_std_deg:
        A sample whose relative-heading 1σ exceeds this is unobservable, degrees (> 0),
        and keeps the estimators' relative heading (module docstring, step 5).
        Default 10° (in one-off runs of the training pipeline of step 5, 5° gave the
        same figures, 20° the shoulder 2.28° and the wrist in the trunk 15.0 mm).
    max_unobservable_fraction:
        The run fails when a larger fraction of its samples is unobservable, in
        [0, 1]. Default 0.5.
    estimate_centers:
        Estimate the joint centres even where the body model declares them. Default
        False (estimated only where not declared).
    center_window:
        Seconds at the start from which the centres are estimated (> 0). Default 20.
    still_threshold_deg_s:
        Both gyroscopes below this rate (after their bias estimates), °/s (≥ 0; 0
        turns the still update off), for ``still_time`` s: each sample then measures
        the biases (module docstring, step 3b). Default 3 °/s: above the MTx's
        turn-on bias (3σ 1.5 °/s) plus one sample's noise (0.5 °/s per axis at 25
        Hz), below any deliberate motion. Chosen on the training motions (reach,
        hand to mouth, joint exercise; trunk 10°/6 s and 12°/4 s; 2 seeds;
        ``python benchmarks/ball_joint.py --tune``): 3 and 4 °/s gave 2.23° / 1.04°
        RMS relative heading, off 3.72° / 1.44°; 2 °/s 2.21° / 0.99° (within the
        noise of six runs, and too close to a 3σ bias to be safe on other sensors).
    still_time:
        Seconds of stillness before the still update starts (> 0). Default 0.5 s
        (0.25 s: 2.29° / 0.99°, 1 s: 2.22° / 0.99° on the same training runs).
    relative_inclination:
        Hand on the filter's whole relative orientation, the child's inclination
        too (default True), or only its relative heading (False: the estimators'
        inclinations kept). Chosen on the training motions (module docstring: the
        relative orientation across the shoulder 2.25° / 1.08° RMS against 2.86° /
        2.06°, ``python benchmarks/ball_joint.py --tune``).
    """

    joint_types = ("spherical",)

    def __init__(
        self,
        gyr_noise: float = math.radians(0.1),
        gyr_bias_std: float = math.radians(0.5),
        gyr_bias_walk: float = math.radians(1.0) / 60.0,
        acc_noise: float = 0.1,
        smoothing_window: float = 0.16,
        initial_heading_std_deg: float = 30.0,
        initial_tilt_std_deg: float = 5.0,
        max_heading_std_deg: float = 10.0,
        max_unobservable_fraction: float = 0.5,
        estimate_centers: bool = False,
        center_window: float = 20.0,
        still_threshold_deg_s: float = 3.0,
        still_time: float = 0.5,
        relative_inclination: bool = True,
    ) -> None:
        check_positive("gyr_noise", gyr_noise)
        check_positive("gyr_bias_std", gyr_bias_std, allow_zero=True)
        check_positive("gyr_bias_walk", gyr_bias_walk, allow_zero=True)
        check_positive("acc_noise", acc_noise)
        check_positive("smoothing_window", smoothing_window)
        check_number("initial_heading_std_deg", initial_heading_std_deg, low=0.0, high=180.0, low_open=True)
        check_number("initial_tilt_std_deg", initial_tilt_std_deg, low=0.0, high=90.0, low_open=True)
        check_number("max_heading_std_deg", max_heading_std_deg, low=0.0, high=180.0, low_open=True)
        check_number("max_unobservable_fraction", max_unobservable_fraction, low=0.0, high=1.0)
        check_bool("estimate_centers", estimate_centers)
        check_positive("center_window", center_window)
        check_positive("still_threshold_deg_s", still_threshold_deg_s, allow_zero=True)
        check_positive("still_time", still_time)
        check_bool("relative_inclination", relative_inclination)
        self.gyr_noise = gyr_noise
        self.gyr_bias_std = gyr_bias_std
        self.gyr_bias_walk = gyr_bias_walk
        self.acc_noise = acc_noise
        self.smoothing_window = smoothing_window
        self.initial_heading_std_deg = initial_heading_std_deg
        self.initial_tilt_std_deg = initial_tilt_std_deg
        self.max_heading_std_deg = max_heading_std_deg
        self.max_unobservable_fraction = max_unobservable_fraction
        self.estimate_centers = estimate_centers
        self.center_window = center_window
        self.still_threshold_deg_s = still_threshold_deg_s
        self.still_time = still_time
        self.relative_inclination = relative_inclination

    @property
    def conformance_tags(self) -> dict[str, bool]:
        """Handing on the relative orientation changes the child's inclination."""
        return {"keeps_inclination": not self.relative_inclination}

    # -- run state --------------------------------------------------------------------

    def _reset(self, rate: float, joints: tuple[SensorJoint, ...]) -> None:
        dt = 1.0 / rate
        half = half_width(float(self.smoothing_window), rate)
        self._settings = FilterSettings(
            rate=rate, half=half,
            q_diag=np.array([2.0 * float(self.gyr_noise) ** 2 * dt] * 3 + [float(self.gyr_bias_walk) ** 2 * dt] * 6),
            acc_var=float(self.acc_noise) ** 2,
            tilt_std=math.radians(float(self.initial_tilt_std_deg)),
            heading_std=math.radians(float(self.initial_heading_std_deg)),
            bias_std=float(self.gyr_bias_std),
            still_rate=math.radians(float(self.still_threshold_deg_s)),
            still_samples=max(1, round(float(self.still_time) * rate)),
            gyr_var=float(self.gyr_noise) ** 2 * rate)
        self._filters: dict[str, JointFilter] = {}
        self._centers: dict[str, tuple[FloatArray, FloatArray]] = {}
        # centres to estimate: those of the joints acted on that need them and, if any, of
        # the other joints that have none (for the segment lengths; their failure is not the run's)
        mine = tuple(j for j in joints if self.estimate_centers or j.centers is None)
        others = tuple(j for j in self._all_joints if j not in joints and (self.estimate_centers or j.centers is None))
        self._fit_joints = mine + others if mine else ()
        for j in joints:
            if j not in self._fit_joints:
                self._centers[j.name] = (np.asarray(j.centers[0], dtype=float), np.asarray(j.centers[1], dtype=float))
        self._window_samples = max(round(float(self.center_window) * rate), 2 * half + 13) if self._fit_joints else 0
        self._buffer: list[tuple[dict[str, ImuSample], dict[str, FloatArray]]] = []  # the window's samples
        self._center_failures: list[str] = []
        self._first_q: dict[str, FloatArray] = {}
        self._n = 0
        self._unobservable = {j.name: 0 for j in joints}
        self._horizontal_sq = {j.name: 0.0 for j in joints}
        self._measured = {j.name: 0 for j in joints}

    def _start_filters(self) -> list[SensorJoint]:
        """Start the filter of every joint whose centres are known; returns those started."""
        started = []
        for j in self.joints_:
            if j.name in self._centers and j.name not in self._filters:
                self._filters[j.name] = JointFilter(self._settings, *self._centers[j.name],
                                                    self._first_q[j.parent], self._first_q[j.child])
                started.append(j)
        return started

    def _fit_centers(self, window: Mapping[str, ImuSample]) -> None:
        """Estimate the joint centres from the window's samples, sensor -> (W, 3) arrays
        (module docstring)."""
        rate = self.rate_
        fits: dict[str, JointCenterFit] = {}
        for j in self._fit_joints:
            a, b = window[j.parent], window[j.child]
            fit = estimate_joint_center(a.gyr, a.acc, b.gyr, b.acc, rate, joint_type=j.type,
                                        smoothing_window=float(self.smoothing_window))
            if not fit.ok:
                reason = f"joint centre not estimated from the first {a.gyr.shape[0] / rate:g} s: {fit.failure}"
                if j in self.joints_:
                    self._center_failures.append(f"{j.name}: {reason}")
                else:
                    self.diagnostics_[f"{j.name}.center"] = reason
                continue
            fits[j.name] = fit
            self.joint_centers_[j.name] = (fit.center_parent.copy(), fit.center_child.copy())
            self.diagnostics_[f"{j.name}.center_rms_residual"] = fit.rms_residual
            self.diagnostics_[f"{j.name}.center_std_parent"] = 1000.0 * float(np.linalg.norm(fit.std_parent))
            self.diagnostics_[f"{j.name}.center_std_child"] = 1000.0 * float(np.linalg.norm(fit.std_child))
            if j in self.joints_:
                self._centers[j.name] = (fit.center_parent, fit.center_child)
        self._segment_lengths(fits)

    def _segment_lengths(self, fits: Mapping[str, JointCenterFit]) -> None:
        """Lengths of the segments between two joints whose centres are known, one estimated."""
        known: dict[str, tuple[FloatArray, FloatArray, FloatArray | None]] = {}
        for j in self._all_joints:
            if j.name in fits:
                f = fits[j.name]
                known[j.name] = (f.center_parent, f.center_child, f.axis_parent)
            elif j.centers is not None:
                axis = np.asarray(j.axes[0], dtype=float) if j.type == "hinge" and j.axes is not None else None
                known[j.name] = (np.asarray(j.centers[0], dtype=float), np.asarray(j.centers[1], dtype=float), axis)
        for prox in self._all_joints:
            for dist in self._all_joints:
                if prox.joint.child != dist.joint.parent or not {prox.name, dist.name} & set(fits):
                    continue
                if prox.name in known and dist.name in known:
                    self.segment_lengths_[prox.joint.child] = segment_length(
                        known[prox.name][1], known[dist.name][0], known[dist.name][2])

    # -- one sample -------------------------------------------------------------------

    def _update(self, samples: Mapping[str, ImuSample], orientations: Mapping[str, FloatArray]
                ) -> tuple[dict[str, FloatArray], dict[str, float]]:
        if self._n == 0:
            self._first_q = {s: np.array(q, dtype=float) for s, q in orientations.items()}
            self._start_filters()
        self._n += 1
        if self._window_samples:
            self._buffer.append((dict(samples), dict(orientations)))
            if len(self._buffer) == self._window_samples:
                self._fit_centers({name: ImuSample(np.array([b[name].gyr for b, _ in self._buffer]),
                                                   np.array([b[name].acc for b, _ in self._buffer]))
                                   for name in samples})
                started = self._start_filters()
                for past, past_q in self._buffer[:-1]:   # catch up on the window (outputs already given)
                    for j in started:
                        self._filters[j.name].feed(past[j.parent], past[j.child], past_q[j.parent])
                self._buffer = []
                self._window_samples = 0
        q = dict(orientations)
        values: dict[str, float] = {}
        prior = self._settings.heading_std
        for j in self.joints_:
            filt = self._filters.get(j.name)
            delta, std, horizontal = 0.0, prior, 0.0
            if filt is not None:
                filt.feed(samples[j.parent], samples[j.child], orientations[j.parent])
                q[j.child], delta, std, horizontal = filt.correct(
                    q[j.parent], carried(q[j.parent], orientations[j.parent], orientations[j.child]),
                    bool(self.relative_inclination), math.radians(float(self.max_heading_std_deg)))
                if horizontal > 0.0:
                    self._measured[j.name] += 1
                    self._horizontal_sq[j.name] += horizontal ** 2
            else:
                q[j.child] = carried(q[j.parent], orientations[j.parent], orientations[j.child])
            values[f"{j.name}.heading_offset"] = delta
            values[f"{j.name}.heading_std"] = math.degrees(std)
            values[f"{j.name}.horizontal_acc"] = horizontal
            if math.degrees(std) > float(self.max_heading_std_deg):
                self._unobservable[j.name] += 1
        return q, values

    def _apply_batch(self, samples: Mapping[str, ImuSample], orientations: Mapping[str, FloatArray]
                     ) -> tuple[dict[str, FloatArray], dict[str, FloatArray]]:
        """The whole recording at once: each joint's filter runs in the compiled kernel
        (:mod:`.ball_joint_kernel`), then :func:`correct_child` on all samples; the same
        numbers as :meth:`_update` sample by sample (which runs without the kernels)."""
        kernel = kernels.load("ball_joint_kernel")
        if kernel is None:
            return super()._apply_batch(samples, orientations)
        n = next(iter(orientations.values())).shape[0]
        self._first_q = {s: np.array(q[0], dtype=float) for s, q in orientations.items()}
        self._n = n
        start = {j.name: 0 for j in self._start_filters()}
        if self._window_samples and n >= self._window_samples:
            w = self._window_samples
            self._fit_centers({s: ImuSample(d.gyr[:w], d.acc[:w]) for s, d in samples.items()})
            start.update({j.name: w - 1 for j in self._start_filters()})   # outputs corrected from the window's end
            self._window_samples = 0
        q = dict(orientations)
        series: dict[str, FloatArray] = {}
        max_std = math.radians(float(self.max_heading_std_deg))
        for j in self.joints_:
            child_in = carried(q[j.parent], orientations[j.parent], orientations[j.child])
            delta, std, horizontal = np.zeros(n), np.full(n, self._settings.heading_std), np.zeros(n)
            filt = self._filters.get(j.name)
            if filt is None:
                q[j.child] = child_in
            else:
                q_now, p_eta, f_parent = self._run_kernel(kernel, filt, samples[j.parent], samples[j.child],
                                                          orientations[j.parent])
                s0 = start[j.name]
                out = np.array(child_in, dtype=float)
                out[s0:], delta[s0:], std[s0:], horizontal[s0:] = correct_child(
                    q[j.parent][s0:], child_in[s0:], q_now[s0:], p_eta[s0:], f_parent[s0:],
                    bool(self.relative_inclination), max_std)
                q[j.child] = out
                measured = horizontal > 0.0
                self._measured[j.name] = int(np.count_nonzero(measured))
                self._horizontal_sq[j.name] = float(np.sum(horizontal[measured] ** 2))
            series[f"{j.name}.heading_offset"] = delta
            series[f"{j.name}.heading_std"] = np.degrees(std)
            series[f"{j.name}.horizontal_acc"] = horizontal
            self._unobservable[j.name] = int(np.count_nonzero(np.degrees(std) > float(self.max_heading_std_deg)))
        return q, series

    def _run_kernel(self, kernel: ModuleType, filt: JointFilter, a: ImuSample, b: ImuSample,
                    q_parent: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Feed every sample through ``filt`` in the kernel; ``filt`` is left in the state
        the per-sample path would leave it in. Returns the kernel's per-sample outputs."""
        s = self._settings
        up = up_in_sensor(q_parent)
        q_r, p = filt.q_r.copy(), filt.p.copy()
        bias = np.concatenate([filt.bias_a, filt.bias_b])
        q_now, p_eta, f_parent, still = kernel.run(
            a.gyr, a.acc, b.gyr, b.acc, up, filt.center_parent, filt.center_child, half=s.half, rate=s.rate,
            q_diag=s.q_diag, acc_var=s.acc_var, still_rate=s.still_rate, still_samples=s.still_samples,
            gyr_var=s.gyr_var, weights=(filt._acc_w, filt._gyr_w, filt._slope_w), q_r=q_r, p=p, bias=bias)
        n = a.gyr.shape[0]
        filt.q_r, filt.p, filt.bias_a, filt.bias_b, filt.still = q_r, p, bias[:3].copy(), bias[3:].copy(), still
        filt.k = n - 1
        rows = min(n, filt._window.shape[0])  # the last samples fed, as feed() keeps them
        filt._window[:] = 0.0
        filt._window[filt._window.shape[0] - rows:] = np.concatenate(
            [x[n - rows:] for x in (a.gyr, a.acc, b.gyr, b.acc, up)], axis=1)
        last = f_parent[-1]
        filt.f_parent = None if np.isnan(last[0]) else last.copy()
        return q_now, p_eta, f_parent

    def _result(self, orientations: Mapping[str, FloatArray]) -> ConstraintResult:
        self._report()
        return super()._result(orientations)

    def _report(self) -> None:
        """Diagnostics and failures (the centre fits', unobservability) for the samples so far."""
        failures = list(self._center_failures)
        if self._n == 0:
            return
        if self._window_samples:
            failures.append(f"joint centres of {', '.join(j.name for j in self._fit_joints)} not estimated: the "
                            f"run has {self._n / self.rate_:g} s, the centre window {float(self.center_window):g} s "
                            "(declare the centres or shorten center_window)")
        for j in self.joints_:
            fraction = self._unobservable[j.name] / self._n
            measured = self._measured[j.name]
            h_rms = math.sqrt(self._horizontal_sq[j.name] / measured) if measured else 0.0
            self.diagnostics_[f"{j.name}.unobservable_fraction"] = fraction
            self.diagnostics_[f"{j.name}.horizontal_acc_rms"] = h_rms
            filt = self._filters.get(j.name)
            if filt is not None:
                for side, bias in (("parent", filt.bias_a), ("child", filt.bias_b)):
                    self.diagnostics_[f"{j.name}.gyr_bias_{side}"] = " ".join(
                        f"{v:+.2f}" for v in np.degrees(bias)) + " deg/s"
            if fraction > float(self.max_unobservable_fraction) and j.name in self._filters:
                failures.append(
                    f"{j.name}: relative heading unobservable for {100 * fraction:.0f} % of the run (its 1σ above "
                    f"{float(self.max_heading_std_deg):g}°): the joint centre's horizontal acceleration was "
                    f"{h_rms:.3f} m/s² RMS; move the trunk or the shoulder, or use another method")
        self.failures_[:] = failures
