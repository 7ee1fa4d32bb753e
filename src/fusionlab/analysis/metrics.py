"""Error metrics of orientation and joint-position estimates against ground truth.

Plain numpy functions over (N, 4) quaternions (w, x, y, z, frame→world) and (N, 3)
positions (metres, world frame). Every reducing function takes an optional (N,)
boolean ``mask`` of the samples to use; a reduction over no samples is NaN.
Per-sample angles are radians; :func:`evaluate_arm` and
:func:`evaluate_orientations` report degrees.

Orientation errors follow the BROAD benchmark (Laidig et al., Data 6(7), 2021): with
``q_err = q_est ⊗ conj(q_ref)`` (the error rotation expressed in the world frame),

* total angle ``2 acos |w|``,
* heading (about world vertical) ``2 atan |z / w|``,
* inclination ``2 acos sqrt(w² + z²)``, which ignores any heading offset and so is
  the fair measure for 6D (magnetometer-free) filters.

Euler-angle errors compare the aerospace ZYX angles (roll about x, pitch about y,
yaw about z; :func:`fusionlab.quaternion.to_euler_zyx`) of estimate and truth,
each taken relative to a reference orientation (see :func:`euler_angle_errors`).

Joint positions are also scored as Zhou & Hu's Table I does, relative to the
joint's distance from the shoulder (:func:`relative_displacement`, percent), and
against the null hypothesis of no systematic difference from the truth
(:func:`wilcoxon_per_axis`, the paper's Task 2 test).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import quaternion as quat
from ..errors import InputDataError

if TYPE_CHECKING:
    from ..kinematics.base import Pose
    from ..recording import GroundTruth

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

SEGMENT_TARGETS: tuple[str, ...] = ("trunk", "upper_arm", "forearm")
JOINT_TARGETS: tuple[str, ...] = ("elbow", "wrist")
#: The elbow and the wrist relative to the shoulder in the trunk's frame (when both
#: the truth and the pose have a trunk): ``joint + TRUNK_FRAME_SUFFIX``.
TRUNK_FRAME_SUFFIX = "_in_trunk"
TRUNK_FRAME_TARGETS: tuple[str, ...] = tuple(j + TRUNK_FRAME_SUFFIX for j in JOINT_TARGETS)
#: joint -> (parent segment, child segment) of the joints whose relative heading is scored.
JOINT_SEGMENTS: Mapping[str, tuple[str, str]] = MappingProxyType(
    {"shoulder": ("trunk", "upper_arm"), "elbow": ("upper_arm", "forearm")})


# -- helpers -------------------------------------------------------------------------


def _mask(mask: ArrayLike | None, n: int) -> BoolArray:
    if mask is None:
        return np.ones(n, dtype=bool)
    m = np.asarray(mask)
    if m.shape != (n,) or m.dtype != bool:
        raise InputDataError(
            f"mask must be a boolean array of shape ({n},), got {m.dtype} {m.shape}"
        )
    return m


def _quats(name: str, q: ArrayLike) -> FloatArray:
    arr = np.asarray(q, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise InputDataError(f"{name} must have shape (N, 4), got {arr.shape}")
    return arr


def _vectors(name: str, p: ArrayLike) -> FloatArray:
    arr = np.asarray(p, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputDataError(f"{name} must have shape (N, 3), got {arr.shape}")
    return arr


def _same_length(**arrays: np.ndarray) -> int:
    lengths = {k: a.shape[0] for k, a in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise InputDataError(f"arrays have different sample counts {lengths}")
    return next(iter(lengths.values()))


def rms(x: ArrayLike, mask: ArrayLike | None = None) -> float | FloatArray:
    """Root mean square over samples (axis 0) of ``x`` (N,) or (N, k).

    Returns a float for (N,) input, a (k,) array for (N, k); NaN over no samples.
    """
    a = np.asarray(x, dtype=float)
    m = _mask(mask, a.shape[0])
    sel = a[m]
    if sel.shape[0] == 0:
        out = np.full(a.shape[1:], np.nan)
    else:
        out = np.sqrt(np.mean(sel**2, axis=0))
    return float(out) if out.ndim == 0 else out


def slope(t: ArrayLike, y: ArrayLike, mask: ArrayLike | None = None) -> float:
    """Least-squares slope of ``y`` (N,) against time ``t`` (N,), units of y per second.

    NaN with fewer than two samples or when the selected times are all equal.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise InputDataError(
            f"time and values must both have shape (N,), got {t.shape} and {y.shape}"
        )
    m = _mask(mask, t.shape[0])
    ts, ys = t[m], y[m]
    if ts.shape[0] < 2:
        return float("nan")
    tc = ts - ts.mean()
    denom = float(np.dot(tc, tc))
    if denom == 0.0:
        return float("nan")
    return float(np.dot(tc, ys - ys.mean()) / denom)


# -- orientation: BROAD --------------------------------------------------------------


