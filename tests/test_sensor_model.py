"""IMU error model: each term alone, their order, seeding, and the presets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionlab.errors import ParameterError
from fusionlab.sources.synthetic.sensor_model import PRESETS, ChannelErrors, SensorModel, get_preset

RATE = 100.0


def _signal(n: int = 2000) -> np.ndarray:
    t = np.arange(n) / RATE
    return np.stack([np.sin(t), 0.5 * np.cos(3 * t), 0.2 + 0.1 * t], axis=1)


def test_ideal_changes_nothing() -> None:
    x = _signal()
    model = PRESETS["ideal"]
    assert model.is_ideal and ChannelErrors().is_ideal and not PRESETS["mtx"].is_ideal
    gyr, acc, mag = model.apply(x, 2 * x, 3 * x, RATE, np.random.default_rng(1))
    np.testing.assert_array_equal(gyr, x)
    np.testing.assert_array_equal(acc, 2 * x)
    np.testing.assert_array_equal(mag, 3 * x)
    assert model.apply(x, x, None, RATE, np.random.default_rng(1))[2] is None


@pytest.mark.parametrize("rate", [25.0, 400.0])
def test_white_noise_std_is_density_times_sqrt_rate(rate: float) -> None:
    density = (0.01, 0.02, 0.005)
    errs = ChannelErrors(noise_density=density)
    x = np.zeros((20000, 3))
    y = errs.apply(x, rate, np.random.default_rng(7))
    expected = np.asarray(density) * math.sqrt(rate)
    np.testing.assert_allclose(y.std(axis=0), expected, rtol=0.03)
    assert np.all(np.abs(y.mean(axis=0)) < 4 * expected / math.sqrt(20000))
    np.testing.assert_allclose(errs.noise_sigma(rate), expected)


def test_noise_std_adds_in_quadrature() -> None:
    errs = ChannelErrors(noise_density=0.01, noise_std=0.3)
    y = errs.apply(np.zeros((20000, 3)), RATE, np.random.default_rng(3))
    np.testing.assert_allclose(y.std(axis=0), math.hypot(0.1, 0.3), rtol=0.03)


def test_constant_bias_is_the_mean() -> None:
    bias = (0.3, -0.2, 0.05)
    errs = ChannelErrors(bias=bias, noise_density=0.01)
    y = errs.apply(np.zeros((20000, 3)), RATE, np.random.default_rng(5))
    np.testing.assert_allclose(y.mean(axis=0), bias, atol=0.005)
    exact = ChannelErrors(bias=bias).apply(_signal(), RATE, np.random.default_rng(5))
    np.testing.assert_allclose(exact - _signal(), np.tile(bias, (2000, 1)), atol=1e-15)


def test_turn_on_bias_is_constant_within_a_run_and_spreads_across_runs() -> None:
    errs = ChannelErrors(turn_on_bias_sigma=(0.5, 0.1, 0.0))
    x = np.zeros((10, 3))
    offsets = []
    for seed in range(400):
        y = errs.apply(x, RATE, np.random.default_rng(seed))
        assert np.all(y == y[0])
        offsets.append(y[0])
    offsets = np.array(offsets)
    np.testing.assert_allclose(offsets.std(axis=0)[:2], [0.5, 0.1], rtol=0.12)
    assert np.all(offsets[:, 2] == 0.0)


def test_bias_random_walk_grows_with_sqrt_time() -> None:
    k = 0.02
    errs = ChannelErrors(bias_walk_density=k)
    n = 401
    x = np.zeros((n, 3))
    ends = np.array([errs.apply(x, RATE, np.random.default_rng(s))[[0, -1]] for s in range(300)])
    assert np.all(ends[:, 0] == 0.0)  # the walk starts at zero
    t_end = (n - 1) / RATE
    np.testing.assert_allclose(ends[:, 1].std(), k * math.sqrt(t_end), rtol=0.08)


def test_scale_factor_and_cross_coupling_are_linear_maps() -> None:
    x = _signal()
    y = ChannelErrors(scale_factor=(0.01, -0.02, 0.0)).apply(x, RATE, np.random.default_rng(0))
    np.testing.assert_allclose(y, x * [1.01, 0.98, 1.0], rtol=1e-15)
    c = ((0.0, 0.002, -0.001), (0.003, 0.0, 0.0), (0.0, -0.004, 0.0))
    y = ChannelErrors(cross_coupling=c).apply(x, RATE, np.random.default_rng(0))
    np.testing.assert_allclose(y, x @ (np.eye(3) + np.asarray(c)).T, rtol=1e-14)
    # random misalignment: off-diagonal only, of the right size
    mis = ChannelErrors(cross_coupling_sigma=0.01)
    draws = [mis.apply(np.eye(3), RATE, np.random.default_rng(s)).T for s in range(200)]
    m = np.array(draws) - np.eye(3)
    assert np.all(m[:, [0, 1, 2], [0, 1, 2]] == 0.0)
    off = m[:, ~np.eye(3, dtype=bool)]
    assert off.std() == pytest.approx(0.01, rel=0.1)


def test_saturation_clips_at_the_range() -> None:
    x = np.linspace(-5, 5, 301)[:, None] * np.ones(3)
    y = ChannelErrors(range=(1.0, 2.0, 10.0)).apply(x, RATE, np.random.default_rng(0))
    assert np.all(y.max(axis=0) == [1.0, 2.0, 5.0]) and np.all(y.min(axis=0) == [-1.0, -2.0, -5.0])
    inside = np.abs(x[:, 0]) <= 1.0
    np.testing.assert_array_equal(y[inside, 0], x[inside, 0])


def test_quantisation_gives_multiples_of_the_lsb() -> None:
    lsb = 0.013
    x = _signal()
    y = ChannelErrors(lsb=lsb, noise_density=0.01).apply(x, RATE, np.random.default_rng(2))
    steps = y / lsb
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert len(np.unique(np.round(steps[:, 0]))) > 50  # not collapsed
    clean = ChannelErrors(lsb=lsb).apply(x, RATE, np.random.default_rng(2))
    assert np.abs(clean - x).max() <= lsb / 2 + 1e-12


def test_order_bias_before_saturation_before_quantisation() -> None:
    errs = ChannelErrors(bias=0.5, range=1.0, lsb=0.3)
    y = errs.apply(np.full((3, 3), 0.9), RATE, np.random.default_rng(0))
    # 0.9 + 0.5 = 1.4 → clipped to 1.0 → nearest multiple of 0.3 is 0.9
    np.testing.assert_allclose(y, 0.9)


def test_same_seed_is_bit_identical_and_terms_do_not_share_streams() -> None:
    model = get_preset("mtx")
    x = _signal()
    a = model.apply(x, x, x, RATE, np.random.default_rng(11))
    b = model.apply(x, x, x, RATE, np.random.default_rng(11))
    c = model.apply(x, x, x, RATE, np.random.default_rng(12))
    for u, v, w in zip(a, b, c, strict=True):
        np.testing.assert_array_equal(u, v)
        assert np.abs(u - w).max() > 0
    # adding a constant bias leaves the noise realisation unchanged
    noisy = ChannelErrors(noise_density=0.01)
    biased = ChannelErrors(noise_density=0.01, turn_on_bias_sigma=0.2)
    d = biased.apply(x, RATE, np.random.default_rng(4))
    d -= noisy.apply(x, RATE, np.random.default_rng(4))
    np.testing.assert_allclose(d, np.tile(d[0], (len(x), 1)), atol=1e-14)
    assert np.abs(d[0]).max() > 0


def test_mtx_preset_numbers() -> None:
    mtx = PRESETS["mtx"]
    deg = math.pi / 180
    assert mtx.gyr.range == pytest.approx((1200 * deg,) * 3)
    assert mtx.gyr.noise_sigma(25.0) == pytest.approx([0.5 * deg] * 3)  # 0.1 °/s/√Hz · √25
    assert mtx.gyr.turn_on_bias_sigma == pytest.approx((0.5 * deg,) * 3)
    assert mtx.acc.range == (50.0,) * 3
    assert mtx.acc.noise_density == (0.002,) * 3
    assert mtx.mag.range == (75.0,) * 3
    assert mtx.mag.noise_sigma(25.0) == pytest.approx([0.05] * 3)
    assert mtx.acc.lsb == pytest.approx((100.0 / 65536,) * 3)
    assert mtx.gyr.cross_coupling_sigma == pytest.approx(0.1 * deg)
    assert "MT0100P" in mtx.description
    # a still sensor: gyro mean within a few turn-on σ, acc noise about 0.01 m/s² per sample
    x = np.zeros((5000, 3))
    gyr, acc, _ = mtx.apply(x, x + [0, 0, 9.81], x, 25.0, np.random.default_rng(0))
    assert np.abs(gyr.mean(axis=0)).max() < 4 * 0.5 * deg
    assert acc.std(axis=0) == pytest.approx([0.01] * 3, rel=0.1)


def test_unknown_preset_and_bad_fields_raise_parameter_errors() -> None:
    with pytest.raises(ParameterError, match="sensor_model") as info:
        get_preset("mti-300")
    assert "mtx" in str(info.value) and "ideal" in str(info.value)
    for kwargs, name in (
        ({"noise_density": -1.0}, "noise_density"),
        ({"range": 0.0}, "range"),
        ({"lsb": (0.1, 0.1)}, "lsb"),
        ({"bias": math.nan}, "bias"),
        ({"cross_coupling": ((1.0, 0, 0), (0, 0, 0), (0, 0, 0))}, "cross_coupling"),
        ({"cross_coupling_sigma": -0.1}, "cross_coupling_sigma"),
        ({"scale_factor": -1.5}, "scale_factor"),
    ):
        with pytest.raises(ParameterError, match=name):
            ChannelErrors(**kwargs)


def test_sensor_model_channels_are_independent() -> None:
    noisy = ChannelErrors(noise_density=0.01)
    model = SensorModel("test", gyr=noisy, acc=noisy)
    x = np.zeros((1000, 3))
    gyr, acc, _ = model.apply(x, x, None, RATE, np.random.default_rng(0))
    assert abs(np.corrcoef(gyr[:, 0], acc[:, 0])[0, 1]) < 0.15
