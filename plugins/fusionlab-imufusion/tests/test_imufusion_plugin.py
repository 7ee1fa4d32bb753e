"""fusionlab-imufusion against BROAD ground truth, closed-form cases and the library's quirks."""

from __future__ import annotations

import math
from functools import cache

import imufusion
import numpy as np
import pytest
from fusionlab_imufusion import filter as fmod
from fusionlab_imufusion.filter import ImuFusion

from fusionlab import quaternion as quat
from fusionlab.analysis import metrics
from fusionlab.data import broad_sample_trials
from fusionlab.errors import InputDataError, ParameterError, PluginError
from fusionlab.estimators import Estimator
from fusionlab.sources.broad import load_broad_trial
from fusionlab.testing import check_plugin_registration

G = 9.81


@cache
def stretch(tag: str, seconds: float = 60.0):
    """``seconds`` of a BROAD trial from its first valid reference sample."""
    (path,) = [p for p in broad_sample_trials() if p.name.startswith(tag)]
    rec = load_broad_trial(path)
    s, valid = rec.sensors["imu"], rec.truth.valid
    k0 = int(np.argmax(valid))
    sl = slice(k0, k0 + int(seconds * rec.rate))
    truth = rec.truth.sensor_orientations["imu"][sl]
    return s.gyr[sl], s.acc[sl], s.mag[sl], rec.rate, truth, valid[sl]


def level_field(yaw_deg: float, n: int):
    """Still, level sensor yawed by ``yaw_deg`` (ENU): acc, mag (north +y, dip 60 deg)."""
    q_true = quat.from_rotvec([0.0, 0.0, math.radians(yaw_deg)])
    dip = math.radians(60.0)
    field = 48.0 * np.array([0.0, math.cos(dip), -math.sin(dip)])
    mag = np.tile(quat.rotate(quat.conjugate(q_true), field), (n, 1))
    acc = np.tile([0.0, 0.0, G], (n, 1))
    return q_true, acc, mag


# -- BROAD -------------------------------------------------------------------------------


@pytest.mark.parametrize("tag", ["02", "11"])
def test_broad_six_d_inclination(tag: str) -> None:
    gyr, acc, _, rate, truth, valid = stretch(tag)
    q = ImuFusion().estimate(gyr, acc, rate=rate)
    incl = math.degrees(metrics.rms_inclination_error(q, truth, valid))
    assert incl < 3.0, f"inclination RMSE {incl:.2f} deg"


@pytest.mark.parametrize("tag", ["02", "11"])
def test_broad_nine_d_heading_is_enu(tag: str) -> None:
    # NWU output would sit near 90 deg here
    gyr, acc, mag, rate, truth, valid = stretch(tag)
    # start from a heading 60 deg off so the magnetometer feedback, not the start, decides
    q0 = quat.multiply(quat.from_rotvec([0.0, 0.0, math.radians(60.0)]), truth[0])
    q = ImuFusion(use_magnetometer=True).estimate(gyr, acc, mag, rate=rate, q0=q0)
    late = valid & (np.arange(len(valid)) > 20 * rate)
    head = math.degrees(metrics.rms_heading_error(q, truth, late))
    incl = math.degrees(metrics.rms_inclination_error(q, truth, valid))
    assert head < 5.0, f"heading RMSE {head:.2f} deg"
    assert incl < 3.0, f"inclination RMSE {incl:.2f} deg"


# -- frame and units on synthetic data ----------------------------------------------------


def test_level_sensor_yawed_30_deg_converges_to_yaw_30() -> None:
    rate, n = 100.0, 3001
    q_true, acc, mag = level_field(30.0, n)
    q = ImuFusion(use_magnetometer=True).estimate(
        np.zeros((n, 3)), acc, mag, rate=rate, q0=[1.0, 0.0, 0.0, 0.0]
    )
    yaw = np.degrees(quat.to_euler_zyx(q)[:, 2])
    assert yaw[0] == 0.0  # the start is q0 ...
    assert abs(yaw[-1] - 30.0) < 0.1  # ... and the filter turns to +30 deg (NWU: -60)
    assert np.degrees(quat.angle_between(q[-1], q_true)) < 0.1