def error_quaternion(q_est: ArrayLike, q_ref: ArrayLike) -> FloatArray:
    """``q_est ⊗ conj(q_ref)`` (N, 4), normalised: the error rotation in the world frame."""
    e = _quats("q_est", q_est)
    r = _quats("q_ref", q_ref)
    _same_length(q_est=e, q_ref=r)
    return quat.normalize(quat.multiply(quat.normalize(e), quat.conjugate(quat.normalize(r))))


def total_angle_error(q_est: ArrayLike, q_ref: ArrayLike) -> FloatArray:
    """Per-sample total rotation angle of the error, ``2 acos |w|``, rad in [0, π]."""
    return _total_angle(error_quaternion(q_est, q_ref))


def heading_error(q_est: ArrayLike, q_ref: ArrayLike) -> FloatArray:
    """Per-sample heading error ``2 atan |z / w|`` (about world vertical), rad in [0, π]."""
    return _heading(error_quaternion(q_est, q_ref))


def inclination_error(q_est: ArrayLike, q_ref: ArrayLike) -> FloatArray:
    """Per-sample inclination error ``2 acos sqrt(w² + z²)``, rad in [0, π]."""
    return _inclination(error_quaternion(q_est, q_ref))


# the three splits of an error quaternion (N, 4) from error_quaternion, rad
def _total_angle(e: FloatArray) -> FloatArray:
    return 2.0 * np.arccos(np.clip(np.abs(e[:, 0]), 0.0, 1.0))


def _heading(e: FloatArray) -> FloatArray:
    return 2.0 * np.arctan2(np.abs(e[:, 3]), np.abs(e[:, 0]))


def _inclination(e: FloatArray) -> FloatArray:
    c = np.sqrt(e[:, 0] ** 2 + e[:, 3] ** 2)
    return 2.0 * np.arccos(np.clip(c, 0.0, 1.0))


def signed_heading_error(q_est: ArrayLike, q_ref: ArrayLike) -> FloatArray:
    """Per-sample signed heading error, rad in (−π, π]: the angle about the world
    vertical of the error rotation's twist, ``2 atan2(z, w)`` of
    ``q_est ⊗ conj(q_ref)`` (positive: the estimate is turned counter-clockwise,
    seen from above). Its magnitude is :func:`heading_error`."""
    e = error_quaternion(q_est, q_ref)
    return wrap_angle(2.0 * np.arctan2(e[:, 3], e[:, 0]))


def relative_heading_error(q_parent_est: ArrayLike, q_parent_ref: ArrayLike, q_child_est: ArrayLike,
                           q_child_ref: ArrayLike) -> FloatArray:
    """Per-sample error of the heading of a child segment relative to its parent, rad:
    ``wrap(ψ_child − ψ_parent)`` with ψ the :func:`signed_heading_error` of each. A
    heading error both segments share (a common world offset, the parent's drift
    inherited by the child) cancels; what is left is the error of the joint's own
    heading, which the joint constraints correct."""
    return wrap_angle(signed_heading_error(q_child_est, q_child_ref)
                      - signed_heading_error(q_parent_est, q_parent_ref))


def rms_total_angle_error(
    q_est: ArrayLike, q_ref: ArrayLike, mask: ArrayLike | None = None
) -> float:
    """RMS of :func:`total_angle_error` over the masked samples, rad."""
    return float(rms(total_angle_error(q_est, q_ref), mask))


def rms_heading_error(
    q_est: ArrayLike, q_ref: ArrayLike, mask: ArrayLike | None = None
) -> float:
    """RMS of :func:`heading_error` over the masked samples, rad."""
    return float(rms(heading_error(q_est, q_ref), mask))


def rms_inclination_error(
    q_est: ArrayLike, q_ref: ArrayLike, mask: ArrayLike | None = None
) -> float:
    """RMS of :func:`inclination_error` over the masked samples, rad."""
    return float(rms(inclination_error(q_est, q_ref), mask))


# -- orientation: Euler angles ---------------------------------------------------------


def wrap_angle(a: ArrayLike) -> FloatArray:
    """Wrap angles (rad) to (−π, π]."""
    a = np.asarray(a, dtype=float)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def euler_angles(q: ArrayLike, q_ref0: ArrayLike = quat.IDENTITY) -> FloatArray:
    """Unwrapped ZYX Euler angles (N, 3) = (roll, pitch, yaw), rad, of ``q ⊗ conj(q_ref0)``.

    ``q ⊗ conj(q_ref0)`` is the rotation, in world axes, from the reference
    orientation ``q_ref0`` (4,) to ``q``. Each column is unwrapped along time
    (:func:`numpy.unwrap`), so a yaw passing ±180° continues past it.
    """
    q = _quats("q", q)
    r = quat.normalize(np.asarray(q_ref0, dtype=float))
    if r.shape != (4,):
        raise InputDataError(f"q_ref0 must have shape (4,), got {r.shape}")
    ang = quat.to_euler_zyx(quat.multiply(quat.normalize(q), quat.conjugate(r)))
    return np.unwrap(ang, axis=0) if ang.shape[0] else ang


