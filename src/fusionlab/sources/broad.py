"""Read one trial of the BROAD benchmark into a :class:`~fusionlab.recording.Recording`.

BROAD (Laidig, Caruso, Cereatti, Seel, "BROAD — A Benchmark for Robust Inertial
Orientation Estimation", Data 6(7), 2021, doi:10.3390/data6070072; CC BY 4.0)
stores each trial as an HDF5 file with one IMU and optical ground truth:

===============  ========  ======================================================
dataset          shape     content
===============  ========  ======================================================
``imu_gyr``      (N, 3)    angular rate, rad/s, sensor frame
``imu_acc``      (N, 3)    specific force, m/s², sensor frame
``imu_mag``      (N, 3)    magnetic field, µT, sensor frame
``opt_quat``     (N, 4)    optical orientation (w, x, y, z), sensor → ENU
``movement``     (N,)      True where errors are to be computed
===============  ========  ======================================================

and the file attributes ``sampling_rate`` (Hz) and ``info`` (free text). These are
already fusionlab's conventions, so the loader converts nothing.

The optical reference has gaps: ``opt_quat`` is NaN where the markers were not
tracked (the first seconds of every trial and a few short dropouts). Such samples
are never part of an error: ``GroundTruth.valid`` is ``movement`` and a finite
``opt_quat``. Because ground-truth arrays must be finite for downstream arithmetic,
the stored ``sensor_orientations["imu"]`` has the identity quaternion in the
invalid NaN rows; everywhere else it is the file's value, unmodified. Use
``valid`` before reading it.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputDataError
from ..recording import GroundTruth, ImuData, Recording

__all__ = ["broad_recording", "load_broad_trial"]

_SENSOR = "imu"
# (dataset, trailing shape) read from every trial
_DATASETS: dict[str, tuple[int, ...]] = {
    "imu_gyr": (3,),
    "imu_acc": (3,),
    "imu_mag": (3,),
    "opt_quat": (4,),
    "movement": (),
}
# the head of the ``info`` text that identifies a trial (title, trial, description)
_INFO_LINES = 4


def _read(h5: Any, name: str, where: str) -> NDArray[Any]:
    if name not in h5:
        raise InputDataError(
            f"dataset {name!r} is missing", where=where, hint="is this a BROAD trial file?"
        )
    return np.asarray(h5[name][()])


def load_broad_trial(path: str | os.PathLike[str]) -> Recording:
    """Load one BROAD trial.

    Parameters
    ----------
    path:
        The trial's HDF5 file, for example one of
        :func:`fusionlab.data.broad_sample_trials`.

    Returns
    -------
    Recording
        Named after the file stem, with one sensor ``"imu"`` (gyr rad/s, acc m/s²,
        mag µT; time ``arange(N) / rate`` s, rate from ``sampling_rate``), and
        ``truth`` with ``sensor_orientations["imu"]`` (N, 4) sensor → ENU and
        ``valid = movement & isfinite(opt_quat)``; the quaternion is the identity
        where the file has NaN (see the module docstring). ``static_samples`` is 0:
        BROAD does not declare a still period. ``meta`` holds ``source``, ``path``,
        ``trial``, ``info`` (the first lines of the file's ``info`` attribute),
        ``reference_gaps`` (number of NaN reference samples) and ``format``
        (``"broad-hdf5"``).

    Raises
    ------
    InputDataError
        If the file is missing or not HDF5, or a dataset or attribute is missing or
        malformed; the message names the file and the dataset.
    """
    import h5py

    file = Path(path)
    where = str(file)
    if not file.is_file():
        raise InputDataError("BROAD trial file not found", where=where)
    try:
        h5 = h5py.File(file, "r")
    except OSError as exc:
        raise InputDataError(f"cannot read the file as HDF5 ({exc})", where=where) from exc
    with h5:
        data = {name: _read(h5, name, where) for name in _DATASETS}
        if "sampling_rate" not in h5.attrs:
            raise InputDataError("attribute 'sampling_rate' is missing", where=where)
        rate = np.asarray(h5.attrs["sampling_rate"])
        info = h5.attrs.get("info", "")
    if isinstance(info, bytes):
        info = info.decode("utf-8", errors="replace")
    return broad_recording(data, rate, str(info), file, source_format="broad-hdf5")


def broad_recording(
    data: Mapping[str, ArrayLike],
    sampling_rate: ArrayLike,
    info: str,
    file: str | os.PathLike[str],
    *,
    source_format: str,
    item: str = "dataset",
    extra_meta: Mapping[str, Any] | None = None,
) -> Recording:
    """Check BROAD arrays read from any container and build the trial's recording.

    Shared by the HDF5 reader above and the MATLAB ``.mat`` reader
    (:mod:`fusionlab.sources.formats.broad_mat`), so both give the same recording
    for the same samples.

    Parameters
    ----------
    data:
        ``imu_gyr`` (N, 3) rad/s, ``imu_acc`` (N, 3) m/s², ``imu_mag`` (N, 3) µT,
        ``opt_quat`` (N, 4) w-first sensor → ENU (NaN where untracked),
        ``movement`` (N,) bool.
    sampling_rate:
        Hz, a scalar (any shape with one element).
    info:
        The trial's free-text description.
    file:
        The file read (the recording is named after its stem).
    source_format:
        ``meta["format"]``.
    item:
        What the container calls an entry, for messages (``"dataset"``,
        ``"variable"``).
    extra_meta:
        More ``meta`` entries.

    Raises
    ------
    InputDataError
        A missing entry, a wrong shape or length, non-finite sensor data or a
        non-positive rate; the message names the file and the entry.
    """
    where = str(file)
    stem = Path(file).stem
    arrays: dict[str, NDArray[Any]] = {}
    for name, tail in _DATASETS.items():
        if name not in data:
            raise InputDataError(
                f"{item} {name!r} is missing", where=where, hint="is this a BROAD trial file?"
            )
        arr = np.asarray(data[name])
        if arr.ndim != 1 + len(tail) or arr.shape[1:] != tail:
            expect = "(N" + "".join(f", {d}" for d in tail) + ")"
            raise InputDataError(
                f"{item} {name!r} has shape {arr.shape}, expected {expect}", where=where
            )
        arrays[name] = arr
    rate_arr = np.asarray(sampling_rate, dtype=float)
    if rate_arr.size != 1:
        raise InputDataError(
            f"'sampling_rate' must be one number, got shape {rate_arr.shape}", where=where
        )
    rate = float(rate_arr.reshape(()))

    n = arrays["imu_gyr"].shape[0]
    for name, arr in arrays.items():
        if arr.shape[0] != n:
            raise InputDataError(
                f"{item} {name!r} has {arr.shape[0]} samples, imu_gyr has {n}", where=where
            )
    if not (np.isfinite(rate) and rate > 0):
        what = "attribute" if item == "dataset" else item
        raise InputDataError(f"{what} 'sampling_rate' must be positive, got {rate}", where=where)
    for name in ("imu_gyr", "imu_acc", "imu_mag"):
        if not np.all(np.isfinite(arrays[name])):
            bad = int(np.argmax(~np.all(np.isfinite(arrays[name]), axis=1)))
            raise InputDataError(
                f"{item} {name!r} has a non-finite value at sample {bad}", where=where
            )

    quat = np.array(arrays["opt_quat"], dtype=float)
    finite = np.all(np.isfinite(quat), axis=1)
    quat[~finite] = (1.0, 0.0, 0.0, 0.0)
    valid = arrays["movement"].astype(bool) & finite

    time = np.arange(n) / rate
    imu = ImuData(time=time, gyr=arrays["imu_gyr"], acc=arrays["imu_acc"], mag=arrays["imu_mag"])
    meta = {
        "source": "broad",
        "path": where,
        "trial": stem,
        "info": "\n".join(str(info).strip().splitlines()[:_INFO_LINES]),
        "reference_gaps": int(np.count_nonzero(~finite)),
        "format": source_format,
        **(extra_meta or {}),
    }
    return Recording(
        name=stem,
        rate=rate,
        sensors={_SENSOR: imu},
        truth=GroundTruth(sensor_orientations={_SENSOR: quat}, valid=valid),
        world_frame="ENU",
        meta=meta,
    )
