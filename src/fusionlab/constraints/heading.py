r"""Heading correction from a hinge or a 2-DoF joint: the child's heading made to agree
with the parent's.

A 6D filter (gyroscope + accelerometer) finds each sensor's inclination and
integrates its heading, which drifts, differently on every sensor. Across a joint
the difference of the two headings is observable without a magnetometer, because
the joint only lets the segments turn about known axes. This module estimates that
difference, the **heading offset** ``δ`` between the two estimates' world frames,
and removes it from the child: ``q_b ← Rz(δ) ⊗ q_b``. The child then inherits the
parent's heading (and its drift); relative orientations — joint angles, positions in
the parent's frame — become right, positions in the world follow the parent.

Facts and formulas from Laidig, Schauer, Seel, "Exploiting kinematic constraints to
compensate magnetic disturbances when calculating joint angles of approximate hinge
joints from orientation estimates of inertial sensors", ICORR 2017
(doi:10.1109/ICORR.2017.8009421), and Laidig, Lehmann, Bégin, Seel,
"Magnetometer-free realtime inertial motion tracking by exploitation of kinematic
constraints in 2-DoF joints", EMBC 2019 (doi:10.1109/EMBC.2019.8857535); the
implementation ``qmt.headingCorrection`` (MIT) is the reference of the method, not
of this code.

Conventions
-----------
``q_a``, ``q_b`` (w, x, y, z) sensor→world of the parent and the child sensor,
``R_a``, ``R_b`` their matrices, world z up; ``ω_a``, ``ω_b`` gyroscope rad/s in the
sensor frames; the joint's axes ``j_a``, ``j_b`` (hinge: one axis in both frames;
2-DoF: ``j1`` in the parent's, ``j2`` in the child's frame, the constant angle
``α`` between them). ``Rz(δ)`` turns by ``δ`` about the world vertical; the true
child orientation in the parent's world is ``Rz(δ) q_b``.

The constraints, each linear in ``(cos δ, sin δ)``
--------------------------------------------------
For world vectors ``p`` and ``v`` (``v`` from the child), ``p · Rz(δ) v = A cos δ +
B sin δ + C`` with ``A = p_x v_x + p_y v_y``, ``B = p_y v_x − p_x v_y``, ``C = p_z v_z``
(:func:`dot_coefficients`). Every residual below is therefore ``r(δ) = φ · u`` with
``u = (cos δ, sin δ, 1)`` and a row ``φ = (A, B, C)`` computed from one sample
(:func:`hinge_rows`, :func:`euler_row`, :func:`gyro_row`):

* **Hinge** (ICORR 2017). The axis is the same world vector from both sides:
  ``v_a = R_a j_a = Rz(δ) R_b j_b = Rz(δ) v_b``. The residual is the vector
  ``v_a − Rz(δ) v_b``; its x and y components are two rows. Their squared sum is
  ``const − 2 |v_a,xy| |v_b,xy| cos(φ_b + δ − φ_a)`` (``φ`` the axes' headings): the
  paper's heading residual weighted by ``|v_a,xy| |v_b,xy|``, so a vertical axis,
  which carries no heading information, counts for nothing.
* **2-DoF, Euler constraint** (EMBC 2019). The relative rotation is a turn about
  ``j1`` then one about ``j2``, so the angle between the two axes in the world never
  changes: ``(R_a j1) · Rz(δ) (R_b j2) = cos α`` (the middle Euler angle of the
  joint's ``j1–j3–j2`` sequence is constant; 0 for perpendicular axes).
* **2-DoF, gyro constraint** (EMBC 2019). The relative angular velocity lies in the
  span of the two axes: ``(R_a ω_a − Rz(δ) R_b ω_b) · (R_a j1 × Rz(δ) R_b j2) = 0``.
  With ``Rz(δ)`` common to the cross product it expands to
  ``(R_a ω_a × R_a j1) · Rz(δ) R_b j2 − (R_a j1) · Rz(δ) (R_b j2 × R_b ω_b)``. It is
  divided by ``|ω_a| + |ω_b| + ω₀`` (``ω₀`` = 0.1 rad/s), which makes it
  dimensionless like the others and weights the noise-only samples of a still arm
  down.

Windowed estimation
-------------------
The data are used at ``data_rate`` (5 Hz: every ``m``-th sample, the gyroscopes
averaged over the ``m`` samples up to it). Each used sample adds ``Σ w φ φᵀ`` of its
rows (3 × 3, weights ``w``: 1 for the hinge and Euler rows, ``gyro_weight`` for the
gyro row) to a window of the last ``window`` seconds. Every ``1/estimation_rate``
seconds (1 s) the window's cost ``f(δ) = uᵀ M u``, ``M`` the window's sum, is
minimised over the circle (:func:`solve_offset`): ``f`` is a trigonometric polynomial
of degree 2, evaluated on a 5° grid and refined by Newton steps, so the minimum is
the global one (the paper's retry from ``δ + π`` is not needed).

The filter starts from ``initial_offset_deg`` (default 0: the estimators start from
a common heading, which is what the runner's initial orientations — the still
period's accelerometer and magnetometer — give, and what the body model's
starting-pose calibration needs anyway); each window is then searched within ±90°
of the filter's prediction, so that the mirror minimum of an Euler constraint with
two horizontal axes (``δ`` and about ``δ + π`` fit it equally; forward reaching keeps
the elbow's axes horizontal all the time) is never taken. The first accepted window
replaces the prior rather than being filtered from it (from a prior far off — an
axis found late — the α–β filter would overshoot by the drift it learns on the way). With
``initial_offset_deg = None`` the offset is unknown: the first window that is
accepted and unambiguous — better than any offset more than 90° away by
:data:`INIT_MARGIN` per unit weight — sets it; before it the child is not corrected.

**Rating** (:func:`window_rating`) of a window: ``√(f''(δ*) / (2 W))``, ``W`` the
sum of the rows' weights — the RMS sensitivity of the residuals to ``δ``, between 0
(nothing in the window depends on the heading: a vertical hinge axis) and about 1
(a horizontal one all the time). A window rated below ``min_rating``, or whose RMS
residual at the minimum exceeds ``max_residual`` (the constraint does not hold:
fast motion, a wrong axis, poor inclination), is ignored.

**Filter** (:func:`filter_update`). The accepted window estimates feed an α–β
filter of the offset and its drift rate with both poles at ``d = exp(−r T / τ)``
(critically damped: ``α = 1 − d²``, ``β = (1 − d)²``; ``T`` the estimation period,
``τ`` = ``tau``, ``r`` the rating); the drift is clipped to ``max_drift_deg_s``. A
window average is the offset at the window's weighted centre time, not now, so the
innovation compares it with the filter's value extrapolated back to that time.
Between estimates the offset moves with the drift rate, sample by sample.

Defaults. The reference's are 8 s windows, ``τ`` ≈ 5 s and drifts up to 2°/s, for
heading offsets that change slowly. The 6D filters compared here let the heading
across the elbow drift by 0.5–2°/s (simulated MTx errors, a moving trunk), which a
window that long and a filter that slow cannot follow: chosen on simulated training
motions (``benchmarks/joint_constraints.py``; the activities reach and hand to mouth
and the joint exercise, none of the motions the scenario tables report), the
defaults are 2 s windows, ``τ`` = 1.5 s and drifts up to 10°/s, the gyro
constraint weighted 0.3, and windows rejected above an RMS residual of 0.05 (hinge) or
0.1 (2-DoF), which a correct axis stays well below. A wrong constraint is not
rescued by the limit: on the joint exercise (moving trunk, MTx errors, ``zhou-hu-kf``)
a 2-DoF elbow declared a hinge has its windows rejected (2.1° of relative heading
error against 2.0° uncorrected), but a flexion axis declared 20° off passes enough
windows to be followed (19.6° with the limit, 16.2° with every window accepted;
``benchmarks/joint_constraints.py --only failures``). Such a run is not failed but
warned about (``warnings_``, which ``compare`` turns into a flag of the run) when the
median residual of the informative windows exceeds ``poor_fit_residual``: the axes
fit the motion poorly.

**Stillness hold**. While both sensors' rates stay below ``still_threshold_deg_s``
(4°/s) for ``still_time`` (3 s), the joint does not move, so any change of the
estimated relative heading is drift: the relative orientation found when the hold
began is held, ``δ_k = δ_0 + d_a − d_b`` with ``d_s`` the heading change of sensor
``s``'s estimate since then. The filter continues from the held offset.

Axes. A hinge's axes may be estimated from the data
(:mod:`fusionlab.constraints.joint_axis`): the method keeps the decimated samples
of the last ``axis_window`` seconds and, once it has :data:`AXIS_MIN_S` (10 s) of them,
every 2 s until an estimate is identifiable (and its relative sign determined),
estimates the axis from them; it
then uses the axis from then on, the window filled from the kept samples. A joint
whose axis never becomes identifiable is reported in ``failures_``.

Outputs
-------
Per joint, series ``"<joint>.heading_offset"`` (the ``δ`` applied at each sample,
rad), ``"<joint>.rating"`` (the last window's rating) and ``"<joint>.holding"``
(1 while the stillness hold is on); diagnostics ``"<joint>.windows_used"``,
``"<joint>.windows_rated"``, ``"<joint>.median_residual"`` (of the windows rated
``min_rating`` or better; the warning above), and for an estimated axis ``"<joint>.axis_found_s"``
(s after the start), ``"<joint>.axis_excitation"``, ``"<joint>.axis_contrast"``;
series ``"<joint>.residual"``, the last window's RMS residual at its minimum.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from .. import quaternion as quat
from ..errors import InputDataError, ParameterError
from ..validation import check_bool, check_number, check_positive
from .base import Constraint, ConstraintResult, ImuSample, SensorJoint, carried
from .joint_axis import AXIS_METHODS, AxisEstimate, estimate_hinge_axis

FloatArray = NDArray[np.float64]

#: Rate added to the gyro constraint's normalisation, rad/s.
OMEGA_0 = 0.1
#: Grid of the global search over the circle, and the Newton refinements.
_GRID = np.radians(np.arange(0.0, 360.0, 5.0))
_NEWTON_STEPS = 6
#: The first window must fit its offset better than any offset more than 90° away by
#: this much per unit weight (mean squared residual), else it cannot start the filter.
INIT_MARGIN = 0.02
#: Seconds of kept samples before the first axis-estimation attempt (a few seconds of
#: motion can look identifiable and be far off).
AXIS_MIN_S = 10.0
#: Seconds between axis-estimation attempts while the axis is not known.
AXIS_RETRY_S = 2.0
#: Fewer informative windows than this say nothing about how well the axes fit
#: (``poor_fit_residual``).
POOR_FIT_MIN_WINDOWS = 5
_EZ = np.array([0.0, 0.0, 1.0])


# -- the constraints, as rows of r(δ) = A cos δ + B sin δ + C --------------------------


def dot_coefficients(p: FloatArray, v: FloatArray) -> FloatArray:
    """(3,) ``(A, B, C)`` of ``p · Rz(δ) v = A cos δ + B sin δ + C`` for world (3,) vectors."""
    return np.array([p[0] * v[0] + p[1] * v[1], p[1] * v[0] - p[0] * v[1], p[2] * v[2]])


def hinge_rows(v_a: FloatArray, v_b: FloatArray) -> FloatArray:
    """(2, 3) rows of the x and y components of ``v_a − Rz(δ) v_b`` (world axis vectors)."""
    return np.array([[-v_b[0], v_b[1], v_a[0]], [-v_b[1], -v_b[0], v_a[1]]])


def euler_row(j1: FloatArray, j2: FloatArray, cos_angle: float) -> FloatArray:
    """(3,) row of ``j1 · Rz(δ) j2 − cos α`` (world vectors, ``j2`` from the child)."""
    row = dot_coefficients(j1, j2)
    row[2] -= cos_angle
    return row


def gyro_row(w_a: FloatArray, w_b: FloatArray, j1: FloatArray, j2: FloatArray) -> FloatArray:
    """(3,) row of ``(w_a − Rz(δ) w_b) · (j1 × Rz(δ) j2) / (|w_a| + |w_b| + ω₀)`` (world
    vectors; ``w_b`` and ``j2`` from the child)."""
    row = dot_coefficients(np.cross(w_a, j1), j2) - dot_coefficients(j1, np.cross(j2, w_b))
    return row / (np.linalg.norm(w_a) + np.linalg.norm(w_b) + OMEGA_0)


# -- the window --------------------------------------------------------------------------


def _trig(m: FloatArray) -> tuple[float, float, float, float, float]:
    """``f(δ) = uᵀ M u = a0 + a1 cos 2δ + b1 sin 2δ + a2 cos δ + b2 sin δ``."""
    return ((m[0, 0] + m[1, 1]) / 2.0 + m[2, 2], (m[0, 0] - m[1, 1]) / 2.0, m[0, 1], 2.0 * m[0, 2],
            2.0 * m[1, 2])


def _f(c: tuple[float, ...], d: FloatArray | float) -> FloatArray:
    a0, a1, b1, a2, b2 = c
    return a0 + a1 * np.cos(2 * d) + b1 * np.sin(2 * d) + a2 * np.cos(d) + b2 * np.sin(d)


def _df(c: tuple[float, ...], d: float) -> tuple[float, float]:
    _, a1, b1, a2, b2 = c
    c1, s1, c2, s2 = math.cos(d), math.sin(d), math.cos(2 * d), math.sin(2 * d)
    return (-2 * a1 * s2 + 2 * b1 * c2 - a2 * s1 + b2 * c1,
            -4 * a1 * c2 - 4 * b1 * s2 - a2 * c1 - b2 * s1)


def solve_offset(m: FloatArray, around: float | None = None) -> tuple[float, float, float]:
    """Minimise ``f(δ) = uᵀ M u`` (``u = (cos δ, sin δ, 1)``) over the circle.

    Parameters
    ----------
    m:
        (3, 3) symmetric window sum ``Σ w φ φᵀ``.
    around:
        ``None``: the global minimum; else the minimum within ±90° of ``around`` (rad).

    Returns
    -------
    (δ* in (−π, π], f(δ*), f''(δ*)).
    """
    c = _trig(m)
    grid = _GRID if around is None else around + np.radians(np.arange(-90.0, 90.1, 5.0))
    values = _f(c, grid)
    d = float(grid[int(np.argmin(values))])
    best = float(np.min(values))
    lo, hi = (-np.inf, np.inf) if around is None else (around - math.pi / 2, around + math.pi / 2)
    for _ in range(_NEWTON_STEPS):
        g, h = _df(c, d)
        if h <= 0:
            break
        nd = min(max(d - g / h, lo), hi)
        nv = float(_f(c, nd))
        if nv > best:
            break
        d, best = nd, nv
    return float(math.remainder(d, 2 * math.pi)), best, _df(c, d)[1]


def margin(m: FloatArray, delta: float) -> float:
    """How much better ``δ`` fits than the best offset more than 90° away from it:
    ``min f(δ + [90°, 270°]) − f(δ)``."""
    c = _trig(m)
    far = delta + np.radians(np.arange(90.0, 270.1, 5.0))
    return float(np.min(_f(c, far)) - _f(c, delta))


def window_rating(curvature: float, weight: float) -> float:
    """``√(f''(δ*) / (2 W))``: the RMS sensitivity of the window's residuals to δ."""
    if weight <= 0 or curvature <= 0:
        return 0.0
    return float(math.sqrt(curvature / (2.0 * weight)))


