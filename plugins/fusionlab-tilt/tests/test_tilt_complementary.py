"""TiltComplementary against closed-form ground truth, and its registration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fusionlab_tilt.filter import TiltComplementary

from fusionlab.errors import ParameterError
from fusionlab.estimators import Estimator
from fusionlab.quaternion import conjugate, from_rotvec, multiply, rotate, to_euler_zyx, to_rotvec
from fusionlab.testing import check_plugin_registration

G = 9.81
UP = np.array([0.0, 0.0, 1.0])


def angle_between(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) from q to p, accurate near zero (unlike 2 acos |<p, q>|)."""
    return np.linalg.norm(to_rotvec(multiply(conjugate(q), p)), axis=-1)


def tilt_angle(q: np.ndarray) -> np.ndarray:
    """Angle (rad) between the sensor's z axis, expressed in the world, and up."""
    z = rotate(q, np.broadcast_to(UP, q.shape[:-1] + (3,)))
    return np.arccos(np.clip(z @ UP, -1.0, 1.0))


def still(n: int, acc=(0.0, 0.0, G)) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros((n, 3)), np.tile(np.asarray(acc, dtype=float), (n, 1))


def test_level_sensor_stays_level() -> None:
    gyr, acc = still(500)
    q = TiltComplementary(gain=2.0).estimate(gyr, acc, rate=100.0)
    np.testing.assert_allclose(q, np.tile([1.0, 0.0, 0.0, 0.0], (500, 1)), atol=1e-12)


def test_initialises_from_accelerometer_tilt() -> None:
    # sensor rolled by +0.4 rad about x: up in the sensor frame is R^T e_z
    q_true = from_rotvec([0.4, 0.0, 0.0])
    up_body = rotate(np.array([q_true[0], *(-q_true[1:])]), UP)
    gyr, acc = still(50, G * up_body)
    q = TiltComplementary().estimate(gyr, acc, rate=50.0)
    assert np.max(angle_between(q, q_true)) < 1e-12


@pytest.mark.parametrize("rate", [25.0, 100.0])
def test_converges_from_a_tilt_as_exp_minus_gain_t(rate: float) -> None:
    gain, tilt0 = 0.8, 0.5
    n = int(5 * rate) + 1
    gyr, acc = still(n)  # level and still; the filter starts tilted by 0.5 rad
    q = TiltComplementary(gain=gain).estimate(gyr, acc, rate=rate, q0=from_rotvec([tilt0, 0, 0]))
    t = np.arange(n) / rate
    np.testing.assert_allclose(tilt_angle(q), tilt0 * np.exp(-gain * t), rtol=1e-9, atol=1e-13)
    # the correction is a rotation about a horizontal axis: no yaw is introduced
    np.testing.assert_allclose(to_euler_zyx(q)[:, 2], 0.0, atol=1e-12)


def test_upside_down_start_recovers() -> None:
    gyr, acc = still(400)
    q = TiltComplementary(gain=2.0).estimate(gyr, acc, rate=100.0, q0=from_rotvec([math.pi, 0, 0]))
    assert tilt_angle(q)[-1] < 0.01


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_positive_rate_rotates_counter_clockwise(axis: int) -> None:
    # gain 0: pure gyro; +1 rad/s about a body axis for 1 s is +1 rad about it
    rate, w = 100.0, 1.0
    gyr = np.zeros((101, 3))
    gyr[:, axis] = w
    _, acc = still(101)
    q = TiltComplementary(gain=0.0).estimate(gyr, acc, rate=rate, q0=[1, 0, 0, 0])
    rv = np.zeros(3)
    rv[axis] = w * 1.0
    assert angle_between(q[-1], from_rotvec(rv)) < 1e-12
    # right-hand rule: rotating about x takes body y towards world z
    if axis == 0:
        q90 = TiltComplementary(gain=0.0).estimate(
            np.tile([math.pi / 2, 0, 0], (101, 1)), acc, rate=rate, q0=[1, 0, 0, 0]
        )[-1]
        np.testing.assert_allclose(rotate(q90, [0.0, 1.0, 0.0]), UP, atol=1e-12)


def test_tracks_rotation_with_consistent_accelerometer() -> None:
    # roll at 0.5 rad/s with the accelerometer reading the true up: truth is tracked
    rate, n, w = 50.0, 200, 0.5
    t = np.arange(n) / rate
    q_true = from_rotvec(np.stack([w * t, np.zeros(n), np.zeros(n)], axis=1))
    up_body = rotate(q_true * np.array([1.0, -1, -1, -1]), np.tile(UP, (n, 1)))
    gyr = np.tile([w, 0.0, 0.0], (n, 1))
    q = TiltComplementary(gain=1.0).estimate(gyr, G * up_body, rate=rate)
    assert np.max(angle_between(q, q_true)) < 1e-10


def test_heading_is_gyro_only() -> None:
    gyr = np.tile([0.0, 0.0, 0.3], (201, 1))
    _, acc = still(201)
    q = TiltComplementary(gain=5.0).estimate(gyr, acc, rate=100.0, q0=[1, 0, 0, 0])
    assert to_euler_zyx(q[-1])[2] == pytest.approx(0.3 * 2.0, abs=1e-12)


def test_online_equals_batch_and_reset_repeats() -> None:
    rng = np.random.default_rng(7)
    gyr = rng.normal(size=(100, 3))
    acc = rng.normal(size=(100, 3)) + [0, 0, G]
    f = TiltComplementary(gain=1.5)
    batch = f.estimate(gyr, acc, rate=100.0)
    f.reset(100.0)
    online = np.array([f.update(g, a) for g, a in zip(gyr, acc, strict=True)])
    np.testing.assert_array_equal(batch, online)
    np.testing.assert_array_equal(batch, f.estimate(gyr, acc, rate=100.0))


@pytest.mark.parametrize("gain", [-0.1, float("nan"), float("inf"), "1", True])
def test_bad_gain(gain) -> None:
    with pytest.raises(ParameterError, match="gain"):
        TiltComplementary(gain=gain)


def test_registered_through_entry_point(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FUSIONLAB_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    check_plugin_registration("fusionlab-tilt", {"tilt-complementary": TiltComplementary})
    assert issubclass(TiltComplementary, Estimator)
    assert TiltComplementary.param_names() == ["gain"]