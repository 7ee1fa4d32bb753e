"""Strapdown integration against analytic rotations."""

from __future__ import annotations

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.errors import InputDataError, ParameterError
from fusionlab.estimators.strapdown import (
    Strapdown,
    first_order_step,
    orthonormalize,
)

G = 9.81
Q0 = quat.from_euler_zyx([0.2, -0.4, 1.0])


def constant_rate(rate: float, duration: float, w: np.ndarray, q0: np.ndarray = Q0):
    """Samples and truth for a constant body rate ``w`` (rad/s) from ``q0``."""
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    truth = quat.multiply(q0, quat.from_rotvec(t[:, None] * w))
    gyr = np.tile(w, (n, 1))
    acc = quat.rotate(quat.conjugate(truth), [0.0, 0.0, G])
    return gyr, acc, truth


def varying_motion(rate: float, duration: float):
    """A smooth multi-axis rotation; gyro = mean rate over each sample interval."""
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    ang = np.stack(
        [
            0.8 * np.sin(2 * np.pi * 0.7 * t),
            0.5 * np.sin(2 * np.pi * 0.4 * t + 1.0),
            1.2 * np.sin(2 * np.pi * 0.3 * t + 0.2),
        ],
        axis=1,
    )
    truth = quat.from_euler_zyx(ang)
    gyr = np.zeros((n, 3))
    gyr[1:] = quat.to_rotvec(quat.multiply(quat.conjugate(truth[:-1]), truth[1:])) * rate
    acc = quat.rotate(quat.conjugate(truth), [0.0, 0.0, G])
    return gyr, acc, truth


def max_angle_error(est: np.ndarray, truth: np.ndarray) -> float:
    # via the rotation vector of the difference (atan2): quat.angle_between uses
    # arccos, which cannot resolve angles below ~3e-8 rad
    diff = quat.multiply(quat.conjugate(truth), est)
    return float(np.max(np.linalg.norm(quat.to_rotvec(diff), axis=-1)))


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_exact_constant_rate_about_each_axis(axis):
    w = np.zeros(3)
    w[axis] = 1.3
    gyr, acc, truth = constant_rate(100.0, 10.0, w)
    est = Strapdown().estimate(gyr, acc, rate=100.0, q0=Q0)
    assert max_angle_error(est, truth) <= 1e-10


def test_exact_constant_non_axis_rate():
    w = np.array([0.4, -0.9, 0.7])
    gyr, acc, truth = constant_rate(100.0, 10.0, w)
    est = Strapdown(integration="exact").estimate(gyr, acc, rate=100.0, q0=Q0)
    assert max_angle_error(est, truth) <= 1e-10
    assert np.allclose(np.linalg.norm(est, axis=1), 1.0, atol=1e-14)


def test_exact_follows_a_varying_rate_given_as_mean_rate_per_interval():
    gyr, acc, truth = varying_motion(100.0, 10.0)
    est = Strapdown().estimate(gyr, acc, rate=100.0, q0=truth[0])
    assert max_angle_error(est, truth) <= 1e-9


def test_positive_z_rate_turns_x_towards_y():
    gyr, acc, _ = constant_rate(100.0, 1.0, np.array([0.0, 0.0, np.pi / 2]), quat.IDENTITY)
    for update in ("exact", "first_order"):
        est = Strapdown(integration=update).estimate(gyr, acc, rate=100.0, q0=quat.IDENTITY)
        x_world = quat.rotate(est[-1], [1.0, 0.0, 0.0])
        assert np.allclose(x_world, [0.0, 1.0, 0.0], atol=1e-3)
        # half-way the x axis points north-east
        mid = quat.rotate(est[50], [1.0, 0.0, 0.0])
        assert np.allclose(mid, [np.sqrt(0.5), np.sqrt(0.5), 0.0], atol=1e-3)


def test_first_order_step_is_eq1_then_polar_projection():
    r = quat.to_matrix(Q0)
    w = np.array([0.3, -1.1, 2.0])
    dt = 0.04
    raw = r + dt * r @ np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    out = first_order_step(r, w, dt)
    assert np.allclose(out.T @ out, np.eye(3), atol=1e-13)
    assert np.linalg.det(out) == pytest.approx(1.0)
    # the polar factor is the nearest rotation: no rotation nearby is closer
    best = np.linalg.norm(out - raw)
    rng = np.random.default_rng(3)
    for _ in range(20):
        other = out @ quat.to_matrix(quat.from_rotvec(1e-3 * rng.standard_normal(3)))
        assert np.linalg.norm(other - raw) > best
    assert np.allclose(orthonormalize(r), r)