def test_gyroscope_is_converted_to_degrees_per_second() -> None:
    # 6D, level: the accelerometer cannot correct yaw, so yaw is the integrated rate:
    # 1 rad/s for 1 s is 1 rad (passing rad/s where Fusion wants deg/s gives 1 deg)
    rate, n = 100.0, 101
    gyr = np.tile([0.0, 0.0, 1.0], (n, 1))
    acc = np.tile([0.0, 0.0, G], (n, 1))
    q = ImuFusion().estimate(gyr, acc, rate=rate, q0=[1.0, 0.0, 0.0, 0.0])
    yaw = quat.to_euler_zyx(q)[:, 2]
    np.testing.assert_allclose(yaw, np.arange(n) / rate, atol=2e-5)  # float32 inside


def test_accelerometer_is_converted_to_g() -> None:
    # Fusion subtracts 1 g of gravity: at rest the linear acceleration is zero only if
    # the accelerometer was passed in g (in m/s² it would read 8.81 "g")
    rate, n = 100.0, 50
    # (|acc| = 1 g exactly; with 9.81 m/s² the 0.0035 % excess would read 3e-3 m/s²)
    up = quat.rotate(
        quat.conjugate(quat.from_rotvec([0.3, -0.2, 0.5])), [0.0, 0.0, fmod.STANDARD_GRAVITY]
    )
    acc = np.tile(up, (n, 1))
    est = ImuFusion()
    est.estimate(np.zeros((n, 3)), acc, rate=rate)
    np.testing.assert_allclose(est.linear_acceleration_, 0.0, atol=1e-4)
    np.testing.assert_allclose(est.earth_acceleration_, 0.0, atol=1e-4)
    # a horizontal push of 2 m/s² (east) on the level sensor reads back as 2 m/s²
    est.reset(rate, q0=[1.0, 0.0, 0.0, 0.0])
    est.update([0.0, 0.0, 0.0], [0.0, 0.0, G])
    est.update([0.0, 0.0, 0.0], [2.0, 0.0, G])
    np.testing.assert_allclose(est.earth_acceleration_[:2], [2.0, 0.0], atol=0.02)  # one step of tilt


def test_gyroscope_range_is_converted_from_rad_s() -> None:
    rate = 100.0
    est = ImuFusion(gyroscope_range=1.0)  # rad/s; Fusion restarts above 98 % of it
    for w, expected in ((0.95, False), (1.2, True)):
        est.reset(rate, q0=[1.0, 0.0, 0.0, 0.0])
        est.update([0.0, 0.0, 0.0], [0.0, 0.0, G])
        est.update([w, 0.0, 0.0], [0.0, 0.0, G])
        assert est.flags_["overrange_recovery"] is expected, w


# -- convention handling --------------------------------------------------------------------


def test_library_ignores_the_convention_argument_so_the_adapter_assigns_it() -> None:
    # the imufusion 1.3.3 quirk this adapter works around
    s = imufusion.AhrsSettings(100.0, imufusion.CONVENTION_ENU, 0.5, 0.0, 0.0, 0.0, 0.0)
    assert s.convention == imufusion.CONVENTION_NWU
    est = ImuFusion()
    est.reset(50.0)
    assert est.settings_.convention == imufusion.CONVENTION_ENU
    assert est.settings_.sample_rate == 50.0


def test_a_convention_that_does_not_take_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    class StuckSettings:
        def __init__(self) -> None:
            object.__setattr__(self, "convention", imufusion.CONVENTION_NWU)

        def __setattr__(self, name, value) -> None:
            if name != "convention":
                object.__setattr__(self, name, value)

    monkeypatch.setattr(fmod.imufusion, "AhrsSettings", StuckSettings)
    with pytest.raises(PluginError, match="ENU"):
        ImuFusion().reset(100.0)


def test_settings_reach_the_library() -> None:
    est = ImuFusion(
        gain=0.25, gyroscope_range=math.radians(500.0), acceleration_rejection=12.0,
        magnetic_rejection=7.0, rejection_timeout=4.0,
    )
    est.reset(200.0)
    s = est.settings_
    assert (s.gain, s.acceleration_rejection, s.magnetic_rejection, s.rejection_timeout) == (
        0.25, 12.0, 7.0, 4.0,
    )
    assert s.gyroscope_range == pytest.approx(500.0, rel=1e-6)