def filter_update(delta: float, drift: float, estimate: float, lag: float, rating: float, period: float,
                  tau: float, max_drift: float) -> tuple[float, float]:
    """One α–β update of the offset filter (module docstring).

    ``delta`` (rad) and ``drift`` (rad/s) are the filter's state now; ``estimate`` is
    the window's offset at ``lag`` seconds ago, rated ``rating``; ``period`` the
    estimation period, s. Returns the new (delta, drift).
    """
    d = math.exp(-rating * period / tau)  # both poles of the filter at d: critically damped
    alpha, beta = 1.0 - d * d, (1.0 - d) ** 2
    innovation = math.remainder(estimate - (delta - drift * lag), 2 * math.pi)
    delta = delta + alpha * innovation
    drift = min(max(drift + beta * innovation / period, -max_drift), max_drift)
    return delta, drift


def heading_change(q: FloatArray, q0: FloatArray) -> float:
    """Signed turn about the world vertical from ``q0`` to ``q`` (rad): the twist of
    ``q ⊗ conj(q0)`` about z."""
    e = quat.multiply(q, quat.conjugate(q0))
    return float(math.remainder(2.0 * math.atan2(e[3], e[0]), 2 * math.pi))


# -- per-joint state --------------------------------------------------------------------


@dataclass
class _JointState:
    """What the method keeps per joint between samples."""

    axes: tuple[FloatArray, FloatArray] | None
    rows: deque = field(default_factory=deque)  # (time, weight, M (3, 3)) per used sample
    kept: deque = field(default_factory=deque)  # (time, gyr_a, gyr_b, acc_a, acc_b, q_a, q_b) for the axis
    gyr_sum: list[FloatArray] = field(default_factory=lambda: [np.zeros(3), np.zeros(3)])
    acc_sum: list[FloatArray] = field(default_factory=lambda: [np.zeros(3), np.zeros(3)])
    in_block: int = 0
    started: bool = False  # a window has set the offset
    delta: float = 0.0
    drift: float = 0.0
    rating: float = 0.0
    residual: float = 0.0
    residuals: list[float] = field(default_factory=list)  # of the windows rated min_rating or better
    still_samples: int = 0
    hold: tuple[float, FloatArray, FloatArray] | None = None  # (δ, q_a, q_b) when the hold began
    next_axis_try: float = 0.0


