"""ReplaySource: npz and CSV/TSV replay, unit conversion, timing checks, clear errors."""

from __future__ import annotations

import math
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from fusionlab.errors import InputDataError, ParameterError
from fusionlab.recording import GroundTruth, ImuData, Recording, SensorPlacement
from fusionlab.recording_io import save_recording
from fusionlab.sources.base import Source
from fusionlab.sources.replay import STANDARD_GRAVITY, ReplaySource, ReplayTimingWarning

N = 60
RATE = 25.0
SENSORS = {"ua": "upper_arm", "fa": "forearm"}


def make_recording(seed: int = 0, name: str = "trial") -> Recording:
    rng = np.random.default_rng(seed)
    t = 2.0 + np.arange(N) / RATE
    sensors, quats = {}, {}
    for segment in SENSORS.values():
        q = rng.normal(size=(N, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        quats[segment] = q
        sensors[segment] = ImuData(
            time=t,
            gyr=rng.normal(size=(N, 3)) * 2.0,
            acc=rng.normal(size=(N, 3)) + [0.0, 0.0, 9.81],
            mag=rng.normal(size=(N, 3)) * 30.0,
            placement=SensorPlacement(segment),
        )
    truth = GroundTruth(sensor_orientations=quats, valid=np.ones(N, dtype=bool))
    return Recording(name, RATE, sensors, static_samples=5, truth=truth, meta={"seed": seed})


# the column mapping a scenario would give for the tables written below
COLUMNS = {
    f"{seg}.{kind}": [f"{short}_{kind}_{a}" for a in axes]
    for short, seg in SENSORS.items()
    for kind, axes in (("gyr", "xyz"), ("acc", "xyz"), ("mag", "xyz"), ("quat", "wxyz"))
}
UNITS = {"gyr": "deg/s", "acc": "g", "mag": "mgauss"}
SCALE = {"gyr": 180.0 / math.pi, "acc": 1.0 / STANDARD_GRAVITY, "mag": 10.0}  # SI -> file unit


def write_table(
    path: Path,
    rec: Recording,
    *,
    delimiter: str = ",",
    banner: tuple[str, ...] = (),
    drop: range | tuple[int, ...] = (),
    time_s: np.ndarray | None = None,
    edit=None,
) -> Path:
    """Write ``rec`` as a table in deg/s, g, mGauss with a millisecond time column."""
    names = ["time_ms"]
    blocks = [((rec.time if time_s is None else time_s) * 1000.0)[:, None]]
    for short, seg in SENSORS.items():
        imu = rec.sensors[seg]
        for kind in ("gyr", "acc", "mag"):
            names += [f"{short}_{kind}_{a}" for a in "xyz"]
            blocks.append(getattr(imu, kind) * SCALE[kind])
        names += [f"{short}_quat_{a}" for a in "wxyz"]
        blocks.append(rec.truth.sensor_orientations[seg])
    table = np.hstack(blocks)
    rows = [[repr(float(v)) for v in row] for k, row in enumerate(table) if k not in drop]
    if edit is not None:
        edit(names, rows)
    sep = " " if delimiter == "whitespace" else delimiter
    lines = [*banner, sep.join(names), *(sep.join(r) for r in rows)]
    path.write_text("\n".join(lines) + "\n")
    return path


def table_source(path: Path, **kw) -> ReplaySource:
    params = dict(
        path=str(path),
        time_column="time_ms",
        time_unit="ms",
        columns=COLUMNS,
        units=UNITS,
        segments={seg: seg for seg in SENSORS.values()},
    )
    params.update(kw)
    return ReplaySource(**params)


def only(source: ReplaySource) -> Recording:
    recs = list(source.recordings([0]))
    assert len(recs) == 1
    return recs[0]


def assert_si_equal(
    got: Recording, want: Recording, rows: np.ndarray | slice = slice(None)
) -> None:
    np.testing.assert_allclose(got.time, want.time[rows], rtol=0, atol=1e-12)
    for seg in SENSORS.values():
        for kind in ("gyr", "acc", "mag"):
            np.testing.assert_allclose(
                getattr(got.sensors[seg], kind),
                getattr(want.sensors[seg], kind)[rows],
                rtol=0,
                atol=1e-12,
            )
        np.testing.assert_allclose(
            got.truth.sensor_orientations[seg],
            want.truth.sensor_orientations[seg][rows],
            rtol=0,
            atol=1e-12,
        )


def error_text(source: ReplaySource) -> str:
    with pytest.raises(InputDataError) as info:
        list(source.recordings([0]))
    return str(info.value)


# -- npz ------------------------------------------------------------------------------


def test_npz_replay_is_exact_and_sorted(tmp_path: Path) -> None:
    recs = {f"rep{i}": make_recording(seed=i, name=f"elev/rep{i}") for i in (2, 0, 1)}
    for stem, rec in recs.items():
        save_recording(rec, tmp_path / f"{stem}.npz")
    (tmp_path / "notes.md").write_text("not a recording")
    for path in (tmp_path, tmp_path / "rep*.npz"):
        src = ReplaySource(path=str(path))
        assert src.count([1, 2, 3]) == 3
        got = list(src.recordings([]))
        assert [r.name for r in got] == ["elev/rep0", "elev/rep1", "elev/rep2"]
        for r in got:
            want = recs[r.name.split("/")[1]]
            assert dict(r.meta) == dict(want.meta) and r.static_samples == want.static_samples
            for seg in SENSORS.values():
                for kind in ("time", "gyr", "acc", "mag"):
                    a, b = getattr(r.sensors[seg], kind), getattr(want.sensors[seg], kind)
                    assert a.tobytes() == b.tobytes()


def test_replay_is_deterministic_and_not_stochastic(tmp_path: Path) -> None:
    save_recording(make_recording(), tmp_path / "a.npz")
    src = ReplaySource(path=str(tmp_path / "a.npz"))
    assert isinstance(src, Source) and src.stochastic is False
    a, b = only(src), next(iter(src.recordings([99])))
    assert a.sensors["forearm"].gyr.tobytes() == b.sensors["forearm"].gyr.tobytes()


# -- CSV round trip -------------------------------------------------------------------


def test_csv_in_deg_g_mgauss_and_ms_comes_back_in_si(tmp_path: Path) -> None:
    rec = make_recording()
    path = write_table(tmp_path / "trial01.csv", rec)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # uniform time stamps: no timing warning
        got = only(table_source(path, static_samples=5))
    assert got.name == "trial01"
    assert got.rate == pytest.approx(RATE, rel=1e-9)
    assert got.static_samples == 5
    assert_si_equal(got, rec)
    assert got.truth.valid.all()
    assert got.sensors["forearm"].placement == SensorPlacement("forearm")
    t = got.meta["time"]
    assert t["n_gaps"] == 0 and t["non_uniform"] is False
    assert got.meta["units"] == {"gyr": "deg/s", "acc": "g", "mag": "mgauss"}


@pytest.mark.parametrize(
    ("kind", "unit", "si"),
    [
        ("gyr", "deg/s", math.pi / 180),
        ("acc", "g", 9.80665),
        ("mag", "nT", 1e-3),
        ("mag", "mT", 1e3),
        ("mag", "gauss", 100.0),
        ("mag", "mgauss", 0.1),
    ],
)
def test_one_file_unit_in_si(tmp_path: Path, kind: str, unit: str, si: float) -> None:
    path = tmp_path / "unit.csv"
    path.write_text("gx,gy,gz,ax,ay,az,mx,my,mz\n" + "1,1,1,1,1,1,1,1,1\n" * 3)
    cols = {"s.gyr": ["gx", "gy", "gz"], "s.acc": ["ax", "ay", "az"], "s.mag": ["mx", "my", "mz"]}
    rec = only(ReplaySource(path=str(path), rate=10.0, columns=cols, units={kind: unit}))
    assert getattr(rec.sensors["s"], kind)[0, 0] == pytest.approx(si, rel=1e-15)
    other = "acc" if kind != "acc" else "gyr"
    assert getattr(rec.sensors["s"], other)[0, 0] == 1.0  # default SI unit untouched


def test_rate_instead_of_time_column(tmp_path: Path) -> None:
    rec = make_recording()
    path = write_table(tmp_path / "t.csv", rec)
    got = only(table_source(path, time_column=None, rate=100.0))
    np.testing.assert_array_equal(got.time, np.arange(N) / 100.0)
    assert got.rate == 100.0 and got.meta["time"] == {"source": "rate", "rate": 100.0}


def test_header_rows_are_skipped(tmp_path: Path) -> None:
    rec = make_recording()
    banner = ("// exported by DeviceStudio 4.2, 2024-05-01", "sensors: 2; rate, 25 Hz", "")
    path = write_table(tmp_path / "banner.csv", rec, banner=banner)
    got = only(table_source(path, header_rows=2))  # the blank third line is skipped too
    assert_si_equal(got, rec)
    assert got.meta["header_line"] == 4
    # without skipping, the banner is taken as the header and the columns are missing
    msg = error_text(table_source(path))
    assert "banner.csv" in msg and "'time_ms'" in msg and "not found" in msg


@pytest.mark.parametrize(
    ("written", "param"),
    [
        ("\t", "auto"),
        ("\t", "tab"),
        (";", "auto"),
        (";", ";"),
        ("whitespace", "auto"),
        (",", "comma"),
    ],
)
def test_delimiters(tmp_path: Path, written: str, param: str) -> None:
    rec = make_recording()
    path = write_table(tmp_path / "d.tsv", rec, delimiter=written)
    got = only(table_source(path, delimiter=param))
    assert_si_equal(got, rec)
    assert got.meta["delimiter"] == ("whitespace" if written == "whitespace" else written)


def test_columns_inferred_from_names(tmp_path: Path) -> None:
    rec = make_recording()

    def rename(names, rows):
        for i, n in enumerate(names):
            if n != "time_ms":
                short, kind, axis = n.split("_")
                names[i] = f"{SENSORS[short]}.{kind}.{axis}"

    path = write_table(tmp_path / "named.csv", rec, edit=rename)
    got = only(ReplaySource(path=str(path), time_column="time_ms", time_unit="ms", units=UNITS))
    assert sorted(got.sensors) == ["forearm", "upper_arm"]
    assert_si_equal(got, rec)


def test_toml_table_builds_the_source(tmp_path: Path) -> None:
    rec = make_recording()
    path = write_table(tmp_path / "scn.csv", rec)
    lines = [
        f"path = '{path}'",
        "time_column = 'time_ms'",
        "time_unit = 'ms'",
        "[units]",
        "gyr = 'deg/s'",
        "acc = 'g'",
        "mag = 'mgauss'",
        "[columns]",
    ]
    lines += [f"'{k}' = {v!r}".replace("'", '"') for k, v in COLUMNS.items()]
    params = tomllib.loads("\n".join(lines))
    assert_si_equal(only(ReplaySource(**params)), rec)


# -- timing ---------------------------------------------------------------------------


def test_gap_is_reported_in_meta_and_warned(tmp_path: Path) -> None:
    rec = make_recording()
    dropped = range(20, 25)
    path = write_table(tmp_path / "gappy.csv", rec, drop=dropped)
    with pytest.warns(ReplayTimingWarning, match=r"gappy\.csv.*1 gap"):
        got = only(table_source(path))
    keep = np.setdiff1d(np.arange(N), list(dropped))
    assert_si_equal(got, rec, keep)  # samples are kept as they are, not interpolated
    t = got.meta["time"]
    assert t["n_gaps"] == 1
    gap = t["gaps"][0]
    assert gap["line"] == 1 + 20 + 1  # header is line 1; the sample after the gap is #25
    assert gap["missing_samples"] == 5
    assert gap["dt"] == pytest.approx(6 / RATE)
    assert got.rate == pytest.approx(RATE, rel=1e-9)


def test_jittery_time_stamps_are_reported(tmp_path: Path) -> None:
    rec = make_recording()
    rng = np.random.default_rng(3)
    t = rec.time + rng.uniform(-0.15, 0.15, N) / RATE  # intervals within ±30%: no gap
    path = write_table(tmp_path / "jitter.csv", rec, time_s=t)
    with pytest.warns(ReplayTimingWarning, match="non-uniform"):
        got = only(table_source(path))
    assert got.meta["time"]["non_uniform"] is True
    assert got.meta["time"]["max_jitter"] > 0.1
    np.testing.assert_allclose(got.time, t, atol=1e-12)


def test_time_not_increasing_names_line(tmp_path: Path) -> None:
    rec = make_recording()
    t = rec.time.copy()
    t[10] = t[9]
    path = write_table(tmp_path / "back.csv", rec, time_s=t)
    msg = error_text(table_source(path))
    assert "back.csv" in msg and "line 12" in msg and "increase" in msg


# -- reference validity -----------------------------------------------------------------


def _blank_reference(names, rows):
    w = names.index("fa_quat_w")
    for j in range(w, w + 4):
        rows[3][j] = "0"
    rows[7][names.index("ua_quat_y")] = ""
    rows[8][names.index("ua_quat_x")] = "nan"


def test_invalid_reference_samples_are_excluded(tmp_path: Path) -> None:
    rec = make_recording()
    path = write_table(tmp_path / "ref.csv", rec, edit=_blank_reference)
    got = only(table_source(path))
    expect = np.ones(N, dtype=bool)
    expect[[3, 7, 8]] = False
    np.testing.assert_array_equal(got.truth.valid, expect)
    assert np.isnan(got.truth.sensor_orientations["forearm"][3]).all()
    assert got.meta["invalid_reference_samples"] == 3
    np.testing.assert_allclose(
        got.truth.sensor_orientations["upper_arm"][expect],
        rec.truth.sensor_orientations["upper_arm"][expect],
        atol=1e-12,
    )


@pytest.mark.parametrize(
    ("mode", "fragment"),
    [
        ("none", "line 9, column 'ua_quat_y'"),
        ("nan", "line 5, column 'fa_quat_w'"),
        ("zero", "line 9, column 'ua_quat_y'"),
    ],
)
def test_invalid_reference_refused_by_mode(tmp_path: Path, mode: str, fragment: str) -> None:
    path = write_table(tmp_path / "ref.csv", make_recording(), edit=_blank_reference)
    msg = error_text(table_source(path, invalid_reference=mode))
    assert "ref.csv" in msg and fragment in msg


# -- errors naming file and column/line ----------------------------------------------


def test_missing_column_suggests_closest(tmp_path: Path) -> None:
    path = write_table(tmp_path / "cols.csv", make_recording())
    cols = dict(COLUMNS, **{"forearm.gyr": ["fa_gyr_x", "fa_gyro_y", "fa_gyr_z"]})
    msg = error_text(table_source(path, columns=cols))
    assert "cols.csv" in msg and "'fa_gyro_y'" in msg and "'fa_gyr_y'" in msg
    assert "columns['forearm.gyr']" in msg


def test_missing_time_column_is_named(tmp_path: Path) -> None:
    path = write_table(tmp_path / "t.csv", make_recording())
    msg = error_text(table_source(path, time_column="timestamp"))
    assert "t.csv" in msg and "'timestamp'" in msg and "time_column" in msg


def test_non_numeric_cell_names_file_line_and_column(tmp_path: Path) -> None:
    def corrupt(names, rows):
        rows[6][names.index("ua_acc_y")] = "12..5"

    path = write_table(tmp_path / "bad.csv", make_recording(), banner=("banner",), edit=corrupt)
    msg = error_text(table_source(path, header_rows=1))
    assert "bad.csv" in msg and "line 9" in msg and "'ua_acc_y'" in msg and "'12..5'" in msg


def test_empty_sensor_cell_is_an_error(tmp_path: Path) -> None:
    def blank(names, rows):
        rows[0][names.index("fa_mag_z")] = ""

    path = write_table(tmp_path / "gap.csv", make_recording(), edit=blank)
    msg = error_text(table_source(path))
    assert "gap.csv" in msg and "line 2" in msg and "'fa_mag_z'" in msg


def test_short_line_is_named(tmp_path: Path) -> None:
    def cut(names, rows):
        del rows[4][10:]

    path = write_table(tmp_path / "short.csv", make_recording(), edit=cut)
    msg = error_text(table_source(path))
    assert "short.csv" in msg and "line 6" in msg and "10 fields" in msg


def test_too_few_samples_for_static_period(tmp_path: Path) -> None:
    path = write_table(tmp_path / "st.csv", make_recording())
    msg = error_text(table_source(path, static_samples=N + 1))
    assert "st.csv" in msg and "static_samples" in msg


def test_auto_format_by_content_and_unknown_content(tmp_path: Path) -> None:
    rec = make_recording()
    save_recording(rec, tmp_path / "rec.bin")
    assert only(ReplaySource(path=str(tmp_path / "rec.bin"))).name == "trial"
    write_table(tmp_path / "table.log", rec)
    assert_si_equal(only(table_source(tmp_path / "table.log")), rec)
    (tmp_path / "blob.dat").write_bytes(bytes(range(256)))
    msg = error_text(ReplaySource(path=str(tmp_path / "blob.dat")))
    assert "blob.dat" in msg and "format" in msg


def test_explicit_npz_format_on_a_table(tmp_path: Path) -> None:
    path = write_table(tmp_path / "t.csv", make_recording())
    msg = error_text(ReplaySource(path=str(path), format="npz"))
    assert "t.csv" in msg and "not an .npz" in msg


def test_table_without_time_information(tmp_path: Path) -> None:
    path = write_table(tmp_path / "t.csv", make_recording())
    msg = error_text(ReplaySource(path=str(path), columns=COLUMNS))
    assert "t.csv" in msg and "time_column" in msg


def test_nothing_to_replay(tmp_path: Path) -> None:
    for path in (tmp_path / "missing.csv", tmp_path / "*.npz", tmp_path):
        with pytest.raises(InputDataError) as info:
            ReplaySource(path=str(path)).count([0])
        assert str(tmp_path) in str(info.value)


# -- parameters --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"path": ""}, "path"),
        ({"format": "hdf5"}, "format"),
        ({"delimiter": "::"}, "delimiter"),
        ({"delimiter": "."}, "delimiter"),
        ({"header_rows": -1}, "header_rows"),
        ({"header_rows": 1.5}, "header_rows"),
        ({"rate": 0.0}, "rate"),
        ({"rate": 25.0, "time_column": "t"}, "time_column"),
        ({"format": "csv"}, "time_column"),
        ({"time_unit": "min"}, "time_unit"),
        ({"units": {"gyro": "deg/s"}}, "units['gyro']"),
        ({"units": {"mag": "tesla"}}, "units['mag']"),
        ({"columns": {"forearm.gyr": ["a", "b"]}}, "columns['forearm.gyr']"),
        ({"columns": {"forearm.gyro": ["a", "b", "c"]}}, "columns['forearm.gyro']"),
        ({"columns": {"forearm.gyr": ["a", "b", "c"]}}, "'forearm.acc'"),
        ({"invalid_reference": "maybe"}, "invalid_reference"),
        ({"static_samples": -2}, "static_samples"),
        ({"columns": COLUMNS, "segments": {"forarm": "forearm"}}, "segments['forarm']"),
        ({"world_frame": ""}, "world_frame"),
    ],
)
def test_bad_parameters_name_the_parameter(kwargs: dict, param: str) -> None:
    params = {"path": "x.csv", **kwargs}
    with pytest.raises(ParameterError) as info:
        ReplaySource(**params)
    assert param in str(info.value)


def test_parameters_are_stored_and_no_work_in_init(tmp_path: Path) -> None:
    src = ReplaySource(path=str(tmp_path / "does-not-exist-yet.csv"), rate=50.0)
    assert src.get_params()["rate"] == 50.0
    assert set(src.get_params()) == set(ReplaySource.param_names())
