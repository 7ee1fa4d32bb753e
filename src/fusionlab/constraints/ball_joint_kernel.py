r"""Compiled sample loop of one :class:`~fusionlab.constraints.ball_joint.JointFilter`.

:func:`run` feeds a whole recording through the filter of one joint — the
propagation, the still update and the late joint-centre measurement of
:mod:`fusionlab.constraints.ball_joint` (steps 2-4), and the prediction to the last
sample fed (step 5's ``q̂_r``) — on the same formulas as the step functions there,
which stay the reference (``tests/test_constraint_kernels.py`` checks the two
agree to 1e-9). What the filter hands on (the child's corrected orientation, the
held heading) does not feed back into its state, so it is computed afterwards from
the per-sample outputs here, by the one function both paths use
(:func:`~fusionlab.constraints.ball_joint.correct_child`).

Matrices are small and fixed (9 × 9 at most): the products are written as loops,
which allocate nothing per sample; the two linear solves (3 × 3 and 6 × 6, both
symmetric positive definite) use a Cholesky factorisation. Importing this module
imports numba; the functions compile on their first call and are cached.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..estimators.kernels import as_input
from ..estimators.kernels._quat import from_rotvec, multiply, normalize

FloatArray = NDArray[np.float64]

_OPTS = {"cache": True, "nogil": True, "error_model": "numpy"}


@njit(**_OPTS)
def _matrix(w: float, x: float, y: float, z: float, out: FloatArray) -> None:
    """``out`` (3, 3) ← the rotation matrix of ``q`` normalised (as ``quaternion.to_matrix``)."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    out[0, 0] = 1 - 2 * (y * y + z * z)
    out[0, 1] = 2 * (x * y - w * z)
    out[0, 2] = 2 * (x * z + w * y)
    out[1, 0] = 2 * (x * y + w * z)
    out[1, 1] = 1 - 2 * (x * x + z * z)
    out[1, 2] = 2 * (y * z - w * x)
    out[2, 0] = 2 * (x * z - w * y)
    out[2, 1] = 2 * (y * z + w * x)
    out[2, 2] = 1 - 2 * (x * x + y * y)


@njit(**_OPTS)
def _solve_spd(s: FloatArray, b: FloatArray, out: FloatArray) -> None:
    """``out`` (m, r) ← ``s⁻¹ b`` for a symmetric positive definite ``s`` (m, m), by Cholesky."""
    m = s.shape[0]
    el = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = s[i, j]
            for k in range(j):
                acc -= el[i, k] * el[j, k]
            el[i, j] = math.sqrt(acc) if i == j else acc / el[j, j]
    for c in range(b.shape[1]):
        for i in range(m):             # L y = b
            acc = b[i, c]
            for k in range(i):
                acc -= el[i, k] * out[k, c]
            out[i, c] = acc / el[i, i]
        for i in range(m - 1, -1, -1):  # Lᵀ x = y
            acc = out[i, c]
            for k in range(i + 1, m):
                acc -= el[k, i] * out[k, c]
            out[i, c] = acc / el[i, i]


@njit(**_OPTS)
def _correct_state(q: FloatArray, bias: FloatArray, p: FloatArray, ph: FloatArray, s: FloatArray,
                   e: FloatArray) -> None:
    """Step 4 for a measurement whose ``P Hᵀ`` is ``ph`` (9, m), innovation covariance
    ``s`` (m, m) and residual ``e`` (m,): ``K = ph s⁻¹``, ``x = K e``, the state and
    ``P ← P − K phᵀ`` (symmetrised) in place; ``q`` (4,) ``q̂_r``, ``bias`` (6,) ``[b̂_a, b̂_b]``."""
    m = s.shape[0]
    kt = np.empty((m, 9))                  # Kᵀ = s⁻¹ phᵀ (s symmetric)
    _solve_spd(s, ph.T.copy(), kt)
    x = np.zeros(9)
    for r in range(9):
        for c in range(m):
            x[r] += kt[c, r] * e[c]
    dw, dx, dy, dz = from_rotvec(x[0], x[1], x[2])
    w, xx, y, z = multiply(dw, dx, dy, dz, q[0], q[1], q[2], q[3])
    q[0], q[1], q[2], q[3] = normalize(w, xx, y, z)
    for i in range(6):
        bias[i] += x[3 + i]
    for r in range(9):
        for c in range(9):
            acc = 0.0
            for i in range(m):
                acc += kt[i, r] * ph[c, i]
            p[r, c] -= acc
    for r in range(9):
        for c in range(r + 1, 9):
            v = 0.5 * (p[r, c] + p[c, r])
            p[r, c] = v
            p[c, r] = v


