"""Replay of recorded trials from files: fusionlab ``.npz`` recordings and CSV/TSV tables.

:class:`ReplaySource` reads one recording per file. ``path`` names a file, a
directory (every ``.npz``, ``.csv``, ``.tsv`` and ``.txt`` file in it, not
recursive) or a glob pattern; files are replayed in sorted order.

``.npz`` files are fusionlab recordings (see :mod:`fusionlab.recording_io`) and are
returned exactly as saved. CSV/TSV tables need a column mapping that says which
columns hold which sensor channel, in which unit; values are converted at the edge
to fusionlab's units (rad/s, m/s² specific force, µT, seconds). A table's layout::

    <header_rows lines skipped: device banner, export settings, ...>
    time_ms, ua_gx, ua_gy, ua_gz, ua_ax, ua_ay, ua_az, ...     <- header line
    0,       0.12,  -0.3,  ...                                  <- one sample per line

Each sensor axis is in the sensor's own frame; a reference quaternion column group
(``"<sensor>.quat"``, w, x, y, z) is taken as the sensor-to-world orientation in
``world_frame`` and becomes the recording's ground truth.

Timing: with ``time_column`` the rate is estimated from the time stamps (the mean
interval over the regular intervals), and gaps (an interval longer than
:data:`GAP_FACTOR` times the median) or non-uniform sampling (a regular interval
off the nominal one by more than :data:`JITTER_TOLERANCE`) are reported in
``recording.meta["time"]`` and as a :class:`ReplayTimingWarning`. The samples are
not resampled or interpolated.
"""

from __future__ import annotations

import csv
import glob
import math
import os
import re
import warnings
from collections.abc import Iterator, Mapping, Sequence
from difflib import get_close_matches
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..errors import InputDataError, ParameterError
from ..quaternion import normalize
from ..recording import GroundTruth, ImuData, Recording, SensorPlacement
from ..recording_io import load_recording
from .base import Source

#: m/s² per g (standard gravity, the definition of the unit "g").
STANDARD_GRAVITY = 9.80665
#: An interval longer than this many median intervals is a gap.
GAP_FACTOR = 1.5
#: A regular interval further than this fraction from the nominal one is jitter.
JITTER_TOLERANCE = 0.1
#: File suffixes picked up from a directory.
TABLE_SUFFIXES = (".csv", ".tsv", ".txt")
#: At most this many gaps are itemised in ``meta["time"]["gaps"]``.
MAX_LISTED_GAPS = 50

# unit name -> factor to fusionlab's unit
_UNITS: dict[str, dict[str, float]] = {
    "gyr": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "acc": {"m/s2": 1.0, "m/s^2": 1.0, "m/s²": 1.0, "g": STANDARD_GRAVITY},
    "mag": {"uT": 1.0, "µT": 1.0, "nT": 1e-3, "mT": 1e3, "gauss": 100.0, "mgauss": 0.1},
}
_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}
_DELIMITER_ALIASES = {"comma": ",", "semicolon": ";", "tab": "\t", "whitespace": "whitespace"}
_INVALID_REFERENCE = ("zero-or-nan", "nan", "zero", "none")
_FORMATS = ("auto", "npz", "csv")
_KINDS = {"gyr": 3, "acc": 3, "mag": 3, "quat": 4}
_AUTO_COLUMN = re.compile(
    r"^(?P<sensor>[A-Za-z0-9_\-]+?)[._](?P<kind>gyr|acc|mag|quat)[._]?(?P<axis>[xyzw])$",
    re.IGNORECASE,
)


class ReplayTimingWarning(UserWarning):
    """Time stamps of a replayed table with gaps or non-uniform intervals."""


