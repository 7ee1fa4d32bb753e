"""Compiled batch kernel of :class:`fusionlab.estimators.zhou_hu.ZhouHuKF`.

One sample loop on plain floats (nothing is allocated per sample) that repeats
:func:`fusionlab.estimators.zhou_hu.kf_step` (module docstring of
:mod:`fusionlab.estimators.zhou_hu`, steps 1-11): gyro prediction with the
bias-corrected rate, linear-acceleration prediction ``c_a l⁺``, the measurement
noise with its dynamic gain, the measurement matrix ``C = [C_φ, -dt C_φ]``, the
Kalman update from the prior ``x⁻ = 0``, ``P⁻ = Q`` that the reference gets from
filterpy (``K = Q C^T (C Q C^T + R_ν)^{-1}``, ``x⁺ = K z_ε``), the offset
feedback on the first update only, the eq. 17 iteration with its threshold and
cap, and the linear-acceleration estimate.

The update is the same algebra written out for the structure at hand: ``Q`` is
diagonal, ``diag(q_θ, q_n)`` (as
:func:`~fusionlab.estimators.zhou_hu.process_covariance` builds it; the estimator
uses the reference for any other ``Q``), so ``C Q C^T = C_φ diag(q_θ + dt² q_n)
C_φ^T``, and ``x⁺ = Q C^T (S^{-1} z_ε)`` with the symmetric 3×3 ``S = C Q C^T +
R_ν`` inverted by its adjugate (``S`` is positive definite, ``R_ν`` alone being
``> 0``). The results equal the reference's matrix products to round-off
(``tests/test_kernels.py``). Importing this module imports numba; the kernel
compiles on its first call.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ._quat import rotate_step

FloatArray = NDArray[np.float64]


@njit(cache=True, nogil=True, error_model="numpy")
def _run(
    gyr: FloatArray,
    acc: FloatArray,
    state: FloatArray,
    dt: float,
    p_diag: FloatArray,
    c_a: float,
    acc_noise: float,
    acc_dynamic_gain: float,
    gravity: float,
    max_updates: int,
    cos_threshold: float,
    out: FloatArray,
) -> int:
    # state: [q (4), bias (3), lin_acc (3)], read at the start, written at the end
    qw, qx, qy, qz = state[0], state[1], state[2], state[3]
    bx, by, bz = state[4], state[5], state[6]
    lx, ly, lz = state[7], state[8], state[9]
    qt0, qt1, qt2 = p_diag[0], p_diag[1], p_diag[2]  # orientation-error prior
    qn0, qn1, qn2 = p_diag[3], p_diag[4], p_diag[5]  # offset-error prior
    e0, e1, e2 = qt0 + dt * dt * qn0, qt1 + dt * dt * qn1, qt2 + dt * dt * qn2
    n_upd = 0
    for k in range(gyr.shape[0]):
        ax, ay, az = acc[k, 0], acc[k, 1], acc[k, 2]
        if k > 0:
            qw, qx, qy, qz = rotate_step(
                qw, qx, qy, qz,
                dt * (gyr[k, 0] - bx), dt * (gyr[k, 1] - by), dt * (gyr[k, 2] - bz),
            )
        px, py, pz = c_a * lx, c_a * ly, c_a * lz
        dev = acc_dynamic_gain * (math.sqrt(ax * ax + ay * ay + az * az) - gravity)
        r = (acc_noise**2 + dev**2) / gravity**2
        n_upd = 0
        while n_upd < max_updates:
            # rotation matrix of q (unit to round-off, so to_matrix's normalisation is skipped)
            w, xx, yy, zz = qw, qx, qy, qz
            m00 = 1 - 2 * (yy * yy + zz * zz)
            m01 = 2 * (xx * yy - w * zz)
            m02 = 2 * (xx * zz + w * yy)
            m10 = 2 * (xx * yy + w * zz)
            m11 = 1 - 2 * (xx * xx + zz * zz)
            m12 = 2 * (yy * zz - w * xx)
            m20 = 2 * (xx * zz - w * yy)
            m21 = 2 * (yy * zz + w * xx)
            m22 = 1 - 2 * (xx * xx + yy * yy)
            # l_s = R^T l⁻ ; z_G = R^T e_z (the third row)
            sx = m00 * px + m10 * py + m20 * pz
            sy = m01 * px + m11 * py + m21 * pz
            sz = m02 * px + m12 * py + m22 * pz
            ux, uy, uz = ax - sx, ay - sy, az - sz
            lam = math.sqrt(ux * ux + uy * uy + uz * uz)
            if lam == 0.0:
                break
            il = 1.0 / lam
            zax, zay, zaz = ux * il, uy * il, uz * il
            if n_upd > 0 and zax * m20 + zay * m21 + zaz * m22 > cos_threshold:
                break
            # C_φ = [z_G ×] + (I - z_A z_A^T) [l_s ×] / λ, entry by entry: with the
            # projection p = I - z_A z_A^T and [l_s ×] = rows (0, -sz, sy),
            # (sz, 0, -sx), (-sy, sx, 0)
            p00, p11, p22 = 1.0 - zax * zax, 1.0 - zay * zay, 1.0 - zaz * zaz
            p01, p02, p12 = -zax * zay, -zax * zaz, -zay * zaz
            c00 = (p01 * sz - p02 * sy) * il
            c01 = (-p00 * sz + p02 * sx) * il - m22
            c02 = (p00 * sy - p01 * sx) * il + m21
            c10 = (p11 * sz - p12 * sy) * il + m22
            c11 = (-p01 * sz + p12 * sx) * il
            c12 = (p01 * sy - p11 * sx) * il - m20
            c20 = (p12 * sz - p22 * sy) * il - m21
            c21 = (-p02 * sz + p22 * sx) * il + m20
            c22 = (p02 * sy - p12 * sx) * il
            # C = [C_φ, -dt C_φ] and Q = diag(q_θ, q_n): C Q C^T = C_φ diag(e) C_φ^T
            # with e = q_θ + dt² q_n; S = C Q C^T + R_ν (symmetric)
            s00 = e0 * c00 * c00 + e1 * c01 * c01 + e2 * c02 * c02 + r
            s11 = e0 * c10 * c10 + e1 * c11 * c11 + e2 * c12 * c12 + r
            s22 = e0 * c20 * c20 + e1 * c21 * c21 + e2 * c22 * c22 + r
            s01 = e0 * c00 * c10 + e1 * c01 * c11 + e2 * c02 * c12
            s02 = e0 * c00 * c20 + e1 * c01 * c21 + e2 * c02 * c22
            s12 = e0 * c10 * c20 + e1 * c11 * c21 + e2 * c12 * c22
            # x⁺ = K z_ε = Q C^T (S^{-1} z_ε); S^{-1} by its adjugate
            a00 = s11 * s22 - s12 * s12
            a01 = s02 * s12 - s01 * s22
            a02 = s01 * s12 - s02 * s11
            a11 = s00 * s22 - s02 * s02
            a12 = s01 * s02 - s00 * s12
            a22 = s00 * s11 - s01 * s01
            idet = 1.0 / (s00 * a00 + s01 * a01 + s02 * a02)
            ex, ey, ez = zax - m20, zay - m21, zaz - m22
            y0 = (a00 * ex + a01 * ey + a02 * ez) * idet
            y1 = (a01 * ex + a11 * ey + a12 * ez) * idet
            y2 = (a02 * ex + a12 * ey + a22 * ez) * idet
            v0 = c00 * y0 + c10 * y1 + c20 * y2  # C_φ^T S^{-1} z_ε
            v1 = c01 * y0 + c11 * y1 + c21 * y2
            v2 = c02 * y0 + c12 * y1 + c22 * y2
            # θ⁺ = q_θ v, n⁺ = -dt q_n v; the offset is fed back on the first update
            # only, and φ = θ⁺ - dt n⁺ (θ⁺ alone on the repeats)
            if n_upd == 0:
                n0, n1, n2 = -dt * qn0 * v0, -dt * qn1 * v1, -dt * qn2 * v2
                bx, by, bz = bx + n0, by + n1, bz + n2
                f0, f1, f2 = qt0 * v0 - dt * n0, qt1 * v1 - dt * n1, qt2 * v2 - dt * n2
            else:
                f0, f1, f2 = qt0 * v0, qt1 * v1, qt2 * v2
            # q ← q ⊗ exp(φ/2)
            qw, qx, qy, qz = rotate_step(qw, qx, qy, qz, f0, f1, f2)
            n_upd += 1
        # l⁺ = R(q) a - g e_z
        w, xx, yy, zz = qw, qx, qy, qz
        lx = (1 - 2 * (yy * yy + zz * zz)) * ax + 2 * (xx * yy - w * zz) * ay + 2 * (
            xx * zz + w * yy
        ) * az
        ly = 2 * (xx * yy + w * zz) * ax + (1 - 2 * (xx * xx + zz * zz)) * ay + 2 * (
            yy * zz - w * xx
        ) * az
        lz = 2 * (xx * zz - w * yy) * ax + 2 * (yy * zz + w * xx) * ay + (
            1 - 2 * (xx * xx + yy * yy)
        ) * az - gravity
        out[k, 0] = qw
        out[k, 1] = qx
        out[k, 2] = qy
        out[k, 3] = qz
    state[0], state[1], state[2], state[3] = qw, qx, qy, qz
    state[4], state[5], state[6] = bx, by, bz
    state[7], state[8], state[9] = lx, ly, lz
    return n_upd


#: Largest ``max_updates`` the kernel takes (an int64 loop counter).
MAX_UPDATES = 2**62


def supports(proc_cov: FloatArray, max_updates: int) -> bool:
    """True if the kernel reproduces the reference for this ``Q`` (6, 6) and cap."""
    p = np.asarray(proc_cov, dtype=float)
    return (
        p.shape == (6, 6)
        and not np.any(p - np.diag(np.diag(p)))
        and 1 <= int(max_updates) <= MAX_UPDATES
    )


def filter_batch(
    gyr: FloatArray,
    acc: FloatArray,
    q_first: FloatArray,
    bias: FloatArray,
    lin_acc: FloatArray,
    *,
    dt: float,
    proc_cov: FloatArray,
    c_a: float,
    acc_noise: float,
    acc_dynamic_gain: float,
    gravity: float,
    max_updates: int,
    threshold_rad: float,
) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """Run the filter over a whole recording (as ``kf_step`` sample after sample).

    Parameters
    ----------
    gyr, acc:
        (N, 3) angular rate (rad/s) and specific force (m/s²), sensor frame.
    q_first:
        (4,) unit orientation at sample 0 before its measurement update
        (w, x, y, z), sensor→world; sample 0 is not propagated.
    bias, lin_acc:
        (3,) initial gyro offset estimate (rad/s, sensor frame) and linear
        acceleration estimate (m/s², world frame).
    dt, proc_cov, c_a, acc_noise, acc_dynamic_gain, gravity, max_updates, threshold_rad:
        As for :func:`fusionlab.estimators.zhou_hu.kf_step`; ``proc_cov`` must be
        diagonal (see :func:`supports`).

    Returns
    -------
    ``(q, bias, lin_acc, n_updates)``: (N, 4) orientations, the final offset (3,)
    and linear acceleration (3,), and the number of updates at the last sample.
    """
    if not supports(proc_cov, max_updates):
        raise ValueError(
            "the kernel needs a diagonal (6, 6) proc_cov and 1 <= max_updates <= 2**62"
        )
    g = np.ascontiguousarray(gyr, dtype=np.float64)
    a = np.ascontiguousarray(acc, dtype=np.float64)
    state = np.concatenate([q_first, bias, lin_acc]).astype(np.float64)
    out = np.empty((g.shape[0], 4))
    n_upd = _run(
        g, a, state, float(dt), np.ascontiguousarray(np.diag(proc_cov), dtype=np.float64),
        float(c_a), float(acc_noise), float(acc_dynamic_gain), float(gravity),
        int(max_updates), math.cos(threshold_rad), out,
    )
    return out, state[4:7].copy(), state[7:10].copy(), int(n_upd)


def dispatchers() -> dict[str, object]:
    """The numba dispatchers of this module (for compile statistics)."""
    return {"zhou-hu-kf": _run}