def euler_angle_errors(
    q_est: ArrayLike, q_ref: ArrayLike, q_ref0: ArrayLike = quat.IDENTITY
) -> FloatArray:
    """Per-sample ZYX Euler-angle errors (N, 3), rad in (−π, π], columns about x, y, z.

    Both orientations are first expressed relative to the reference orientation
    ``q_ref0`` (``q ⊗ conj(q_ref0)``, see :func:`euler_angles`); the difference of the
    unwrapped angles, estimate minus truth, is wrapped to (−π, π].

    Why a reference orientation: ZYX angles are singular at pitch ±90° (gimbal lock),
    where roll and yaw are individually undefined and a tiny orientation error can
    show up as a large, opposite roll and yaw error. In the paper's starting pose the
    hanging upper arm's frame (x along the segment, pointing down) is exactly a 90°
    pitch from the world frame, so its absolute Euler angles sit on the singularity.
    Relative to its declared starting-pose orientation the same arm starts at
    (0, 0, 0), far from it; the scenario runner passes that orientation per segment.
    (A movement whose relative pitch reaches ±90° meets the singularity again; the
    BROAD angles, which have none, are the robust complement.) The default,
    identity, gives the absolute angles.

    Why unwrap and wrap: a yaw going from +179° to −179° is a 2° move, not 358°.
    Unwrapping keeps each angle series continuous (as :func:`euler_angles` returns
    them, for plots); wrapping the difference makes an error of +181° count as
    −179°. The wrap alone already keeps a ±180° crossing from counting as 360°.
    """
    e = _quats("q_est", q_est)
    r = _quats("q_ref", q_ref)
    _same_length(q_est=e, q_ref=r)
    return wrap_angle(euler_angles(e, q_ref0) - euler_angles(r, q_ref0))


def rms_euler_angle_errors(
    q_est: ArrayLike,
    q_ref: ArrayLike,
    q_ref0: ArrayLike = quat.IDENTITY,
    mask: ArrayLike | None = None,
) -> FloatArray:
    """RMS of :func:`euler_angle_errors` per axis, (3,) rad (about x, y, z).

    Only the masked samples are converted and unwrapped, so invalid samples (NaN
    truth, for example) outside the mask cannot spoil the unwrapping of later ones.
    """
    e = _quats("q_est", q_est)
    r = _quats("q_ref", q_ref)
    m = _mask(mask, _same_length(q_est=e, q_ref=r))
    return np.asarray(rms(euler_angle_errors(e[m], r[m], q_ref0)))


# -- positions -----------------------------------------------------------------------


def position_error(p_est: ArrayLike, p_ref: ArrayLike) -> FloatArray:
    """Per-sample error vectors ``p_est − p_ref`` (N, 3), metres."""
    e = _vectors("p_est", p_est)
    r = _vectors("p_ref", p_ref)
    _same_length(p_est=e, p_ref=r)
    return e - r


def position_error_norm(p_est: ArrayLike, p_ref: ArrayLike) -> FloatArray:
    """Per-sample 3D error distance ``|p_est − p_ref|`` (N,), metres."""
    return np.linalg.norm(position_error(p_est, p_ref), axis=1)


def rms_position_error(p_est: ArrayLike, p_ref: ArrayLike, mask: ArrayLike | None = None) -> float:
    """RMS of the 3D error distance, metres."""
    return float(rms(position_error_norm(p_est, p_ref), mask))


def rms_position_error_per_axis(
    p_est: ArrayLike, p_ref: ArrayLike, mask: ArrayLike | None = None
) -> FloatArray:
    """RMS of the error along each world axis, (3,) metres."""
    return np.asarray(rms(position_error(p_est, p_ref), mask))


def position_drift(
    t: ArrayLike, p_est: ArrayLike, p_ref: ArrayLike, mask: ArrayLike | None = None
) -> float:
    """Drift: least-squares slope of the 3D error distance against time, m/s."""
    return slope(t, position_error_norm(p_est, p_ref), mask)


def angle_drift(
    t: ArrayLike, q_est: ArrayLike, q_ref: ArrayLike, mask: ArrayLike | None = None
) -> float:
    """Drift: least-squares slope of the total angle error against time, rad/s."""
    return slope(t, total_angle_error(q_est, q_ref), mask)