@njit(**_OPTS)
def _propagate(q: FloatArray, p: FloatArray, ga: FloatArray, gb: FloatArray, bias: FloatArray, dt: float,
               q_diag: FloatArray, rot: FloatArray, f: FloatArray, fp: FloatArray) -> None:
    """Step 2 in place (``ball_joint.propagate``); ``rot``, ``f``, ``fp`` are scratch."""
    aw, ax, ay, az = from_rotvec((ga[0] - bias[0]) * dt, (ga[1] - bias[1]) * dt, (ga[2] - bias[2]) * dt)
    bw, bx, by, bz = from_rotvec((gb[0] - bias[3]) * dt, (gb[1] - bias[4]) * dt, (gb[2] - bias[5]) * dt)
    w, x, y, z = multiply(aw, -ax, -ay, -az, q[0], q[1], q[2], q[3])
    w, x, y, z = multiply(w, x, y, z, bw, bx, by, bz)
    q[0], q[1], q[2], q[3] = normalize(w, x, y, z)
    f[:, :] = 0.0
    for i in range(9):
        f[i, i] = 1.0
    _matrix(aw, ax, ay, az, rot)
    for r in range(3):
        for c in range(3):
            f[r, c] = rot[c, r]
    _matrix(q[0], q[1], q[2], q[3], rot)
    for r in range(3):
        f[r, 3 + r] = dt
        for c in range(3):
            f[r, 6 + c] = -dt * rot[r, c]
    for r in range(9):               # fp = F P
        for c in range(9):
            acc = 0.0
            for i in range(9):
                acc += f[r, i] * p[i, c]
            fp[r, c] = acc
    for r in range(9):               # P = F P Fᵀ + Q
        for c in range(9):
            acc = 0.0
            for i in range(9):
                acc += fp[r, i] * f[c, i]
            p[r, c] = acc
        p[r, r] += q_diag[r]


@njit(**_OPTS)
def _center_force(acc: FloatArray, omega: FloatArray, omega_dot: FloatArray, c: FloatArray, out: FloatArray) -> None:
    """``out`` ← ``a + ω × (ω × c) + ω̇ × c`` (``ball_joint.center_force``)."""
    wx, wy, wz = omega[0], omega[1], omega[2]
    ax, ay, az = omega_dot[0], omega_dot[1], omega_dot[2]
    cx, cy, cz = c[0], c[1], c[2]
    ux, uy, uz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
    out[0] = acc[0] + wy * uz - wz * uy + ay * cz - az * cy
    out[1] = acc[1] + wz * ux - wx * uz + az * cx - ax * cz
    out[2] = acc[2] + wx * uy - wy * ux + ax * cy - ay * cx