def test_first_order_error_shrinks_with_the_step():
    # With the polar (SVD) projection, Euler's step agrees with the exponential up
    # to second order (polar(I + dt W) = I + dt W + dt² W²/2 + O(dt³)), so the
    # global error falls as dt², not dt: measured ratio ~4 per halving.
    errors = []
    for rate in (50.0, 100.0, 200.0):
        gyr, acc, truth = varying_motion(rate, 4.0)
        est = Strapdown(integration="first_order").estimate(gyr, acc, rate=rate, q0=truth[0])
        errors.append(max_angle_error(est, truth))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(3.5 < r < 4.5 for r in ratios), (errors, ratios)
    # and it is far less accurate than the exact update
    gyr, acc, truth = varying_motion(50.0, 4.0)
    exact = Strapdown().estimate(gyr, acc, rate=50.0, q0=truth[0])
    assert max_angle_error(exact, truth) < 1e-3 * errors[0]


def test_first_order_constant_rate_error_is_small_and_unit_norm():
    w = np.array([0.4, -0.9, 0.7])
    gyr, acc, truth = constant_rate(100.0, 10.0, w)
    est = Strapdown(integration="first_order").estimate(gyr, acc, rate=100.0, q0=Q0)
    assert np.allclose(np.linalg.norm(est, axis=1), 1.0, atol=1e-12)
    assert 1e-8 < max_angle_error(est, truth) < 1e-3
    # the output's sign is continuous (no jumps between q and -q)
    assert np.all(np.sum(est[1:] * est[:-1], axis=1) > 0)


@pytest.mark.parametrize("integration", ["exact", "first_order"])
def test_online_loop_equals_batch(integration):
    gyr, acc, _ = varying_motion(50.0, 3.0)
    est = Strapdown(integration=integration)
    batch = est.estimate(gyr, acc, rate=50.0)
    est.reset(50.0)
    online = np.array([est.update(g, a) for g, a in zip(gyr, acc)])
    # the batch path may run the compiled kernel, equal to round-off (test_kernels.py)
    np.testing.assert_allclose(online, batch, rtol=0, atol=1e-9)
    np.testing.assert_allclose(est.quaternion_, batch[-1], rtol=0, atol=1e-9)


def test_first_sample_is_q0_and_its_rate_is_not_integrated():
    gyr = np.array([[5.0, 5.0, 5.0], [0.0, 0.0, 0.0]])
    acc = np.tile([0.0, 0.0, G], (2, 1))
    est = Strapdown().estimate(gyr, acc, rate=100.0, q0=Q0)
    assert np.allclose(est, Q0)


def test_q0_none_takes_the_accelerometer_inclination_with_yaw_zero():
    tilt = quat.from_euler_zyx([0.3, -0.5, 0.0])
    n = 20
    acc = np.tile(quat.rotate(quat.conjugate(tilt), [0.0, 0.0, G]), (n, 1))
    est = Strapdown().estimate(np.zeros((n, 3)), acc, rate=25.0)
    assert np.allclose(quat.canonical(est), quat.canonical(tilt), atol=1e-12)
    assert np.allclose(quat.to_euler_zyx(est[0]), [0.3, -0.5, 0.0], atol=1e-12)


def test_zero_first_accelerometer_sample_without_q0_is_an_input_error():
    with pytest.raises(InputDataError):
        Strapdown().estimate(np.zeros((3, 3)), np.zeros((3, 3)), rate=25.0)


def test_parameter_validation_and_params():
    with pytest.raises(ParameterError, match="integration"):
        Strapdown(integration="euler")
    with pytest.raises(ParameterError, match="one of"):
        Strapdown(integration=3)  # type: ignore[arg-type]
    est = Strapdown(integration="first_order")
    assert est.get_params() == {"integration": "first_order"}
    assert repr(est) == "Strapdown(integration='first_order')"
    assert Strapdown.param_names() == ["integration"]


