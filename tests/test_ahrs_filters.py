"""The ahrs adapters: fusionlab's frames on real data, convention probes, references.

The BROAD checks run each adapter from the true orientation on a stretch of two
shipped trials (the first 30 s of the movement phase, every second sample) and score
it with BROAD's own error split. A wrong world frame or gravity sign shows as tens
of degrees of inclination; north on x instead of y as ~90° of heading.
"""

from __future__ import annotations

import functools
import math

import ahrs
import numpy as np
import pytest
from ahrs import filters as ahrs_filters

from fusionlab import quaternion as quat
from fusionlab.data import broad_sample_trials
from fusionlab.errors import InputDataError, ParameterError
from fusionlab.estimators.ahrs_filters import (
    AhrsComplementary,
    AhrsEKF,
    AhrsMadgwick,
    AhrsMahony,
)
from fusionlab.sources.broad import load_broad_trial

ADAPTERS = [AhrsMadgwick, AhrsMahony, AhrsEKF, AhrsComplementary]
G = 9.81
FIELD_UT, DIP_DEG = 50.0, 60.0  # synthetic earth field: 50 µT, dipping 60° below north
Q_NWU_TO_ENU = quat.from_rotvec([0.0, 0.0, math.pi / 2])

only_ahrs_040 = pytest.mark.skipif(
    ahrs.__version__ != "0.4.0", reason="pins a quirk of ahrs 0.4.0 that the adapters work around"
)


def _broad_errors_deg(q_est, q_ref):
    """BROAD's inclination and heading errors (degrees) of ``q_err = q_est ⊗ q_ref*``."""
    e = quat.multiply(q_est, quat.conjugate(q_ref))
    w, z = e[:, 0], e[:, 3]
    inclination = 2.0 * np.arccos(np.clip(np.sqrt(w * w + z * z), 0.0, 1.0))
    heading = 2.0 * np.arctan(np.abs(z / w))
    return np.degrees(inclination), np.degrees(heading)


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def _make(cls, use_magnetometer, **params):
    return cls(use_magnetometer=use_magnetometer, **params)


# -- BROAD stretches ------------------------------------------------------------------

BROAD_TRIALS = ("02", "11")  # slow rotation; slow translation
MOVE_S, DECIMATE = 30.0, 2
# ahrs' complementary gain weighs one *sample*; 0.9 (its default) is a 9-sample time
# constant, so at 143 Hz it follows linear acceleration (9° on trial 11). 0.99 is 0.7 s.
BROAD_PARAMS = {AhrsComplementary: {"gain": 0.99}}


def _load(trial: str):
    (path,) = [p for p in broad_sample_trials() if p.name.startswith(trial + "_")]
    return load_broad_trial(path)


@functools.lru_cache(maxsize=None)
def _broad_stretch(trial: str):
    """(gyr, acc, mag, rate, q_ref, valid): the movement phase's first MOVE_S seconds,
    every DECIMATE-th sample."""
    rec = _load(trial)
    imu = rec.sensors["imu"]
    q_ref = rec.truth.sensor_orientations["imu"]
    valid = rec.truth.valid
    start = int(np.argmax(valid))  # the movement phase's first sample; reference valid
    idx = np.arange(start, start + int(MOVE_S * rec.rate), DECIMATE)
    # the decimated rate sample covers the interval ending at idx: mean of its samples
    gyr = np.mean([imu.gyr[idx - j] for j in range(DECIMATE)], axis=0)
    return gyr, imu.acc[idx], imu.mag[idx], rec.rate / DECIMATE, q_ref[idx], valid[idx]


@functools.lru_cache(maxsize=None)
def _broad_run(trial: str, cls, use_magnetometer: bool):
    gyr, acc, mag, rate, q_ref, valid = _broad_stretch(trial)
    est = _make(cls, use_magnetometer, **BROAD_PARAMS.get(cls, {}))
    q = est.estimate(gyr, acc, mag, rate=rate, q0=q_ref[0])
    inclination, heading = _broad_errors_deg(q[valid], q_ref[valid])
    return _rms(inclination), _rms(heading)


@pytest.mark.parametrize("trial", BROAD_TRIALS)
@pytest.mark.parametrize("cls", ADAPTERS, ids=lambda c: c.__name__)
def test_6d_inclination_on_broad_is_a_few_degrees(cls, trial):
    inclination, _ = _broad_run(trial, cls, False)
    assert inclination < 5.0


