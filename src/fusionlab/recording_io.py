"""Saving and loading :class:`~fusionlab.recording.Recording` objects as ``.npz`` files.

The file is a NumPy ``.npz`` archive that loads with ``allow_pickle=False``: every
entry is a numeric or boolean array, or a 0-d unicode string (JSON for structured
values). The layout is documented in ``docs/recording-format.md``; in short::

    format                               "fusionlab.recording"
    format_version                       1
    layout                               JSON: sensor names (in order), which
                                         optional entries exist, truth names
    name, world_frame                    strings
    rate                                 float64, Hz
    static_samples                       int64
    meta                                 JSON string
    sensor/<sensor>/time                 (N,)   s
    sensor/<sensor>/gyr                  (N, 3) rad/s
    sensor/<sensor>/acc                  (N, 3) m/s², specific force
    sensor/<sensor>/mag                  (N, 3) µT            (if present)
    sensor/<sensor>/placement            JSON or "null"
    truth/sensor_orientations/<sensor>   (N, 4) w, x, y, z, sensor→world
    truth/segment_orientations/<segment> (N, 4) w, x, y, z, segment→world
    truth/joint_positions/<joint>        (N, 3) m, world
    truth/valid                          (N,) bool            (if present)

Arrays are stored as float64 (booleans for ``truth/valid``), so a round trip is
bit-identical. ``meta`` goes through JSON: it comes back equal as long as it holds
only JSON types (tuples come back as lists).
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputDataError
from .recording import GroundTruth, ImuData, Recording, SensorPlacement, hand_over

FORMAT_NAME = "fusionlab.recording"
FORMAT_VERSION = 1
#: Versions :func:`load_recording` can read.
SUPPORTED_VERSIONS = (1,)

_TRUTH_GROUPS = {
    "sensor_orientations": 4,
    "segment_orientations": 4,
    "joint_positions": 3,
}


def sensor_key(sensor: str, item: str) -> str:
    """Archive key of a sensor's entry, e.g. ``sensor_key("forearm", "gyr")``."""
    return f"sensor/{sensor}/{item}"


def truth_key(group: str, name: str) -> str:
    """Archive key of a ground-truth array, e.g. ``truth_key("joint_positions", "elbow")``."""
    return f"truth/{group}/{name}"


# -- saving ---------------------------------------------------------------------------


def _json(value: Any, what: str) -> str:
    try:
        return json.dumps(value, sort_keys=False, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise InputDataError(
            f"{what} cannot be stored: it is not JSON-serialisable ({exc})",
            hint="keep meta to str, int, float, bool, None, lists and dicts with string keys",
        ) from exc


def _check_name(kind: str, name: str) -> None:
    if not isinstance(name, str) or not name:
        raise InputDataError(f"{kind} name {name!r} must be a non-empty string")


def _placement_json(p: SensorPlacement | None) -> str:
    if p is None:
        return "null"
    return json.dumps(
        {
            "segment": p.segment,
            "position": [float(x) for x in p.position],
            "description": p.description,
        }
    )


def recording_to_arrays(recording: Recording) -> dict[str, np.ndarray]:
    """The archive entries of ``recording`` (the content :func:`save_recording` writes)."""
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT_NAME),
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
        "name": np.array(str(recording.name)),
        "rate": np.array(float(recording.rate), dtype=np.float64),
        "static_samples": np.array(int(recording.static_samples), dtype=np.int64),
        "world_frame": np.array(str(recording.world_frame)),
        "meta": np.array(_json(dict(recording.meta), f"recording {recording.name!r} meta")),
    }
    layout: dict[str, Any] = {"sensors": [], "truth": None}
    for name, imu in recording.sensors.items():
        _check_name("sensor", name)
        arrays[sensor_key(name, "time")] = np.asarray(imu.time, dtype=np.float64)
        arrays[sensor_key(name, "gyr")] = np.asarray(imu.gyr, dtype=np.float64)
        arrays[sensor_key(name, "acc")] = np.asarray(imu.acc, dtype=np.float64)
        if imu.mag is not None:
            arrays[sensor_key(name, "mag")] = np.asarray(imu.mag, dtype=np.float64)
        arrays[sensor_key(name, "placement")] = np.array(_placement_json(imu.placement))
        layout["sensors"].append({"name": name, "mag": imu.mag is not None})
    truth = recording.truth
    if truth is not None:
        tl: dict[str, Any] = {"valid": truth.valid is not None}
        for group in _TRUTH_GROUPS:
            items = getattr(truth, group)
            for name, arr in items.items():
                _check_name(group.rstrip("s"), name)
                arrays[truth_key(group, name)] = np.asarray(arr, dtype=np.float64)
            tl[group] = list(items)
        if truth.valid is not None:
            arrays["truth/valid"] = np.asarray(truth.valid, dtype=bool)
        layout["truth"] = tl
    arrays["layout"] = np.array(json.dumps(layout))
    return arrays


