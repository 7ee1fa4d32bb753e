"""Reference-frame alignment: q_est ≈ q_w ⊗ q_ref ⊗ q_s."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis import metrics
from fusionlab.analysis.alignment import (
    FrameAlignment,
    align_frames,
    align_heading,
    apply_alignment,
)
from fusionlab.errors import InputDataError, ParameterError

RATE = 100.0


def _motion(n: int = 3000) -> np.ndarray:
    """A reference rotating about all three axes (marker cluster → mocap world)."""
    t = np.arange(n) / RATE
    rv = np.stack(
        [0.8 * np.sin(0.7 * t), 0.6 * np.sin(1.1 * t + 1.0), 1.5 * np.sin(0.3 * t + 2.0)], 1
    )
    return quat.from_rotvec(rv)


def _noise(n: int, deg: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return quat.from_rotvec(rng.normal(scale=math.radians(deg), size=(n, 3)))


def _deg(p, q) -> float:
    return math.degrees(float(quat.angle_between(p, q)))


Q_W = quat.normalize(np.array([0.3, -0.5, 0.7, 0.2]))
Q_S = quat.normalize(np.array([-0.6, 0.1, 0.4, 0.5]))


def test_recovers_known_rotations_under_noise():
    q_ref = _motion()
    noise = _noise(len(q_ref), 0.5, seed=1)
    q_est = quat.multiply(noise, quat.multiply(Q_W, quat.multiply(q_ref, Q_S)))
    a = align_frames(q_est, q_ref)
    assert isinstance(a, FrameAlignment)
    assert a.converged and 1 < a.iterations < 500
    assert _deg(a.q_w, Q_W) < 0.1 and _deg(a.q_s, Q_S) < 0.1
    assert a.q_w[0] >= 0 and a.q_s[0] >= 0
    # residual is the noise: RMS of a 3-D Gaussian rotation vector, sqrt(3)·0.5°
    assert a.residual_rms_deg == pytest.approx(math.sqrt(3) * 0.5, rel=0.05)
    assert a.n == len(q_ref) and a.excitation > 0.2
    # sign flips of either series change nothing
    flipped = q_est * np.where(np.arange(len(q_est)) % 3 == 0, -1.0, 1.0)[:, None]
    b = align_frames(flipped, -q_ref)
    assert _deg(b.q_w, a.q_w) < 1e-6 and _deg(b.q_s, a.q_s) < 1e-6


def test_noise_free_recovery_is_exact():
    q_ref = _motion(1000)
    q_est = quat.multiply(Q_W, quat.multiply(q_ref, Q_S))
    a = align_frames(q_est, q_ref)
    assert _deg(a.q_w, Q_W) < 1e-6 and _deg(a.q_s, Q_S) < 1e-6
    assert a.residual_rms < 1e-8
    np.testing.assert_allclose(quat.angle_between(a.apply(q_ref), q_est), 0.0, atol=1e-7)


def test_no_misalignment_gives_identity():
    q_ref = _motion(1500)
    a = align_frames(q_ref, q_ref)
    assert _deg(a.q_w, quat.IDENTITY) < 1e-9 and _deg(a.q_s, quat.IDENTITY) < 1e-9
    assert a.residual_rms < 1e-12
    noisy = quat.multiply(_noise(1500, 1.0, seed=2), q_ref)
    b = align_frames(noisy, q_ref)
    assert _deg(b.q_w, quat.IDENTITY) < 0.1 and _deg(b.q_s, quat.IDENTITY) < 0.1


def test_heading_only_variant_for_a_6d_like_estimate():
    q_ref = _motion()
    q_z = quat.from_rotvec([0.0, 0.0, math.radians(-130.0)])
    # a 6D estimate: correct vertical, arbitrary heading, sensor misaligned with markers
    true = quat.multiply(q_z, quat.multiply(q_ref, Q_S))
    q_est = quat.multiply(_noise(len(q_ref), 0.5, seed=3), true)
    a = align_heading(q_est, q_ref)
    assert a.world == "heading" and a.converged
    assert a.q_w[1] == 0.0 and a.q_w[2] == 0.0
    assert _deg(a.q_w, q_z) < 0.1 and _deg(a.q_s, Q_S) < 0.1
    aligned = a.apply(q_ref)
    assert math.degrees(metrics.rms(metrics.total_angle_error(q_est, aligned))) < 1.0
    # the full variant finds the same rotations here
    full = align_frames(q_est, q_ref)
    assert _deg(full.q_w, q_z) < 0.1
    # the heading variant cannot absorb a tilt between the world frames
    tilted = quat.multiply(quat.from_rotvec([0.3, 0.0, 0.0]), q_est)
    assert align_heading(tilted, q_ref).residual_rms_deg > 5.0
    assert align_frames(tilted, q_ref).residual_rms_deg < 1.0


def test_single_rotation_estimated_in_closed_form():
    q_ref = _motion(800)
    only_world = quat.multiply(Q_W, q_ref)
    a = align_frames(only_world, q_ref, sensor=False)
    assert a.iterations == 1 and a.excitation == 1.0
    assert _deg(a.q_w, Q_W) < 1e-6 and np.array_equal(a.q_s, quat.IDENTITY)
    only_sensor = quat.multiply(q_ref, Q_S)
    b = align_frames(only_sensor, q_ref, world="none")
    assert _deg(b.q_s, Q_S) < 1e-6 and np.array_equal(b.q_w, quat.IDENTITY)
    q_z = quat.from_rotvec([0.0, 0.0, 2.0])
    c = align_heading(quat.multiply(q_z, q_ref), q_ref, sensor=False)
    assert _deg(c.q_w, q_z) < 1e-6


def test_rotation_about_one_axis_is_flagged_as_ambiguous():
    n = 2000
    t = np.arange(n) / RATE
    axis_motion = quat.from_rotvec(np.outer(1.5 * np.sin(0.4 * t), [0.0, 0.0, 1.0]))
    q_ref = quat.multiply(axis_motion, quat.from_rotvec([0.3, 0.2, 0.0]))
    q_est = quat.multiply(Q_W, quat.multiply(q_ref, Q_S))
    a = align_frames(q_est, q_ref)
    assert a.excitation < 0.05
    # the fit is still exact on this trial, although q_w, q_s are one of a family
    assert a.residual_rms < 1e-8
    np.testing.assert_allclose(quat.angle_between(a.apply(q_ref), q_est), 0.0, atol=1e-7)
    assert _deg(a.q_w, Q_W) > 1.0
    # no rotation at all: q_w stays the identity, everything goes into q_s
    still = np.tile(quat.from_rotvec([0.3, 0.2, 0.1]), (500, 1))
    s = align_frames(quat.multiply(Q_W, quat.multiply(still, Q_S)), still)
    assert s.excitation == 0.0 and _deg(s.q_w, quat.IDENTITY) < 1e-9 and s.residual_rms < 1e-8


def test_mask_and_non_finite_rows_are_left_out():
    q_ref = _motion(1200)
    q_est = quat.multiply(Q_W, quat.multiply(q_ref, Q_S))
    corrupt = q_est.copy()
    corrupt[100:300] = quat.from_rotvec([2.0, 0.0, 0.0])  # wrong, but masked out
    corrupt[400] = np.nan  # non-finite: always left out
    ref = q_ref.copy()
    ref[500] = np.inf
    mask = np.ones(len(q_ref), dtype=bool)
    mask[100:300] = False
    a = align_frames(corrupt, ref, mask)
    assert a.n == 1200 - 200 - 2
    assert _deg(a.q_w, Q_W) < 1e-6 and _deg(a.q_s, Q_S) < 1e-6
    out = apply_alignment(ref, a)
    assert out.shape == (1200, 4) and not np.all(np.isfinite(out[500]))
    assert apply_alignment(q_ref[0], a).shape == (4,)


def test_bad_inputs_raise():
    q = _motion(10)
    with pytest.raises(InputDataError, match="shape"):
        align_frames(q[:, :3], q)
    with pytest.raises(InputDataError, match="sample counts"):
        align_frames(q, q[:5])
    with pytest.raises(InputDataError, match="mask"):
        align_frames(q, q, np.ones(10))
    with pytest.raises(InputDataError, match="no sample"):
        align_frames(q, q, np.zeros(10, dtype=bool))
    with pytest.raises(ParameterError, match="nothing to estimate"):
        align_frames(q, q, world="none", sensor=False)
    with pytest.raises(ParameterError, match="world"):
        align_frames(q, q, world="tilt")  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        align_frames(q, q, max_iterations=0)
    with pytest.raises(ParameterError):
        align_frames(q, q, tolerance=-1.0)


# -- on a BROAD trial --------------------------------------------------------------


@pytest.fixture(scope="module")
def broad_stretch():
    """20 s of BROAD trial 02 (slow rotations) with a 9D Madgwick estimate."""
    from fusionlab.data import broad_sample_trials
    from fusionlab.estimators.ahrs_filters import AhrsMadgwick
    from fusionlab.sources.broad import load_broad_trial

    path = next(p for p in broad_sample_trials() if p.name.startswith("02_"))
    rec = load_broad_trial(path)
    imu = rec.sensors["imu"]
    valid = rec.truth.valid
    q = rec.truth.sensor_orientations["imu"]
    i0 = int(np.argmax(valid))
    s = slice(i0, i0 + int(20 * rec.rate))
    est9 = AhrsMadgwick(use_magnetometer=True).estimate(
        imu.gyr[s], imu.acc[s], imu.mag[s], rate=rec.rate, q0=q[i0])
    # a 6D estimate started with a 60° heading error it can never correct
    q0 = quat.multiply(quat.from_rotvec([0.0, 0.0, math.radians(60.0)]), q[i0])
    est6 = AhrsMadgwick(use_magnetometer=False).estimate(
        imu.gyr[s], imu.acc[s], rate=rec.rate, q0=q0)
    return est9, est6, q[s], valid[s]


def _total_deg(est, ref, mask) -> float:
    return math.degrees(metrics.rms(metrics.total_angle_error(est, ref), mask))


def test_broad_is_pre_aligned(broad_stretch):
    est9, _, ref, mask = broad_stretch
    a = align_frames(est9, ref, mask)
    assert a.converged
    assert _deg(a.q_w, quat.IDENTITY) < 2.5 and _deg(a.q_s, quat.IDENTITY) < 2.5
    assert a.residual_rms_deg <= _total_deg(est9, ref, mask) + 1e-9


def test_alignment_undoes_a_deliberately_rotated_reference(broad_stretch):
    est9, _, ref, mask = broad_stretch
    unrotated = _total_deg(est9, ref, mask)
    assert unrotated < 3.0
    q_w = quat.from_rotvec(np.radians([20.0, -30.0, 40.0]))
    q_s = quat.from_rotvec(np.radians([-25.0, 10.0, 35.0]))
    rotated = quat.multiply(quat.conjugate(q_w), quat.multiply(ref, quat.conjugate(q_s)))
    assert _total_deg(est9, rotated, mask) > 30.0
    a = align_frames(est9, rotated, mask)
    fixed = _total_deg(est9, a.apply(rotated), mask)
    assert fixed <= unrotated + 1e-6
    # the same as aligning the unrotated reference: the rotation is fully undone
    b = align_frames(est9, ref, mask)
    assert fixed == pytest.approx(_total_deg(est9, b.apply(ref), mask), abs=1e-6)
    assert _deg(quat.multiply(a.q_w, quat.conjugate(q_w)), b.q_w) < 1e-4


def test_heading_alignment_of_a_6d_estimate_on_broad(broad_stretch):
    _, est6, ref, mask = broad_stretch
    assert _total_deg(est6, ref, mask) > 50.0
    a = align_heading(est6, ref, mask, sensor=False)
    heading = math.degrees(2.0 * math.atan2(a.q_w[3], a.q_w[0]))
    assert heading == pytest.approx(60.0, abs=3.0)
    aligned = a.apply(ref)
    assert _total_deg(est6, aligned, mask) < 2.0
    # a heading rotation of the reference leaves the inclination error unchanged
    np.testing.assert_allclose(metrics.inclination_error(est6, aligned)[mask],
                               metrics.inclination_error(est6, ref)[mask], atol=1e-9)


def test_heading_variant_finds_the_profile_minimum_of_a_weak_window():
    # a short window that turns mostly about one axis: heading and mount trade off
    # along a shallow valley (alternating descent needed hundreds of sweeps here)
    rng = np.random.default_rng(12)
    n = 125
    axis = np.array([0.2, 0.1, 1.0])
    q_ref = quat.from_rotvec(np.cumsum(rng.normal(0, 0.01, (n, 3)) + 0.004 * axis, axis=0))
    q_z = quat.from_rotvec([0.0, 0.0, math.radians(35.0)])
    q_est = quat.multiply(_noise(n, 1.0, seed=13), quat.multiply(q_z, quat.multiply(q_ref, Q_S)))
    a = align_heading(q_est, q_ref)
    assert a.converged and a.iterations < 120

    def cost(psi):  # the cost with the mount at its best, for every heading at once
        q_w = quat.from_rotvec(np.asarray(psi, dtype=float).reshape(-1, 1) * np.array([0.0, 0.0, 1.0]))
        b = quat.multiply(quat.conjugate(quat.multiply(q_w[:, None], q_ref[None])), q_est[None])
        return n - np.linalg.eigvalsh(np.einsum("pni,pnj->pij", b, b))[:, -1]

    coarse = np.radians(np.arange(-180.0, 180.0, 0.1))
    near = coarse[int(np.argmin(cost(coarse)))]
    fine = near + np.radians(np.arange(-0.2, 0.2, 0.001))
    best = fine[int(np.argmin(cost(fine)))]
    found = 2.0 * math.atan2(a.q_w[3], a.q_w[0])
    assert abs(math.degrees(found - best)) < 0.002
    assert cost(found)[0] <= cost(best)[0] + 1e-12