def _is_int(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _split_key(key: str) -> tuple[str, str]:
    sensor, _, kind = key.rpartition(".")
    return sensor, kind


class ReplaySource(Source):
    """Recorded trials from ``.npz`` recordings or CSV/TSV tables, one recording per file.

    Parameters
    ----------
    path:
        A file, a directory (its ``.npz``/``.csv``/``.tsv``/``.txt`` files) or a
        glob pattern (``"data/trial*.csv"``, ``**`` allowed). ``~`` is expanded;
        relative paths are relative to the working directory.
    format:
        ``"npz"``, ``"csv"`` (any delimited text table) or ``"auto"`` (default:
        by suffix, ``.npz`` or ``.csv``/``.tsv``/``.txt``, else by content).
    delimiter:
        Table delimiter: ``"auto"`` (default: tab, semicolon, comma or whitespace,
        tried in that order on the header line), a single character, or one of
        ``"comma"``, ``"semicolon"``, ``"tab"``, ``"whitespace"``.
    header_rows:
        Lines to skip before the header line that names the columns (default 0).
        Blank lines before the header and blank data lines are skipped as well.
    time_column:
        Column with the time stamps, in ``time_unit``. The rate is estimated from
        it. Give either ``time_column`` or ``rate`` for a table.
    rate:
        Sample rate, Hz, for a table without a time column (time stamps are then
        ``k / rate``).
    time_unit:
        Unit of ``time_column``: ``"s"`` (default), ``"ms"`` or ``"us"``.
    columns:
        Table mapping ``"<sensor>.gyr"``, ``"<sensor>.acc"``, ``"<sensor>.mag"`` to
        three column names (x, y, z, sensor frame) and ``"<sensor>.quat"`` to four
        (reference orientation w, x, y, z, sensor→world). Every sensor needs
        ``gyr`` and ``acc``. Default (``None``): columns named like
        ``upper_arm.gyr.x`` or ``upper_arm_gyr_x`` (``upper_arm.quat.w`` … for references).
    units:
        Table of units per channel, converted at read time: ``"gyr"``:
        ``"rad/s"`` (default) or ``"deg/s"``; ``"acc"``: ``"m/s2"`` (default) or
        ``"g"`` (×9.80665); ``"mag"``: ``"uT"`` (default), ``"nT"``, ``"mT"``,
        ``"gauss"`` or ``"mgauss"``.
    invalid_reference:
        Which reference quaternions mark an invalid sample (excluded through
        ``GroundTruth.valid``): ``"zero-or-nan"`` (default: all four components
        zero, or any of them NaN/empty), ``"nan"``, ``"zero"``, or ``"none"``
        (every reference sample must be valid). Invalid rows hold NaN; valid ones
        are normalised.
    static_samples:
        Number of samples at the start during which the subject holds the
        starting pose still (default 0). Tables only; ``.npz`` recordings carry
        their own.
    segments:
        Table sensor name → body segment name, for each sensor's placement
        (default: no placement).
    world_frame:
        Name of the world frame the reference quaternions refer to (default
        ``"ENU"``).

    Notes
    -----
    The table options apply to CSV/TSV files only; ``.npz`` recordings are
    returned as saved, with their own name. A table's recording is named after
    the file stem. Every parameter is a TOML type (string, integer, float, array
    or table); ``None`` defaults are expressed by leaving the key out.
    """

    stochastic = False

    def __init__(
        self,
        path: str,
        format: Literal["auto", "npz", "csv"] = "auto",  # noqa: A002 - the parameter's natural name in a scenario
        delimiter: str = "auto",
        header_rows: int = 0,
        time_column: str | None = None,
        rate: float | None = None,
        time_unit: Literal["s", "ms", "us", "µs"] = "s",
        columns: Mapping[str, Sequence[str]] | None = None,
        units: Mapping[str, str] | None = None,
        invalid_reference: Literal["zero-or-nan", "nan", "zero", "none"] = "zero-or-nan",
        static_samples: int = 0,
        segments: Mapping[str, str] | None = None,
        world_frame: str = "ENU",
    ) -> None:
        self.path = path
        self.format = format
        self.delimiter = delimiter
        self.header_rows = header_rows
        self.time_column = time_column
        self.rate = rate
        self.time_unit = time_unit
        self.columns = columns
        self.units = units
        self.invalid_reference = invalid_reference
        self.static_samples = static_samples
        self.segments = segments
        self.world_frame = world_frame
        self._validate()

    # -- parameter validation -----------------------------------------------------

    def _validate(self) -> None:
        if not isinstance(self.path, (str, os.PathLike)) or not str(self.path):
            raise ParameterError(f"path must be a non-empty string, got {self.path!r}")
        if self.format not in _FORMATS:
            raise ParameterError(
                f"format must be one of {', '.join(_FORMATS)}; got {self.format!r}"
            )
        d = self.delimiter
        if not isinstance(d, str) or not (d == "auto" or d in _DELIMITER_ALIASES or len(d) == 1):
            raise ParameterError(
                f"delimiter must be 'auto', a single character or one of "
                f"{', '.join(_DELIMITER_ALIASES)}; got {d!r}"
            )
        if isinstance(d, str) and len(d) == 1 and (d in '\r\n"' or d.isalnum() or d in ".-+"):
            raise ParameterError(f"delimiter {d!r} cannot separate numeric columns")
        if not _is_int(self.header_rows) or self.header_rows < 0:
            raise ParameterError(f"header_rows must be an integer >= 0, got {self.header_rows!r}")
        if self.time_column is not None and (
            not isinstance(self.time_column, str) or not self.time_column
        ):
            raise ParameterError(f"time_column must be a column name, got {self.time_column!r}")
        if self.rate is not None and not (
            _is_number(self.rate) and math.isfinite(self.rate) and self.rate > 0
        ):
            raise ParameterError(f"rate must be a positive number of Hz, got {self.rate!r}")
        if self.rate is not None and self.time_column is not None:
            raise ParameterError(
                "give either time_column (the rate is then estimated) or rate, not both"
            )
        if self.format == "csv" and self.rate is None and self.time_column is None:
            raise ParameterError("format='csv' needs time_column or rate")
        if self.time_unit not in _TIME_UNITS:
            raise ParameterError(
                f"time_unit must be one of {', '.join(_TIME_UNITS)}; got {self.time_unit!r}"
            )
        if self.invalid_reference not in _INVALID_REFERENCE:
            raise ParameterError(
                f"invalid_reference must be one of {', '.join(_INVALID_REFERENCE)}; "
                f"got {self.invalid_reference!r}"
            )
        if not _is_int(self.static_samples) or self.static_samples < 0:
            raise ParameterError(
                f"static_samples must be an integer >= 0, got {self.static_samples!r}"
            )
        if not isinstance(self.world_frame, str) or not self.world_frame:
            raise ParameterError(
                f"world_frame must be a non-empty string, got {self.world_frame!r}"
            )
        self._validate_units()
        sensors = self._validate_columns()
        self._validate_segments(sensors)

    def _validate_units(self) -> None:
        if self.units is None:
            return
        if not isinstance(self.units, Mapping):
            raise ParameterError(f"units must be a table, got {type(self.units).__name__}")
        for key, value in self.units.items():
            if key not in _UNITS:
                close = get_close_matches(str(key), list(_UNITS), n=1)
                raise ParameterError(
                    f"units[{key!r}]: unknown channel; expected one of {', '.join(_UNITS)}",
                    hint=f"did you mean {close[0]!r}?" if close else None,
                )
            if value not in _UNITS[key]:
                raise ParameterError(
                    f"units[{key!r}] must be one of {', '.join(_UNITS[key])}; got {value!r}"
                )

    def _validate_columns(self) -> set[str] | None:
        if self.columns is None:
            return None
        if not isinstance(self.columns, Mapping) or not self.columns:
            raise ParameterError("columns must be a non-empty table like {'forearm.gyr' = [...]}")
        kinds: dict[str, set[str]] = {}
        for key, names in self.columns.items():
            sensor, kind = _split_key(key) if isinstance(key, str) else ("", "")
            if not sensor or kind not in _KINDS:
                raise ParameterError(
                    f"columns[{key!r}]: keys are '<sensor>.gyr', '<sensor>.acc', '<sensor>.mag' "
                    "or '<sensor>.quat'"
                )
            want = _KINDS[kind]
            if (
                isinstance(names, (str, bytes))
                or not isinstance(names, Sequence)
                or len(names) != want
                or not all(isinstance(n, str) and n for n in names)
            ):
                raise ParameterError(
                    f"columns[{key!r}] must be a list of {want} column names, got {names!r}"
                )
            kinds.setdefault(sensor, set()).add(kind)
        for sensor, have in kinds.items():
            missing = [k for k in ("gyr", "acc") if k not in have]
            if missing:
                raise ParameterError(
                    f"columns: sensor {sensor!r} has no "
                    + " and no ".join(f"'{sensor}.{k}'" for k in missing)
                    + " (every sensor needs gyr and acc)"
                )
        return set(kinds)

    def _validate_segments(self, sensors: set[str] | None) -> None:
        if self.segments is None:
            return
        if not isinstance(self.segments, Mapping):
            raise ParameterError(f"segments must be a table, got {type(self.segments).__name__}")
        for sensor, segment in self.segments.items():
            if not isinstance(segment, str) or not segment:
                raise ParameterError(
                    f"segments[{sensor!r}] must be a segment name, got {segment!r}"
                )
            if sensors is not None and sensor not in sensors:
                close = get_close_matches(str(sensor), sorted(sensors), n=1)
                raise ParameterError(
                    f"segments[{sensor!r}]: no such sensor in columns "
                    f"(sensors: {', '.join(sorted(sensors))})",
                    hint=f"did you mean {close[0]!r}?" if close else None,
                )

    # -- Source interface ---------------------------------------------------------

    def files(self) -> list[Path]:
        """The files to replay, sorted.

        Raises
        ------
        InputDataError
            If ``path`` matches no file.
        """
        text = os.path.expanduser(os.fspath(self.path))
        if glob.has_magic(text):
            found = sorted(Path(p) for p in glob.glob(text, recursive=True) if Path(p).is_file())
            if not found:
                raise InputDataError("no file matches this pattern", where=text)
            return found
        p = Path(text)
        if p.is_dir():
            suffixes = {"npz": (".npz",), "csv": TABLE_SUFFIXES}.get(
                self.format, (".npz", *TABLE_SUFFIXES)
            )
            found = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in suffixes)
            if not found:
                raise InputDataError(f"directory holds no {'/'.join(suffixes)} files", where=text)
            return found
        if p.is_file():
            return [p]
        raise InputDataError("no such file or directory", where=text)

    def count(self, seeds: Sequence[int]) -> int:
        """Number of files (the seeds are ignored)."""
        return len(self.files())

    def recordings(self, seeds: Sequence[int]) -> Iterator[Recording]:
        """One :class:`Recording` per file, in sorted order (the seeds are ignored)."""
        for f in self.files():
            yield self.load(f)

    def load(self, file: str | os.PathLike[str]) -> Recording:
        """Read one file with this source's settings."""
        f = Path(file)
        fmt = self._format_of(f)
        if fmt == "npz":
            return load_recording(f)
        return self._load_table(f)

    # -- format detection ---------------------------------------------------------

    def _format_of(self, f: Path) -> str:
        if self.format != "auto":
            return self.format
        suffix = f.suffix.lower()
        if suffix == ".npz":
            return "npz"
        if suffix in TABLE_SUFFIXES:
            return "csv"
        try:
            with open(f, "rb") as fh:
                head = fh.read(4096)
        except OSError as exc:
            raise InputDataError(f"cannot read the file ({exc})", where=str(f)) from exc
        if head.startswith(b"PK\x03\x04"):
            return "npz"
        if head and b"\x00" not in head:
            try:
                text = head.decode("utf-8")
            except UnicodeDecodeError as exc:
                # a multi-byte character cut by the 4096-byte read is still text
                text = head[: exc.start].decode("utf-8") if exc.start > len(head) - 4 else ""
            if text and ("\n" in text or any(c in text for c in ",;\t")):
                return "csv"
        raise InputDataError(
            "cannot tell whether this file is an .npz recording or a CSV/TSV table",
            where=str(f),
            hint="set format = 'npz' or format = 'csv'",
        )

    # -- tables -------------------------------------------------------------------

    def _resolve_delimiter(self, header: str) -> str:
        d = _DELIMITER_ALIASES.get(self.delimiter, self.delimiter)
        if d != "auto":
            return d
        for candidate in ("\t", ";", ","):
            if candidate in header:
                return candidate
        return "whitespace"

    def _load_table(self, f: Path) -> Recording:
        where = str(f)
        try:
            text = f.read_text(encoding="utf-8-sig")
        except UnicodeDecodeError as exc:
            raise InputDataError(
                f"not a UTF-8 text table (byte {exc.start})",
                where=where,
                hint="set format = 'npz' if this is a recording archive",
            ) from exc
        except OSError as exc:
            raise InputDataError(f"cannot read the file ({exc})", where=where) from exc
        lines = text.splitlines()

        h = self.header_rows
        while h < len(lines) and not lines[h].strip():
            h += 1
        if h >= len(lines):
            raise InputDataError(
                f"no header line after skipping header_rows={self.header_rows} "
                f"(the file has {len(lines)} lines)",
                where=where,
            )
        header_line = h + 1  # 1-based
        delim = self._resolve_delimiter(lines[h])

        def split(rows: list[str]) -> list[list[str]]:
            if delim == "whitespace":
                return [r.split() for r in rows]
            return [[c.strip() for c in row] for row in csv.reader(rows, delimiter=delim)]

        header = split([lines[h]])[0]
        data: list[tuple[int, list[str]]] = [
            (header_line + 1 + i, row)
            for i, row in enumerate(split(lines[h + 1 :]))
            if any(c for c in row)
        ]
        if not data:
            raise InputDataError(
                f"no data lines after the header (line {header_line})", where=where
            )

        mapping = self._mapping_for(header, where, header_line)
        positions: dict[str, int] = {}
        for name in [self.time_column] if self.time_column else []:
            positions[name] = self._find_column(name, "time_column", header, where, header_line)
        for key, names in mapping.items():
            for name in names:
                positions[name] = self._find_column(
                    name, f"columns[{key!r}]", header, where, header_line
                )

        need = max(positions.values()) + 1
        for lineno, row in data:
            if len(row) < need:
                missing = [n for n, j in positions.items() if j >= len(row)]
                raise InputDataError(
                    f"line {lineno} has {len(row)} fields; column {missing[0]!r} is field "
                    f"{positions[missing[0]] + 1}",
                    where=where,
                )

        def column(name: str, allow_nan: bool) -> np.ndarray:
            j = positions[name]
            cells = [row[j] for _, row in data]
            try:
                values = np.array(cells, dtype=float)
            except ValueError:
                values = np.empty(len(cells))
                for i, cell in enumerate(cells):
                    if cell == "" and allow_nan:
                        values[i] = np.nan
                        continue
                    try:
                        values[i] = float(cell)
                    except ValueError:
                        hint = "decimal commas are not supported" if "," in cell else None
                        raise InputDataError(
                            f"line {data[i][0]}, column {name!r}: {cell!r} is not a number",
                            where=where,
                            hint=hint,
                        ) from None
            if not allow_nan and not np.all(np.isfinite(values)):
                i = int(np.argmax(~np.isfinite(values)))
                raise InputDataError(
                    f"line {data[i][0]}, column {name!r}: {cells[i]!r} is not a finite number",
                    where=where,
                )
            return values

        def block(key: str, scale: float = 1.0, allow_nan: bool = False) -> np.ndarray:
            cols = [column(name, allow_nan) for name in mapping[key]]
            out = np.stack(cols, axis=1)
            return out * scale if scale != 1.0 else out

        n = len(data)
        if self.time_column is not None:
            t = column(self.time_column, allow_nan=False) * _TIME_UNITS[self.time_unit]
            rate, timing = self._timing(t, [ln for ln, _ in data], where)
        elif self.rate is not None:
            rate = float(self.rate)
            t = np.arange(n) / rate
            timing = {"source": "rate", "rate": rate}
        else:
            raise InputDataError(
                "a table needs time stamps: set time_column (or rate for a fixed rate)",
                where=where,
            )

        units = {ch: (self.units or {}).get(ch, next(iter(_UNITS[ch]))) for ch in _UNITS}
        scale = {ch: _UNITS[ch][units[ch]] for ch in _UNITS}
        sensors: dict[str, ImuData] = {}
        references: dict[str, np.ndarray] = {}
        valid = np.ones(n, dtype=bool)
        segments = self.segments or {}
        for sensor in dict.fromkeys(_split_key(k)[0] for k in mapping):
            placement = SensorPlacement(segments[sensor]) if sensor in segments else None
            sensors[sensor] = ImuData(
                time=t,
                gyr=block(f"{sensor}.gyr", scale["gyr"]),
                acc=block(f"{sensor}.acc", scale["acc"]),
                mag=block(f"{sensor}.mag", scale["mag"]) if f"{sensor}.mag" in mapping else None,
                placement=placement,
            )
            if f"{sensor}.quat" in mapping:
                q, ok = self._reference(
                    block(f"{sensor}.quat", allow_nan=True), mapping[f"{sensor}.quat"], data, where
                )
                references[sensor] = q
                valid &= ok
        truth = GroundTruth(sensor_orientations=references, valid=valid) if references else None

        meta = {
            "source": "replay",
            "file": where,
            "format": "csv",
            "delimiter": delim,
            "header_line": header_line,
            "columns": {k: list(v) for k, v in mapping.items()},
            "units": units,
            "time": timing,
        }
        if references:
            meta["invalid_reference_samples"] = int(n - valid.sum())
        try:
            return Recording(
                name=f.stem,
                rate=rate,
                sensors=sensors,
                static_samples=self.static_samples,
                truth=truth,
                world_frame=self.world_frame,
                meta=meta,
            )
        except InputDataError as exc:
            raise InputDataError(exc.message, where=where, hint=exc.hint) from exc

    def _mapping_for(self, header: list[str], where: str, header_line: int) -> dict[str, list[str]]:
        if self.columns is not None:
            return {k: list(v) for k, v in self.columns.items()}
        groups: dict[str, dict[str, str]] = {}
        for name in header:
            m = _AUTO_COLUMN.match(name)
            if m:
                key = f"{m['sensor']}.{m['kind'].lower()}"
                groups.setdefault(key, {})[m["axis"].lower()] = name
        mapping: dict[str, list[str]] = {}
        for key, axes in groups.items():
            order = "wxyz" if key.endswith(".quat") else "xyz"
            if all(a in axes for a in order):
                mapping[key] = [axes[a] for a in order]
        sensors = {_split_key(k)[0] for k in mapping}
        complete = {s for s in sensors if f"{s}.gyr" in mapping and f"{s}.acc" in mapping}
        mapping = {k: v for k, v in mapping.items() if _split_key(k)[0] in complete}
        if not mapping:
            raise InputDataError(
                f"no columns parameter given and the header (line {header_line}) has no columns "
                "named like 'upper_arm.gyr.x' or 'upper_arm_gyr_x'",
                where=where,
                hint="set columns = {'<sensor>.gyr' = [x, y, z], '<sensor>.acc' = [x, y, z]}",
            )
        return mapping

    @staticmethod
    def _find_column(name: str, param: str, header: list[str], where: str, header_line: int) -> int:
        hits = [j for j, h in enumerate(header) if h == name]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise InputDataError(
                f"column {name!r} ({param}) appears {len(hits)} times in the header "
                f"(line {header_line})",
                where=where,
            )
        close = get_close_matches(name, header, n=3, cutoff=0.5)
        if close:
            hint = "closest columns: " + ", ".join(repr(c) for c in close)
        else:
            shown = ", ".join(repr(c) for c in header[:12]) + (", ..." if len(header) > 12 else "")
            hint = f"columns found: {shown}"
        raise InputDataError(
            f"column {name!r} ({param}) not found in the header (line {header_line})",
            where=where,
            hint=hint,
        )

    def _reference(
        self,
        q: np.ndarray,
        names: list[str],
        data: list[tuple[int, list[str]]],
        where: str,
    ) -> tuple[np.ndarray, np.ndarray]:
        has_nan = ~np.all(np.isfinite(q), axis=1)
        is_zero = np.all(q == 0.0, axis=1)
        mode = self.invalid_reference
        invalid = np.zeros(len(q), dtype=bool)
        if mode in ("zero-or-nan", "nan"):
            invalid |= has_nan
        if mode in ("zero-or-nan", "zero"):
            invalid |= is_zero
        bad = (has_nan | is_zero) & ~invalid
        if np.any(bad):
            i = int(np.argmax(bad))
            what = "a non-finite or empty value" if has_nan[i] else "an all-zero quaternion"
            j = int(np.argmax(~np.isfinite(q[i]))) if has_nan[i] else 0
            raise InputDataError(
                f"line {data[i][0]}, column {names[j]!r}: reference has {what}, which "
                f"invalid_reference={mode!r} does not accept",
                where=where,
                hint="set invalid_reference = 'zero-or-nan' to exclude such samples",
            )
        out = np.full_like(q, np.nan)
        if np.any(~invalid):
            out[~invalid] = normalize(q[~invalid])
        return out, ~invalid

    @staticmethod
    def _timing(t: np.ndarray, line_numbers: list[int], where: str) -> tuple[float, dict[str, Any]]:
        if len(t) < 2:
            raise InputDataError(
                "need at least 2 samples to estimate the rate from time stamps", where=where
            )
        dt = np.diff(t)
        if not np.all(dt > 0):
            i = int(np.argmax(~(dt > 0)))
            raise InputDataError(
                f"line {line_numbers[i + 1]}: time {t[i + 1]!r} s is not after the previous "
                f"sample's {t[i]!r} s (time stamps must increase strictly)",
                where=where,
            )
        dt_median = float(np.median(dt))
        regular = (dt >= dt_median / GAP_FACTOR) & (dt <= GAP_FACTOR * dt_median)
        dt_nominal = float(np.mean(dt[regular]))
        rate = 1.0 / dt_nominal
        jitter = float(np.max(np.abs(dt[regular] - dt_nominal)) / dt_nominal)
        gaps = np.flatnonzero(dt > GAP_FACTOR * dt_median)
        short = np.flatnonzero(dt < dt_median / GAP_FACTOR)
        non_uniform = bool(jitter > JITTER_TOLERANCE or short.size)
        timing: dict[str, Any] = {
            "source": "column",
            "rate_estimated": rate,
            "dt_nominal": dt_nominal,
            "dt_min": float(dt.min()),
            "dt_max": float(dt.max()),
            "max_jitter": jitter,
            "non_uniform": non_uniform,
            "n_short_intervals": int(short.size),
            "n_gaps": int(gaps.size),
            "gaps": [
                {
                    "line": line_numbers[i + 1],
                    "time": float(t[i + 1]),
                    "dt": float(dt[i]),
                    "missing_samples": max(int(round(dt[i] / dt_nominal)) - 1, 1),
                }
                for i in gaps[:MAX_LISTED_GAPS]
            ],
        }
        if gaps.size:
            worst = int(gaps[np.argmax(dt[gaps])])
            warnings.warn(
                f"{where}: {gaps.size} gap(s) in the time stamps (longest {dt[worst]:.6g} s "
                f"before line {line_numbers[worst + 1]}, nominal interval {dt_nominal:.6g} s); "
                "samples are not interpolated",
                ReplayTimingWarning,
                stacklevel=4,
            )
        if non_uniform:
            warnings.warn(
                f"{where}: non-uniform time stamps (intervals {dt.min():.6g}..{dt.max():.6g} s, "
                f"largest deviation {100 * jitter:.1f}% of the nominal {dt_nominal:.6g} s, "
                f"{short.size} short interval(s)); the estimated rate is {rate:.6g} Hz",
                ReplayTimingWarning,
                stacklevel=4,
            )
        return rate, timing
