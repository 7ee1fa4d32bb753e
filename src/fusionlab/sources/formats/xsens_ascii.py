"""Xsens MT Manager ASCII exports (``.txt``) of one MTi/MTx/MTw.

Layout (see ``docs`` xbus notes, section 9.2): a block of ``//`` comment lines — 4,
5 or 12 of them depending on the MT Manager generation, so the header row is found
by scanning, never by a fixed skip — then one tab-separated header row, then one
tab-separated row per sample (legacy rows start with a space and end with a tab).

=================  ==============================================================
layout             header row
=================  ==============================================================
``legacy``         ``Counter  Acc_X Acc_Y Acc_Z  Gyr_X … Mag_X … Quat_w Quat_x …``
                   (MTx era, ``// Sample rate: 50.0Hz``)
``mt-manager``     ``PacketCounter  SampleTimeFine  [UTC …]  Acc_X …  Gyr_X …
                   Mag_X …  Quat_q0 Quat_q1 Quat_q2 Quat_q3`` (or ``Mat[i][j]`` or
                   ``Roll Pitch Yaw``), ``// Update Rate: 100.0Hz``
=================  ==============================================================

Conversions at this edge:

* **acc** m/s² and **gyr** rad/s, the units the device sends (override with
  ``units``); sensor frame, unchanged.
* **mag** is in arbitrary units normalised to the earth field strength at the
  calibration site. With ``mag_field_strength`` (µT, that local field's magnitude)
  it is converted to µT; otherwise it is kept as it is (≈ 1) and ``meta["units"]
  ["mag"]`` says ``"a.u."`` — direction-only uses (heading) are unaffected, any
  magnitude threshold is not in µT.
* **rate** from the ``Update Rate`` (or legacy ``Sample rate``) comment; the
  ``rate`` argument overrides it (a disagreement is warned about).
* **time** from the sample counter (16 bit, wrapping 65535 → 0) and the rate:
  ``t = unwrapped_counter / rate``, starting at 0 — never from wall-clock columns.
  Counter jumps are gaps (reported, not filled); a repeated counter is an error.
  ``SampleTimeFine`` (10 kHz device ticks), when exported, checks the declared rate
  and the uniformity of the sampling (see :mod:`.timing`).
* **orientation** (Xsens' own filter output q_GS, sensor → global, scalar first)
  becomes ``truth.sensor_orientations`` only with ``orientation_as_reference``;
  it is converted from the export's global frame to ENU by left-multiplying the
  fixed frame change (q_ENU←G ⊗ q_G←S; the sensor frame stays the one the inertial
  data are in). The global frame is the export's ``// Coordinate system:`` line,
  else the ``world_frame`` argument, else the generation's default: NWU (x magnetic
  north, y west, z up) for the legacy MTi/MTx (MT0100P §4.1.2), ENU for the newer
  MT Manager exports (MT0605P: ENU default, NWU the default "up to the third
  generation"). North is magnetic north. Rows whose orientation is empty hold the
  identity quaternion and are excluded through ``truth.valid``.

Bad files raise :class:`~fusionlab.errors.InputDataError` naming the file and the
line: no header row, a header that is not tab-separated (wrong delimiter), no
counter column (unknown layout), missing Acc/Gyr columns, a short row, a cell that
is not a number, and sensor cells that are empty or NaN (all such lines are
listed: sensor samples cannot be NaN, and are not silently dropped). A **last**
row cut short without a final line break — a file copied while MT Manager was
still writing it — is the one exception: that row is dropped, with a
:class:`~fusionlab.sources.formats.ReplayFormatWarning` and ``meta["truncated"]``
naming its line.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputDataError
from ...quaternion import from_euler_zyx, from_matrix, multiply, normalize
from ...recording import GroundTruth, ImuData, Recording, SensorPlacement
from . import ReplayFormatWarning
from .timing import check_timing, compare_rates, unwrap_counter

__all__ = ["FRAME_TO_ENU", "read_xsens_ascii"]

_S2 = math.sqrt(0.5)
#: q_ENU←G for each Xsens global frame G (w, x, y, z).
FRAME_TO_ENU: dict[str, tuple[float, float, float, float]] = {
    "ENU": (1.0, 0.0, 0.0, 0.0),
    # NWU → ENU: north (x) becomes +y, west (y) becomes -x: +90° about z
    "NWU": (_S2, 0.0, 0.0, _S2),
    # NED → ENU: swap x and y, flip z: 180° about (1, 1, 0)/√2
    "NED": (0.0, _S2, _S2, 0.0),
}
_DEFAULT_FRAME = {
    "legacy": ("NWU", "assumed: default global frame of the MTi/MTx (MT0100P §4.1.2)"),
    "mt-manager": ("ENU", "assumed: default global frame of MT Manager 4.x+ devices (MT0605P)"),
}
_UNITS: dict[str, dict[str, float]] = {
    "gyr": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "acc": {"m/s2": 1.0, "m/s^2": 1.0, "m/s²": 1.0, "g": 9.80665},
    "mag": {"uT": 1.0, "µT": 1.0, "nT": 1e-3, "mT": 1e3, "gauss": 100.0, "mgauss": 0.1},
}
_SENSOR_COLUMNS = {
    "acc": ("Acc_X", "Acc_Y", "Acc_Z"),
    "gyr": ("Gyr_X", "Gyr_Y", "Gyr_Z"),
    "mag": ("Mag_X", "Mag_Y", "Mag_Z"),
}
_QUAT_COLUMNS = (
    ("Quat_w", "Quat_x", "Quat_y", "Quat_z"),
    ("Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"),
)
_MAT_COLUMNS = tuple(f"Mat[{i}][{j}]" for j in (1, 2, 3) for i in (1, 2, 3))  # column by column
_EULER_COLUMNS = ("Roll", "Pitch", "Yaw")
_RATE_KEYS = ("update rate", "sample rate", "sampling rate", "output rate")
_FRAME_KEYS = ("coordinate system", "coordinate frame")
_RATE_VALUE = re.compile(r"([0-9]+(?:\.[0-9]*)?|\.[0-9]+)\s*hz", re.IGNORECASE)
_MAX_LISTED = 10


def _settings(comments: list[tuple[int, str]]) -> dict[str, tuple[str, int]]:
    out: dict[str, tuple[str, int]] = {}
    for line, text in comments:
        body = text[2:].strip()
        key, sep, value = body.partition(":")
        if sep and value.strip() and key.strip():
            out.setdefault(key.strip(), (value.strip(), line))
    return out


def _lookup(
    settings: dict[str, tuple[str, int]], keys: tuple[str, ...]
) -> tuple[str, str, int] | None:
    for key, (value, line) in settings.items():
        if key.lower() in keys:
            return key, value, line
    return None


def _decode(path: Path, where: str) -> str:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputDataError(f"cannot read the file ({exc})", where=where) from exc
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputDataError(
            f"not a text export: byte {exc.start} is not UTF-8 text", where=where
        ) from exc


def _column_index(names: list[str]) -> dict[str, int]:
    index: dict[str, int] = {}
    for j, name in enumerate(names):
        if name:
            index.setdefault(name, j)
            index.setdefault(name.lower(), j)
    return index


def _find(index: dict[str, int], names: tuple[str, ...]) -> list[int] | None:
    found = [index.get(n, index.get(n.lower())) for n in names]
    return None if any(j is None for j in found) else [int(j) for j in found if j is not None]


def read_xsens_ascii(
    path: str | os.PathLike[str],
    *,
    rate: float | None = None,
    units: Mapping[str, str] | None = None,
    mag_field_strength: float | None = None,
    orientation_as_reference: bool = False,
    world_frame: str = "auto",
    sensor: str = "imu",
    placement: SensorPlacement | None = None,
    static_samples: int = 0,
) -> Recording:
    """Read one MT Manager ASCII export (see the module docstring).

    Parameters
    ----------
    path:
        The ``.txt`` export.
    rate:
        Hz; overrides the export's ``Update Rate`` (needed if it has none).
    units:
        ``"gyr"``: ``"rad/s"`` (default) or ``"deg/s"``; ``"acc"``: ``"m/s2"``
        (default) or ``"g"``; ``"mag"``: a physical unit (``"uT"``, ``"mgauss"``, …)
        if the export is known to hold one instead of normalised units.
    mag_field_strength:
        µT, the magnitude of the earth field the magnetometer was normalised to;
        multiplies the normalised magnetometer values.
    orientation_as_reference:
        Use the exported orientation as ``truth.sensor_orientations[sensor]``.
    world_frame:
        ``"auto"`` (the export's ``Coordinate system`` line, else the generation's
        default), or ``"ENU"``, ``"NED"``, ``"NWU"`` to override.
    sensor:
        Name of the sensor in the recording.
    placement:
        The sensor's placement, if known.
    static_samples:
        Samples at the start during which the subject stands still.

    Returns
    -------
    Recording
        Named after the file stem, one sensor, world frame ENU, ``meta`` with the
        layout, header line, export settings, units, frame and ``timing``.
    """
    file = Path(path)
    where = str(file)
    text = _decode(file, where)
    lines = text.splitlines()
    ends_with_newline = text.endswith(("\n", "\r"))

    comments: list[tuple[int, str]] = []
    header_idx: int | None = None
    for idx, line in enumerate(lines):
        s = line.strip()
        if not s:
            continue
        if s.startswith("//"):
            comments.append((idx + 1, s))
            continue
        header_idx = idx
        break
    if header_idx is None:
        raise InputDataError(
            f"no header row: the file has {len(comments)} '//' comment line(s) and nothing after",
            where=where,
        )
    header_line = header_idx + 1
    raw_header = lines[header_idx]
    if "\t" not in raw_header:
        guess = next((c for c in (",", ";", "|") if raw_header.count(c) >= 3), None)
        seen = f"; it looks {guess!r}-separated" if guess else ""
        raise InputDataError(
            f"header row (line {header_line}) has no tab: MT Manager exports are "
            f"tab-separated{seen}",
            where=where,
            hint="if the export was re-saved with another delimiter, read it with "
            "format = 'csv' and a columns mapping",
        )
    names = [c.strip() for c in raw_header.split("\t")]
    while names and not names[-1]:
        names.pop()
    index = _column_index(names)
    if "PacketCounter" in index:
        layout, counter_name = "mt-manager", "PacketCounter"
    elif "Counter" in index:
        layout, counter_name = "legacy", "Counter"
    else:
        shown = ", ".join(repr(n) for n in names[:12]) + (", ..." if len(names) > 12 else "")
        raise InputDataError(
            f"unknown Xsens export layout: the header row (line {header_line}) has no "
            f"'PacketCounter' (MT Manager) or 'Counter' (legacy) column; columns: {shown}",
            where=where,
        )
    used: dict[str, list[int]] = {"counter": [index[counter_name]]}
    for kind in ("acc", "gyr"):
        cols = _find(index, _SENSOR_COLUMNS[kind])
        if cols is None:
            missing = [
                n for n in _SENSOR_COLUMNS[kind] if n not in index and n.lower() not in index
            ]
            raise InputDataError(
                f"header row (line {header_line}) lacks column(s) "
                + ", ".join(repr(m) for m in missing)
                + " (every export needs Acc_X..Z and Gyr_X..Z)",
                where=where,
            )
        used[kind] = cols
    mag_cols = _find(index, _SENSOR_COLUMNS["mag"])
    if mag_cols is not None:
        used["mag"] = mag_cols
    if "SampleTimeFine" in index:
        used["clock"] = [index["SampleTimeFine"]]
    orientation: tuple[str, list[int]] | None = None
    for kind, group in (
        ("quat", _QUAT_COLUMNS[0]),
        ("quat", _QUAT_COLUMNS[1]),
        ("matrix", _MAT_COLUMNS),
        ("euler", _EULER_COLUMNS),
    ):
        cols = _find(index, group)
        if cols is not None:
            orientation = (kind, cols)
            break
    if orientation_as_reference:
        if orientation is None:
            raise InputDataError(
                f"orientation requested as reference, but the header row (line {header_line}) "
                "has no orientation columns (Quat_w..z, Quat_q0..q3, Mat[i][j] or Roll/Pitch/Yaw)",
                where=where,
            )
        used["orientation"] = orientation[1]

    # -- rows -----------------------------------------------------------------------
    need = len(names)
    positions = sorted({j for cols in used.values() for j in cols})
    data_idx = [i for i in range(header_idx + 1, len(lines)) if lines[i].strip()]
    truncated: dict[str, Any] | None = None
    rows: list[list[str]] = []
    row_lines: list[int] = []
    for k, i in enumerate(data_idx):
        fields = [c.strip() for c in lines[i].split("\t")]
        last = k == len(data_idx) - 1
        if len(fields) < need:
            if last and not ends_with_newline:
                truncated = {"line": i + 1, "fields": len(fields), "expected": need}
                break
            raise InputDataError(
                f"line {i + 1} has {len(fields)} field(s); the header row (line {header_line}) "
                f"has {need}",
                where=where,
            )
        rows.append(fields)
        row_lines.append(i + 1)
    if truncated is None and rows and not ends_with_newline:
        # a cut inside the last field leaves an empty or malformed last cell
        last_cells = [rows[-1][j] for j in positions]
        try:
            [float(c) for c in last_cells]
        except ValueError:
            truncated = {"line": row_lines[-1], "fields": len(rows[-1]), "expected": need}
            rows.pop()
            row_lines.pop()
    if truncated is not None:
        warnings.warn(
            f"{where}: the last row (line {truncated['line']}) is cut short and has no line "
            f"break (a truncated file?); it is dropped, {len(rows)} complete row(s) kept",
            ReplayFormatWarning,
            stacklevel=3,
        )
    if len(rows) < 2:
        raise InputDataError(
            f"need at least 2 samples after the header row (line {header_line}), found {len(rows)}",
            where=where,
        )
    n = len(rows)
    values = np.full((n, len(names)), np.nan)
    for r, fields in enumerate(rows):
        for j in positions:
            cell = fields[j]
            if cell == "":
                continue
            try:
                values[r, j] = float(cell)
            except ValueError:
                raise InputDataError(
                    f"line {row_lines[r]}, column {names[j]!r}: {cell!r} is not a number",
                    where=where,
                ) from None

    sensor_cols = [
        j for key in ("counter", "acc", "gyr", "mag", "clock") for j in used.get(key, [])
    ]
    bad_rows = np.flatnonzero(~np.all(np.isfinite(values[:, sensor_cols]), axis=1))
    if bad_rows.size:
        r = int(bad_rows[0])
        j = next(j for j in sensor_cols if not np.isfinite(values[r, j]))
        listed = ", ".join(str(row_lines[b]) for b in bad_rows[:_MAX_LISTED])
        more = ", ..." if bad_rows.size > _MAX_LISTED else ""
        raise InputDataError(
            f"line {row_lines[r]}, column {names[j]!r}: {rows[r][j]!r} is not a finite number; "
            f"{bad_rows.size} row(s) have empty or NaN sensor values (lines {listed}{more})",
            where=where,
            hint="sensor samples cannot be NaN; remove or repair these rows",
        )

    # -- rate and time --------------------------------------------------------------
    settings = _settings(comments)
    header_rate = None
    found = _lookup(settings, _RATE_KEYS)
    rate_report: dict[str, Any] = {}
    if found is not None:
        key, value, line = found
        m = _RATE_VALUE.search(value)
        if m is None:
            raise InputDataError(
                f"line {line}: cannot read a rate from '// {key}: {value}' (expected e.g. 100.0Hz)",
                where=where,
            )
        header_rate = float(m.group(1))
        header_origin = f"header line {line} ('// {key}: {value}')"
        rate_report = {"header": header_rate, "header_origin": header_origin}
    if rate is not None:
        declared, origin = float(rate), "the rate parameter"
        if header_rate is not None:
            rate_report["parameter_vs_header"] = compare_rates(
                header_rate, header_origin, declared, "the rate parameter", where
            )
    elif header_rate is not None:
        declared, origin = header_rate, header_origin
    else:
        raise InputDataError(
            "no sample rate: the export has no '// Update Rate:' (or '// Sample rate:') line",
            where=where,
            hint="set the rate parameter",
        )
    clock = None
    if "clock" in used:
        ticks, _ = unwrap_counter(
            values[:, used["clock"][0]], 2**32, where, row_lines, what="SampleTimeFine"
        )
        clock = ticks / 10000.0
    timing = check_timing(
        where,
        n=n,
        counter=values[:, used["counter"][0]],
        counter_modulus=65536,
        clock=clock,
        declared_rate=declared,
        rate_origin=origin,
        lines=row_lines,
    )

    # -- units ----------------------------------------------------------------------
    units = dict(units or {})
    acc_unit = units.get("acc", "m/s2")
    gyr_unit = units.get("gyr", "rad/s")
    acc = values[:, used["acc"]] * _UNITS["acc"][acc_unit]
    gyr = values[:, used["gyr"]] * _UNITS["gyr"][gyr_unit]
    mag = None
    mag_unit = None
    mag_note = None
    if mag_cols is not None:
        mag = values[:, mag_cols]
        if mag_field_strength is not None:
            mag = mag * float(mag_field_strength)
            mag_unit = "uT"
            mag_note = f"normalised units × mag_field_strength = {float(mag_field_strength):g} µT"
        elif "mag" in units:
            mag_unit = units["mag"]
            mag = mag * _UNITS["mag"][mag_unit]
            mag_note = f"converted from {mag_unit} as the units parameter says"
        else:
            mag_unit = "a.u."
            mag_note = (
                "arbitrary units normalised to the earth field at calibration, not "
                "converted to µT (set mag_field_strength in µT to convert)"
            )

    # -- frame and reference --------------------------------------------------------
    header_frame = _lookup(settings, _FRAME_KEYS)
    exported_frame = None
    if header_frame is not None:
        key, value, line = header_frame
        exported_frame = value.strip().upper()
        if exported_frame not in FRAME_TO_ENU:
            raise InputDataError(
                f"line {line}: unknown coordinate system {value!r} (expected ENU, NED or NWU)",
                where=where,
            )
    if world_frame != "auto":
        frame, frame_origin = world_frame, "the world_frame parameter"
        if exported_frame is not None and exported_frame != frame:
            warnings.warn(
                f"{where}: the export says its coordinate system is {exported_frame} "
                f"(line {header_frame[2]}), the world_frame parameter says {frame}; using {frame}",
                ReplayFormatWarning,
                stacklevel=3,
            )
    elif exported_frame is not None:
        frame, frame_origin = exported_frame, f"header line {header_frame[2]}"
    else:
        frame, frame_origin = _DEFAULT_FRAME[layout]

    truth = None
    reference_meta: dict[str, Any] = {
        "columns": [names[j] for j in orientation[1]] if orientation else [],
        "kind": orientation[0] if orientation else None,
        "used_as_reference": bool(orientation_as_reference),
    }
    if orientation_as_reference and orientation is not None:
        o = values[:, orientation[1]]
        ok = np.all(np.isfinite(o), axis=1)
        q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        if orientation[0] == "quat":
            norm = np.linalg.norm(np.where(ok[:, None], o, 0.0), axis=1)
            ok &= norm > 0.5
            q[ok] = normalize(o[ok])
        elif orientation[0] == "matrix":
            m = o[ok].reshape(-1, 3, 3).transpose(0, 2, 1)  # columns were written one by one
            q[ok] = from_matrix(m)
        else:
            q[ok] = from_euler_zyx(np.radians(o[ok]))
        q[ok] = normalize(multiply(np.array(FRAME_TO_ENU[frame]), q[ok]))
        truth = GroundTruth(sensor_orientations={sensor: q}, valid=ok)
        reference_meta["invalid_samples"] = int(n - ok.sum())

    imu = ImuData(time=timing.time, gyr=gyr, acc=acc, mag=mag, placement=placement)
    meta: dict[str, Any] = {
        "source": "replay",
        "file": where,
        "format": "xsens-ascii",
        "layout": layout,
        "header_line": header_line,
        "comment_lines": len(comments),
        "settings": {k: v for k, (v, _) in settings.items()},
        "columns": names,
        "units": {"acc": acc_unit, "gyr": gyr_unit, "mag": mag_unit},
        "mag_note": mag_note,
        "rate": rate_report,
        "export_frame": frame,
        "export_frame_origin": frame_origin,
        "orientation": reference_meta,
        "timing": timing.report,
        "truncated": truncated,
    }
    try:
        return Recording(
            name=file.stem,
            rate=timing.rate,
            sensors={sensor: imu},
            static_samples=static_samples,
            truth=truth,
            world_frame="ENU",
            meta=meta,
        )
    except InputDataError as exc:
        raise InputDataError(exc.message, where=where, hint=exc.hint) from exc
