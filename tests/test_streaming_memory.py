"""Long recordings are held once: no copies on loading, tables read in chunks."""

from __future__ import annotations

import pickle
import tracemalloc
import warnings

import numpy as np
import pytest

from fusionlab.errors import InputDataError
from fusionlab.recording import GroundTruth, ImuData, Recording, hand_over
from fusionlab.recording_io import load_recording, save_recording
from fusionlab.sources import replay
from fusionlab.sources.replay import TABLE_CHUNK_ROWS, ReplaySource


def _recording(n: int, seed: int = 0) -> Recording:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    sensors = {s: ImuData(t, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))
               for s in ("upper_arm", "forearm")}
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Recording("long", 100.0, sensors, truth=GroundTruth(sensor_orientations={"upper_arm": q, "forearm": q}))


def _nbytes(rec: Recording) -> int:
    n = sum(a.nbytes for imu in rec.sensors.values() for a in (imu.time, imu.gyr, imu.acc, imu.mag))
    return n + sum(a.nbytes for a in rec.truth.sensor_orientations.values())


def test_a_writeable_array_is_copied_a_frozen_one_shared():
    gyr = np.zeros((5, 3))
    imu = ImuData(np.arange(5.0), gyr, np.zeros((5, 3)))
    gyr[0, 0] = 1.0  # the caller's array changes, the recording's does not
    assert imu.gyr[0, 0] == 0.0 and not imu.gyr.flags.writeable
    frozen = hand_over(np.ones((5, 3)))
    other = ImuData(np.arange(5.0), frozen, imu.acc)
    assert other.gyr is frozen and other.acc is imu.acc
    # a read-only view of memory someone can still write is not trusted
    base = np.ones((5, 3))
    view = base[:]
    view.flags.writeable = False
    third = ImuData(np.arange(5.0), view, imu.acc)
    base[1, 1] = 7.0
    assert third.gyr[1, 1] == 1.0
    # nor is another dtype
    assert ImuData(np.arange(5.0), hand_over(np.ones((5, 3), np.float32)), imu.acc).gyr.dtype == np.float64


def test_pickled_recordings_come_back_frozen_and_equal():
    rec = _recording(50)
    back = pickle.loads(pickle.dumps(rec))
    for s in rec.sensors:
        for k in ("time", "gyr", "acc", "mag"):
            a, b = getattr(rec.sensors[s], k), getattr(back.sensors[s], k)
            assert a.tobytes() == b.tobytes() and not b.flags.writeable
    q = back.truth.sensor_orientations["forearm"]
    assert q.tobytes() == rec.truth.sensor_orientations["forearm"].tobytes() and not q.flags.writeable