def pearson_per_axis(
    p_est: ArrayLike, p_ref: ArrayLike, mask: ArrayLike | None = None, *, atol: float = 1e-12
) -> FloatArray:
    """Pearson correlation of estimate and truth along each axis, (3,).

    An axis is NaN when fewer than two samples are selected or when either signal
    is constant on it (standard deviation ≤ ``atol``, in the signals' units, so that
    rounding noise on a truly constant coordinate does not yield a meaningless r).
    """
    e = _vectors("p_est", p_est)
    r = _vectors("p_ref", p_ref)
    n = _same_length(p_est=e, p_ref=r)
    m = _mask(mask, n)
    e, r = e[m], r[m]
    out = np.full(e.shape[1], np.nan)
    if e.shape[0] < 2:
        return out
    ec = e - e.mean(axis=0)
    rc = r - r.mean(axis=0)
    se = np.sqrt(np.mean(ec**2, axis=0))
    sr = np.sqrt(np.mean(rc**2, axis=0))
    ok = (se > atol) & (sr > atol)
    cov = np.mean(ec * rc, axis=0)
    out[ok] = np.clip(cov[ok] / (se[ok] * sr[ok]), -1.0, 1.0)
    return out


def mean_correlation(
    p_est: ArrayLike, p_ref: ArrayLike, mask: ArrayLike | None = None, *, atol: float = 1e-12
) -> float:
    """Mean of :func:`pearson_per_axis` over the axes where it is defined.

    A constant axis (for example the lateral coordinate of a movement in a vertical
    plane) is left out of the mean rather than making it NaN; NaN only if no axis is
    defined.
    """
    r = pearson_per_axis(p_est, p_ref, mask, atol=atol)
    ok = np.isfinite(r)
    return float(np.mean(r[ok])) if ok.any() else float("nan")


