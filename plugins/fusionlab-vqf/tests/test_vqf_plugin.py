"""fusionlab-vqf against the vqf package itself, BROAD ground truth and closed-form cases."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
import vqf
from fusionlab_vqf.filters import VQF_PARAMS, Vqf, VqfBasic, VqfOffline, heading_alignment

from fusionlab import quaternion as quat
from fusionlab.analysis import metrics
from fusionlab.data import broad_sample_trials
from fusionlab.errors import InputDataError, ParameterError
from fusionlab.estimators import Estimator
from fusionlab.recording import Recording
from fusionlab.sources.broad import load_broad_trial
from fusionlab.testing import check_plugin_registration

TRIALS = [p.name[:2] for p in broad_sample_trials()]
UNDISTURBED = ("02", "07", "11")
G = 9.81


@cache
def trial(tag: str) -> Recording:
    (path,) = [p for p in broad_sample_trials() if p.name.startswith(tag)]
    return load_broad_trial(path)


def arrays(tag: str, seconds: float | None = None, start: int = 0):
    rec = trial(tag)
    s = rec.sensors["imu"]
    stop = None if seconds is None else start + int(seconds * rec.rate)
    sl = slice(start, stop)
    return s.gyr[sl], s.acc[sl], s.mag[sl], rec.rate


def direct(variant: str, gyr, acc, mag, rate: float, params: dict | None = None) -> np.ndarray:
    """The vqf package called directly, as its documentation shows."""
    g, a = np.ascontiguousarray(gyr), np.ascontiguousarray(acc)
    m = None if mag is None else np.ascontiguousarray(mag)
    key = "quat6D" if m is None else "quat9D"
    p = params or {}
    if variant == "vqf":
        f = vqf.VQF(1.0 / rate, **p)
        return f.updateBatch(g, a)[key] if m is None else f.updateBatch(g, a, m)[key]
    if variant == "basic":
        f = vqf.BasicVQF(1.0 / rate, **p)
        return f.updateBatch(g, a)[key] if m is None else f.updateBatch(g, a, m)[key]
    return vqf.offlineVQF(g, a, m, 1.0 / rate, p)[key]


VARIANTS = {
    "6D": (lambda: Vqf(), "vqf", False),
    "9D": (lambda: Vqf(use_magnetometer=True), "vqf", True),
    "basic": (lambda: VqfBasic(), "basic", False),
    "basic-9D": (lambda: VqfBasic(use_magnetometer=True), "basic", True),
    "offline": (lambda: VqfOffline(), "offline", False),
    "offline-9D": (lambda: VqfOffline(use_magnetometer=True), "offline", True),
}


@cache
def plugin_output(tag: str, variant: str) -> np.ndarray:
    make, _, _ = VARIANTS[variant]
    gyr, acc, mag, rate = arrays(tag)
    return make().estimate(gyr, acc, mag, rate=rate)


# -- acceptance: the plugin is vqf ---------------------------------------------------


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("tag", TRIALS)
def test_equals_vqf_called_directly(tag: str, variant: str) -> None:
    _, kind, nine = VARIANTS[variant]
    gyr, acc, mag, rate = arrays(tag)
    ref = direct(kind, gyr, acc, mag if nine else None, rate)
    q = plugin_output(tag, variant)
    assert q.shape == (gyr.shape[0], 4)
    assert np.degrees(np.max(quat.angle_between(q, ref))) < 0.01


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("tag", TRIALS)
def test_broad_accuracy(tag: str, variant: str) -> None:
    rec = trial(tag)
    truth, valid = rec.truth.sensor_orientations["imu"], rec.truth.valid
    q = plugin_output(tag, variant)
    incl = math.degrees(metrics.rms_inclination_error(q, truth, valid))
    assert incl < 2.0, f"inclination RMSE {incl:.2f} deg"
    if variant in ("9D", "offline-9D"):
        head = math.degrees(metrics.rms_heading_error(q, truth, valid))
        # a few degrees undisturbed; the magnet trial (32) still within 10 deg
        assert head < (3.0 if tag in UNDISTURBED else 10.0), f"heading RMSE {head:.2f} deg"


def test_a_q0_heading_offset_persists_in_6d_but_not_in_9d() -> None:
    # Start from a q0 whose heading is 40 deg off the truth: 6D keeps that reference
    # heading (its error stays near 40 deg), 9D takes north from the magnetometer
    # (q0 is not used) and stays near the truth, which is ENU.
    rec = trial("02")
    truth, valid = rec.truth.sensor_orientations["imu"], rec.truth.valid
    gyr, acc, mag, rate = arrays("02")
    q_off = quat.multiply(quat.from_rotvec([0.0, 0.0, math.radians(40.0)]), truth[valid][0])
    k0 = int(np.argmax(valid))
    sl = slice(k0, k0 + int(30 * rate))
    six = Vqf().estimate(gyr[sl], acc[sl], rate=rate, q0=q_off)
    nine = Vqf(use_magnetometer=True).estimate(gyr[sl], acc[sl], mag[sl], rate=rate, q0=q_off)
    m = valid[sl]
    h6 = np.degrees(metrics.heading_error(six, truth[sl])[m])
    h9 = np.degrees(metrics.heading_error(nine, truth[sl])[m])
    assert abs(np.median(h6) - 40.0) < 3.0
    assert np.median(h9) < 3.0


# -- online == batch -------------------------------------------------------------------


@pytest.mark.parametrize("variant", ["6D", "9D", "basic", "basic-9D"])
@pytest.mark.parametrize("with_q0", [False, True])
def test_online_equals_batch(variant: str, with_q0: bool) -> None:
    make, _, nine = VARIANTS[variant]
    gyr, acc, mag, rate = arrays("07", seconds=10.0, start=20000)
    m = mag if nine else None
    q0 = quat.from_rotvec([0.3, -0.2, 1.1]) if with_q0 else None
    est = make()
    batch = est.estimate(gyr, acc, m, rate=rate, q0=q0)
    est.reset(rate, q0)
    online = np.array(
        [est.update(g, a, None if m is None else mm) for g, a, mm in zip(gyr, acc, mag, strict=True)]
    )
    assert np.max(quat.angle_between(online, batch)) < 1e-6
    # and a second run from reset repeats the first exactly
    np.testing.assert_array_equal(est.estimate(gyr, acc, m, rate=rate, q0=q0), batch)


def test_online_equals_vqf_per_sample_loop() -> None:
    gyr, acc, mag, rate = arrays("11", seconds=5.0, start=30000)
    ref = vqf.VQF(1.0 / rate)
    expected = []
    for g, a, mm in zip(gyr, acc, mag, strict=True):
        ref.update(np.ascontiguousarray(g), np.ascontiguousarray(a), np.ascontiguousarray(mm))
        expected.append(ref.getQuat9D())
    est = Vqf(use_magnetometer=True)
    est.reset(rate)
    got = np.array([est.update(g, a, mm) for g, a, mm in zip(gyr, acc, mag, strict=True)])
    assert np.max(quat.angle_between(got, np.array(expected))) < 1e-12


# -- offline is batch only ---------------------------------------------------------------


def test_offline_update_raises_a_clear_error() -> None:
    est = VqfOffline()
    assert VqfOffline.online is False and Vqf.online is True
    est.reset(100.0)
    with pytest.raises(RuntimeError, match="non-causal.*estimate"):
        est.update([0.0, 0.0, 0.0], [0.0, 0.0, G])
    with pytest.raises(RuntimeError, match="non-causal.*estimate"):
        est._update(np.zeros(3), np.array([0.0, 0.0, G]), None, True)


def test_offline_uses_the_future() -> None:
    # non-causal: changing the last half of the data changes the first outputs
    gyr, acc, _, rate = arrays("07", seconds=20.0, start=15000)
    n = gyr.shape[0]
    gyr2 = gyr.copy()
    gyr2[n // 2 :] += math.radians(1.5)  # a bias step in the second half
    a = VqfOffline().estimate(gyr, acc, rate=rate)
    b = VqfOffline().estimate(gyr2, acc, rate=rate)
    assert np.max(quat.angle_between(a[: n // 4], b[: n // 4])) > 1e-6
    c, d = Vqf().estimate(gyr, acc, rate=rate), Vqf().estimate(gyr2, acc, rate=rate)
    np.testing.assert_array_equal(c[: n // 2], d[: n // 2])


# -- q0 -------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [Vqf, VqfBasic, VqfOffline])
def test_q0_sets_the_six_d_reference_heading_only(cls) -> None:
    rec = trial("02")
    truth, valid = rec.truth.sensor_orientations["imu"], rec.truth.valid
    k0 = int(np.argmax(valid))
    gyr, acc, _, rate = arrays("02", seconds=20.0, start=k0)
    sl = slice(k0, k0 + gyr.shape[0])
    q0 = quat.multiply(quat.from_rotvec([0.0, 0.0, 2.5]), truth[k0])  # heading far off
    raw = cls().estimate(gyr, acc, rate=rate)
    out = cls().estimate(gyr, acc, rate=rate, q0=q0)
    # every output is the raw one turned about the world vertical by one fixed angle
    rz = quat.multiply(out, quat.conjugate(raw))
    assert np.max(np.abs(rz[:, 1:3])) < 1e-9
    psi = 2 * np.arctan2(rz[:, 3], rz[:, 0])
    assert np.ptp(np.unwrap(psi)) < 1e-9
    # output 0 has q0's heading and VQF's (the accelerometer's) inclination
    assert metrics.heading_error(out[:1], q0[None])[0] < 1e-9
    np.testing.assert_allclose(
        metrics.inclination_error(out[:1], q0[None]), metrics.inclination_error(raw[:1], q0[None]),
        atol=1e-9,
    )
    # inclination errors against the truth are untouched by the heading choice
    m = valid[sl]
    np.testing.assert_allclose(
        metrics.inclination_error(out, truth[sl])[m], metrics.inclination_error(raw, truth[sl])[m],
        atol=1e-9,
    )


@pytest.mark.parametrize("cls", [Vqf, VqfBasic, VqfOffline])
def test_q0_is_not_used_in_nine_d(cls) -> None:
    gyr, acc, mag, rate = arrays("11", seconds=5.0, start=20000)
    est = cls(use_magnetometer=True)
    a = est.estimate(gyr, acc, mag, rate=rate)
    b = est.estimate(gyr, acc, mag, rate=rate, q0=quat.from_rotvec([0.1, 0.2, 2.0]))
    np.testing.assert_array_equal(a, b)


def test_heading_alignment_removes_heading_keeps_inclination() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        q0 = quat.normalize(rng.normal(size=4))
        q1 = quat.normalize(rng.normal(size=4))
        aligned = quat.multiply(heading_alignment(q0, q1), q1)
        assert metrics.heading_error(aligned[None], q0[None])[0] < 1e-9
        np.testing.assert_allclose(
            metrics.inclination_error(aligned[None], q0[None]),
            metrics.inclination_error(q1[None], q0[None]), atol=1e-9,
        )


# -- frames on synthetic data -------------------------------------------------------------


@pytest.mark.parametrize("cls", [Vqf, VqfBasic, VqfOffline])
def test_level_sensor_yawed_30_deg_reads_yaw_30_in_nine_d(cls) -> None:
    # a level, still sensor whose x axis points 30 deg left of east (yaw +30 deg, ENU):
    # the earth field (north +y, dipping 60 deg) seen in the sensor frame
    yaw = math.radians(30.0)
    q_true = quat.from_rotvec([0.0, 0.0, yaw])
    field = 50.0 * np.array([0.0, math.cos(math.radians(60)), -math.sin(math.radians(60))])
    n, rate = 500, 100.0
    mag = np.tile(quat.rotate(quat.conjugate(q_true), field), (n, 1))
    acc = np.tile([0.0, 0.0, G], (n, 1))
    q = cls(use_magnetometer=True).estimate(np.zeros((n, 3)), acc, mag, rate=rate)
    assert np.degrees(np.max(quat.angle_between(q, q_true))) < 0.01


# -- parameters reach vqf -----------------------------------------------------------------


def test_every_parameter_is_passed_to_vqf() -> None:
    defaults = vqf.VQF(0.01).params
    assert set(VQF_PARAMS.values()) == set(defaults)  # all of VQF's parameters exposed
    changed = {}
    for name, key in VQF_PARAMS.items():
        value = defaults[key]
        changed[name] = (not value) if isinstance(value, bool) else value * 1.5 + 0.25
    est = Vqf(**changed)
    est.reset(100.0)
    got = est.filter_.params
    for name, key in VQF_PARAMS.items():
        assert got[key] == pytest.approx(changed[name]), name
    # the defaults are VQF's
    for name, key in VQF_PARAMS.items():
        assert Vqf().get_params()[name] == defaults[key], name
    assert VqfBasic().get_params() == {"tau_acc": 3.0, "tau_mag": 9.0, "use_magnetometer": False}


@pytest.mark.parametrize("kind,cls", [("vqf", Vqf), ("basic", VqfBasic), ("offline", VqfOffline)])
def test_changed_tau_acc_matches_vqf_with_that_parameter(kind: str, cls) -> None:
    gyr, acc, _, rate = arrays("11", seconds=10.0, start=25000)
    q = cls(tau_acc=0.7).estimate(gyr, acc, rate=rate)
    ref = direct(kind, gyr, acc, None, rate, {"tauAcc": 0.7})
    assert np.max(quat.angle_between(q, ref)) < 1e-9
    default = cls().estimate(gyr, acc, rate=rate)
    assert np.degrees(np.max(quat.angle_between(q, default))) > 0.05


def test_offline_switches_reach_offline_vqf() -> None:
    gyr, acc, mag, rate = arrays("32", seconds=20.0, start=15000)
    q = VqfOffline(mag_dist_rejection_enabled=False, use_magnetometer=True).estimate(
        gyr, acc, mag, rate=rate
    )
    ref = direct("offline", gyr, acc, mag, rate, {"magDistRejectionEnabled": False})
    assert np.max(quat.angle_between(q, ref)) < 1e-9
    on = VqfOffline(use_magnetometer=True).estimate(gyr, acc, mag, rate=rate)
    assert np.degrees(np.max(quat.angle_between(q, on))) > 0.1  # the magnet trial: it matters


@pytest.mark.parametrize(
    "kwargs",
    [
        {"tau_acc": -1.0},
        {"tau_acc": "3"},
        {"tau_mag": 0.0},
        {"rest_bias_est_enabled": "yes"},
        {"bias_clip_deg_s": float("nan")},
        {"use_magnetometer": 1},
    ],
)
def test_bad_parameters(kwargs) -> None:
    with pytest.raises(ParameterError, match=next(iter(kwargs))):
        Vqf(**kwargs)


def test_nine_d_without_magnetometer_raises() -> None:
    gyr, acc, _, rate = arrays("02", seconds=1.0)
    for cls in (Vqf, VqfBasic, VqfOffline):
        with pytest.raises(InputDataError, match="mag"):
            cls(use_magnetometer=True).estimate(gyr, acc, rate=rate)
    est = Vqf(use_magnetometer=True)
    est.reset(rate)
    with pytest.raises(InputDataError, match="mag"):
        est.update(gyr[0], acc[0])


def test_non_contiguous_input_is_handled() -> None:
    gyr, acc, mag, rate = arrays("07", seconds=3.0, start=10000)
    ref = Vqf(use_magnetometer=True).estimate(gyr, acc, mag, rate=rate)
    f = [np.asfortranarray(x) for x in (gyr, acc, mag)]
    wide = [np.repeat(x, 2, axis=1)[:, ::2] for x in (gyr, acc, mag)]  # strided views
    for g, a, m in (f, wide):
        assert not g.flags["C_CONTIGUOUS"]
        np.testing.assert_array_equal(Vqf(use_magnetometer=True).estimate(g, a, m, rate=rate), ref)


# -- registration -------------------------------------------------------------------------


def test_registered_through_entry_point(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FUSIONLAB_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    check_plugin_registration("fusionlab-vqf", {"vqf": Vqf, "vqf-basic": VqfBasic, "vqf-offline": VqfOffline})
    assert all(issubclass(c, Estimator) for c in (Vqf, VqfBasic, VqfOffline))
    assert Vqf.param_names()[:2] == ["tau_acc", "tau_mag"]