def test_loading_an_npz_holds_the_data_once(tmp_path):
    rec = _recording(100_000)
    path = save_recording(rec, tmp_path / "long.npz")
    size = _nbytes(rec)
    del rec
    tracemalloc.start()
    try:
        back = load_recording(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert _nbytes(back) == size
    # once, plus one decompressed entry at a time (it used to be twice)
    assert peak < 1.25 * size, (peak, size)


def _write_table(path, rec: Recording, newline: str = "\n", blank_every: int = 0) -> np.ndarray:
    cols, blocks = ["time"], [rec.time[:, None]]
    for s, imu in rec.sensors.items():
        for kind in ("gyr", "acc"):
            cols += [f"{s}.{kind}.{a}" for a in "xyz"]
            blocks.append(getattr(imu, kind))
        cols += [f"{s}.quat.{a}" for a in "wxyz"]
        blocks.append(rec.truth.sensor_orientations[s])
    table = np.hstack(blocks)
    lines = [",".join(cols)]
    for i, row in enumerate(table):
        lines.append(",".join(repr(float(v)) for v in row))
        if blank_every and i % blank_every == 0:
            lines.append("")
    path.write_text(newline.join(lines) + newline, newline="")
    return table


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"], ids=["lf", "crlf", "cr"])
def test_a_long_table_reads_in_chunks_with_the_exact_numbers(tmp_path, newline):
    n = 2 * TABLE_CHUNK_ROWS + 123
    rec = _recording(n, seed=1)
    path = tmp_path / "long.csv"
    table = _write_table(path, rec, newline, blank_every=997)
    got = ReplaySource(path=str(path), time_column="time").load(path)
    assert got.n_samples == n
    assert got.time.tobytes() == table[:, 0].tobytes()
    assert got.sensors["forearm"].acc.tobytes() == rec.sensors["forearm"].acc.tobytes()
    np.testing.assert_allclose(got.truth.sensor_orientations["upper_arm"],
                               rec.truth.sensor_orientations["upper_arm"], rtol=0, atol=1e-15)
    # the sensors share one time array; nothing is writeable
    assert got.sensors["forearm"].time is got.sensors["upper_arm"].time
    assert not got.sensors["upper_arm"].gyr.flags.writeable


def test_a_table_longer_than_its_line_count_estimate_still_loads(tmp_path, monkeypatch):
    n = TABLE_CHUNK_ROWS + 10
    rec = _recording(n, seed=2)
    path = tmp_path / "t.csv"
    _write_table(path, rec)
    monkeypatch.setattr(replay, "_line_count", lambda p: 5)  # the arrays must grow
    got = ReplaySource(path=str(path), time_column="time").load(path)
    assert got.n_samples == n
    assert got.sensors["upper_arm"].gyr.tobytes() == rec.sensors["upper_arm"].gyr.tobytes()


def test_errors_past_the_first_chunk_name_their_line(tmp_path):
    n = TABLE_CHUNK_ROWS + 50
    rec = _recording(n, seed=3)
    path = tmp_path / "bad.csv"
    _write_table(path, rec)
    lines = path.read_text().splitlines()
    k = TABLE_CHUNK_ROWS + 20  # data row k is on line k + 2 (header on line 1)
    cells = lines[k + 1].split(",")
    cells[3] = "1x"  # not a number
    lines[k + 1] = ",".join(cells)
    row = lines[k + 5].split(",")
    row[4] = ""  # an empty sensor cell (a NaN row), later in the file
    lines[k + 5] = ",".join(row)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputDataError) as err:
        ReplaySource(path=str(path), time_column="time").load(path)
    assert f"line {k + 2}, column 'upper_arm.gyr.z': '1x' is not a number" in str(err.value)
    # repaired, the empty cell is reported with its line
    cells[3] = "0.5"
    lines[k + 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputDataError) as err:
        ReplaySource(path=str(path), time_column="time").load(path)
    assert f"line {k + 6}, column 'upper_arm.acc.x': '' is not a finite number" in str(err.value)
    assert "1 row(s)" in str(err.value)


def test_a_truncated_last_line_past_the_first_chunk_is_dropped(tmp_path):
    n = TABLE_CHUNK_ROWS + 5
    rec = _recording(n, seed=4)
    path = tmp_path / "cut.csv"
    _write_table(path, rec)
    text = path.read_text()
    path.write_text(text[: text.rstrip("\n").rfind(",")])  # cut inside the last line
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = ReplaySource(path=str(path), time_column="time").load(path)
    assert got.n_samples == n - 1
    assert got.meta["truncated"]["line"] == n + 1
    assert any("truncated" in str(w.message) for w in caught)


def _peak_of_loading(path) -> int:
    tracemalloc.start()
    try:
        ReplaySource(path=str(path), time_column="time").load(path)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_reading_a_longer_table_costs_about_its_numbers_only(tmp_path):
    peaks, sizes = [], []
    for n in (2 * TABLE_CHUNK_ROWS, 8 * TABLE_CHUNK_ROWS):
        path = tmp_path / f"t{n}.csv"
        sizes.append(_write_table(path, _recording(n, seed=5)).nbytes)
        peaks.append(_peak_of_loading(path))
    # each further row costs its numbers (8 bytes a cell) and a little; a chunk of split
    # text is the same for both. Reading the whole table's cells at once, as strings,
    # cost more than ten times the numbers.
    per_byte = (peaks[1] - peaks[0]) / (sizes[1] - sizes[0])
    assert per_byte < 1.6, (peaks, sizes)