class HeadingCorrection(Constraint):
    """Windowed heading correction across a joint, the part :class:`HingeHeading` and
    :class:`TwoDofHeading` share (see the module docstring); they differ in the rows
    of their constraint (:meth:`_rows`)."""

    window: float
    estimation_rate: float
    data_rate: float
    tau: float
    max_drift_deg_s: float
    min_rating: float
    max_residual: float
    poor_fit_residual: float
    still_threshold_deg_s: float
    still_time: float
    initial_offset_deg: float | None

    def _set_common(self, window: float, estimation_rate: float, data_rate: float, tau: float,
                    max_drift_deg_s: float, min_rating: float, max_residual: float,
                    poor_fit_residual: float, still_threshold_deg_s: float, still_time: float,
                    initial_offset_deg: float | None) -> None:
        """Keep the parameters every heading method shares (the subclasses' signatures
        list them, so that ``describe`` and the scenario checks see each one)."""
        self.window = window
        self.estimation_rate = estimation_rate
        self.data_rate = data_rate
        self.tau = tau
        self.max_drift_deg_s = max_drift_deg_s
        self.min_rating = min_rating
        self.max_residual = max_residual
        self.poor_fit_residual = poor_fit_residual
        self.still_threshold_deg_s = still_threshold_deg_s
        self.still_time = still_time
        self.initial_offset_deg = initial_offset_deg

    def _check_common(self) -> None:
        check_positive("window", self.window)
        check_positive("estimation_rate", self.estimation_rate)
        check_positive("data_rate", self.data_rate)
        check_positive("tau", self.tau)
        check_positive("max_drift_deg_s", self.max_drift_deg_s, allow_zero=True)
        check_number("min_rating", self.min_rating, low=0.0, high=1.0)
        check_positive("max_residual", self.max_residual)
        check_positive("poor_fit_residual", self.poor_fit_residual)
        check_positive("still_threshold_deg_s", self.still_threshold_deg_s, allow_zero=True)
        check_positive("still_time", self.still_time)
        if self.initial_offset_deg is not None:
            check_number("initial_offset_deg", self.initial_offset_deg, low=-180.0, high=180.0)

    @abstractmethod
    def _rows(self, joint: SensorJoint, axes: tuple[FloatArray, FloatArray], q_a: FloatArray,
              q_b: FloatArray, w_a: FloatArray, w_b: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(k, 3) rows and (k,) weights of one used sample: unit orientations ``q_a``,
        ``q_b``, world-frame rates ``w_a``, ``w_b`` (rad/s), the joint's axes in the
        sensors' frames."""

    def _estimates_axes(self, joint: SensorJoint) -> bool:
        """Whether the joint's axes are estimated from the data rather than taken as given."""
        return False

    def _identify_axes(self, joint: SensorJoint, kept: deque) -> AxisEstimate | None:
        """An axis estimate from the kept samples, or ``None`` if the method cannot estimate."""
        return None

    # -- the Constraint interface ---------------------------------------------------------

    def _reset(self, rate: float, joints: tuple[SensorJoint, ...]) -> None:
        self._step = max(1, round(rate / self.data_rate))
        self._dt = 1.0 / rate
        self._period = 1.0 / self.estimation_rate
        self._next_estimate = self._period
        self._k = 0
        self._still_needed = max(1, round(self.still_time * rate))
        self._still_rate = math.radians(self.still_threshold_deg_s)
        self._state: dict[str, _JointState] = {}
        self._axis_failures: dict[str, str] = {}
        for j in joints:
            if self._estimates_axes(j):
                self._state[j.name] = _JointState(axes=None)
                self._axis_failures[j.name] = f"{j.name}: the joint axis was not identified: too few samples"
            else:
                if j.axes is None:
                    raise InputDataError(f"{type(self).__name__}: joint {j.describe()} has no axes; declare them "
                                         "in the body model's joints table")
                self._state[j.name] = _JointState(axes=(np.asarray(j.axes[0], dtype=float),
                                                        np.asarray(j.axes[1], dtype=float)))
            if self.initial_offset_deg is not None:
                st = self._state[j.name]
                st.delta, st.started = math.radians(self.initial_offset_deg), True
            self.diagnostics_[f"{j.name}.windows_rated"] = 0
            self.diagnostics_[f"{j.name}.windows_used"] = 0
        self.failures_[:] = list(self._axis_failures.values())

    def _update(self, samples: Mapping[str, ImuSample], orientations: Mapping[str, FloatArray]
                ) -> tuple[dict[str, FloatArray], dict[str, float]]:
        t = self._k * self._dt
        self._k += 1
        used = self._k % self._step == 0
        estimate_now = t + 1e-9 >= self._next_estimate
        if estimate_now:
            self._next_estimate += self._period
        q = dict(orientations)
        values: dict[str, float] = {}
        for j in self.joints_:  # proximal first: a child's corrected parent is already in q
            st = self._state[j.name]
            a, b = samples[j.parent], samples[j.child]
            # the child turned with its parent's correction, so that δ is this joint's own
            q_a, q_b = q[j.parent], carried(q[j.parent], orientations[j.parent], orientations[j.child])
            if self._block(j, st, a, b, q_a, q_b, t, used) and st.axes is None and t >= st.next_axis_try:
                self._try_axes(j, st, t)
            self._stillness(st, a, b, q_a, q_b)
            if st.axes is not None and st.hold is None and estimate_now:
                self._estimate(j, st, t)
            if st.hold is not None:
                delta0, qa0, qb0 = st.hold
                st.delta = delta0 + heading_change(q_a, qa0) - heading_change(q_b, qb0)
            elif st.started:
                st.delta += st.drift * self._dt
            q[j.child] = quat.multiply(quat.from_rotvec(st.delta * _EZ), q_b)
            values[f"{j.name}.heading_offset"] = st.delta
            values[f"{j.name}.rating"] = st.rating
            values[f"{j.name}.residual"] = st.residual
            values[f"{j.name}.holding"] = float(st.hold is not None)
        return q, values

    # -- steps ----------------------------------------------------------------------------

    def _block(self, joint: SensorJoint, st: _JointState, a: ImuSample, b: ImuSample, q_a: FloatArray,
               q_b: FloatArray, t: float, used: bool) -> bool:
        """Average the samples over the data-rate block; at its end (returns True) add
        the block's rows to the window, or keep it for the axis estimation."""
        st.gyr_sum[0] = st.gyr_sum[0] + a.gyr
        st.gyr_sum[1] = st.gyr_sum[1] + b.gyr
        st.acc_sum[0] = st.acc_sum[0] + a.acc
        st.acc_sum[1] = st.acc_sum[1] + b.acc
        st.in_block += 1
        if not used:
            return False
        g_a, g_b = st.gyr_sum[0] / st.in_block, st.gyr_sum[1] / st.in_block
        f_a, f_b = st.acc_sum[0] / st.in_block, st.acc_sum[1] / st.in_block
        st.gyr_sum, st.acc_sum, st.in_block = [np.zeros(3), np.zeros(3)], [np.zeros(3), np.zeros(3)], 0
        if st.axes is None:
            st.kept.append((t, g_a, g_b, f_a, f_b, q_a, q_b))
            while st.kept and st.kept[0][0] < t - self.axis_window + 1e-9:  # type: ignore[attr-defined]
                st.kept.popleft()
        else:
            self._add_rows(joint, st, t, g_a, g_b, q_a, q_b)
        return True

    def _add_rows(self, joint: SensorJoint, st: _JointState, t: float, g_a: FloatArray, g_b: FloatArray,
                  q_a: FloatArray, q_b: FloatArray) -> None:
        assert st.axes is not None
        rows, weights = self._rows(joint, st.axes, q_a, q_b, quat.rotate(q_a, g_a), quat.rotate(q_b, g_b))
        st.rows.append((t, float(np.sum(weights)), (rows * weights[:, None]).T @ rows))
        while st.rows and st.rows[0][0] < t - self.window + 1e-9:
            st.rows.popleft()

    def _try_axes(self, joint: SensorJoint, st: _JointState, t: float) -> None:
        st.next_axis_try = t + AXIS_RETRY_S
        if st.kept[-1][0] - st.kept[0][0] < AXIS_MIN_S - 1e-9:
            return
        est = self._identify_axes(joint, st.kept)
        if est is None:
            return
        if not est.ok or not est.sign_determined:
            why = est.reason or ("the relative sign of the two axes is undetermined: the axis stayed "
                                 "horizontal; tilt the joint's axis too")
            self._axis_failures[joint.name] = f"{joint.name}: the joint axis was not identified: {why}"
            self.failures_[:] = list(self._axis_failures.values())
            return
        st.axes = (est.axes[0].copy(), est.axes[1].copy())
        self.joint_axes_[joint.name] = st.axes
        del self._axis_failures[joint.name]
        self.failures_[:] = list(self._axis_failures.values())
        self.diagnostics_[f"{joint.name}.axis_found_s"] = t
        self.diagnostics_[f"{joint.name}.axis_excitation"] = est.excitation
        self.diagnostics_[f"{joint.name}.axis_contrast"] = est.contrast
        for (ti, g_a, g_b, _, _, q_a, q_b) in st.kept:
            if ti >= t - self.window + 1e-9:
                self._add_rows(joint, st, ti, g_a, g_b, q_a, q_b)
        st.kept.clear()

    def _stillness(self, st: _JointState, a: ImuSample, b: ImuSample, q_a: FloatArray, q_b: FloatArray) -> None:
        still = (float(np.linalg.norm(a.gyr)) < self._still_rate
                 and float(np.linalg.norm(b.gyr)) < self._still_rate)
        st.still_samples = st.still_samples + 1 if still else 0
        if st.still_samples >= self._still_needed:
            if st.hold is None:
                st.hold = (st.delta, q_a.copy(), q_b.copy())
        else:
            st.hold = None

    def _estimate(self, joint: SensorJoint, st: _JointState, t: float) -> None:
        """One window estimate and, if it is good enough, one filter update."""
        if not st.rows:
            return
        m = sum(r[2] for r in st.rows)
        weight = sum(r[1] for r in st.rows)
        delta, cost, curvature = solve_offset(m, st.delta if st.started else None)
        st.rating = window_rating(curvature, weight)
        name = joint.name
        self.diagnostics_[f"{name}.windows_rated"] = int(self.diagnostics_[f"{name}.windows_rated"]) + 1
        residual = st.residual = math.sqrt(max(cost, 0.0) / weight) if weight > 0 else math.inf
        if st.rating >= self.min_rating:
            st.residuals.append(residual)
        if st.rating < self.min_rating or residual > self.max_residual:
            return
        info = np.array([r[2][0, 0] + r[2][1, 1] for r in st.rows])
        times = np.array([r[0] for r in st.rows])
        centre = float(info @ times / info.sum()) if info.sum() > 0 else float(times.mean())
        if not st.started:
            if margin(m, delta) < INIT_MARGIN * weight:
                return  # the mirror minimum fits (nearly) as well: not a window to start from
            st.delta, st.drift, st.started = delta, 0.0, True
        elif not self.diagnostics_[f"{name}.windows_used"]:
            # The first estimate replaces the prior (which only chose the side of the mirror
            # minimum): filtered from a prior far off (an axis found late, a start that was not
            # common), the α–β filter would overshoot it by the drift it learns on the way.
            st.delta, st.drift = delta, 0.0
        else:
            st.delta, st.drift = filter_update(st.delta, st.drift, delta, t - centre, st.rating, self._period,
                                               self.tau, math.radians(self.max_drift_deg_s))
        self.diagnostics_[f"{name}.windows_used"] = int(self.diagnostics_[f"{name}.windows_used"]) + 1

    def _result(self, orientations: Mapping[str, FloatArray]) -> ConstraintResult:
        self._report_fit()
        return super()._result(orientations)

    def _report_fit(self) -> None:
        """``<joint>.median_residual`` and a warning for a joint whose axes fit the motion
        poorly (above ``poor_fit_residual``), for the windows so far."""
        warnings = []
        for j in self.joints_:
            residuals = self._state[j.name].residuals
            if not residuals:
                continue
            median = float(np.median(residuals))
            self.diagnostics_[f"{j.name}.median_residual"] = median
            if len(residuals) >= POOR_FIT_MIN_WINDOWS and median > self.poor_fit_residual:
                warnings.append(
                    f"{j.name}: the joint's axes fit the motion poorly: median window residual {median:.3f}, "
                    f"above poor_fit_residual {self.poor_fit_residual:g}; check the joint's axes and type")
        self.warnings_[:] = warnings


_COMMON_PARAMS = """
    window:
        Length of the estimation window, s (default 2).
    estimation_rate:
        Window estimates per second, Hz (default 1).
    data_rate:
        Rate at which samples enter the window, Hz (default 5; the gyroscopes are
        averaged over each block).
    tau:
        Time constant of the offset filter at rating 1, s (default 1.5).
    max_drift_deg_s:
        Largest drift rate of the offset the filter follows, deg/s (default 10).
    min_rating:
        Windows rated below it are ignored, in [0, 1] (default 0.4).
    max_residual:
        Windows whose RMS residual at the optimum exceeds it are ignored
        (dimensionless; default 0.05 for a hinge, 0.1 for a 2-DoF joint).
    poor_fit_residual:
        When the median RMS residual of the informative windows (rated
        ``min_rating`` or better; 5 or more) exceeds it, the run is warned about:
        the joint's axes fit the motion poorly (default 0.02 for a hinge, 0.04 for
        a 2-DoF joint). Chosen on the training motions (reach, hand to mouth, joint
        exercise; MTx errors, trunk 10°/6 s, ``zhou-hu-kf``, 3 seeds): the median is
        0.002-0.005 (hinge) and 0.007-0.028 (2-DoF) with the true axes, 0.036-0.040
        and 0.058-0.077 with the flexion axis declared 10° off, 0.081-0.086 and
        0.112-0.138 20° off.
    still_threshold_deg_s:
        Both sensors' rates below it count as still, deg/s (default 4).
    still_time:
        Stillness that long starts the hold of the relative orientation, s (default 3).
    initial_offset_deg:
        The heading offset at the start, degrees (default 0: the estimators start
        from a common heading, as the runner's initial orientations and the body
        model's starting-pose calibration assume); the filter tracks from it, each
        window searched within ±90° of its prediction. ``None``: unknown; the first
        unambiguous window sets it."""


class HingeHeading(HeadingCorrection):
    """Heading correction across a hinge (1-DoF) joint: the child's heading from the
    joint axis constraint, windowed and rated, held while still (Laidig, Schauer, Seel,
    ICORR 2017; :mod:`fusionlab.constraints.heading`).

    Parameters
    ----------{common}
    estimate_axes:
        Estimate the axis from the data even where the body model gives it (to
        compare with the measured one); a joint declared without axes is always
        estimated. Default false.
    axis_method:
        ``"gyro"`` (Seel et al. 2014, default) or ``"acc"`` (Olsson et al. 2020):
        :func:`fusionlab.constraints.joint_axis.estimate_hinge_axis`.
    axis_window:
        Seconds of samples the axis is estimated from (the last ones), s (default 60).
    """

    joint_types: ClassVar[tuple[str, ...]] = ("hinge",)

    def __init__(self, window: float = 2.0, estimation_rate: float = 1.0, data_rate: float = 5.0,
                 tau: float = 1.5, max_drift_deg_s: float = 10.0, min_rating: float = 0.4,
                 max_residual: float = 0.05, poor_fit_residual: float = 0.02, still_threshold_deg_s: float = 4.0,
                 still_time: float = 3.0, initial_offset_deg: float | None = 0.0, estimate_axes: bool = False,
                 axis_method: Literal["gyro", "acc"] = "gyro", axis_window: float = 60.0):
        self._set_common(window, estimation_rate, data_rate, tau, max_drift_deg_s, min_rating,
                         max_residual, poor_fit_residual, still_threshold_deg_s, still_time, initial_offset_deg)
        self.estimate_axes = estimate_axes
        self.axis_method = axis_method
        self.axis_window = axis_window
        self._check_common()
        check_bool("estimate_axes", estimate_axes)
        if axis_method not in AXIS_METHODS:
            raise ParameterError(f"axis_method must be one of {', '.join(map(repr, AXIS_METHODS))}, "
                                 f"got {axis_method!r}")
        check_positive("axis_window", axis_window)

    def _estimates_axes(self, joint: SensorJoint) -> bool:
        return bool(self.estimate_axes) or joint.axes is None

    def _identify_axes(self, joint: SensorJoint, kept: deque) -> AxisEstimate:
        arr = [np.array([k[i] for k in kept]) for i in (1, 2, 3, 4)]
        return estimate_hinge_axis(*arr, method=self.axis_method)  # type: ignore[arg-type]

    def _rows(self, joint: SensorJoint, axes: tuple[FloatArray, FloatArray], q_a: FloatArray,
              q_b: FloatArray, w_a: FloatArray, w_b: FloatArray) -> tuple[FloatArray, FloatArray]:
        return hinge_rows(quat.rotate(q_a, axes[0]), quat.rotate(q_b, axes[1])), np.ones(2)


HingeHeading.__doc__ = (HingeHeading.__doc__ or "").format(common=_COMMON_PARAMS)


class TwoDofHeading(HeadingCorrection):
    """Heading correction across a 2-DoF joint (the elbow: flexion, then pronation):
    the child's heading from the Euler and the gyro constraints, windowed and rated,
    held while still (Laidig, Lehmann, Bégin, Seel, EMBC 2019;
    :mod:`fusionlab.constraints.heading`).

    Parameters
    ----------{common}
    constraints:
        ``"both"`` (default), ``"euler"`` (the constant angle between the axes) or
        ``"gyro"`` (the relative angular velocity in the axes' span).
    gyro_weight:
        Weight of the gyro constraint's rows against the Euler constraint's (default 0.3).
    """

    joint_types: ClassVar[tuple[str, ...]] = ("2dof",)

    def __init__(self, window: float = 2.0, estimation_rate: float = 1.0, data_rate: float = 5.0,
                 tau: float = 1.5, max_drift_deg_s: float = 10.0, min_rating: float = 0.4,
                 max_residual: float = 0.1, poor_fit_residual: float = 0.04, still_threshold_deg_s: float = 4.0,
                 still_time: float = 3.0, initial_offset_deg: float | None = 0.0,
                 constraints: Literal["both", "euler", "gyro"] = "both", gyro_weight: float = 0.3):
        self._set_common(window, estimation_rate, data_rate, tau, max_drift_deg_s, min_rating,
                         max_residual, poor_fit_residual, still_threshold_deg_s, still_time, initial_offset_deg)
        self.constraints = constraints
        self.gyro_weight = gyro_weight
        self._check_common()
        if constraints not in ("both", "euler", "gyro"):
            raise ParameterError(f"constraints must be 'both', 'euler' or 'gyro', got {constraints!r}")
        check_positive("gyro_weight", gyro_weight)

    def _rows(self, joint: SensorJoint, axes: tuple[FloatArray, FloatArray], q_a: FloatArray,
              q_b: FloatArray, w_a: FloatArray, w_b: FloatArray) -> tuple[FloatArray, FloatArray]:
        j1, j2 = quat.rotate(q_a, axes[0]), quat.rotate(q_b, axes[1])
        rows, weights = [], []
        if self.constraints in ("both", "euler"):
            rows.append(euler_row(j1, j2, math.cos(math.radians(joint.joint.angle_deg))))
            weights.append(1.0)
        if self.constraints in ("both", "gyro"):
            rows.append(gyro_row(w_a, w_b, j1, j2))
            weights.append(self.gyro_weight)
        return np.array(rows), np.array(weights)


TwoDofHeading.__doc__ = (TwoDofHeading.__doc__ or "").format(common=_COMMON_PARAMS)
