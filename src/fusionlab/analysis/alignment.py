"""Align a reference orientation from another frame with an estimate.

A reference from motion capture gives the orientation of a *marker cluster* in the
*capture system's world frame*; an estimate gives the orientation of the *sensor*
in ENU. Two constant rotations relate them:

``q_est(t) ≈ q_w ⊗ q_ref(t) ⊗ q_s``

with ``q_w`` the rotation from the reference world frame to the estimate's ENU
frame and ``q_s`` from the sensor frame to the marker-cluster frame (all
quaternions w-first, Hamilton, frame → world; the aligned reference
``q_w ⊗ q_ref ⊗ q_s`` is sensor → ENU, comparable sample by sample with the
estimate). :func:`align_frames` estimates both over a trial by least squares;
:func:`apply_alignment` (or :meth:`FrameAlignment.apply`) maps a reference series.

Cost and solver
---------------
The cost is the chordal distance ``J = Σ_t (1 − ⟨q_est(t), q_w ⊗ q_ref(t) ⊗ q_s⟩²)
= Σ_t sin²(θ_t / 2)``, where ``θ_t`` is the residual angle at ``t``; it does not
depend on the signs of the quaternions. Holding one rotation fixed, the other has a
closed form, because multiplying by a unit quaternion is an orthogonal map of R⁴:

* fixed ``q_s``: ``⟨q_est, q_w ⊗ p⟩ = ⟨q_est ⊗ p*, q_w⟩`` with ``p = q_ref ⊗ q_s``,
  so ``q_w`` is the eigenvector of the largest eigenvalue of
  ``Σ a aᵀ``, ``a = q_est ⊗ conj(q_ref ⊗ q_s)`` (the quaternion average,
  :func:`fusionlab.quaternion.mean`);
* fixed ``q_w``: ``q_s`` is the average of ``conj(q_w ⊗ q_ref) ⊗ q_est``;
* heading only, ``q_w = (cos ψ/2, 0, 0, sin ψ/2)``: ``(cos ψ/2, sin ψ/2)`` is the
  top eigenvector of the 2 × 2 matrix ``Σ (a_w, a_z)ᵀ (a_w, a_z)``.

The solver alternates these updates (block coordinate descent). Every update
minimises ``J`` over its block, so ``J`` never increases and the iteration
converges; it stops when neither rotation moves by more than ``tolerance`` rad in
one sweep, or after ``max_iterations`` sweeps (``converged`` is then False).

The heading variant with a sensor rotation has only one angle to search, so it is
solved directly instead: with ``q_s`` at its closed form, the cost is a function of
``ψ`` alone, ``J(ψ) = N − λ_max(Σ a aᵀ)`` with ``a = conj(q_z(ψ) ⊗ q_ref) ⊗ q_est``.
It is evaluated on a 5° grid over the full turn (starting at the initial estimate
below, which a flat profile keeps) and its minimum refined by bounded Brent
iterations to ``tolerance``; ``iterations`` then counts the profile evaluations.
Alternating descent creeps along the valley where ``ψ`` and ``q_s`` trade off
(hundreds of sweeps for a short, weakly exciting calibration window); the profile
search reaches the same minimum in a fixed, small number of evaluations.

Alternating descent only finds the minimum near its start, so it starts from a
closed-form estimate of ``q_w`` that does not involve ``q_s``: the *world-frame*
relative rotations ``q_est(i) ⊗ conj(q_est(j)) = q_w ⊗ (q_ref(i) ⊗ conj(q_ref(j)))
⊗ conj(q_w)`` are conjugates, so their vector parts map by ``R(q_w)``.
With ``u = w·vec`` of each relative rotation (``½ sin θ`` times its axis: sign
invariant, and zero for no rotation and for half turns whose axis sign is noise),
``u_est ≈ R(q_w) u_ref``, and ``R(q_w)`` is the orthogonal Procrustes (Kabsch)
solution; the heading-only variant solves the same problem in the horizontal plane.
Relative rotations are taken against a few anchor samples spread over the trial.

Ambiguities
-----------
``q_w`` and ``q_s`` are separately determined only if the reference rotates about
at least two non-parallel axes during the trial:

* no rotation at all: only the product ``q_w ⊗ q_ref ⊗ q_s`` is determined
  (3 of 6 degrees of freedom). The solver then keeps ``q_w`` at the identity and
  puts everything in ``q_s``;
* rotation about one fixed (world) axis ``n`` only: ``q_w ⊗ rot(n, α)`` with a
  matching ``q_s`` fits equally well for every ``α`` — a one-parameter family;
  the heading-only variant has the same family when the one axis is vertical.

In these cases the residual is still small and :meth:`FrameAlignment.apply` still
reproduces the estimate *on this trial*, but the individual rotations are
arbitrary within the family. :attr:`FrameAlignment.excitation` measures this: the
ratio of the second to the largest singular value of the Procrustes covariance
(full variant) or the horizontal share of the reference's relative rotations
(heading variant), in [0, 1]; below about 0.05 treat ``q_w`` and ``q_s`` as
unidentified. When only one of the rotations is estimated the problem is
well-posed whatever the motion and ``excitation`` is 1.

The heading variant is for 6D (magnetometer-free) estimates, whose world frame
shares the vertical with the reference but not the heading; a 6D estimate's
heading drifts, so its residual includes that drift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import quaternion as quat
from ..errors import InputDataError, ParameterError
from ..validation import check_positive

__all__ = ["FrameAlignment", "align_frames", "align_heading", "apply_alignment"]

FloatArray = NDArray[np.float64]
WorldMode = Literal["full", "heading", "none"]

#: Anchor samples for the relative rotations of the initial estimate.
_ANCHORS = 8
#: Samples per anchor used for the initial estimate (the trial is subsampled).
_SAMPLES_PER_ANCHOR = 2000
#: Per pair of samples: below this (summed ``|u|·|v|``-sized terms over the pairs)
#: the reference is taken as not rotating at all.
_STILL = 1e-12


@dataclass(frozen=True, eq=False)
class FrameAlignment:
    """The result of :func:`align_frames`.

    Attributes
    ----------
    q_w:
        (4,) rotation from the reference world frame to the estimate's (ENU) world
        frame, w ≥ 0. About z only for the heading variant; identity when not
        estimated.
    q_s:
        (4,) rotation from the sensor frame to the reference body (marker-cluster)
        frame, w ≥ 0; identity when not estimated.
    residual_rms:
        RMS over the samples used of the angle (rad) between ``q_est`` and the
        aligned reference.
    iterations:
        Alternating sweeps performed (1 when only one rotation is estimated; for the
        heading variant with a sensor rotation, evaluations of its profile cost).
    converged:
        False if ``max_iterations`` was reached before the ``tolerance``.
    excitation:
        How well the motion separates ``q_w`` from ``q_s``, in [0, 1] (see the
        module docstring); 1 when only one rotation is estimated.
    n:
        Number of samples used.
    world:
        ``"full"``, ``"heading"`` or ``"none"``; ``sensor`` whether ``q_s`` was
        estimated.
    """

    q_w: FloatArray
    q_s: FloatArray
    residual_rms: float
    iterations: int
    converged: bool
    excitation: float
    n: int
    world: str
    sensor: bool

    @property
    def residual_rms_deg(self) -> float:
        """:attr:`residual_rms` in degrees."""
        return math.degrees(self.residual_rms)

    def apply(self, q_ref: ArrayLike) -> FloatArray:
        """The aligned reference ``q_w ⊗ q_ref ⊗ q_s`` (see :func:`apply_alignment`)."""
        return apply_alignment(q_ref, self)


def apply_alignment(q_ref: ArrayLike, alignment: FrameAlignment) -> FloatArray:
    """Map a reference series into the estimate's frames: ``q_w ⊗ q_ref ⊗ q_s``.

    Parameters
    ----------
    q_ref:
        (N, 4) or (4,) reference orientations, marker cluster → reference world.
    alignment:
        From :func:`align_frames`.

    Returns
    -------
    (N, 4) or (4,) sensor → ENU orientations, unit norm; each keeps the sign
    (hemisphere) the product gives, so a continuous input stays continuous.
    Non-finite rows stay non-finite.
    """
    q = quat.as_quat(q_ref)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        out = quat.multiply(alignment.q_w, quat.multiply(q, alignment.q_s))
        return out / np.linalg.norm(out, axis=-1, keepdims=True)


# -- helpers ------------------------------------------------------------------------


def _quats(name: str, q: ArrayLike) -> FloatArray:
    arr = np.asarray(q, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise InputDataError(f"{name} must have shape (N, 4), got {arr.shape}")
    return arr


def _select(
    q_est: ArrayLike, q_ref: ArrayLike, mask: ArrayLike | None
) -> tuple[FloatArray, FloatArray]:
    e = _quats("q_est", q_est)
    r = _quats("q_ref", q_ref)
    if e.shape[0] != r.shape[0]:
        raise InputDataError(
            f"q_est and q_ref have different sample counts ({e.shape[0]} and {r.shape[0]})"
        )
    keep = np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(r), axis=1)
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != (e.shape[0],) or m.dtype != bool:
            raise InputDataError(
                f"mask must be a boolean array of shape ({e.shape[0]},), got {m.dtype} {m.shape}"
            )
        keep &= m
    e, r = e[keep], r[keep]
    if e.shape[0] == 0:
        raise InputDataError("no sample to align: the mask selects no finite sample")
    ne = np.linalg.norm(e, axis=1, keepdims=True)
    nr = np.linalg.norm(r, axis=1, keepdims=True)
    if np.any(ne == 0.0) or np.any(nr == 0.0):
        raise InputDataError("a quaternion of zero norm cannot be an orientation")
    return e / ne, r / nr


def _average(a: FloatArray) -> FloatArray:
    """Top eigenvector of Σ a aᵀ, w ≥ 0 (the chordal quaternion average)."""
    _vals, vecs = np.linalg.eigh(a.T @ a)
    return quat.canonical(vecs[:, -1])


def _average_heading(a: FloatArray) -> FloatArray:
    """The rotation about z maximising Σ ⟨a, q_z⟩² (top eigenvector in the (w, z) plane)."""
    wz = a[:, [0, 3]]
    _vals, vecs = np.linalg.eigh(wz.T @ wz)
    c, s = vecs[:, -1]
    return quat.canonical(quat.normalize(np.array([c, 0.0, 0.0, s])))


def _relative_vectors(q: FloatArray) -> FloatArray:
    """``w·vec`` of world-frame relative rotations against anchors, (M, 3)."""
    n = q.shape[0]
    anchors = np.unique(np.linspace(0, n - 1, min(_ANCHORS, n)).round().astype(int))
    step = max(1, n // _SAMPLES_PER_ANCHOR)
    idx = np.arange(0, n, step)
    parts = []
    for j in anchors:
        rel = quat.multiply(q[idx], quat.conjugate(q[j]))
        parts.append(rel[:, :1] * rel[:, 1:])
    return np.concatenate(parts, axis=0)


def _initial_world_full(e: FloatArray, r: FloatArray) -> tuple[FloatArray, float]:
    u = _relative_vectors(e)
    v = _relative_vectors(r)
    h = u.T @ v  # Σ u vᵀ, u ≈ R v
    left, s, right_t = np.linalg.svd(h)
    if s[0] <= _STILL * u.shape[0]:
        return quat.IDENTITY.copy(), 0.0
    d = np.sign(np.linalg.det(left @ right_t)) or 1.0
    rot = left @ np.diag([1.0, 1.0, d]) @ right_t
    return quat.from_matrix(rot), float(s[1] / s[0])


def _initial_world_heading(e: FloatArray, r: FloatArray) -> tuple[FloatArray, float]:
    u = _relative_vectors(e)
    v = _relative_vectors(r)
    total = float(np.sum(v**2))
    horizontal = float(np.sum(v[:, :2] ** 2))
    if total <= _STILL * v.shape[0]:
        return quat.IDENTITY.copy(), 0.0
    cross = float(np.sum(v[:, 0] * u[:, 1] - v[:, 1] * u[:, 0]))
    dot = float(np.sum(v[:, 0] * u[:, 0] + v[:, 1] * u[:, 1]))
    psi = math.atan2(cross, dot) if (cross or dot) else 0.0
    return quat.from_rotvec(np.array([0.0, 0.0, psi])), math.sqrt(horizontal / total)


def _update_world(e: FloatArray, r: FloatArray, q_s: FloatArray, world: str) -> FloatArray:
    a = quat.multiply(e, quat.conjugate(quat.multiply(r, q_s)))
    return _average(a) if world == "full" else _average_heading(a)


def _update_sensor(e: FloatArray, r: FloatArray, q_w: FloatArray) -> FloatArray:
    return _average(quat.multiply(quat.conjugate(quat.multiply(q_w, r)), e))


def _heading_profile(e: FloatArray, r: FloatArray, q0: FloatArray, tol: float
                     ) -> tuple[FloatArray, FloatArray, int, bool]:
    """``(q_w, q_s, evaluations, converged)`` minimising the heading variant's profile
    cost over ψ (see the module docstring), from the initial estimate ``q0``."""
    from scipy.optimize import minimize_scalar

    psi0 = 2.0 * math.atan2(float(q0[3]), float(q0[0]))

    def a_of(psi: float) -> FloatArray:
        q_z = np.array([math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi)])
        return quat.multiply(quat.conjugate(quat.multiply(q_z, r)), e)

    def cost(psi: float) -> float:
        a = a_of(psi)
        return -float(np.linalg.eigvalsh(a.T @ a)[-1])

    grid = psi0 + np.radians(np.arange(0.0, 360.0, 5.0))
    values = np.array([cost(float(p)) for p in grid])
    k = int(np.argmin(values))
    evaluations = len(grid)
    converged = True
    if values.max() - values.min() > _STILL * e.shape[0]:
        step = math.radians(5.0)
        res = minimize_scalar(cost, bounds=(grid[k] - step, grid[k] + step), method="bounded",
                              options={"xatol": tol, "maxiter": 500})
        psi = float(res.x) if res.fun <= values[k] else float(grid[k])
        evaluations += int(res.nfev)
        converged = bool(res.success)
    else:  # no rotation separates heading from sensor: keep the initial estimate
        psi = psi0
    q_w = quat.canonical(np.array([math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi)]))
    return q_w, _average(a_of(psi)), evaluations, converged


# -- solver ---------------------------------------------------------------------------


def align_frames(
    q_est: ArrayLike,
    q_ref: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    world: WorldMode = "full",
    sensor: bool = True,
    max_iterations: int = 500,
    tolerance: float = 1e-10,
) -> FrameAlignment:
    """Least-squares ``q_w`` and ``q_s`` with ``q_est(t) ≈ q_w ⊗ q_ref(t) ⊗ q_s``.

    Parameters
    ----------
    q_est:
        (N, 4) estimated orientations, sensor → ENU (w, x, y, z).
    q_ref:
        (N, 4) reference orientations, marker cluster → reference world, at the
        same instants.
    mask:
        (N,) booleans of the samples to use (for example ``GroundTruth.valid``);
        default all. Rows with a non-finite value in either series are left out
        in any case.
    world:
        ``"full"`` (default): ``q_w`` any rotation; ``"heading"``: a rotation
        about the vertical z only, for 6D estimates whose world shares the
        vertical with the reference; ``"none"``: ``q_w`` is the identity.
    sensor:
        Estimate ``q_s`` (default); ``False`` fixes it at the identity (markers
        aligned with the sensor).
    max_iterations:
        Cap on the alternating sweeps (default 500).
    tolerance:
        Stop when neither rotation changes by more than this angle (rad) in one
        sweep; default 1e-10.

    Returns
    -------
    FrameAlignment
        The rotations, the residual RMS angle, iterations, convergence and the
        excitation measure (see the module docstring for the ambiguous cases).

    Raises
    ------
    ParameterError
        An unknown ``world``, ``world="none"`` with ``sensor=False`` (nothing to
        estimate), or a bad ``max_iterations`` / ``tolerance``.
    InputDataError
        Wrong shapes, different lengths, a bad mask, or no usable sample.
    """
    if world not in ("full", "heading", "none"):
        raise ParameterError(f"world must be 'full', 'heading' or 'none', got {world!r}")
    if not isinstance(sensor, (bool, np.bool_)):
        raise ParameterError(f"sensor must be true or false, got {sensor!r}")
    if world == "none" and not sensor:
        raise ParameterError("nothing to estimate: world='none' and sensor=False")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) \
            or max_iterations < 1:
        raise ParameterError(f"max_iterations must be a positive integer, got {max_iterations!r}")
    tol = check_positive("tolerance", tolerance)
    e, r = _select(q_est, q_ref, mask)

    identity = quat.IDENTITY.copy()
    iterations, converged, excitation = 1, True, 1.0
    if not sensor:
        q_s = identity
        q_w = _update_world(e, r, q_s, world)
    elif world == "none":
        q_w = identity
        q_s = _update_sensor(e, r, q_w)
    else:
        if world == "full":
            q_w, excitation = _initial_world_full(e, r)
        else:
            q_w, excitation = _initial_world_heading(e, r)
        if world == "heading":
            q_w, q_s, iterations, converged = _heading_profile(e, r, q_w, tol)
        else:
            q_s = _update_sensor(e, r, q_w)
            converged = False
            for iterations in range(1, int(max_iterations) + 1):
                new_w = _update_world(e, r, q_s, world)
                new_s = _update_sensor(e, r, new_w)
                step = max(float(quat.angle_between(new_w, q_w)), float(quat.angle_between(new_s, q_s)))
                q_w, q_s = new_w, new_s
                if step <= tol:
                    converged = True
                    break

    q_w = quat.canonical(quat.normalize(q_w))
    q_s = quat.canonical(quat.normalize(q_s))
    aligned = quat.multiply(q_w, quat.multiply(r, q_s))
    residual = quat.angle_between(e, aligned)
    return FrameAlignment(
        q_w=q_w,
        q_s=q_s,
        residual_rms=float(np.sqrt(np.mean(residual**2))),
        iterations=iterations,
        converged=converged,
        excitation=float(min(1.0, max(0.0, excitation))),
        n=int(e.shape[0]),
        world=world,
        sensor=bool(sensor),
    )


def align_heading(
    q_est: ArrayLike,
    q_ref: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    sensor: bool = True,
    max_iterations: int = 500,
    tolerance: float = 1e-10,
) -> FrameAlignment:
    """:func:`align_frames` with ``world="heading"``: ``q_w`` about the vertical only.

    For 6D (gyroscope + accelerometer) estimates, whose heading is arbitrary but
    whose vertical is the reference's.
    """
    return align_frames(q_est, q_ref, mask, world="heading", sensor=sensor,
                        max_iterations=max_iterations, tolerance=tolerance)
