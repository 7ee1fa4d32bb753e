"""Inverse kinematics of the two-segment arm of :mod:`fusionlab.kinematics.arm`.

Given a wrist target ``p`` (world frame ENU, metres, relative to the shoulder) and the
segment lengths ``L_u`` (shoulder–elbow) and ``L_f`` (elbow–wrist), the arm has one
redundant degree of freedom: the elbow may sit anywhere on a circle around the
shoulder–wrist axis. This module resolves it with a **swivel angle** φ.

Geometry (``D = |p|``, ``n = p / D``):

* elbow flexion from the law of cosines. The interior elbow angle γ between
  elbow→shoulder and elbow→wrist obeys ``D² = L_u² + L_f² − 2 L_u L_f cos γ``; the
  flexion of :func:`fusionlab.sources.synthetic.motion.arm_orientations` is
  ``β = π − γ`` (0 = straight arm, π/2 in the starting pose), so
  ``cos β = (D² − L_u² − L_f²) / (2 L_u L_f)``.
* elbow circle: centre ``c = a n`` with ``a = (L_u² − L_f² + D²) / (2 D)``,
  radius ``r = √(L_u² − a²)``, in the plane through ``c`` perpendicular to ``n``.
* swivel reference ``u₀``: the unit vector perpendicular to ``n`` pointing as far
  *down* (−z) as possible, i.e. the lowest elbow position; ``u₀ ∝ −z + n_z n``.
  For a target straight above or below the shoulder (``n`` vertical within 1e-12)
  the lowest position is undefined and ``u₀`` is taken as the limit from targets in
  front (+x) of the shoulder: ``−x`` for a target below, ``+x`` for one above.
* swivel φ: the elbow direction is ``u(φ) = cos φ u₀ + sin φ (u₀ × n)`` and the
  elbow sits at ``e = c + r u(φ)``. For a target in front of the shoulder
  (``n ≈ +x``) ``u₀ × n ≈ −y``: **positive swivel moves the elbow outward**, to the
  lateral side of the modelled right arm. ``φ = 0`` is the lowest elbow; the
  default :data:`DEFAULT_SWIVEL_DEG` = 20° is "down and slightly outward", the
  posture of a seated subject working on a desk (an approximation: reported
  natural swivel angles for reaching lie roughly in the range 10°–45° from the
  lowest elbow position and depend on the target).

Segment frames (those of :mod:`fusionlab.kinematics.arm`): ``x_u = e / L_u``;
the flexion axis ``y_u = y_f = n × u(φ)`` (the normal of the arm's plane, well
defined also for the straight arm); ``z_u = x_u × y_u``; ``x_f = (p − e) / L_f``,
``z_f = x_f × y_f``; then an optional forearm axial rotation ρ about ``x_f``. These
satisfy ``R_f = R_u · Ry(−β) · Rx(ρ)``, the composition of ``arm_orientations``, and
``forward_kinematics(q_u, q_f, L_u, L_f) = p``. In the starting pose (wrist at
``(L_f, 0, −L_u)``, swivel 0, ρ = 0) the solution is the declared starting pose.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import quaternion as quat
from ..errors import ParameterError
from ..validation import check_positive
from .arm import STARTING_POSES

FloatArray = NDArray[np.float64]

#: Default swivel angle, degrees: elbow 20° outward from its lowest position.
DEFAULT_SWIVEL_DEG: float = 20.0
_DEFAULT_SWIVEL: float = math.radians(DEFAULT_SWIVEL_DEG)

_EPS_VERTICAL = 1e-12
_Q_UPPER0 = STARTING_POSES["paper"]["upper_arm"]


class ArmSolution(NamedTuple):
    """Result of :func:`inverse_kinematics`; all arrays have the target's leading shape.

    Attributes
    ----------
    upper_arm, forearm:
        (..., 4) segment→world quaternions (w, x, y, z).
    elbow:
        (..., 3) elbow position, metres, world frame (relative to the shoulder).
    shoulder_zyx:
        (..., 3) shoulder rotation from the starting pose, ``R_u = R_sh · R_u0``, as ZYX
        Euler angles ordered (about x, about y, about z), rad — the ``shoulder_zyx``
        argument of ``arm_orientations``.
    elbow_flexion:
        (...,) β, rad (0 = straight arm, π/2 in the starting pose).
    axial_rotation:
        (...,) ρ, forearm rotation about its own x axis, rad (as given).
    swivel:
        (...,) φ, rad (as given).
    """

    upper_arm: FloatArray
    forearm: FloatArray
    elbow: FloatArray
    shoulder_zyx: FloatArray
    elbow_flexion: FloatArray
    axial_rotation: FloatArray
    swivel: FloatArray


def _lengths(upper_arm_length: float, forearm_length: float) -> tuple[float, float]:
    lu = check_positive("upper_arm_length", upper_arm_length)
    lf = check_positive("forearm_length", forearm_length)
    return float(lu), float(lf)


def swivel_reference(direction: ArrayLike) -> FloatArray:
    """Unit vector ``u₀`` perpendicular to ``direction`` pointing as far down as possible.

    Parameters
    ----------
    direction:
        (..., 3) unit shoulder→wrist direction, world frame.

    Returns
    -------
    (..., 3) unit vector, world frame (the direction of the lowest elbow position).
    """
    n = np.asarray(direction, dtype=float)
    down = np.zeros_like(n)
    down[..., 2] = -1.0
    u = down - (down * n).sum(axis=-1, keepdims=True) * n
    norm = np.linalg.norm(u, axis=-1, keepdims=True)
    vertical = np.hypot(n[..., 0], n[..., 1])[..., None] < _EPS_VERTICAL
    fallback = np.zeros_like(n)
    fallback[..., 0] = np.sign(n[..., 2])  # −x below the shoulder, +x above
    safe = np.where(vertical, 1.0, norm)
    return np.where(vertical, fallback, u / safe)


def elbow_flexion_from_distance(
    distance: ArrayLike, upper_arm_length: float, forearm_length: float
) -> FloatArray:
    """Elbow flexion β (rad, 0 = straight) that puts the wrist ``distance`` m from the
    shoulder: ``cos β = (D² − L_u² − L_f²) / (2 L_u L_f)`` (law of cosines).

    Raises :class:`~fusionlab.errors.ParameterError` if ``distance`` is outside the
    arm's reach ``[|L_u − L_f|, L_u + L_f]``.
    """
    lu, lf = _lengths(upper_arm_length, forearm_length)
    d = np.asarray(distance, dtype=float)
    _check_reach(d, lu, lf)
    c = (d * d - lu * lu - lf * lf) / (2.0 * lu * lf)
    return np.arccos(np.clip(c, -1.0, 1.0))


def _check_reach(d: FloatArray, lu: float, lf: float) -> None:
    reach, inner = lu + lf, abs(lu - lf)
    tol = 1e-12 * reach
    bad = ~np.isfinite(d) | (d > reach + tol) | (d < inner - tol)
    if np.any(bad):
        idx = np.unravel_index(int(np.argmax(bad)), d.shape) if d.ndim else ()
        dist = float(d[idx])
        where = f" (target index {tuple(int(i) for i in idx)})" if d.ndim else ""
        raise ParameterError(
            f"wrist target unreachable{where}: distance {dist:.6g} m from the shoulder, "
            f"the arm reaches from {inner:.6g} to {reach:.6g} m "
            f"(upper_arm_length {lu:.6g} m, forearm_length {lf:.6g} m)"
        )


def _frame_quat(x: FloatArray, y: FloatArray) -> FloatArray:
    z = np.cross(x, y)
    m = np.stack([x, y, z], axis=-1)  # columns: segment axes in world coordinates
    return quat.normalize(quat.from_matrix(m))


def inverse_kinematics(
    target: ArrayLike,
    upper_arm_length: float,
    forearm_length: float,
    swivel: ArrayLike = _DEFAULT_SWIVEL,
    axial_rotation: ArrayLike = 0.0,
) -> ArmSolution:
    """Segment orientations and joint angles that put the wrist at ``target``.

    Parameters
    ----------
    target:
        (..., 3) wrist position, metres, world frame (ENU), shoulder at the origin.
    upper_arm_length, forearm_length:
        Segment lengths, metres.
    swivel:
        Swivel angle φ, rad, broadcast against ``target[..., 0]``: rotation of the
        elbow about the shoulder→wrist axis away from its lowest position, positive
        outward (see the module docstring). Default 20°.
    axial_rotation:
        Forearm rotation ρ about its own x axis, rad (does not move the wrist).

    Returns
    -------
    ArmSolution
        ``forward_kinematics(sol.upper_arm, sol.forearm, L_u, L_f)`` returns
        ``(sol.elbow, target)``.

    Raises
    ------
    ParameterError
        If a target lies outside the reachable shell ``|L_u − L_f| ≤ |p| ≤ L_u + L_f``
        (the message names the distance and the reach), or a length is not positive.
    """
    lu, lf = _lengths(upper_arm_length, forearm_length)
    p = np.asarray(target, dtype=float)
    if p.shape[-1:] != (3,):
        raise ParameterError(f"target must have shape (..., 3), got {p.shape}")
    d = np.linalg.norm(p, axis=-1)
    _check_reach(d, lu, lf)
    d = np.clip(d, abs(lu - lf), lu + lf)
    shape = d.shape
    phi = np.broadcast_to(np.asarray(swivel, dtype=float), shape)
    rho = np.broadcast_to(np.asarray(axial_rotation, dtype=float), shape)
    if d.size and np.min(d) == 0.0:
        raise ParameterError(
            "wrist target at the shoulder: the direction is undefined "
            f"(upper_arm_length equals forearm_length = {lu:.6g} m)"
        )
    n = p / d[..., None]
    a = (lu * lu - lf * lf + d * d) / (2.0 * d)
    r = np.sqrt(np.clip(lu * lu - a * a, 0.0, None))
    u0 = swivel_reference(n)
    w0 = np.cross(u0, n)
    u = np.cos(phi)[..., None] * u0 + np.sin(phi)[..., None] * w0
    elbow = a[..., None] * n + r[..., None] * u
    x_u = elbow / lu
    y = np.cross(n, u)
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    x_f = (p - elbow) / lf
    q_u = _frame_quat(x_u, y)
    q_f = _frame_quat(x_f, y)
    q_f = quat.normalize(
        quat.multiply(q_f, quat.from_rotvec(rho[..., None] * np.array([1.0, 0.0, 0.0])))
    )
    beta = elbow_flexion_from_distance(d, lu, lf)
    shoulder_zyx = quat.to_euler_zyx(quat.multiply(q_u, quat.conjugate(_Q_UPPER0)))
    return ArmSolution(
        upper_arm=q_u,
        forearm=q_f,
        elbow=elbow,
        shoulder_zyx=shoulder_zyx,
        elbow_flexion=beta,
        axial_rotation=np.array(rho, dtype=float),
        swivel=np.array(phi, dtype=float),
    )


def swivel_angle(elbow: ArrayLike, wrist: ArrayLike) -> FloatArray:
    """Swivel angle φ (rad) of an arm pose, the inverse of the choice made by
    :func:`inverse_kinematics`.

    Parameters
    ----------
    elbow, wrist:
        (..., 3) positions, metres, world frame, shoulder at the origin.

    Returns
    -------
    (...,) φ in (−π, π], positive outward; ``nan`` for a straight arm (elbow on the
    shoulder–wrist axis).
    """
    e = np.asarray(elbow, dtype=float)
    p = np.asarray(wrist, dtype=float)
    n = p / np.linalg.norm(p, axis=-1, keepdims=True)
    perp = e - (e * n).sum(axis=-1, keepdims=True) * n
    u0 = swivel_reference(n)
    w0 = np.cross(u0, n)
    phi = np.arctan2((perp * w0).sum(axis=-1), (perp * u0).sum(axis=-1))
    straight = np.linalg.norm(perp, axis=-1) <= 1e-12 * np.linalg.norm(e, axis=-1)
    return np.where(straight, np.nan, phi)