@njit(**_OPTS)
def _measure(q: FloatArray, bias: FloatArray, p: FloatArray, f_a: FloatArray, f_b: FloatArray, up: FloatArray,
             acc_var: float, rot: FloatArray) -> None:
    """Steps 3-4 in place (``ball_joint.measurement_update``)."""
    _matrix(q[0], q[1], q[2], q[3], rot)
    v = np.empty(3)
    for r in range(3):
        v[r] = rot[r, 0] * f_b[0] + rot[r, 1] * f_b[1] + rot[r, 2] * f_b[2]
    e = np.empty(3)
    for r in range(3):
        e[r] = f_a[r] - v[r]
    vu = v[0] * up[0] + v[1] * up[1] + v[2] * up[2]
    horizontal_sq = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) - vu * vu
    rho = math.sqrt(1.0 - acc_var / horizontal_sq) if horizontal_sq > acc_var else 0.0
    sk = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    h = np.empty((3, 3))             # −[v×] (I − (1 − ρ) u uᵀ)
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for i in range(3):
                m = (1.0 if i == c else 0.0) - (1.0 - rho) * up[i] * up[c]
                acc += sk[r, i] * m
            h[r, c] = -acc
    ph = np.empty((9, 3))            # P Hᵀ: only P's first three columns enter
    for r in range(9):
        for c in range(3):
            acc = 0.0
            for i in range(3):
                acc += p[r, i] * h[c, i]
            ph[r, c] = acc
    s = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for i in range(3):
                acc += h[r, i] * ph[i, c]
            s[r, c] = acc + (acc_var if r == c else 0.0)
    _correct_state(q, bias, p, ph, s, e)


@njit(**_OPTS)
def _still(q: FloatArray, bias: FloatArray, p: FloatArray, ga: FloatArray, gb: FloatArray, gyr_var: float) -> None:
    """Step 3b in place (``ball_joint.bias_update``)."""
    e = np.empty(6)
    for i in range(3):
        e[i] = ga[i] - bias[i]
        e[3 + i] = gb[i] - bias[3 + i]
    ph = p[:, 3:].copy()
    s = ph[3:].copy()
    for i in range(6):
        s[i, i] += gyr_var
    _correct_state(q, bias, p, ph, s, e)


@njit(**_OPTS)
def _run(gyr_a: FloatArray, acc_a: FloatArray, gyr_b: FloatArray, acc_b: FloatArray, up_a: FloatArray,
         center_a: FloatArray, center_b: FloatArray, half: int, rate: float, q_diag: FloatArray, acc_var: float,
         still_rate: float, still_samples: int, gyr_var: float, acc_w: FloatArray, gyr_w: FloatArray,
         slope_w: FloatArray, q: FloatArray, p: FloatArray, bias: FloatArray,
         q_now: FloatArray, p_eta: FloatArray, f_parent: FloatArray) -> int:
    n = gyr_a.shape[0]
    d = half
    dt = 1.0 / rate
    rot = np.empty((3, 3))
    f = np.empty((9, 9))
    fp = np.empty((9, 9))
    fa = np.empty(3)
    fb = np.empty(3)
    sa = np.empty(9)                 # fitted a, ω, ω̇ of the parent, then the child
    sb = np.empty(9)
    still = 0
    has_f = False
    for k in range(n):
        j = k - d
        if j >= 1:
            _propagate(q, p, gyr_a[j], gyr_b[j], bias, dt, q_diag, rot, f, fp)
            if still_rate > 0.0:
                na = nb = 0.0
                for i in range(3):
                    na += (gyr_a[j, i] - bias[i]) ** 2
                    nb += (gyr_b[j, i] - bias[3 + i]) ** 2
                still = still + 1 if max(na, nb) < still_rate * still_rate else 0
                if still >= still_samples:
                    _still(q, bias, p, gyr_a[j], gyr_b[j], gyr_var)
            if j >= d:
                for side in range(2):
                    acc_s = acc_a if side == 0 else acc_b
                    gyr_s = gyr_a if side == 0 else gyr_b
                    out = sa if side == 0 else sb
                    for ax in range(3):
                        v = 0.0
                        for i in range(2 * d + 1):
                            v += acc_w[i] * acc_s[k - 2 * d + i, ax]
                        g = 0.0
                        sl = 0.0
                        for i in range(2 * d):
                            g += gyr_w[i] * gyr_s[k - 2 * d + 1 + i, ax]
                            sl += slope_w[i] * gyr_s[k - 2 * d + 1 + i, ax]
                        out[ax] = v
                        out[3 + ax] = g - bias[3 * side + ax]
                        out[6 + ax] = sl * rate
                _center_force(sa[0:3], sa[3:6], sa[6:9], center_a, fa)
                _center_force(sb[0:3], sb[3:6], sb[6:9], center_b, fb)
                _measure(q, bias, p, fa, fb, up_a[j], acc_var, rot)
                has_f = True
        # step 5's q̂_r: the state predicted with the gyroscope samples not in it yet
        w, x, y, z = q[0], q[1], q[2], q[3]
        for i in range(max(k - d, 0) + 1, k + 1):
            aw, ax_, ay, az = from_rotvec((bias[0] - gyr_a[i, 0]) * dt, (bias[1] - gyr_a[i, 1]) * dt,
                                          (bias[2] - gyr_a[i, 2]) * dt)
            bw, bx, by, bz = from_rotvec((gyr_b[i, 0] - bias[3]) * dt, (gyr_b[i, 1] - bias[4]) * dt,
                                         (gyr_b[i, 2] - bias[5]) * dt)
            w, x, y, z = multiply(aw, ax_, ay, az, w, x, y, z)
            w, x, y, z = multiply(w, x, y, z, bw, bx, by, bz)
        q_now[k, 0], q_now[k, 1], q_now[k, 2], q_now[k, 3] = normalize(w, x, y, z)
        for r in range(3):
            for c in range(3):
                p_eta[k, r, c] = p[r, c]
            f_parent[k, r] = fa[r] if has_f else math.nan
    return still