def save_recording(recording: Recording, path: str | os.PathLike[str]) -> Path:
    """Write ``recording`` to ``path`` as a fusionlab ``.npz`` file.

    The archive is written to a temporary file in the same directory and renamed
    into place, so ``path`` either keeps its old content or holds the complete new
    file, never a partial one. The name is used exactly as given (no ``.npz`` is
    appended).

    Parameters
    ----------
    recording:
        The recording to store.
    path:
        Destination file.

    Returns
    -------
    The path written, as a :class:`~pathlib.Path`.

    Raises
    ------
    InputDataError
        If ``meta`` is not JSON-serialisable or a sensor/truth name is empty.
    """
    path = Path(path)
    arrays = recording_to_arrays(recording)
    directory = path.parent if str(path.parent) else Path(".")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez_compressed(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        try:
            os.unlink(tmp_name)
        except FileNotFoundError:
            pass
        raise
    return path


# -- loading --------------------------------------------------------------------------


class _Archive:
    """Typed, checked access to the entries of an open npz file."""

    def __init__(self, npz: Any, where: str) -> None:
        self.npz = npz
        self.where = where
        self.files = set(npz.files)

    def error(
        self, message: str, key: str | None = None, hint: str | None = None
    ) -> InputDataError:
        where = self.where if key is None else f"{self.where} [{key}]"
        return InputDataError(message, where=where, hint=hint)

    def raw(self, key: str) -> np.ndarray:
        if key not in self.files:
            raise self.error(
                "missing entry", key, hint="the file is truncated or not written by fusionlab"
            )
        try:
            return self.npz[key]
        except ValueError as exc:  # object arrays need pickle, which is refused
            raise self.error(f"entry cannot be read without pickle ({exc})", key) from exc
        except (OSError, zipfile.BadZipFile, EOFError) as exc:
            raise self.error(f"entry is corrupt ({type(exc).__name__}: {exc})", key) from exc

    def string(self, key: str) -> str:
        arr = self.raw(key)
        if arr.ndim != 0 or arr.dtype.kind != "U":
            raise self.error(
                f"expected a string, got an array of dtype {arr.dtype} and shape {arr.shape}", key
            )
        return str(arr[()])

    def json(self, key: str) -> Any:
        text = self.string(key)
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise self.error(f"invalid JSON ({exc})", key) from exc

    def scalar(self, key: str, kinds: str) -> Any:
        arr = self.raw(key)
        if arr.ndim != 0 or arr.dtype.kind not in kinds:
            raise self.error(f"expected a number, got dtype {arr.dtype} and shape {arr.shape}", key)
        return arr[()]

    def array(
        self, key: str, tail: tuple[int, ...], n: int | None, kinds: str = "fiu"
    ) -> np.ndarray:
        arr = self.raw(key)
        if arr.dtype.kind not in kinds:
            raise self.error(f"expected a numeric array, got dtype {arr.dtype}", key)
        if (
            arr.ndim != 1 + len(tail)
            or arr.shape[1:] != tail
            or (n is not None and arr.shape[0] != n)
        ):
            expect = "(" + ", ".join([str(n) if n is not None else "N", *map(str, tail)]) + ")"
            raise self.error(f"wrong shape {arr.shape}, expected {expect}", key)
        # each access decompresses a fresh array that only we hold: the recording takes it
        # as it is instead of copying it (one copy of the data in memory, not two)
        return hand_over(arr)


def _placement_from(obj: Any, arc: _Archive, key: str) -> SensorPlacement | None:
    if obj is None:
        return None
    try:
        pos = tuple(float(x) for x in obj.get("position", (0.0, 0.0, 0.0)))
        if len(pos) != 3:
            raise ValueError("position needs 3 values")
        return SensorPlacement(
            segment=str(obj["segment"]), position=pos, description=str(obj.get("description", ""))
        )
    except (AttributeError, KeyError, TypeError, ValueError) as exc:
        raise arc.error(f"invalid placement {obj!r} ({exc})", key) from exc


def _names(arc: _Archive, value: Any, what: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise arc.error(f"layout {what} must be a list of names, got {value!r}", "layout")
    return value


def _read(arc: _Archive) -> Recording:
    if "format" not in arc.files:
        raise arc.error(
            "not a fusionlab recording (no 'format' entry)",
            hint="write recordings with fusionlab.recording_io.save_recording",
        )
    fmt = arc.string("format")
    if fmt != FORMAT_NAME:
        raise arc.error(f"unknown format {fmt!r}, expected {FORMAT_NAME!r}", "format")
    version = int(arc.scalar("format_version", "iu"))
    if version not in SUPPORTED_VERSIONS:
        raise arc.error(
            f"format version {version} is not supported (this fusionlab reads "
            f"{', '.join(map(str, SUPPORTED_VERSIONS))})",
            "format_version",
            hint="upgrade fusionlab" if version > max(SUPPORTED_VERSIONS) else None,
        )
    layout = arc.json("layout")
    if not isinstance(layout, dict) or not isinstance(layout.get("sensors"), list):
        raise arc.error("layout must be an object with a 'sensors' list", "layout")

    name = arc.string("name")
    rate = float(arc.scalar("rate", "fiu"))
    static_samples = int(arc.scalar("static_samples", "iu"))
    world_frame = arc.string("world_frame")
    meta = arc.json("meta")
    if not isinstance(meta, dict):
        raise arc.error(f"meta must be a JSON object, got {type(meta).__name__}", "meta")

    sensors: dict[str, ImuData] = {}
    n: int | None = None
    for entry in layout["sensors"]:
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise arc.error(f"invalid sensor entry {entry!r}", "layout")
        s = entry["name"]
        time = arc.array(sensor_key(s, "time"), (), n)
        n = time.shape[0]
        gyr = arc.array(sensor_key(s, "gyr"), (3,), n)
        acc = arc.array(sensor_key(s, "acc"), (3,), n)
        mag = arc.array(sensor_key(s, "mag"), (3,), n) if entry.get("mag") else None
        pkey = sensor_key(s, "placement")
        placement = _placement_from(arc.json(pkey), arc, pkey)
        try:
            sensors[s] = ImuData(time=time, gyr=gyr, acc=acc, mag=mag, placement=placement)
        except InputDataError as exc:
            raise arc.error(f"sensor {s!r}: {exc.message}", sensor_key(s, "time")) from exc

    truth = None
    tl = layout.get("truth")
    if tl is not None:
        if not isinstance(tl, dict):
            raise arc.error(f"layout truth must be an object or null, got {tl!r}", "layout")
        groups: dict[str, dict[str, np.ndarray]] = {}
        for group, width in _TRUTH_GROUPS.items():
            groups[group] = {
                k: arc.array(truth_key(group, k), (width,), n)
                for k in _names(arc, tl.get(group, []), f"truth.{group}")
            }
        valid = arc.array("truth/valid", (), n, kinds="b") if tl.get("valid") else None
        truth = GroundTruth(valid=valid, **groups)

    try:
        return Recording(
            name=name,
            rate=rate,
            sensors=sensors,
            static_samples=static_samples,
            truth=truth,
            world_frame=world_frame,
            meta=meta,
        )
    except InputDataError as exc:
        raise arc.error(exc.message, hint=exc.hint) from exc


def load_recording(path: str | os.PathLike[str]) -> Recording:
    """Read a recording written by :func:`save_recording`.

    Parameters
    ----------
    path:
        The ``.npz`` file.

    Returns
    -------
    The :class:`~fusionlab.recording.Recording`, with arrays equal bit for bit to
    those saved.

    Raises
    ------
    InputDataError
        Naming the file (and the archive key, where one is concerned) if the file
        is missing, is not an npz archive, is not a fusionlab recording, has an
        unsupported format version, lacks an entry or has an entry of the wrong
        type or shape.
    """
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise InputDataError("no such file", where=where)
    try:
        npz = np.load(path, allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise InputDataError(
            f"not an .npz archive ({type(exc).__name__}: {exc})", where=where
        ) from exc
    if not hasattr(npz, "files"):
        raise InputDataError("not an .npz archive (a single .npy array)", where=where)
    with npz:
        return _read(_Archive(npz, where))
