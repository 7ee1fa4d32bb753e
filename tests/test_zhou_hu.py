"""The Zhou & Hu complementary Kalman filter against ground truth it has to find."""

from __future__ import annotations

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.errors import InputDataError, ParameterError
from fusionlab.estimators.strapdown import Strapdown
from fusionlab.estimators.zhou_hu import (
    ZhouHuKF,
    accelerometer_inclination,
    apply_correction,
    error_update,
    inclination_residual,
    measurement_covariance,
    measurement_matrix,
    process_covariance,
)

G = 9.81
TILT = quat.from_euler_zyx([0.3, -0.2, 0.5])
BIAS = np.radians([0.5, 0.5, 0.0])


# -- ground truth generators --------------------------------------------------------



# The mechanism tests below (convergence from a large initial error, the iteration's
# effect, linear-acceleration rejection) were measured with a slow offset
# adaptation; with the faster default the offset estimate winds up more after a
# 20° start error, which is a tuning trade-off, not the mechanism under test.
SLOW_OFFSET = {"gyr_bias_std": 4e-4}

def still(rate: float, duration: float, q: np.ndarray = TILT) -> np.ndarray:
    n = int(round(duration * rate)) + 1
    return np.tile(q, (n, 1))


def smooth_rotation(rate: float, duration: float, amp_deg: float = 40.0) -> np.ndarray:
    """A smooth rotation about all three axes (ZYX angles are incommensurate sines)."""
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    a = np.radians(amp_deg)
    ang = np.stack(
        [
            a * np.sin(2 * np.pi * 0.31 * t + 0.3),
            0.8 * a * np.sin(2 * np.pi * 0.23 * t + 1.1),
            1.5 * a * np.sin(2 * np.pi * 0.17 * t),
        ],
        axis=1,
    )
    return quat.from_euler_zyx(ang)


def simulate(
    truth: np.ndarray,
    rate: float,
    *,
    seed: int,
    bias: np.ndarray | None = None,
    gyr_density: float = np.radians(0.1),
    acc_std: float = 0.02,
    lin_acc: np.ndarray | None = None,
):
    """IMU samples of the orientation sequence ``truth`` (N, 4), sensor→ENU.

    Gyro: the mean rate over each sample interval, ``to_rotvec(q_{k-1}* ⊗ q_k)·rate``,
    plus ``bias`` (rad/s) and white noise of density ``gyr_density`` (rad/s/√Hz,
    std ``gyr_density·sqrt(rate/2)`` per sample). Accelerometer: specific force
    ``R^T (lin_acc + [0, 0, g])`` plus white noise of std ``acc_std`` (m/s²).
    """
    rng = np.random.default_rng(seed)
    n = truth.shape[0]
    gyr = np.zeros((n, 3))
    gyr[1:] = quat.to_rotvec(quat.multiply(quat.conjugate(truth[:-1]), truth[1:])) * rate
    f_world = np.tile([0.0, 0.0, G], (n, 1))
    if lin_acc is not None:
        f_world = f_world + lin_acc
    acc = quat.rotate(quat.conjugate(truth), f_world)
    if bias is not None:
        gyr = gyr + bias
    gyr = gyr + gyr_density * np.sqrt(rate / 2) * rng.standard_normal((n, 3))
    acc = acc + acc_std * rng.standard_normal((n, 3))
    return gyr, acc