@pytest.mark.parametrize("trial", BROAD_TRIALS)
@pytest.mark.parametrize("cls", ADAPTERS, ids=lambda c: c.__name__)
def test_9d_heading_on_broad_puts_north_on_y(cls, trial):
    inclination, heading = _broad_run(trial, cls, True)
    assert inclination < 5.0
    assert heading < 10.0


# -- synthetic convention probes ------------------------------------------------------


def _still(q_true, n, *, with_mag=True):
    """n samples of a sensor at rest in orientation q_true: gyr exactly 0."""
    q_inv = quat.conjugate(q_true)
    acc = np.tile(quat.rotate(q_inv, [0.0, 0.0, G]), (n, 1))
    dip = math.radians(DIP_DEG)
    field = FIELD_UT * np.array([0.0, math.cos(dip), -math.sin(dip)])  # north (+y), down
    mag = np.tile(quat.rotate(q_inv, field), (n, 1)) if with_mag else None
    return np.zeros((n, 3)), acc, mag


PROBE_RATE = 50.0
# Converging runs: 60 s at 25 Hz. Mahony's heading loop is the slowest: the field's
# dip scales its yaw feedback by about cos²(dip), so with k_I = 0.3 it rings for ~30 s.
SLOW_RATE, SLOW_N = 25.0, 1500


