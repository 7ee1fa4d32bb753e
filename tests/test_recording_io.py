"""The .npz recording format: exact round trips, atomic writes, and errors naming file and key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fusionlab import recording_io
from fusionlab.errors import InputDataError
from fusionlab.recording import GroundTruth, ImuData, Recording, SensorPlacement
from fusionlab.recording_io import load_recording, recording_to_arrays, save_recording


def make_recording(n: int = 40, seed: int = 0, truth: bool = True, valid: bool = True) -> Recording:
    rng = np.random.default_rng(seed)
    t = 0.5 + np.arange(n) / 25.0
    ua = ImuData(
        time=t,
        gyr=rng.normal(size=(n, 3)),
        acc=rng.normal(size=(n, 3)) + [0.0, 0.0, 9.81],
        mag=rng.normal(size=(n, 3)) * 40.0,
        placement=SensorPlacement("upper_arm", (0.15, 0.0, 0.04), "lateral upper arm"),
    )
    fa = ImuData(time=t, gyr=rng.normal(size=(n, 3)), acc=rng.normal(size=(n, 3)))
    gt = None
    if truth:
        q = rng.normal(size=(n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        gt = GroundTruth(
            sensor_orientations={"upper_arm": q, "forearm": q[::-1]},
            segment_orientations={"upper_arm": q[:, [1, 0, 3, 2]]},
            joint_positions={"elbow": rng.normal(size=(n, 3)), "wrist": rng.normal(size=(n, 3))},
            valid=rng.random(n) > 0.2 if valid else None,
        )
    return Recording(
        name="elevation/rep03",
        rate=25.0,
        sensors={"upper_arm": ua, "forearm": fa},
        static_samples=7,
        truth=gt,
        world_frame="ENU",
        meta={"source": "test", "seed": seed, "params": {"noise": 0.1, "list": [1, 2.5, None]}},
    )


def assert_bits_equal(a: np.ndarray | None, b: np.ndarray | None) -> None:
    if a is None or b is None:
        assert a is None and b is None
        return
    assert a.dtype == b.dtype and a.shape == b.shape
    assert a.tobytes() == b.tobytes()


def assert_same_recording(a: Recording, b: Recording) -> None:
    assert (a.name, a.rate, a.static_samples, a.world_frame) == (
        b.name,
        b.rate,
        b.static_samples,
        b.world_frame,
    )
    assert dict(a.meta) == dict(b.meta)
    assert list(a.sensors) == list(b.sensors)
    for name in a.sensors:
        sa, sb = a.sensors[name], b.sensors[name]
        for attr in ("time", "gyr", "acc", "mag"):
            assert_bits_equal(getattr(sa, attr), getattr(sb, attr))
        assert sa.placement == sb.placement
    if a.truth is None:
        assert b.truth is None
        return
    assert b.truth is not None
    for group in ("sensor_orientations", "segment_orientations", "joint_positions"):
        ga, gb = getattr(a.truth, group), getattr(b.truth, group)
        assert list(ga) == list(gb)
        for k in ga:
            assert_bits_equal(ga[k], gb[k])
    assert_bits_equal(a.truth.valid, b.truth.valid)


@pytest.mark.parametrize(
    "kwargs", [{}, {"truth": False}, {"valid": False}], ids=["full", "no-truth", "no-valid-mask"]
)
def test_round_trip_is_bit_identical(tmp_path: Path, kwargs: dict) -> None:
    rec = make_recording(**kwargs)
    out = save_recording(rec, tmp_path / "trial.npz")
    assert out == tmp_path / "trial.npz"
    assert_same_recording(rec, load_recording(out))


def test_round_trip_keeps_empty_ground_truth_distinct_from_none(tmp_path: Path) -> None:
    rec = make_recording(truth=False)
    rec = Recording(rec.name, rec.rate, rec.sensors, truth=GroundTruth())
    back = load_recording(save_recording(rec, tmp_path / "x.npz"))
    assert back.truth is not None and not back.truth.sensor_orientations
    assert back.truth.valid is None


def test_file_loads_without_pickle_and_uses_documented_keys(tmp_path: Path) -> None:
    path = save_recording(make_recording(), tmp_path / "trial.npz")
    with np.load(path, allow_pickle=False) as npz:
        for key in npz.files:  # every entry must be readable without pickle
            assert npz[key].dtype != object
        assert str(npz["format"]) == "fusionlab.recording"
        assert int(npz["format_version"]) == 1
        assert npz["sensor/upper_arm/gyr"].shape == (40, 3)
        assert npz["sensor/forearm/time"].shape == (40,)
        assert "sensor/forearm/mag" not in npz.files
        assert npz["truth/joint_positions/elbow"].shape == (40, 3)
        assert npz["truth/sensor_orientations/forearm"].shape == (40, 4)
        assert npz["truth/valid"].dtype == bool


def test_overwrite_replaces_content(tmp_path: Path) -> None:
    path = tmp_path / "trial.npz"
    save_recording(make_recording(seed=1), path)
    save_recording(make_recording(seed=2), path)
    assert load_recording(path).meta["seed"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trial.npz"]


def test_crash_while_writing_leaves_old_file_and_no_temp(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "trial.npz"
    save_recording(make_recording(seed=1), path)
    before = path.read_bytes()

    def half_write(fh, **arrays):
        fh.write(b"PK\x03\x04 half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(recording_io.np, "savez_compressed", half_write)
    with pytest.raises(KeyboardInterrupt):
        save_recording(make_recording(seed=2), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trial.npz"]


def test_meta_that_is_not_json_is_refused_on_save(tmp_path: Path) -> None:
    rec = make_recording()
    rec = Recording(rec.name, rec.rate, rec.sensors, meta={"bad": object()})
    with pytest.raises(InputDataError, match="meta"):
        save_recording(rec, tmp_path / "x.npz")
    assert list(tmp_path.iterdir()) == []


# -- errors -------------------------------------------------------------------------


def write_archive(path: Path, arrays: dict) -> Path:
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def load_error(path: Path) -> str:
    with pytest.raises(InputDataError) as info:
        load_recording(path)
    return str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    msg = load_error(tmp_path / "nope.npz")
    assert "nope.npz" in msg and "no such file" in msg


def test_not_an_npz(tmp_path: Path) -> None:
    path = tmp_path / "table.npz"
    path.write_text("time,gx\n0,1\n")
    msg = load_error(path)
    assert "table.npz" in msg and "not an .npz" in msg


def test_single_npy_array_is_not_a_recording(tmp_path: Path) -> None:
    path = tmp_path / "arr.npy"
    np.save(path, np.zeros(3))
    msg = load_error(path)
    assert "arr.npy" in msg and "not an .npz" in msg


def test_npz_without_format_entry(tmp_path: Path) -> None:
    path = write_archive(tmp_path / "other.npz", {"x": np.zeros(3)})
    msg = load_error(path)
    assert "other.npz" in msg and "not a fusionlab recording" in msg


def test_unknown_format_version(tmp_path: Path) -> None:
    arrays = recording_to_arrays(make_recording())
    arrays["format_version"] = np.array(7)
    msg = load_error(write_archive(tmp_path / "future.npz", arrays))
    assert "future.npz" in msg and "[format_version]" in msg and "version 7" in msg


@pytest.mark.parametrize(
    "key",
    [
        "sensor/forearm/acc",
        "sensor/upper_arm/mag",
        "truth/joint_positions/wrist",
        "truth/valid",
        "rate",
    ],
)
def test_missing_key_is_named(tmp_path: Path, key: str) -> None:
    arrays = recording_to_arrays(make_recording())
    del arrays[key]
    msg = load_error(write_archive(tmp_path / "cut.npz", arrays))
    assert "cut.npz" in msg and f"[{key}]" in msg and "missing" in msg


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("sensor/upper_arm/gyr", np.zeros((40, 2))),
        ("sensor/forearm/time", np.arange(39.0)),
        ("truth/sensor_orientations/upper_arm", np.zeros((40, 3))),
        ("truth/valid", np.ones(41, dtype=bool)),
    ],
)
def test_wrong_shape_is_named(tmp_path: Path, key: str, value: np.ndarray) -> None:
    arrays = recording_to_arrays(make_recording())
    arrays[key] = value
    msg = load_error(write_archive(tmp_path / "bent.npz", arrays))
    assert "bent.npz" in msg and f"[{key}]" in msg and "shape" in msg


def test_pickled_entry_is_refused_and_named(tmp_path: Path) -> None:
    arrays = recording_to_arrays(make_recording())
    arrays["sensor/forearm/gyr"] = np.array([{"evil": 1}], dtype=object)
    msg = load_error(write_archive(tmp_path / "pickled.npz", arrays))
    assert "pickled.npz" in msg and "[sensor/forearm/gyr]" in msg and "pickle" in msg


def test_invalid_time_is_reported_with_file(tmp_path: Path) -> None:
    arrays = recording_to_arrays(make_recording())
    t = arrays["sensor/forearm/time"].copy()
    t[5] = t[4]
    arrays["sensor/forearm/time"] = t
    msg = load_error(write_archive(tmp_path / "time.npz", arrays))
    assert "time.npz" in msg and "sensor/forearm/time" in msg and "increasing" in msg


def test_recordings_pickle_to_equal_recordings():
    import pickle

    from fusionlab.sources.synthetic.source import SyntheticArmSource

    rec = next(iter(SyntheticArmSource(duration=3.0).recordings([4])))
    back = pickle.loads(pickle.dumps(rec))
    assert back.name == rec.name and back.static_samples == rec.static_samples
    assert np.array_equal(back.sensors["forearm"].acc, rec.sensors["forearm"].acc)
    assert np.array_equal(back.truth.joint_positions["wrist"], rec.truth.joint_positions["wrist"])
    assert dict(back.meta) == dict(rec.meta)