def test_rejection_needs_a_timeout() -> None:
    # Fusion disables rejection when rejection_timeout is 0 (the library default)
    gyr, acc, _, rate, _, _ = stretch("11", 20.0)
    plain = ImuFusion().estimate(gyr, acc, rate=rate)
    no_timeout = ImuFusion(acceleration_rejection=2.0).estimate(gyr, acc, rate=rate)
    rejecting = ImuFusion(acceleration_rejection=2.0, rejection_timeout=5.0).estimate(
        gyr, acc, rate=rate
    )
    np.testing.assert_array_equal(no_timeout, plain)
    assert np.degrees(np.max(quat.angle_between(rejecting, plain))) > 0.1


# -- start, q0, online == batch ---------------------------------------------------------------


def test_q0_is_the_first_output_and_startup_is_skipped() -> None:
    gyr, acc, mag, rate, truth, _ = stretch("02", 2.0)
    q0 = quat.from_rotvec([0.2, -0.1, 1.0])
    est = ImuFusion(use_magnetometer=True)
    q = est.estimate(gyr, acc, mag, rate=rate, q0=q0)
    np.testing.assert_array_equal(q[0], q0)
    assert est.flags_["startup"] is False
    # without q0: the first accelerometer and magnetometer sample (TRIAD, ENU)
    q = est.estimate(gyr, acc, mag, rate=rate)
    np.testing.assert_allclose(q[0], quat.from_two_vectors(acc[0], mag[0]), atol=1e-15)
    assert np.degrees(quat.angle_between(q[0], truth[0])) < 10.0


@pytest.mark.parametrize("nine", [False, True])
def test_online_equals_batch(nine: bool) -> None:
    gyr, acc, mag, rate, _, _ = stretch("02", 10.0)
    m = mag if nine else None
    est = ImuFusion(use_magnetometer=nine, acceleration_rejection=10.0, rejection_timeout=5.0)
    batch = est.estimate(gyr, acc, m, rate=rate)
    est.reset(rate)
    online = np.array(
        [est.update(g, a, mm if nine else None) for g, a, mm in zip(gyr, acc, mag, strict=True)]
    )
    np.testing.assert_array_equal(online, batch)
    np.testing.assert_array_equal(est.estimate(gyr, acc, m, rate=rate), batch)


def test_inputs_are_not_modified() -> None:
    gyr, acc, mag, rate, _, _ = stretch("02", 1.0)
    g, a, m = gyr.copy(), acc.copy(), mag.copy()
    ImuFusion(use_magnetometer=True).estimate(g, a, m, rate=rate)
    for x, y in ((g, gyr), (a, acc), (m, mag)):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"gain": -0.1},
        {"gain": "0.5"},
        {"gyroscope_range": -1.0},
        {"acceleration_rejection": 200.0},
        {"magnetic_rejection": float("nan")},
        {"rejection_timeout": -5.0},
        {"use_magnetometer": "no"},
    ],
)
def test_bad_parameters(kwargs) -> None:
    with pytest.raises(ParameterError, match=next(iter(kwargs))):
        ImuFusion(**kwargs)


def test_nine_d_without_magnetometer_raises() -> None:
    gyr, acc, _, rate, _, _ = stretch("02", 1.0)
    with pytest.raises(InputDataError, match="mag"):
        ImuFusion(use_magnetometer=True).estimate(gyr, acc, rate=rate)
    with pytest.raises(InputDataError, match="first sample"):
        ImuFusion().estimate(np.zeros((3, 3)), np.zeros((3, 3)), rate=rate)


# -- registration ---------------------------------------------------------------------------


def test_registered_through_entry_point(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FUSIONLAB_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    check_plugin_registration("fusionlab-imufusion", {"imufusion": ImuFusion})
    assert issubclass(ImuFusion, Estimator)
    assert ImuFusion.param_names() == [
        "gain", "gyroscope_range", "acceleration_rejection", "magnetic_rejection",
        "rejection_timeout", "use_magnetometer",
    ]