def inclination_error_deg(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    up = np.array([0.0, 0.0, 1.0])
    ze = quat.rotate(quat.conjugate(est), up)
    zt = quat.rotate(quat.conjugate(truth), up)
    return np.degrees(np.arccos(np.clip(np.sum(ze * zt, axis=-1), -1.0, 1.0)))


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


# -- the measurement model ----------------------------------------------------------


def random_state(rng: np.random.Generator, with_lin_acc: bool):
    q = quat.normalize(rng.standard_normal(4))
    lin = rng.normal(0.0, 2.0, 3) if with_lin_acc else np.zeros(3)
    # an accelerometer that disagrees with the prediction by a few degrees
    q_true = quat.multiply(q, quat.from_rotvec(rng.normal(0.0, 0.05, 3)))
    acc = quat.rotate(quat.conjugate(q_true), lin + [0.0, 0.0, G]) + rng.normal(0, 0.3, 3)
    return q, acc, lin


@pytest.mark.parametrize("with_lin_acc", [False, True])
@pytest.mark.parametrize("seed", range(5))
def test_measurement_matrix_matches_central_differences(with_lin_acc, seed):
    rng = np.random.default_rng(seed)
    q, acc, lin = random_state(rng, with_lin_acc)
    dt = 1.0 / rng.choice([25.0, 100.0])
    m = quat.to_matrix(q)
    lin_s = m.T @ lin
    z_a, lam = accelerometer_inclination(acc, lin_s)
    c = measurement_matrix(m[2], z_a, lin_s, lam, dt)
    h = 1e-6
    numeric = np.empty((3, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        plus = inclination_residual(q, acc, lin, e, dt)
        minus = inclination_residual(q, acc, lin, -e, dt)
        numeric[:, j] = -(plus - minus) / (2 * h)
    assert np.allclose(c, numeric, rtol=1e-6, atol=1e-8)
    # the a_lin term matters when there is linear acceleration
    c_no_lin = measurement_matrix(m[2], z_a, np.zeros(3), lam, dt)
    assert np.allclose(c, c_no_lin) == (not with_lin_acc)


def test_residual_vanishes_for_the_true_state_with_linear_acceleration():
    q = quat.normalize(np.array([0.9, 0.2, -0.3, 0.1]))
    lin = np.array([1.0, -2.0, 0.5])
    acc = quat.rotate(quat.conjugate(q), lin + [0.0, 0.0, G])
    assert np.allclose(inclination_residual(q, acc, lin, np.zeros(6), 0.01), 0.0, atol=1e-15)
    # without the linear acceleration model the same sample is off by ~|lin|/g
    off = inclination_residual(q, acc, np.zeros(3), np.zeros(6), 0.01)
    assert np.linalg.norm(off) > 0.15


def test_correction_sign_removes_a_known_orientation_error():
    # truth = prediction ⊗ exp(φ/2): one update with a trusted accelerometer
    # (tiny R) must move the inclination most of the way to the truth.
    q_pred = quat.from_euler_zyx([0.1, 0.2, 0.3])
    phi = np.radians([3.0, -2.0, 0.0])
    q_true = quat.multiply(q_pred, quat.from_rotvec(phi))
    acc = quat.rotate(quat.conjugate(q_true), [0.0, 0.0, G])
    m = quat.to_matrix(q_pred)
    z_a, lam = accelerometer_inclination(acc, np.zeros(3))
    c = measurement_matrix(m[2], z_a, np.zeros(3), lam, 0.01)
    x = error_update(z_a - m[2], c, process_covariance(0.01, 0.01, 1e-4), np.eye(3) * 1e-12)
    q_new = apply_correction(q_pred, x, 0.01)
    before = inclination_error_deg(q_pred, q_true)
    after = inclination_error_deg(q_new, q_true)
    assert after < 0.01 * before


def test_measurement_noise_grows_with_the_specific_force_deviation():
    quiet = measurement_covariance(np.array([0.0, 0.0, G]), 0.02, 1.0, G)
    moving = measurement_covariance(np.array([0.0, 3.0, G]), 0.02, 1.0, G)
    assert quiet[0, 0] == pytest.approx((0.02 / G) ** 2)
    assert moving[0, 0] > 100 * quiet[0, 0]
    assert measurement_covariance(np.array([0.0, 3.0, G]), 0.02, 0.0, G)[0, 0] == quiet[0, 0]


def test_process_covariance_scales_the_orientation_prior_with_dt():
    q25 = process_covariance(1 / 25, 0.002, 4e-4)
    q100 = process_covariance(1 / 100, 0.002, 4e-4)
    assert np.allclose(np.diag(q25)[:3], 4 * np.diag(q100)[:3])
    assert np.allclose(np.diag(q25)[3:], (4e-4) ** 2)


# -- behaviour on simulated data ----------------------------------------------------


@pytest.mark.parametrize("rate", [25.0, 100.0])
def test_still_sensor_started_20_degrees_off_converges(rate):
    truth = still(rate, 10.0)
    gyr, acc = simulate(truth, rate, seed=1)
    q0 = quat.multiply(TILT, quat.from_rotvec(np.radians([20.0, 0.0, 0.0])))
    err = inclination_error_deg(ZhouHuKF(**SLOW_OFFSET).estimate(gyr, acc, rate=rate, q0=q0), truth)
    assert err[0] > 15.0
    assert err[int(2 * rate)] < 1.5  # measured 0.6° at 2 s
    assert err[int(5 * rate) :].max() < 1.0  # measured 0.46°
    # the ablation converges too, more slowly
    err_no = inclination_error_deg(
        ZhouHuKF(iterate=False, **SLOW_OFFSET).estimate(gyr, acc, rate=rate, q0=q0), truth
    )
    # measured: 7.0° at 2 s, 0.3° at 5 s, then a 1.5° overshoot as the offset
    # estimate, wound up by the initial error, unwinds
    assert err_no[int(2 * rate)] > 3 * err[int(2 * rate)]
    assert err_no[int(5 * rate)] < 2.0
    assert err_no[int(9 * rate) :].max() < 2.5


def test_rest_with_gyro_bias_kf_stays_level_strapdown_drifts_and_bias_is_found():
    rate = 25.0
    truth = still(rate, 60.0)
    gyr, acc = simulate(truth, rate, seed=2, bias=BIAS)
    kf = ZhouHuKF()
    err = inclination_error_deg(kf.estimate(gyr, acc, rate=rate), truth)
    err_sd = inclination_error_deg(Strapdown().estimate(gyr, acc, rate=rate), truth)
    assert err.max() < 1.5  # measured 0.94°
    assert rms(err) < 1.0  # measured 0.51°
    assert err[-int(10 * rate) :].max() < 0.5  # measured 0.20°
    assert err_sd[-1] > 30.0  # 0.71°/s for 60 s: measured 40°, RMS 23°
    # the offset's horizontal part (perpendicular to the vertical) is observable
    up = quat.rotate(quat.conjugate(TILT), [0.0, 0.0, 1.0])
    d = kf.bias_ - BIAS
    horizontal = d - up * np.dot(d, up)
    assert np.degrees(np.linalg.norm(horizontal)) < 0.05  # measured 0.01°/s
    assert kf.bias_.shape == (3,)


@pytest.mark.parametrize(
    ("rate", "duration", "bias_tol_deg"), [(25.0, 60.0, 0.25), (100.0, 30.0, 0.45)]
)
def test_rotating_with_gyro_bias_defaults_work_at_25_and_100_hz(rate, duration, bias_tol_deg):
    truth = smooth_rotation(rate, duration)
    gyr, acc = simulate(truth, rate, seed=3, bias=BIAS)
    kf = ZhouHuKF()
    err = inclination_error_deg(kf.estimate(gyr, acc, rate=rate, q0=truth[0]), truth)
    err_sd = inclination_error_deg(Strapdown().estimate(gyr, acc, rate=rate, q0=truth[0]), truth)
    assert err.max() < 1.5  # measured 0.95° (25 Hz), 0.90° (100 Hz)
    assert rms(err) < 1.0  # measured 0.54°, 0.66°
    assert rms(err_sd) > 6.0  # measured 16.3° (60 s), 8.0° (30 s)
    assert err_sd[-1] > 5 * err[-1]
    # while rotating about all axes every component of the offset is observable;
    # the estimate approaches |BIAS| = 0.71°/s over tens of seconds
    # (measured error 0.18°/s after 60 s, 0.35°/s after 30 s)
    assert np.degrees(np.linalg.norm(kf.bias_ - BIAS)) < bias_tol_deg


def translating(rate: float, duration: float, amp: float, freq: float, direction):
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    d = np.asarray(direction, dtype=float)
    return amp * np.sin(2 * np.pi * freq * t)[:, None] * (d / np.linalg.norm(d))


def test_linear_acceleration_is_partly_rejected():
    rate = 25.0
    truth = smooth_rotation(rate, 30.0, amp_deg=30.0)
    lin = translating(rate, 30.0, 2.0, 0.5, [1.0, 0.0, 0.0])
    gyr, acc = simulate(truth, rate, seed=4, bias=np.radians([0.3, -0.3, 0.0]), lin_acc=lin)
    errs = {}
    for label, params in {
        "default": {},
        "c_a=0.5": {"c_a": 0.5},
        "no dynamic R": {"acc_dynamic_gain": 0.0},
    }.items():
        est = ZhouHuKF(**params, **SLOW_OFFSET).estimate(gyr, acc, rate=rate, q0=truth[0])
        errs[label] = rms(inclination_error_deg(est, truth))
    sd = rms(inclination_error_deg(Strapdown().estimate(gyr, acc, rate=rate, q0=truth[0]), truth))
    # measured RMS: default 0.81°, c_a=0.5 1.05°, no dynamic R 6.2°, strapdown 5.8°
    assert errs["default"] < 1.5
    assert errs["default"] < 0.5 * sd
    # the rejection comes from the dynamic measurement noise: without it the
    # accelerometer's 12° swings pass straight into the inclination
    assert errs["no dynamic R"] > 3 * errs["default"]
    # the linear acceleration model is bounded but does not help here (hence c_a = 0)
    assert errs["c_a=0.5"] < 2.0
    assert errs["default"] <= errs["c_a=0.5"]


def test_linear_acceleration_estimate_tracks_the_truth():
    rate = 100.0
    truth = still(rate, 4.0)
    lin = translating(rate, 4.0, 1.5, 0.5, [0.0, 1.0, 0.5])
    gyr, acc = simulate(truth, rate, seed=5, lin_acc=lin, acc_std=0.005)
    kf = ZhouHuKF()
    kf.reset(rate, TILT)
    worst = 0.0
    for k in range(len(truth)):
        kf.update(gyr[k], acc[k])
        worst = max(worst, float(np.linalg.norm(kf.lin_acc_ - lin[k])))
    assert kf.lin_acc_.shape == (3,)
    assert worst < 0.1  # m/s²; measured 0.03


@pytest.mark.parametrize("iterate", [True, False])
def test_iteration_count_respects_the_switch_and_the_maximum(iterate):
    rate = 25.0
    truth = still(rate, 6.0)
    gyr, acc = simulate(truth, rate, seed=6)
    q0 = quat.multiply(TILT, quat.from_rotvec(np.radians([0.0, 25.0, 0.0])))
    kf = ZhouHuKF(iterate=iterate, max_iterations=3, **SLOW_OFFSET)
    kf.reset(rate, q0)
    counts = []
    for k in range(len(truth)):
        kf.update(gyr[k], acc[k])
        counts.append(kf.iterations_)
    counts = np.array(counts)
    assert counts.min() >= 1
    if iterate:
        assert counts[0] == 3  # 25° off: the maximum is used
        assert counts.max() == 3
        assert np.all(counts[-25:] == 1)  # converged: no repeats
    else:
        assert np.all(counts == 1)


def test_iteration_threshold_controls_when_repeats_stop():
    rate = 25.0
    truth = still(rate, 3.0)
    gyr, acc = simulate(truth, rate, seed=7)
    q0 = quat.multiply(TILT, quat.from_rotvec(np.radians([10.0, 0.0, 0.0])))
    totals = []
    for threshold in (0.5, 5.0):
        kf = ZhouHuKF(iteration_threshold_deg=threshold, max_iterations=50)
        kf.reset(rate, q0)
        total = 0
        for k in range(len(truth)):
            kf.update(gyr[k], acc[k])
            total += kf.iterations_
        totals.append(total)
    assert totals[0] > totals[1] > len(truth)


def test_online_loop_equals_batch_and_reset_reruns_identically():
    rate = 25.0
    truth = smooth_rotation(rate, 6.0)
    gyr, acc = simulate(truth, rate, seed=8, bias=BIAS)
    kf = ZhouHuKF(c_a=0.3)
    batch = kf.estimate(gyr, acc, rate=rate)
    bias_batch, lin_batch = kf.bias_.copy(), kf.lin_acc_.copy()
    again = kf.estimate(gyr, acc, rate=rate)
    assert np.array_equal(batch, again)
    kf.reset(rate)
    online = np.array([kf.update(g, a) for g, a in zip(gyr, acc)])
    # the batch path may run the compiled kernel, equal to round-off (test_kernels.py)
    np.testing.assert_allclose(online, batch, rtol=0, atol=1e-9)
    np.testing.assert_allclose(kf.bias_, bias_batch, rtol=0, atol=1e-9)
    np.testing.assert_allclose(kf.lin_acc_, lin_batch, rtol=0, atol=1e-9)
    assert np.allclose(np.linalg.norm(batch, axis=1), 1.0)


def test_q0_none_starts_from_the_accelerometer_and_magnetometer_is_ignored():
    rate = 25.0
    truth = still(rate, 1.0)
    gyr, acc = simulate(truth, rate, seed=9, acc_std=0.0, gyr_density=0.0)
    kf = ZhouHuKF()
    est = kf.estimate(gyr, acc, rate=rate)
    assert inclination_error_deg(est[0], truth[0]) < 1e-6
    assert abs(quat.to_euler_zyx(est[0])[2]) < 1e-9
    mag = np.tile([0.0, 20.0, -40.0], (len(truth), 1))
    assert np.array_equal(kf.estimate(gyr, acc, mag, rate=rate), est)
    with pytest.raises(InputDataError):
        ZhouHuKF().estimate(np.zeros((2, 3)), np.zeros((2, 3)), rate=rate)


def test_heading_is_only_gyro_integrated():
    # a gyro offset along the vertical turns the heading exactly as strapdown does
    rate = 25.0
    truth = still(rate, 20.0, quat.IDENTITY)
    gyr, acc = simulate(truth, rate, seed=10, bias=np.radians([0.0, 0.0, 1.0]))
    kf = ZhouHuKF().estimate(gyr, acc, rate=rate, q0=quat.IDENTITY)
    sd = Strapdown().estimate(gyr, acc, rate=rate, q0=quat.IDENTITY)
    yaw_kf = np.degrees(quat.to_euler_zyx(kf[-1])[2])
    yaw_sd = np.degrees(quat.to_euler_zyx(sd[-1])[2])
    assert yaw_kf == pytest.approx(20.0, abs=1.0)
    assert yaw_kf == pytest.approx(yaw_sd, abs=0.2)


# -- parameters ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("gyr_noise", 0.0),
        ("gyr_noise", -1.0),
        ("gyr_noise", float("nan")),
        ("gyr_bias_std", -1e-4),
        ("acc_noise", 0.0),
        ("acc_dynamic_gain", -0.5),
        ("c_a", 1.0),
        ("c_a", -0.1),
        ("c_a", "0.5"),
        ("gravity", 0.0),
        ("iterate", 1),
        ("iteration_threshold_deg", 0.0),
        ("max_iterations", 0),
        ("max_iterations", 2.5),
        ("max_iterations", True),
    ],
)
def test_bad_parameters_raise_naming_the_parameter(name, value):
    with pytest.raises(ParameterError, match=name):
        ZhouHuKF(**{name: value})


def test_parameters_round_trip():
    params = ZhouHuKF().get_params()
    assert list(params) == ZhouHuKF.param_names()
    assert params["iterate"] is True
    assert params["iteration_threshold_deg"] == 1.0
    assert params["c_a"] == 0.0
    kf = ZhouHuKF(**params)
    assert kf.get_params() == params
    assert "ZhouHuKF(gyr_noise=" in repr(kf)