@pytest.mark.parametrize("use_magnetometer", [False, True], ids=["6D", "9D"])
@pytest.mark.parametrize("cls", ADAPTERS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("q0", [quat.IDENTITY, None], ids=["q0", "q0=None"])
def test_level_sensor_at_rest_stays_level(cls, use_magnetometer, q0):
    gyr, acc, mag = _still(quat.IDENTITY, 200)
    q = _make(cls, use_magnetometer).estimate(gyr, acc, mag, rate=PROBE_RATE, q0=q0)
    # Madgwick's normalised gradient step makes it chatter by ~2·gain/rate rad (0.1°)
    # about the equilibrium; the others stay put.
    assert np.degrees(quat.angle_between(q, quat.IDENTITY)).max() < 0.2


TILTS = {"roll+20": (20.0, 0.0), "roll-25,pitch+10": (-25.0, 10.0)}


@pytest.mark.parametrize("use_magnetometer", [False, True], ids=["6D", "9D"])
@pytest.mark.parametrize("cls", ADAPTERS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("tilt", TILTS)
def test_tilted_sensor_converges_to_its_tilt_from_level(cls, use_magnetometer, tilt):
    # Started level (q0 = identity) with the gyro reading exactly zero: only the
    # accelerometer correction can move it, which ahrs skips for ‖gyr‖ = 0 by itself.
    roll, pitch = TILTS[tilt]
    q_true = quat.from_euler_zyx(np.radians([roll, pitch, 0.0]))
    gyr, acc, mag = _still(q_true, SLOW_N)
    q = _make(cls, use_magnetometer).estimate(gyr, acc, mag, rate=SLOW_RATE, q0=quat.IDENTITY)
    got = np.degrees(quat.to_euler_zyx(q[-1]))
    np.testing.assert_allclose(got[:2], [roll, pitch], atol=0.5)
    if use_magnetometer:
        assert got[2] == pytest.approx(0.0, abs=0.5)


@pytest.mark.parametrize("cls", ADAPTERS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("rpy", [(0.0, 0.0, 30.0), (10.0, -8.0, 30.0)], ids=["level", "tilted"])
def test_9d_yaw_converges_to_plus_30_degrees_with_north_on_y(cls, rpy):
    # World field north along +y (dipping down); the sensor is turned +30° about up
    # (counter-clockwise seen from above). Started at yaw 0, a filter whose earth
    # frame had north on x would settle at -60°.
    q_true = quat.from_euler_zyx(np.radians(rpy))
    gyr, acc, mag = _still(q_true, SLOW_N)
    q = _make(cls, True).estimate(gyr, acc, mag, rate=SLOW_RATE, q0=quat.IDENTITY)
    np.testing.assert_allclose(np.degrees(quat.to_euler_zyx(q[-1])), rpy, atol=0.5)


@pytest.mark.parametrize("cls", ADAPTERS, ids=lambda c: c.__name__)
def test_initialisation_from_the_first_sample_is_enu(cls):
    q_true = quat.from_euler_zyx(np.radians([15.0, -10.0, 30.0]))
    gyr, acc, mag = _still(q_true, 2)
    q = _make(cls, True).estimate(gyr, acc, mag, rate=PROBE_RATE)
    assert np.degrees(quat.angle_between(q[0], q_true)) < 1e-6


@pytest.mark.parametrize("use_magnetometer", [False, True], ids=["6D", "9D"])
@pytest.mark.parametrize("cls", ADAPTERS, ids=lambda c: c.__name__)
def test_first_output_is_q0(cls, use_magnetometer):
    gyr, acc, mag = _broad_stretch("02")[:3]
    q0 = quat.from_euler_zyx([0.3, -0.2, 1.0])
    q = _make(cls, use_magnetometer).estimate(gyr[:3], acc[:3], mag[:3], rate=100.0, q0=q0)
    np.testing.assert_allclose(q[0], q0, atol=1e-15)


# -- online equals batch; references ----------------------------------------------------


@pytest.mark.parametrize("use_magnetometer", [False, True], ids=["6D", "9D"])
@pytest.mark.parametrize("cls", ADAPTERS, ids=lambda c: c.__name__)
def test_online_update_equals_batch_estimate(cls, use_magnetometer):
    gyr, acc, mag, rate, q_ref, _ = _broad_stretch("02")
    sl = slice(0, 400)
    est = _make(cls, use_magnetometer)
    batch = est.estimate(gyr[sl], acc[sl], mag[sl], rate=rate, q0=q_ref[0])
    est.reset(rate, q_ref[0])
    online = np.array([est.update(g, a, m) for g, a, m in zip(gyr[sl], acc[sl], mag[sl])])
    np.testing.assert_array_equal(online, batch)
    # a second run from reset gives the same numbers (state is rebuilt)
    again = est.estimate(gyr[sl], acc[sl], mag[sl], rate=rate, q0=q_ref[0])
    np.testing.assert_array_equal(again, batch)


def _same_rotations(p, q, atol=1e-9):
    np.testing.assert_allclose(quat.canonical(p), quat.canonical(q), atol=atol)


@pytest.fixture(scope="module")
def ref_stretch():
    """600 samples of trial 11 at full rate (no zero gyro samples, no ±180° roll)."""
    rec = _load("11")
    imu = rec.sensors["imu"]
    k = int(np.argmax(rec.truth.valid))
    sl = slice(k, k + 600)
    assert np.all(np.linalg.norm(imu.gyr[sl], axis=1) > 0)
    return imu.gyr[sl], imu.acc[sl], imu.mag[sl], rec.rate, rec.truth.sensor_orientations["imu"][k]


def test_madgwick_6d_equals_ahrs_batch(ref_stretch):
    gyr, acc, _, rate, q0 = ref_stretch
    expected = ahrs_filters.Madgwick(gyr=gyr, acc=acc, frequency=rate, q0=q0).Q
    _same_rotations(AhrsMadgwick().estimate(gyr, acc, rate=rate, q0=q0), expected)


def test_madgwick_9d_is_ahrs_rotated_from_nwu_to_enu(ref_stretch):
    # ahrs' batch MARG mode ignores q0, so the reference is its per-sample loop
    gyr, acc, mag, rate, q0 = ref_stretch
    f = ahrs_filters.Madgwick(frequency=rate, gain=0.041)
    q_nwu = [quat.multiply(quat.conjugate(Q_NWU_TO_ENU), q0)]
    for k in range(1, len(gyr)):
        q_nwu.append(f.updateMARG(q_nwu[-1], gyr[k], acc[k], mag[k]))
    expected = quat.multiply(Q_NWU_TO_ENU, np.array(q_nwu))
    got = AhrsMadgwick(use_magnetometer=True).estimate(gyr, acc, mag, rate=rate, q0=q0)
    _same_rotations(got, expected)


@pytest.mark.parametrize("use_magnetometer", [False, True], ids=["6D", "9D"])
def test_mahony_equals_ahrs_batch(ref_stretch, use_magnetometer):
    gyr, acc, mag, rate, q0 = ref_stretch
    m = mag if use_magnetometer else None
    expected = ahrs_filters.Mahony(gyr=gyr, acc=acc, mag=m, frequency=rate, q0=q0).Q
    got = AhrsMahony(use_magnetometer=use_magnetometer).estimate(gyr, acc, m, rate=rate, q0=q0)
    _same_rotations(got, expected)


def test_ekf_6d_equals_ahrs_ned_mode_on_specific_force(ref_stretch):
    # ahrs' 'NED' gravity reference is +z, i.e. z-up specific force: the same numbers
    # as the adapter's frame='ENU' with the accelerometer negated.
    gyr, acc, _, rate, q0 = ref_stretch
    expected = ahrs_filters.EKF(gyr=gyr, acc=acc, frequency=rate, frame="NED", q0=q0).Q
    _same_rotations(AhrsEKF().estimate(gyr, acc, rate=rate, q0=q0), expected)


@only_ahrs_040
def test_ekf_enu_flag_on_specific_force_turns_upside_down(ref_stretch):
    gyr, acc, _, rate, q0 = ref_stretch
    raw = ahrs_filters.EKF(gyr=gyr, acc=acc, frequency=rate, frame="ENU", q0=q0).Q
    adapted = AhrsEKF().estimate(gyr, acc, rate=rate, q0=q0)
    inclination, _ = _broad_errors_deg(raw[-100:], adapted[-100:])
    assert inclination.min() > 150.0


def test_ekf_9d_equals_ahrs_enu_mode_on_gravity(ref_stretch):
    gyr, acc, mag, rate, q0 = ref_stretch
    cos_up_field = np.dot(acc[0], mag[0]) / (np.linalg.norm(acc[0]) * np.linalg.norm(mag[0]))
    dip = math.degrees(math.asin(-cos_up_field))
    expected = ahrs_filters.EKF(
        gyr=gyr, acc=-acc, mag=mag, frequency=rate, frame="ENU", q0=q0, magnetic_ref=dip
    ).Q
    est = AhrsEKF(use_magnetometer=True)
    _same_rotations(est.estimate(gyr, acc, mag, rate=rate, q0=q0), expected)
    assert est.magnetic_dip_ == pytest.approx(dip)
    fixed = AhrsEKF(use_magnetometer=True, magnetic_dip=dip)
    _same_rotations(fixed.estimate(gyr, acc, mag, rate=rate, q0=q0), expected)


@pytest.mark.parametrize("use_magnetometer", [False, True], ids=["6D", "9D"])
def test_complementary_equals_ahrs_batch_away_from_angle_wrap(ref_stretch, use_magnetometer):
    gyr, acc, mag, rate, q0 = ref_stretch
    if use_magnetometer:
        w0 = quat.to_euler_zyx(quat.multiply(quat.conjugate(Q_NWU_TO_ENU), q0))
        raw = ahrs_filters.Complementary(gyr=gyr, acc=acc, mag=mag, frequency=rate, w0=w0)
        expected = quat.multiply(Q_NWU_TO_ENU, raw.Q)
    else:
        q0 = quat.from_euler_zyx(quat.to_euler_zyx(q0) * [1.0, 1.0, 0.0])  # ahrs' 6D yaw is 0
        raw = ahrs_filters.Complementary(gyr=gyr, acc=acc, frequency=rate, w0=quat.to_euler_zyx(q0))
        expected = raw.Q
        mag = None
    est = AhrsComplementary(use_magnetometer=use_magnetometer)
    got = est.estimate(gyr, acc, mag, rate=rate, q0=q0)
    _same_rotations(got, expected)


def test_complementary_crosses_180_degrees_of_roll_smoothly():
    # Rolling at 90°/s through ±180° (upside down): ahrs' plain angle blend would
    # swing back through 0°; the wrapped blend follows the truth.
    rate, n = 100.0, 300
    rolls = np.radians(150.0) + np.radians(90.0) * np.arange(n) / rate
    q_true = quat.from_euler_zyx(np.stack([rolls, np.zeros(n), np.zeros(n)], axis=1))
    acc = quat.rotate(quat.conjugate(q_true), np.array([0.0, 0.0, G]))
    gyr = np.tile([np.radians(90.0), 0.0, 0.0], (n, 1))
    q = AhrsComplementary().estimate(gyr, acc, rate=rate, q0=q_true[0])
    assert np.degrees(quat.angle_between(q, q_true)).max() < 1.0


@only_ahrs_040
def test_zero_gyro_skips_corrections_in_ahrs_but_not_in_the_adapters():
    q_true = quat.from_euler_zyx(np.radians([20.0, 0.0, 0.0]))
    gyr, acc, mag = _still(q_true, 2)
    for raw in (ahrs_filters.Madgwick(frequency=50.0), ahrs_filters.Mahony(frequency=50.0)):
        np.testing.assert_array_equal(raw.updateIMU(quat.IDENTITY, gyr[1], acc[1]), quat.IDENTITY)
    for cls in (AhrsMadgwick, AhrsMahony):
        q = cls().estimate(gyr, acc, rate=50.0, q0=quat.IDENTITY)
        assert quat.to_euler_zyx(q[1])[0] > 0  # moved towards +20° roll


# -- parameters and errors --------------------------------------------------------------


@pytest.mark.parametrize(
    "cls, params",
    [
        (AhrsMadgwick, {"gain": None, "use_magnetometer": False}),
        (AhrsMahony, {"k_P": 1.0, "k_I": 0.3, "use_magnetometer": False}),
        (
            AhrsEKF,
            {
                "var_gyr": 0.09,
                "var_acc": 0.25,
                "var_mag": 0.64,
                "magnetic_dip": None,
                "use_magnetometer": False,
            },
        ),
        (AhrsComplementary, {"gain": 0.9, "use_magnetometer": False}),
    ],
    ids=lambda x: getattr(x, "__name__", ""),
)
def test_parameters_are_explicit_with_ahrs_defaults(cls, params):
    est = cls()
    assert est.param_names() == list(params)
    assert est.get_params() == pytest.approx(params)
    assert not est.uses_magnetometer
    assert cls(use_magnetometer=True).uses_magnetometer


def test_madgwick_default_gain_follows_the_mode():
    assert AhrsMadgwick().effective_gain == 0.033
    assert AhrsMadgwick(use_magnetometer=True).effective_gain == 0.041
    assert AhrsMadgwick(gain=0.1, use_magnetometer=True).effective_gain == 0.1


@pytest.mark.parametrize(
    "cls, params, name",
    [
        (AhrsMadgwick, {"gain": 0.0}, "gain"),
        (AhrsMadgwick, {"gain": float("nan")}, "gain"),
        (AhrsMahony, {"k_P": -1.0}, "k_P"),
        (AhrsMahony, {"k_I": -0.1}, "k_I"),
        (AhrsEKF, {"var_acc": 0.0}, "var_acc"),
        (AhrsEKF, {"magnetic_dip": 95.0}, "magnetic_dip"),
        (AhrsComplementary, {"gain": 1.5}, "gain"),
        (AhrsComplementary, {"use_magnetometer": "yes"}, "use_magnetometer"),
    ],
)
def test_bad_parameters_raise_naming_the_parameter(cls, params, name):
    with pytest.raises(ParameterError, match=name):
        cls(**params)


def test_mahony_accepts_zero_integral_gain():
    gyr, acc, _ = _still(quat.from_euler_zyx(np.radians([10.0, 0.0, 0.0])), 500, with_mag=False)
    est = AhrsMahony(k_I=0.0)
    q = est.estimate(gyr, acc, rate=SLOW_RATE, q0=quat.IDENTITY)
    assert np.degrees(quat.to_euler_zyx(q[-1])[0]) == pytest.approx(10.0, abs=0.5)
    np.testing.assert_array_equal(est.gyro_bias_, 0.0)


@pytest.mark.parametrize("cls", ADAPTERS, ids=lambda c: c.__name__)
def test_9d_without_magnetometer_samples_is_an_input_data_error(cls):
    gyr, acc, _ = _still(quat.IDENTITY, 5, with_mag=False)
    with pytest.raises(InputDataError, match="mag"):
        _make(cls, True).estimate(gyr, acc, rate=PROBE_RATE)


@pytest.mark.parametrize("cls", ADAPTERS, ids=lambda c: c.__name__)
def test_9d_survives_an_all_zero_magnetometer_sample(cls):
    # a dropped magnetometer sample: a 6D step instead (ahrs' EKF would raise)
    q_true = quat.from_euler_zyx(np.radians([5.0, 0.0, 30.0]))
    gyr, acc, mag = _still(q_true, 50)
    mag[20:25] = 0.0
    q = _make(cls, True).estimate(gyr, acc, mag, rate=PROBE_RATE, q0=q_true)
    assert np.degrees(quat.angle_between(q, q_true)).max() < 0.5
