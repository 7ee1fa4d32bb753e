"""The BROAD sample trials shipped in the package, and their loader."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.data import broad_sample_dir, broad_sample_trials
from fusionlab.errors import InputDataError
from fusionlab.sources.broad import load_broad_trial

TRIALS = [
    "02_undisturbed_slow_rotation_B",
    "07_undisturbed_fast_rotation_B",
    "11_undisturbed_slow_translation_B",
    "32_disturbed_attached_magnet_1cm",
]
BROAD_RATE = 2000.0 / 7.0  # 285.714… Hz


@pytest.fixture(scope="module")
def trial02():
    return load_broad_trial(broad_sample_trials()[0])


def _raw(path, name):
    with h5py.File(path, "r") as h5:
        return h5[name][()]


def test_sample_directory_holds_the_trials_licence_and_citation():
    root = broad_sample_dir()
    assert [p.stem for p in broad_sample_trials()] == TRIALS
    for name in ("LICENSE", "README.md", "trials.json"):
        assert (root / name).is_file()
    assert "Attribution 4.0 International" in (root / "LICENSE").read_text()
    readme = (root / "README.md").read_text()
    assert "doi:10.3390/data6070072" in readme
    assert "Shipped with fusionlab" in readme and "unmodified" in readme
    listed = json.loads((root / "trials.json").read_text())["trials"]
    assert len(listed) == 39 and set(TRIALS) <= set(listed)


def test_loaded_trial_has_one_imu_with_shapes_rate_and_time(trial02):
    rec = trial02
    n = rec.n_samples
    assert rec.name == TRIALS[0]
    assert list(rec.sensors) == ["imu"]
    imu = rec.sensors["imu"]
    for arr in (imu.gyr, imu.acc, imu.mag):
        assert arr.shape == (n, 3)
    assert rec.rate == pytest.approx(BROAD_RATE, rel=1e-9)
    np.testing.assert_allclose(imu.time, np.arange(n) / rec.rate)
    path = broad_sample_trials()[0]
    np.testing.assert_array_equal(imu.gyr, _raw(path, "imu_gyr"))
    np.testing.assert_array_equal(imu.mag, _raw(path, "imu_mag"))
    assert rec.truth.sensor_orientations["imu"].shape == (n, 4)
    assert rec.truth.valid.shape == (n,)
    assert rec.world_frame == "ENU"
    assert rec.meta["trial"] == TRIALS[0]
    assert rec.meta["path"] == str(path)
    assert rec.meta["info"].startswith("Berlin Robust Orientation Estimation")
    assert f"Trial: {TRIALS[0]}" in rec.meta["info"]


def test_accelerometer_reads_gravity_at_rest(trial02):
    imu = trial02.sensors["imu"]
    first_second = slice(0, int(trial02.rate))
    assert np.max(np.linalg.norm(imu.gyr[first_second], axis=1)) < 0.05  # still
    norm = np.linalg.norm(imu.acc[first_second], axis=1)
    assert np.mean(norm) == pytest.approx(9.81, abs=0.05)


def test_reference_nans_are_excluded_and_replaced_by_identity(trial02):
    raw = _raw(broad_sample_trials()[0], "opt_quat")
    nan_rows = ~np.all(np.isfinite(raw), axis=1)
    assert nan_rows[0], "BROAD's optical reference starts with a gap"
    truth = trial02.truth
    q = truth.sensor_orientations["imu"]
    assert np.all(np.isfinite(q))
    np.testing.assert_array_equal(q[nan_rows], np.tile([1.0, 0.0, 0.0, 0.0], (nan_rows.sum(), 1)))
    np.testing.assert_array_equal(q[~nan_rows], raw[~nan_rows])
    movement = _raw(broad_sample_trials()[0], "movement").astype(bool)
    np.testing.assert_array_equal(truth.valid, movement & ~nan_rows)
    assert trial02.meta["reference_gaps"] == int(nan_rows.sum())


@pytest.mark.parametrize("path", broad_sample_trials(), ids=lambda p: p.stem[:2])
def test_every_trial_loads_with_unit_reference_quaternions(path):
    rec = load_broad_trial(path)
    q = rec.truth.sensor_orientations["imu"]
    valid = rec.truth.valid
    assert valid.sum() > 0.4 * rec.n_samples
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    assert rec.rate == pytest.approx(BROAD_RATE, rel=1e-9)


@pytest.mark.parametrize("index", [0, 2], ids=["02", "11"])
def test_reference_is_sensor_to_enu_with_magnetic_north_on_y(index):
    # At rest, the specific force rotated into the reference frame points up and the
    # magnetometer's horizontal part points along +y: the truth is sensor -> ENU.
    rec = load_broad_trial(broad_sample_trials()[index])
    imu = rec.sensors["imu"]
    raw = _raw(broad_sample_trials()[index], "opt_quat")
    rest = np.zeros(rec.n_samples, bool)
    rest[: np.argmax(rec.truth.valid)] = True
    rest &= np.all(np.isfinite(raw), axis=1)
    rest &= np.linalg.norm(imu.gyr, axis=1) < 0.05
    q = rec.truth.sensor_orientations["imu"][rest]
    acc_w = quat.rotate(q, imu.acc[rest])
    mag_w = quat.rotate(q, imu.mag[rest])
    up_angle = np.degrees(np.arccos(acc_w[:, 2] / np.linalg.norm(acc_w, axis=1)))
    assert np.mean(up_angle) < 2.0
    heading = np.degrees(np.arctan2(np.mean(mag_w[:, 0]), np.mean(mag_w[:, 1])))
    assert abs(heading) < 5.0
    assert np.mean(mag_w[:, 2]) < 0  # dips down (northern hemisphere)


def test_missing_file_is_an_input_data_error(tmp_path):
    missing = tmp_path / "no_such_trial.hdf5"
    with pytest.raises(InputDataError) as err:
        load_broad_trial(missing)
    assert str(missing) in str(err.value)


def test_missing_dataset_is_named(tmp_path):
    path = tmp_path / "partial.hdf5"
    n = 10
    with h5py.File(path, "w") as h5:
        h5.attrs["sampling_rate"] = 100.0
        h5["imu_gyr"] = np.zeros((n, 3))
        h5["imu_acc"] = np.tile([0.0, 0.0, 9.81], (n, 1))
        h5["opt_quat"] = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        h5["movement"] = np.ones(n, bool)
    with pytest.raises(InputDataError) as err:
        load_broad_trial(path)
    assert "imu_mag" in str(err.value) and str(path) in str(err.value)


def test_a_file_that_is_not_hdf5_is_an_input_data_error(tmp_path):
    path = tmp_path / "text.hdf5"
    path.write_text("not an HDF5 file")
    with pytest.raises(InputDataError, match="HDF5"):
        load_broad_trial(path)
