"""Replay formats: BROAD HDF5/.mat, Xsens MT Manager ASCII, CSV defects, timing, detection."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from fusionlab.data import broad_sample_dir, broad_sample_trials
from fusionlab.errors import InputDataError, ParameterError
from fusionlab.quaternion import rotate
from fusionlab.sources.broad import load_broad_trial
from fusionlab.sources.formats import FORMATS, ReplayFormatWarning, detect_format
from fusionlab.sources.formats.broad_mat import read_broad_mat
from fusionlab.sources.formats.timing import check_timing
from fusionlab.sources.replay import ReplaySource, ReplayTimingWarning

DATA = Path(__file__).parent / "data" / "replay"
MAT = DATA / "broad_02_excerpt.mat"
BROAD_START, BROAD_COUNT = 11300, 286  # see tests/data/replay/README.md
XSENS = {
    "xsens_legacy.txt": ("legacy", "NWU", 4),
    "xsens_mtmanager.txt": ("mt-manager", "ENU", 5),
    "xsens_mtmanager2022.txt": ("mt-manager", "NED", 12),
}


def only(source: ReplaySource):
    recs = list(source.recordings([0]))
    assert len(recs) == 1
    return recs[0]


def error_text(source: ReplaySource) -> str:
    with pytest.raises(InputDataError) as info:
        list(source.recordings([0]))
    return str(info.value)


def no_warnings(source: ReplaySource):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return only(source)


def xsens_table(name: str) -> tuple[list[str], list[str], np.ndarray]:
    """(comment + header lines, column names, numbers) of a sample export, parsed plainly."""
    lines = (DATA / name).read_text().splitlines()
    h = next(i for i, line in enumerate(lines) if not line.startswith("//"))
    names = lines[h].split("\t")
    rows = [[float(c) for c in line.split()] for line in lines[h + 1 :]]
    return lines[: h + 1], names, np.array(rows)


def write_variant(tmp_path: Path, name: str, edit, *, newline: bool = True) -> Path:
    lines = (DATA / name).read_text().splitlines()
    lines = edit(lines)
    path = tmp_path / name
    path.write_text("\n".join(lines) + ("\n" if newline else ""))
    return path


# -- BROAD ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trial02():
    path = next(p for p in broad_sample_trials() if p.name.startswith("02_"))
    return load_broad_trial(path)


def assert_same_broad(got, want, rows=slice(None)) -> None:
    a, b = got.sensors["imu"], want.sensors["imu"]
    for kind in ("gyr", "acc", "mag"):
        assert getattr(a, kind).tobytes() == getattr(b, kind)[rows].tobytes()
    qa, qb = got.truth.sensor_orientations["imu"], want.truth.sensor_orientations["imu"]
    assert qa.tobytes() == qb[rows].tobytes()
    np.testing.assert_array_equal(got.truth.valid, want.truth.valid[rows])
    assert got.rate == want.rate


def test_broad_mat_v5_excerpt_equals_hdf5_on_the_same_samples(trial02) -> None:
    rec = no_warnings(ReplaySource(path=str(MAT)))
    rows = slice(BROAD_START, BROAD_START + BROAD_COUNT)
    assert rec.name == "broad_02_excerpt" and rec.n_samples == BROAD_COUNT
    assert_same_broad(rec, trial02, rows)
    assert not rec.truth.valid[:100].any() and rec.truth.valid[-100:].all()  # movement starts
    np.testing.assert_array_equal(rec.time, np.arange(BROAD_COUNT) / trial02.rate)
    assert rec.meta["format"] == "broad-mat" and rec.meta["mat_version"] == "5"
    assert rec.meta["timing"]["source"] == "rate" and rec.meta["timing"]["checked"] is False
    assert "Trial:" in rec.meta["info"]


def _write_v73(path: Path, variables: dict) -> None:
    """A MAT-file laid out as MATLAB's -v7.3 writes it: 512-byte user block, column-major."""
    with h5py.File(path, "w", userblock_size=512) as h5:
        for name, value in variables.items():
            if isinstance(value, str):
                ds = h5.create_dataset(name, data=np.array([[ord(c) for c in value]], np.uint16).T)
                ds.attrs["MATLAB_class"] = np.bytes_("char")
                continue
            arr = np.atleast_2d(np.asarray(value))
            if arr.dtype == bool:
                ds = h5.create_dataset(name, data=arr.astype(np.uint8).T)
                ds.attrs["MATLAB_class"] = np.bytes_("logical")
                ds.attrs["MATLAB_int_decode"] = np.int32(1)
            else:
                ds = h5.create_dataset(name, data=arr.astype(float).T)
                ds.attrs["MATLAB_class"] = np.bytes_("double")
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    with open(path, "r+b") as fh:
        fh.write(header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02IM")


def test_broad_mat_v73_is_read_through_hdf5(tmp_path: Path, trial02) -> None:
    v5 = read_broad_mat(MAT)
    imu = v5.sensors["imu"]
    quat = trial02.truth.sensor_orientations  # the HDF5 original, with NaN rows identity
    with h5py.File(next(p for p in broad_sample_trials() if p.name.startswith("02_")), "r") as h5:
        opt_quat = h5["opt_quat"][BROAD_START : BROAD_START + BROAD_COUNT]
        movement = h5["movement"][BROAD_START : BROAD_START + BROAD_COUNT]
    path = tmp_path / "trial_v73.mat"
    _write_v73(
        path,
        {
            "imu_gyr": imu.gyr,
            "imu_acc": imu.acc,
            "imu_mag": imu.mag,
            "opt_quat": opt_quat,
            "movement": movement[None, :],
            "sampling_rate": trial02.rate,
            "info": "BROAD trial 02",
        },
    )
    assert detect_format(path) == "broad-mat"
    rec = no_warnings(ReplaySource(path=str(path)))
    assert rec.meta["mat_version"] == "7.3" and rec.meta["info"] == "BROAD trial 02"
    assert_same_broad(rec, v5)
    assert quat["imu"].shape[0] == trial02.n_samples


def test_broad_hdf5_directory_yields_every_trial_sorted(trial02) -> None:
    src = ReplaySource(path=str(broad_sample_dir()), format="broad-hdf5")
    files = src.files()
    assert [f.name for f in files] == sorted(p.name for p in broad_sample_trials())
    assert src.count([0]) == 4
    assert [f.name for f in ReplaySource(path=str(broad_sample_dir())).files()] == [
        f.name for f in files
    ]  # auto: README.md, LICENSE and trials.json are not picked up
    rec = src.load(files[0])
    assert rec.name == files[0].stem and rec.meta["format"] == "broad-hdf5"
    assert_same_broad(rec, trial02)
    assert rec.meta["timing"]["rate"] == trial02.rate


def test_broad_settings_placement_and_static_samples_apply(tmp_path: Path) -> None:
    rec = only(ReplaySource(path=str(MAT), static_samples=50, segments={"imu": "forearm"}))
    assert rec.static_samples == 50 and rec.sensors["imu"].placement.segment == "forearm"
    with pytest.warns(ReplayFormatWarning, match=r"broad_02_excerpt\.mat.*rate parameter"):
        rec = only(ReplaySource(path=str(MAT), rate=100.0))
    assert rec.rate == pytest.approx(285.714285, rel=1e-6)


def test_bad_mat_files_name_file_and_variable(tmp_path: Path) -> None:
    text = tmp_path / "notes.mat"
    text.write_text("just some words")
    msg = error_text(ReplaySource(path=str(text)))
    assert "notes.mat" in msg and "MATLAB 5.0 MAT-file" in msg and "byte 0" in msg
    import scipy.io

    partial = tmp_path / "partial.mat"
    scipy.io.savemat(partial, {"imu_gyr": np.zeros((5, 3)), "imu_acc": np.zeros((5, 3))})
    msg = error_text(ReplaySource(path=str(partial)))
    assert "partial.mat" in msg and "variable 'imu_mag' is missing" in msg
    wrong = tmp_path / "wrong.mat"
    scipy.io.savemat(
        wrong,
        {
            "imu_gyr": np.zeros((5, 2)),
            "imu_acc": np.zeros((5, 3)),
            "imu_mag": np.zeros((5, 3)),
            "opt_quat": np.zeros((5, 4)),
            "movement": np.ones(5, bool),
            "sampling_rate": 100.0,
        },
    )
    msg = error_text(ReplaySource(path=str(wrong)))
    assert "wrong.mat" in msg and "variable 'imu_gyr' has shape (5, 2)" in msg


# -- Xsens MT Manager ASCII ------------------------------------------------------------


@pytest.mark.parametrize("name", list(XSENS))
def test_xsens_export_values_time_and_reference_frame(name: str) -> None:
    layout, frame, n_comments = XSENS[name]
    _, names, table = xsens_table(name)
    src = ReplaySource(path=str(DATA / name), xsens_orientation_as_reference=True)
    assert detect_format(DATA / name) == "xsens-ascii"
    rec = no_warnings(src)
    imu = rec.sensors["imu"]
    col = {n: j for j, n in enumerate(names)}
    for kind, cols in (("acc", "Acc"), ("gyr", "Gyr"), ("mag", "Mag")):
        np.testing.assert_array_equal(
            getattr(imu, kind), table[:, [col[f"{cols}_{a}"] for a in "XYZ"]]
        )
    assert rec.rate == 100.0 and rec.name == Path(name).stem
    np.testing.assert_allclose(rec.time, np.arange(12) / 100.0, rtol=0, atol=1e-15)
    assert rec.meta["layout"] == layout and rec.meta["comment_lines"] == n_comments
    assert rec.meta["header_line"] == n_comments + 1
    assert rec.meta["export_frame"] == frame and rec.world_frame == "ENU"
    assert rec.meta["units"]["mag"] == "a.u." and "not converted" in rec.meta["mag_note"]
    timing = rec.meta["timing"]
    assert timing["source"] == "counter" and timing["n_gaps"] == 0
    # the reference, converted to ENU, puts gravity on +z and magnetic north on +y
    q = rec.truth.sensor_orientations["imu"]
    assert rec.truth.valid.all()
    up = rotate(q, imu.acc)
    np.testing.assert_allclose(up, np.tile([0, 0, 9.81], (12, 1)), atol=0.08)
    field = rotate(q, imu.mag)
    heading = np.degrees(np.arctan2(field[:, 0], field[:, 1]))  # 0 = north (+y)
    assert np.max(np.abs(heading)) < 2.0
    assert np.all(field[:, 2] < -0.8)  # dips down, 67° inclination


def test_xsens_frame_override_changes_the_heading() -> None:
    name = "xsens_legacy.txt"
    rec = only(
        ReplaySource(
            path=str(DATA / name), xsens_orientation_as_reference=True, xsens_world_frame="ENU"
        )
    )
    field = rotate(rec.truth.sensor_orientations["imu"], rec.sensors["imu"].mag)
    # NWU quaternions taken as ENU: magnetic north lands on +x, 90° off
    assert np.all(field[:, 0] > 0.35) and np.all(np.abs(field[:, 1]) < 0.02)
    assert rec.meta["export_frame_origin"] == "the world_frame parameter"


def test_xsens_header_frame_conflict_is_warned() -> None:
    with pytest.warns(ReplayFormatWarning, match="NED.*NWU"):
        rec = only(
            ReplaySource(
                path=str(DATA / "xsens_mtmanager2022.txt"),
                xsens_orientation_as_reference=True,
                xsens_world_frame="NWU",
            )
        )
    assert rec.meta["export_frame"] == "NWU"


def test_xsens_without_reference_and_with_field_strength() -> None:
    rec = only(
        ReplaySource(
            path=str(DATA / "xsens_mtmanager.txt"),
            xsens_mag_field_strength=49.0,
            units={"gyr": "rad/s"},
        )
    )
    assert rec.truth is None
    assert rec.meta["orientation"] == {
        "columns": ["Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"],
        "kind": "quat",
        "used_as_reference": False,
    }
    _, names, table = xsens_table("xsens_mtmanager.txt")
    j = names.index("Mag_X")
    np.testing.assert_allclose(rec.sensors["imu"].mag[:, 0], table[:, j] * 49.0, rtol=1e-15)
    assert rec.meta["units"]["mag"] == "uT"
    n = np.linalg.norm(rec.sensors["imu"].mag, axis=1)
    assert np.all(np.abs(n - 49.0) < 1.0)  # an earth field of 49 µT


def test_xsens_deg_s_gyro_units() -> None:
    rec = only(ReplaySource(path=str(DATA / "xsens_legacy.txt"), units={"gyr": "deg/s"}))
    _, names, table = xsens_table("xsens_legacy.txt")
    np.testing.assert_allclose(
        rec.sensors["imu"].gyr[:, 2], table[:, names.index("Gyr_Z")] * math.pi / 180, rtol=1e-15
    )


def test_xsens_counter_wraps_without_a_gap() -> None:
    rec = only(ReplaySource(path=str(DATA / "xsens_mtmanager.txt")))
    t = rec.meta["timing"]
    assert t["counter_wraps"] == 1 and t["first_counter"] == 65530 and t["n_gaps"] == 0
    assert t["clock"]["rate_estimated"] == pytest.approx(100.0, rel=1e-12)
    assert t["rate_mismatch"] is None and t["non_uniform"] is False


def test_xsens_missing_sample_is_a_gap_with_its_line(tmp_path: Path) -> None:
    # drop sample 5 (counter 65535, line 12): the counter jumps 65534 -> 0
    path = write_variant(tmp_path, "xsens_mtmanager.txt", lambda ls: ls[:11] + ls[12:])
    with pytest.warns(ReplayTimingWarning, match=r"xsens_mtmanager\.txt: 1 gap.*line 12"):
        rec = only(ReplaySource(path=str(path)))
    assert rec.n_samples == 11
    np.testing.assert_allclose(rec.time, np.delete(np.arange(12), 5) / 100.0, atol=1e-15)
    gap = rec.meta["timing"]["gaps"][0]
    assert gap == {"sample": 5, "line": 12, "time": 0.06, "dt": 0.02, "missing_samples": 1}


def test_xsens_header_rate_that_lies_is_caught_by_sample_time_fine(tmp_path: Path) -> None:
    def lie(lines):
        return [ln.replace("Update Rate: 100.0Hz", "Update Rate: 50.0Hz") for ln in lines]

    path = write_variant(tmp_path, "xsens_mtmanager.txt", lie)
    with pytest.warns(
        ReplayTimingWarning,
        match=r"xsens_mtmanager\.txt.*header line 2.*50 Hz"
        r".*device clock \(100 Hz",
    ):
        rec = only(ReplaySource(path=str(path)))
    mismatch = rec.meta["timing"]["rate_mismatch"]
    assert mismatch["declared"] == 50.0 and mismatch["estimated"] == pytest.approx(100.0)
    assert rec.rate == 50.0  # the header's rate is kept; the report says it is suspect


def test_xsens_rate_parameter_overrides_the_header_with_a_warning() -> None:
    with pytest.warns(ReplayTimingWarning, match=r"xsens_legacy\.txt.*100 Hz.*rate parameter"):
        rec = only(ReplaySource(path=str(DATA / "xsens_legacy.txt"), rate=120.0))
    assert rec.rate == 120.0 and rec.meta["rate"]["parameter_vs_header"]["estimated"] == 120.0


def test_xsens_truncated_last_row_is_dropped_and_said(tmp_path: Path) -> None:
    def cut(lines):
        return lines[:-1] + [lines[-1][: len(lines[-1]) // 2]]

    path = write_variant(tmp_path, "xsens_mtmanager.txt", cut, newline=False)
    with pytest.warns(ReplayFormatWarning, match=r"xsens_mtmanager\.txt.*line 18.*dropped"):
        rec = only(ReplaySource(path=str(path)))
    assert rec.n_samples == 11 and rec.meta["truncated"]["line"] == 18
    # the same short row followed by a line break is a malformed file, not a truncation
    path = write_variant(tmp_path, "xsens_mtmanager.txt", cut, newline=True)
    msg = error_text(ReplaySource(path=str(path)))
    assert "xsens_mtmanager.txt" in msg and "line 18 has" in msg


def test_xsens_wrong_delimiter_unknown_layout_missing_columns(tmp_path: Path) -> None:
    commas = write_variant(
        tmp_path, "xsens_mtmanager.txt", lambda ls: [ln.replace("\t", ",") for ln in ls]
    )
    msg = error_text(ReplaySource(path=str(commas), format="xsens-ascii"))
    assert "xsens_mtmanager.txt" in msg and "line 6" in msg and "no tab" in msg and "','" in msg

    renamed = write_variant(
        tmp_path, "xsens_legacy.txt", lambda ls: [ln.replace("Counter", "Index") for ln in ls]
    )
    assert detect_format(renamed) == "csv"  # no counter column: not recognised as Xsens
    msg = error_text(ReplaySource(path=str(renamed), format="xsens-ascii"))
    assert "xsens_legacy.txt" in msg and "unknown Xsens export layout" in msg and "line 5" in msg

    def drop_gyr_y(lines):
        out = []
        for ln in lines:
            if ln.startswith("//"):
                out.append(ln)
                continue
            cells = ln.split("\t")
            del cells[5]  # Gyr_Y in the legacy layout
            out.append("\t".join(cells))
        return out

    path = write_variant(tmp_path, "xsens_legacy.txt", drop_gyr_y)
    msg = error_text(ReplaySource(path=str(path)))
    assert "xsens_legacy.txt" in msg and "'Gyr_Y'" in msg and "line 5" in msg


def test_xsens_nan_rows_are_refused_with_every_line(tmp_path: Path) -> None:
    def blank(lines):
        for i in (8, 11):
            cells = lines[i].split("\t")
            cells[3] = "" if i == 8 else "NaN"  # Acc_Y
            lines[i] = "\t".join(cells)
        return lines

    path = write_variant(tmp_path, "xsens_mtmanager.txt", blank)
    msg = error_text(ReplaySource(path=str(path)))
    assert "xsens_mtmanager.txt" in msg and "line 9, column 'Acc_Y'" in msg
    assert "2 row(s)" in msg and "lines 9, 12" in msg


def test_xsens_repeated_counter_and_missing_rate(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "xsens_legacy.txt", lambda ls: ls[:8] + [ls[7]] + ls[8:])
    msg = error_text(ReplaySource(path=str(path)))
    assert "xsens_legacy.txt" in msg and "line 9" in msg and "duplicated" in msg
    path = write_variant(
        tmp_path, "xsens_legacy.txt", lambda ls: [ln for ln in ls if "Sample rate" not in ln]
    )
    msg = error_text(ReplaySource(path=str(path)))
    assert "xsens_legacy.txt" in msg and "Update Rate" in msg
    assert only(ReplaySource(path=str(path), rate=100.0)).rate == 100.0


# -- CSV defects ------------------------------------------------------------------------


def _table(
    path: Path,
    n: int = 20,
    rate: float = 25.0,
    banner: tuple[str, ...] = (),
    sep: str = ",",
    newline: bool = True,
    edit=None,
) -> Path:
    rng = np.random.default_rng(7)
    rows = []
    for k in range(n):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        rows.append(
            [
                f"{k / rate:.6f}",
                *(f"{v:.6f}" for v in rng.normal(size=6)),
                *(f"{v:.6f}" for v in q),
                "1",
            ]
        )
    names = [
        "t",
        "s_gyr_x",
        "s_gyr_y",
        "s_gyr_z",
        "s_acc_x",
        "s_acc_y",
        "s_acc_z",
        "s_quat_w",
        "s_quat_x",
        "s_quat_y",
        "s_quat_z",
        "visible",
    ]
    if edit is not None:
        edit(names, rows)
    text = "\n".join([*banner, sep.join(names), *(sep.join(r) for r in rows)])
    path.write_text(text + ("\n" if newline else ""))
    return path


def test_csv_banner_rate_that_lies_is_warned(tmp_path: Path) -> None:
    path = _table(tmp_path / "lie.csv", banner=("logger v2; sample rate: 50 Hz",))
    with pytest.warns(ReplayTimingWarning, match=r"lie\.csv.*header line 1.*50 Hz.*time stamps"):
        rec = only(ReplaySource(path=str(path), header_rows=1, time_column="t"))
    m = rec.meta["timing"]["rate_mismatch"]
    assert m["declared"] == 50.0 and m["estimated"] == pytest.approx(25.0, rel=1e-6)
    assert rec.rate == pytest.approx(25.0, rel=1e-6)
    # an honest banner, or a matching nominal_rate, says nothing
    ok = _table(tmp_path / "ok.csv", banner=("sample rate: 25 Hz",))
    assert (
        no_warnings(ReplaySource(path=str(ok), header_rows=1, time_column="t")).meta["timing"][
            "rate_mismatch"
        ]
        is None
    )
    with pytest.warns(ReplayTimingWarning, match=r"nominal_rate parameter \(26 Hz\)"):
        only(ReplaySource(path=str(ok), header_rows=1, time_column="t", nominal_rate=26.0))
    assert no_warnings(
        ReplaySource(path=str(ok), header_rows=1, time_column="t", nominal_rate=25.2)
    ).rate == pytest.approx(25.0)


def test_csv_banner_rate_against_rate_parameter(tmp_path: Path) -> None:
    path = _table(tmp_path / "r.csv", banner=("rate: 50 Hz",))
    with pytest.warns(ReplayTimingWarning, match=r"r\.csv.*50 Hz.*rate parameter \(25 Hz"):
        rec = only(ReplaySource(path=str(path), header_rows=1, rate=25.0))
    assert rec.meta["time"] == {"source": "rate", "rate": 25.0}
    assert rec.meta["timing"]["rate_mismatch"]["declared"] == 50.0


def test_csv_nan_rows_are_refused_listing_lines(tmp_path: Path) -> None:
    def nan(names, rows):
        rows[3][names.index("s_acc_y")] = "nan"
        rows[9][names.index("s_gyr_z")] = ""

    path = _table(tmp_path / "nan.csv", edit=nan)
    msg = error_text(ReplaySource(path=str(path), time_column="t"))
    assert "nan.csv" in msg and "line 5, column 's_acc_y'" in msg
    assert "2 row(s)" in msg and "lines 5, 11" in msg


def test_csv_truncated_last_line_is_dropped(tmp_path: Path) -> None:
    def cut(names, rows):
        rows[-1] = rows[-1][:5]

    path = _table(tmp_path / "cut.csv", edit=cut, newline=False)
    with pytest.warns(ReplayFormatWarning, match=r"cut\.csv.*line 21.*dropped, 19"):
        rec = only(ReplaySource(path=str(path), time_column="t"))
    assert rec.n_samples == 19 and rec.meta["truncated"] == {
        "line": 21,
        "fields": 5,
        "expected": 12,
    }
    path = _table(tmp_path / "short.csv", edit=cut, newline=True)
    msg = error_text(ReplaySource(path=str(path), time_column="t"))
    assert "short.csv" in msg and "line 21 has 5 fields" in msg


def test_csv_wrong_delimiter_says_which_would_work(tmp_path: Path) -> None:
    path = _table(tmp_path / "semi.csv", sep=";")
    msg = error_text(ReplaySource(path=str(path), time_column="t", delimiter=","))
    assert "semi.csv" in msg and "';'" in msg and "delimiter" in msg


def test_csv_valid_column_marks_reference_samples(tmp_path: Path) -> None:
    def occlude(names, rows):
        for i in (2, 3, 4):
            rows[i][names.index("visible")] = "0"

    path = _table(tmp_path / "occ.csv", edit=occlude)
    rec = only(ReplaySource(path=str(path), time_column="t", valid_column="visible"))
    expect = np.ones(20, bool)
    expect[[2, 3, 4]] = False
    np.testing.assert_array_equal(rec.truth.valid, expect)
    assert rec.meta["valid_column"] == {"name": "visible", "marked_invalid": 3}
    assert np.isnan(rec.truth.sensor_orientations["s"][2]).all()

    def bad(names, rows):
        rows[6][names.index("visible")] = "maybe"

    path = _table(tmp_path / "flag.csv", edit=bad)
    msg = error_text(ReplaySource(path=str(path), time_column="t", valid_column="visible"))
    assert "flag.csv" in msg and "line 8" in msg and "'maybe'" in msg


# -- timing -------------------------------------------------------------------------------


def test_check_timing_counter_wrap_gap_and_clock_jitter() -> None:
    counter = np.array([65533, 65534, 65535, 0, 3, 4])  # wrap, then 2 missing
    clock = np.array([0.0, 0.01, 0.02, 0.03, 0.06, 0.0745])  # last interval 45% long
    with pytest.warns(ReplayTimingWarning) as record:
        res = check_timing(
            "f.txt",
            n=6,
            counter=counter,
            clock=clock,
            declared_rate=100.0,
            rate_origin="header",
            lines=[10, 11, 12, 13, 14, 15],
        )
    text = " ".join(str(w.message) for w in record)
    assert "f.txt: 1 gap(s)" in text and "2 missing" in text and "non-uniform" in text
    np.testing.assert_allclose(res.time, [0, 0.01, 0.02, 0.03, 0.06, 0.07], atol=1e-15)
    r = res.report
    assert r["counter_wraps"] == 1 and r["missing_samples"] == 2
    assert r["gaps"][0]["line"] == 14 and r["first_irregular"] == {"sample": 5, "line": 15}
    np.testing.assert_array_equal(res.counter, [0, 1, 2, 3, 6, 7])


def test_check_timing_time_stamps_and_errors() -> None:
    t = np.r_[np.arange(10), np.arange(13, 20)] / 50.0
    with pytest.warns(ReplayTimingWarning, match="sample 10"):
        res = check_timing("g.csv", n=len(t), time=t)
    assert res.rate == pytest.approx(50.0) and res.report["gaps"][0]["missing_samples"] == 3
    with pytest.raises(InputDataError, match=r"g\.csv: sample 2: time"):
        check_timing("g.csv", n=3, time=[0.0, 0.1, 0.1])
    with pytest.raises(InputDataError, match=r"g\.csv: line 4: sample counter 7 repeats"):
        check_timing("g.csv", n=3, counter=[6, 7, 7], declared_rate=10.0, lines=[2, 3, 4])
    with pytest.raises(InputDataError, match="no sample rate"):
        check_timing("g.csv", n=3, counter=[1, 2, 3])


# -- detection ------------------------------------------------------------------------------


def test_detection_by_content_and_suffix(tmp_path: Path) -> None:
    assert detect_format(MAT) == "broad-mat"
    assert detect_format(broad_sample_trials()[0]) == "broad-hdf5"
    moved = tmp_path / "trial.bin"  # no suffix to go by: the HDF5 signature decides
    moved.write_bytes(broad_sample_trials()[0].read_bytes()[:4096])
    assert detect_format(moved) == "broad-hdf5"
    with h5py.File(tmp_path / "ub.dat", "w", userblock_size=1024) as h5:
        h5["x"] = np.zeros(3)
    assert detect_format(tmp_path / "ub.dat") == "broad-hdf5"  # signature after a user block
    export = tmp_path / "export.csv"  # an Xsens export named .csv is still an Xsens export
    export.write_text((DATA / "xsens_legacy.txt").read_text())
    assert detect_format(export) == "xsens-ascii"
    banner = tmp_path / "banner.txt"  # '//' banner but no counter header: a table
    banner.write_text("// exported by logger\nt,s_gyr_x\n0,1\n")
    assert detect_format(banner) == "csv"


def test_undetectable_file_lists_every_format_tried(tmp_path: Path) -> None:
    path = tmp_path / "blob.xyz"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(InputDataError) as info:
        detect_format(path)
    msg = str(info.value)
    assert "blob.xyz" in msg
    for fmt in FORMATS:
        assert f"{fmt}:" in msg
    assert "PacketCounter" in msg and "MATLAB 5.0 MAT-file" in msg and "HDF5" in msg
    empty = tmp_path / "empty.csv"
    empty.write_bytes(b"")
    assert "empty" in error_text(ReplaySource(path=str(empty)))


# -- parameters ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"nominal_rate": -1.0}, "nominal_rate"),
        ({"nominal_rate": 25.0}, "nominal_rate"),  # without time_column
        ({"valid_column": ""}, "valid_column"),
        ({"xsens_orientation_as_reference": "yes"}, "xsens_orientation_as_reference"),
        ({"xsens_world_frame": "XYZ"}, "xsens_world_frame"),
        ({"xsens_mag_field_strength": 0.0}, "xsens_mag_field_strength"),
        ({"format": "mat"}, "format"),
    ],
)
def test_new_parameters_are_checked(kwargs: dict, param: str) -> None:
    with pytest.raises(ParameterError) as info:
        ReplaySource(path="x.txt", **kwargs)
    assert param in str(info.value)