def relative_displacement(
    p_est: ArrayLike, p_ref: ArrayLike, p_origin: ArrayLike | None = None
) -> FloatArray:
    """Per-sample ΔD/D = ``|p_est − p_ref| / |p_ref − p_origin| · 100``, percent (N,).

    Zhou & Hu's Table I measure: the displacement of the estimated joint from the
    true one over the true joint's distance ``D`` from ``p_origin`` (the shoulder;
    ``None`` = the world origin, where the body models put it). ``p_origin`` is (3,)
    or (N, 3) metres. A sample with ``D = 0`` gives NaN.
    """
    e = _vectors("p_est", p_est)
    r = _vectors("p_ref", p_ref)
    n = _same_length(p_est=e, p_ref=r)
    o = np.zeros(3) if p_origin is None else np.asarray(p_origin, dtype=float)
    if o.shape not in ((3,), (n, 3)):
        raise InputDataError(f"p_origin must have shape (3,) or ({n}, 3), got {o.shape}")
    dist = np.linalg.norm(r - o, axis=-1)
    disp = np.linalg.norm(e - r, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(dist > 0.0, 100.0 * disp / np.where(dist > 0.0, dist, 1.0), np.nan)


def mean_sd(x: ArrayLike, mask: ArrayLike | None = None) -> tuple[float, float]:
    """Mean and sample SD (``ddof=1``) of the finite masked values of ``x`` (N,).

    NaN mean without a finite value, NaN SD with fewer than two.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise InputDataError(f"values must have shape (N,), got {a.shape}")
    sel = a[_mask(mask, a.shape[0])]
    sel = sel[np.isfinite(sel)]
    mean = float(np.mean(sel)) if sel.shape[0] else float("nan")
    sd = float(np.std(sel, ddof=1)) if sel.shape[0] > 1 else float("nan")
    return mean, sd


def speed(t: ArrayLike, p: ArrayLike) -> FloatArray:
    """Per-sample speed ``|dp/dt|`` (N,), m/s, by central differences (one-sided at the ends).

    NaN for fewer than two samples.
    """
    tt = np.asarray(t, dtype=float)
    pp = _vectors("p", p)
    if tt.shape != (pp.shape[0],):
        raise InputDataError(f"time must have shape ({pp.shape[0]},), got {tt.shape}")
    if pp.shape[0] < 2:
        return np.full(pp.shape[0], np.nan)
    return np.linalg.norm(np.gradient(pp, tt, axis=0), axis=1)


def mean_speed(t: ArrayLike, p: ArrayLike, mask: ArrayLike | None = None) -> float:
    """Mean of :func:`speed` over the masked samples, m/s (non-finite speeds left out)."""
    return mean_sd(speed(t, p), mask)[0]


def wilcoxon_per_axis(
    p_est: ArrayLike, p_ref: ArrayLike, mask: ArrayLike | None = None, *, atol: float = 1e-12
) -> FloatArray:
    """Two-sided Wilcoxon signed-rank p of estimate vs truth along each axis, (3,).

    The test is :func:`fusionlab.analysis.stats.paired_wilcoxon` on the masked samples of one
    coordinate (p = 1 when every difference is zero, NaN over no samples). A
    difference of at most ``atol`` (metres) counts as zero, as the test discards
    zeros: rounding residues of an exact estimate (1e-16 m) share a sign often
    enough to look "significant" otherwise. It is the
    test the paper applies to estimated vs optical joint positions (reporting
    p > 0.05), and the same caveat applies: the samples of one trial are serially
    correlated, not independent, so the test's effective sample size is far smaller
    than the sample count and the p-values are anti-conservative (too small when
    there is a difference, though "p > 0.05" is then also weaker evidence of
    agreement than it looks: a large p only says that the error has no consistent
    sign, never that it is small).
    """
    from .stats import paired_wilcoxon

    e = _vectors("p_est", p_est)
    r = _vectors("p_ref", p_ref)
    m = _mask(mask, _same_length(p_est=e, p_ref=r))
    d = e[m] - r[m]
    d[np.abs(d) <= atol] = 0.0
    return np.array([paired_wilcoxon(d[:, i], np.zeros(d.shape[0])).p_value for i in range(3)])


# -- the arm evaluation ------------------------------------------------------------------


@dataclass(frozen=True)
class MetricValue:
    """One number of an evaluation.

    Attributes
    ----------
    target:
        What it is about: a segment (``"upper_arm"``, ``"forearm"``) or a joint
        (``"elbow"``, ``"wrist"``).
    metric:
        Metric name, a key of :data:`METRICS`.
    value:
        The value (NaN when undefined, e.g. over no samples).
    unit:
        Unit of ``value`` (``"deg"``, ``"deg/s"``, ``"m"``, ``"m/s"``, ``"1"``, ``"%"``,
        ``"p"`` for a p-value).
    """

    target: str
    metric: str
    value: float
    unit: str


@dataclass(frozen=True)
class MetricInfo:
    """Description of a metric name: its unit, what it applies to and what it means."""

    unit: str
    applies_to: Literal["segment", "joint", "reference"]
    description: str
    #: ``False`` for metrics that are not errors (a property of the reference such
    #: as ``wrist_speed``, or a p-value): reported, never put through paired tests.
    compared: bool = True


_S: Literal["segment"] = "segment"
_J: Literal["joint"] = "joint"
_R: Literal["reference"] = "reference"
_REL = "relative to the starting pose"

#: metric name -> :class:`MetricInfo`, in report order.
METRICS: Mapping[str, MetricInfo] = MappingProxyType(
    {
        "rms_angle_x": MetricInfo(
            "deg", _S, f"RMS error of the ZYX Euler angle about x (roll), {_REL}."
        ),
        "rms_angle_y": MetricInfo(
            "deg", _S, f"RMS error of the ZYX Euler angle about y (pitch), {_REL}."
        ),
        "rms_angle_z": MetricInfo(
            "deg", _S, f"RMS error of the ZYX Euler angle about z (yaw), {_REL}."
        ),
        "rms_inclination": MetricInfo("deg", _S, "RMS inclination error (BROAD), heading-free."),
        "rms_heading": MetricInfo("deg", _S, "RMS heading error about the world vertical (BROAD)."),
        "rms_total": MetricInfo("deg", _S, "RMS total orientation error angle (BROAD)."),
        "drift_angle": MetricInfo("deg/s", _S, "Least-squares slope of the total angle error."),
        "rms_relative_heading": MetricInfo(
            "deg", _J, "Per joint (elbow: upper arm–forearm, shoulder: trunk–upper arm): RMS of the "
            "child segment's heading error minus the parent's, about the world vertical."
        ),
        "joint_axis_error": MetricInfo(
            "deg", _J, "Per joint, for a joint-constraint method that estimated its axes: the larger "
            "angle between an estimated and the true axis, sign ignored."
        ),
        "rms_position": MetricInfo("m", _J, "RMS of the 3D joint position error distance."),
        "rms_position_x": MetricInfo("m", _J, "RMS joint position error along world x (east)."),
        "rms_position_y": MetricInfo("m", _J, "RMS joint position error along world y (north)."),
        "rms_position_z": MetricInfo("m", _J, "RMS joint position error along world z (up)."),
        "drift_position": MetricInfo("m/s", _J, "Least-squares slope of the 3D position error."),
        "correlation": MetricInfo(
            "1", _J, "Pearson r of estimated vs true position, mean over non-constant axes."
        ),
        "relative_displacement": MetricInfo(
            "%", _J, "Mean over samples of ΔD/D = |p_est − p_true| / |p_true − p_shoulder| · 100 "
            "(Zhou & Hu Table I)."
        ),
        "relative_displacement_sd": MetricInfo(
            "%", _J, "SD over samples (ddof=1) of ΔD/D, the per-trial spread (Table I)."
        ),
        "wrist_speed": MetricInfo(
            "m/s", _J, "Wrist only: mean true wrist speed over the scored samples (the speed simulated).",
            compared=False,
        ),
        "path_correlation": MetricInfo(
            "1", _J, "Wrist only, with a designed path in the truth ('wrist_path'): Pearson r of the "
            "estimated wrist vs the designed path, mean over non-constant axes."
        ),
        "wilcoxon_truth_p": MetricInfo(
            "p", _J, "Smallest over x, y, z of the two-sided Wilcoxon signed-rank p of estimated vs "
            "true coordinates over the samples (anti-conservative: samples are serially correlated).",
            compared=False,
        ),
        "alignment_world": MetricInfo(
            "deg", _R, "Per sensor: angle of the fitted rotation of the reference's world into the "
            "estimate's (the world heading with a body model).", compared=False,
        ),
        "alignment_sensor": MetricInfo(
            "deg", _R, "Per sensor: angle of the fitted sensor-to-segment (or -marker) rotation.",
            compared=False,
        ),
        "alignment_residual": MetricInfo(
            "deg", _R, "Per sensor: RMS angle between estimate and aligned reference on the fit samples.",
            compared=False,
        ),
        "alignment_excitation": MetricInfo(
            "1", _R, "Per sensor: how well the fit samples' motion separates world heading from mount "
            "(0 none, 1 fully).", compared=False,
        ),
        "calibration_window": MetricInfo(
            "s", _R, "Span of the samples the mounts and headings were fitted on.", compared=False,
        ),
        "clock_offset": MetricInfo(
            "ms", _R, "Optical reference: IMU time − optical time found by cross-correlating |ω|.",
            compared=False,
        ),
        "sync_correlation": MetricInfo(
            "1", _R, "Optical reference: correlation of the gyroscopes' and the clusters' |ω| at the "
            "offset (mean over the sensors).", compared=False,
        ),
        "cluster_residual": MetricInfo(
            "mm", _R, "Optical reference, per segment: RMS residual of the rigid cluster fit.",
            compared=False,
        ),
    }
)

#: Truth joint holding the designed path point of a path-following motion, world metres.
WRIST_PATH = "wrist_path"


def _valid_mask(n: int, first: int, valid: ArrayLike | None) -> BoolArray:
    if not 0 <= first <= n:
        raise InputDataError(f"first={first} is outside 0..{n}")
    m = np.arange(n) >= first
    if valid is not None:
        v = np.asarray(valid, dtype=bool)
        if v.shape != (n,):
            raise InputDataError(f"truth.valid must have shape ({n},), got {v.shape}")
        m &= v
    return m


_DEG = 180.0 / np.pi


def _orientation_metrics(
    target: str,
    q_est: FloatArray,
    q_ref: FloatArray,
    mask: BoolArray,
    t: FloatArray | None,
    ref0: ArrayLike | None,
) -> list[MetricValue]:
    """Segment metrics of one target; Euler angles only with ``ref0``, drift only with ``t``."""
    values: list[tuple[str, float]] = []
    if ref0 is not None:
        euler = rms_euler_angle_errors(q_est, q_ref, ref0, mask) * _DEG
        values += [("rms_angle_x", euler[0]), ("rms_angle_y", euler[1]), ("rms_angle_z", euler[2])]
    # one error quaternion for the three splits and the drift (as the rms_* functions)
    error = error_quaternion(q_est, q_ref)
    total = _total_angle(error)
    values += [
        ("rms_inclination", float(rms(_inclination(error), mask)) * _DEG),
        ("rms_heading", float(rms(_heading(error), mask)) * _DEG),
        ("rms_total", float(rms(total, mask)) * _DEG),
    ]
    if t is not None:
        values.append(("drift_angle", slope(t, total, mask) * _DEG))
    return [MetricValue(target, m, float(v), METRICS[m].unit) for m, v in values]


def _time(time: ArrayLike) -> FloatArray:
    t = np.asarray(time, dtype=float)
    if t.ndim != 1:
        raise InputDataError(f"time must have shape (N,), got {t.shape}")
    return t


def _finite(mask: BoolArray, a: FloatArray) -> BoolArray:
    """``mask`` where ``a`` (N, k) has no NaN: a reference gap leaves that target's sample out."""
    return mask & np.all(np.isfinite(a), axis=1)


def _position_metrics(p_est: FloatArray, p_ref: FloatArray, mask: BoolArray, t: FloatArray,
                      origin: FloatArray | None) -> list[tuple[str, float]]:
    """The position metrics of one target in report order (ΔD/D with D from ``origin``)."""
    axes = rms_position_error_per_axis(p_est, p_ref, mask)
    rel_mean, rel_sd = mean_sd(relative_displacement(p_est, p_ref, origin), mask)
    return [
        ("rms_position", rms_position_error(p_est, p_ref, mask)),
        ("rms_position_x", axes[0]),
        ("rms_position_y", axes[1]),
        ("rms_position_z", axes[2]),
        ("drift_position", position_drift(t, p_est, p_ref, mask)),
        ("correlation", mean_correlation(p_est, p_ref, mask)),
        ("relative_displacement", rel_mean),
        ("relative_displacement_sd", rel_sd),
    ]


def _wilcoxon(p_est: FloatArray, p_ref: FloatArray, mask: BoolArray) -> tuple[str, float]:
    p_axes = wilcoxon_per_axis(p_est, p_ref, mask)
    p_axes = p_axes[np.isfinite(p_axes)]
    return "wilcoxon_truth_p", float(np.min(p_axes)) if p_axes.size else float("nan")


def evaluate_arm(
    truth: GroundTruth,
    pose: Pose,
    reference: Mapping[str, ArrayLike],
    time: ArrayLike,
    first: int = 0,
    *,
    origin: str | None = None,
) -> list[MetricValue]:
    """All arm metrics of one body-model output against the ground truth.

    Parameters
    ----------
    truth:
        The recording's :class:`fusionlab.recording.GroundTruth`
        (``segment_orientations`` (N, 4), ``joint_positions`` (N, 3) m, ``valid``).
    pose:
        The body model's :class:`fusionlab.kinematics.Pose` over the same N samples.
    reference:
        segment name -> (4,) declared starting-pose orientation (segment→world), the
        reference of the Euler-angle errors (see :func:`euler_angle_errors`); for
        example ``UpperLimb.starting_orientations()``. A segment missing here uses
        the identity.
    time:
        (N,) seconds.
    first:
        Index of the first sample evaluated (the end of the still period). The
        samples used are ``k >= first`` where ``truth.valid`` (if given) is true and
        the target's own truth is finite (a gap in an optical reference).
    origin:
        ``None`` (default): positions are compared as they are (world frame, the
        body model's shoulder at the origin). ``"shoulder"``: relative to the
        shoulder joint centre — ``p − p_shoulder`` of the truth against the same of
        the pose (the pose's ``"shoulder"``, else the origin), for a reference whose
        world origin means nothing to the body model (an optical lab).

    Returns
    -------
    A list of :class:`MetricValue`: for each segment in :data:`SEGMENT_TARGETS`
    present in both truth and pose, the seven segment metrics of :data:`METRICS`
    (deg, deg/s); for each joint of :data:`JOINT_SEGMENTS` whose two segments both
    have, ``rms_relative_heading`` (deg, :func:`relative_heading_error`); for each joint in :data:`JOINT_TARGETS` present in both, the
    position metrics (m, m/s, 1), ``relative_displacement`` and its ``_sd`` (%,
    ΔD/D with D the true joint's distance from the true shoulder,
    ``truth.joint_positions["shoulder"]``, or the origin without one) and
    ``wilcoxon_truth_p`` (p); for the wrist also ``wrist_speed`` (m/s, from the
    true wrist) and, when the truth has a designed path :data:`WRIST_PATH`,
    ``path_correlation``. When both truth and pose have a ``"trunk"`` and the truth
    a shoulder, the same position metrics of the elbow and the wrist relative to
    the shoulder in the trunk's frame, ``R_trunkᵀ (p − p_shoulder)`` of each
    (targets :data:`TRUNK_FRAME_TARGETS`; axes x, y, z are the trunk's). Targets the
    truth (or the pose) lacks are skipped.
    """
    t = _time(time)
    mask = _valid_mask(t.shape[0], int(first), truth.valid)
    out: list[MetricValue] = []
    for seg in SEGMENT_TARGETS:
        if seg not in truth.segment_orientations or seg not in pose.segment_orientations:
            continue
        q_ref = _quats(f"truth.segment_orientations[{seg!r}]", truth.segment_orientations[seg])
        q_est = _quats(f"pose.segment_orientations[{seg!r}]", pose.segment_orientations[seg])
        _same_length(truth=q_ref, pose=q_est, time=t)
        ref0 = reference.get(seg, quat.IDENTITY)
        out += _orientation_metrics(seg, q_est, q_ref, _finite(mask, q_ref), t, ref0)

    for joint, (parent, child) in JOINT_SEGMENTS.items():
        if not all(s in truth.segment_orientations and s in pose.segment_orientations for s in (parent, child)):
            continue
        ref = {s: _quats(f"truth.segment_orientations[{s!r}]", truth.segment_orientations[s]) for s in (parent, child)}
        est = {s: _quats(f"pose.segment_orientations[{s!r}]", pose.segment_orientations[s]) for s in (parent, child)}
        m = _finite(_finite(mask, ref[parent]), ref[child])
        with np.errstate(invalid="ignore"):
            rel = relative_heading_error(est[parent], ref[parent], est[child], ref[child])
        out.append(MetricValue(joint, "rms_relative_heading", float(rms(rel, m)) * _DEG, "deg"))

    shoulder = truth.joint_positions.get("shoulder")
    if shoulder is not None:
        shoulder = _vectors("truth.joint_positions['shoulder']", shoulder)
        _same_length(shoulder=shoulder, time=t)
    if origin not in (None, "shoulder"):
        raise InputDataError(f"origin must be None or 'shoulder', got {origin!r}")
    if origin == "shoulder" and shoulder is None:
        raise InputDataError("positions are to be scored relative to the shoulder, and the truth has no "
                             "shoulder joint centre")
    pose_shoulder = pose.joint_positions.get("shoulder")
    est_origin = np.zeros(3) if pose_shoulder is None else np.asarray(pose_shoulder, dtype=float)
    trunk = ("trunk" in truth.segment_orientations and "trunk" in pose.segment_orientations
             and shoulder is not None)
    for joint in JOINT_TARGETS:
        if joint not in truth.joint_positions or joint not in pose.joint_positions:
            continue
        p_ref = _vectors(f"truth.joint_positions[{joint!r}]", truth.joint_positions[joint])
        p_est = _vectors(f"pose.joint_positions[{joint!r}]", pose.joint_positions[joint])
        _same_length(truth=p_ref, pose=p_est, time=t)
        d_origin = shoulder  # ΔD/D: D is the true joint's distance from the true shoulder
        if origin == "shoulder":
            p_ref, p_est, d_origin = p_ref - shoulder, p_est - est_origin, None
        m = _finite(mask, p_ref)
        values = _position_metrics(p_est, p_ref, m, t, d_origin)
        if joint == "wrist":
            values.append(("wrist_speed", mean_speed(t, p_ref, m)))
            if WRIST_PATH in truth.joint_positions:
                path = _vectors(f"truth.joint_positions[{WRIST_PATH!r}]", truth.joint_positions[WRIST_PATH])
                _same_length(truth=path, time=t)
                values.append(("path_correlation", mean_correlation(p_est, path, m)))
        values.append(_wilcoxon(p_est, p_ref, m))
        out += [MetricValue(joint, k, float(v), METRICS[k].unit) for k, v in values]
        if trunk:
            assert shoulder is not None
            q_t_ref = _quats("truth.segment_orientations['trunk']", truth.segment_orientations["trunk"])
            q_t_est = _quats("pose.segment_orientations['trunk']", pose.segment_orientations["trunk"])
            rel_ref = p_ref if origin == "shoulder" else p_ref - shoulder
            rel_est = p_est if origin == "shoulder" else p_est - est_origin
            with np.errstate(invalid="ignore"):
                in_ref = quat.rotate(quat.conjugate(q_t_ref), rel_ref)
            in_est = quat.rotate(quat.conjugate(quat.normalize(q_t_est)), rel_est)
            tm = _finite(mask, in_ref)
            values = _position_metrics(in_est, in_ref, tm, t, None) + [_wilcoxon(in_est, in_ref, tm)]
            out += [MetricValue(joint + TRUNK_FRAME_SUFFIX, k, float(v), METRICS[k].unit) for k, v in values]
    return out


def evaluate_orientations(
    truth: GroundTruth,
    estimates: Mapping[str, ArrayLike],
    *,
    first: int = 0,
    time: ArrayLike | None = None,
) -> list[MetricValue]:
    """Orientation-only metrics of estimated *sensor* orientations (no body model).

    Parameters
    ----------
    truth:
        Ground truth with ``sensor_orientations`` (N, 4) per sensor and optional
        ``valid``.
    estimates:
        sensor name -> (N, 4) estimated sensor→world quaternions.
    first:
        First sample evaluated; samples ``k >= first`` where ``truth.valid`` holds.
    time:
        (N,) seconds; when given, ``drift_angle`` is reported too.

    Returns
    -------
    For each sensor present in both ``estimates`` and ``truth.sensor_orientations``
    (in the order of ``estimates``): ``rms_inclination``, ``rms_heading``,
    ``rms_total`` (deg) and, with ``time``, ``drift_angle`` (deg/s). No Euler-angle
    errors: a sensor has no declared reference pose to keep them off gimbal lock.
    """
    out: list[MetricValue] = []
    t = None if time is None else _time(time)
    for name, q in estimates.items():
        if name not in truth.sensor_orientations:
            continue
        q_ref = _quats(f"truth.sensor_orientations[{name!r}]", truth.sensor_orientations[name])
        q_est = _quats(f"estimates[{name!r}]", q)
        n = _same_length(truth=q_ref, estimate=q_est)
        if t is not None:
            _same_length(truth=q_ref, time=t)
        mask = _valid_mask(n, int(first), truth.valid)
        out += _orientation_metrics(name, q_est, q_ref, mask, t, None)
    return out


__all__ = [
    "JOINT_SEGMENTS",
    "JOINT_TARGETS",
    "METRICS",
    "SEGMENT_TARGETS",
    "TRUNK_FRAME_SUFFIX",
    "TRUNK_FRAME_TARGETS",
    "WRIST_PATH",
    "MetricInfo",
    "MetricValue",
    "angle_drift",
    "error_quaternion",
    "euler_angle_errors",
    "euler_angles",
    "evaluate_arm",
    "evaluate_orientations",
    "heading_error",
    "inclination_error",
    "mean_correlation",
    "mean_sd",
    "mean_speed",
    "pearson_per_axis",
    "position_drift",
    "position_error",
    "position_error_norm",
    "relative_displacement",
    "relative_heading_error",
    "rms",
    "rms_euler_angle_errors",
    "rms_heading_error",
    "rms_inclination_error",
    "rms_position_error",
    "rms_position_error_per_axis",
    "rms_total_angle_error",
    "signed_heading_error",
    "slope",
    "speed",
    "total_angle_error",
    "wilcoxon_per_axis",
    "wrap_angle",
]