def run(gyr_a: FloatArray, acc_a: FloatArray, gyr_b: FloatArray, acc_b: FloatArray, up_parent: FloatArray,
        center_a: FloatArray, center_b: FloatArray, *, half: int, rate: float, q_diag: FloatArray, acc_var: float,
        still_rate: float, still_samples: int, gyr_var: float, weights: tuple[FloatArray, FloatArray, FloatArray],
        q_r: FloatArray, p: FloatArray, bias: FloatArray
        ) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """Feed samples ``0 … N−1`` of both sensors through one joint's filter.

    Parameters
    ----------
    gyr_a, acc_a, gyr_b, acc_b:
        (N, 3) parent and child samples: rad/s, m/s², each sensor's frame.
    up_parent:
        (N, 3) the world's vertical in the parent sensor's frame from the parent's
        estimated orientation, per sample.
    center_a, center_b:
        (3,) joint centre in each sensor's frame, metres.
    half, rate, q_diag, acc_var, still_rate, still_samples, gyr_var:
        The :class:`~fusionlab.constraints.ball_joint.FilterSettings`.
    weights:
        ``joint_center.fit_weights(half)``.
    q_r, p, bias:
        The start state: (4,) ``q̂_r``, (9, 9) ``P``, (6,) ``[b̂_a, b̂_b]`` rad/s; updated in
        place to the state after sample ``N−1``.

    Returns
    -------
    ``(q_now (N, 4), p_eta (N, 3, 3), f_parent (N, 3), still)``: per sample ``k``
    after feeding it, ``q̂_r`` predicted to ``k``, the rotation block of ``P``, the
    parent-side joint-centre specific force of the last measurement (NaN before
    the first, m/s²); and the final count of still samples.
    """
    n = gyr_a.shape[0]
    q_now = np.empty((n, 4))
    p_eta = np.empty((n, 3, 3))
    f_parent = np.empty((n, 3))
    acc_w, gyr_w, slope_w = (as_input(w) for w in weights)
    still = _run(as_input(gyr_a), as_input(acc_a), as_input(gyr_b), as_input(acc_b), as_input(up_parent),
                 as_input(center_a), as_input(center_b), int(half), float(rate), as_input(q_diag), float(acc_var),
                 float(still_rate), int(still_samples), float(gyr_var), acc_w, gyr_w, slope_w,
                 q_r, p, bias, q_now, p_eta, f_parent)
    return q_now, p_eta, f_parent, int(still)


def dispatchers() -> dict[str, object]:
    """The numba dispatchers of this module (for compile statistics)."""
    return {"ball-joint-acc": _run}
