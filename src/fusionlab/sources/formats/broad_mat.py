"""BROAD trials distributed as MATLAB ``.mat`` files.

The BROAD benchmark (Laidig, Caruso, Cereatti, Seel, Data 6(7), 2021,
doi:10.3390/data6070072) ships every trial both as HDF5 and as a MATLAB file with
the same variables: ``imu_gyr`` (N, 3) rad/s, ``imu_acc`` (N, 3) m/s², ``imu_mag``
(N, 3) µT, ``opt_quat`` (N, 4) w-first sensor → ENU, ``opt_pos`` (N, 3) m,
``movement`` (N,) logical, ``sampling_rate`` Hz and (optionally) ``info`` text.
:func:`read_broad_mat` reads either MAT-file generation and hands the arrays to
:func:`fusionlab.sources.broad.broad_recording`, the same code the HDF5 reader
uses, so a trial gives the same recording from either file.

* **v5** (``MATLAB 5.0 MAT-file`` in the 128-byte text header; MATLAB's default up
  to ``-v7``): read with :func:`scipy.io.loadmat`. MATLAB vectors come back as
  (1, N) or (N, 1) matrices; ``movement`` is flattened to (N,).
* **v7.3** (``MATLAB 7.3 MAT-file`` in a 512-byte user block, HDF5 after it): read
  with h5py. MATLAB writes arrays column-major, so an (N, 3) variable is an (3, N)
  HDF5 dataset and is transposed back; ``logical`` variables are stored as uint8
  (attribute ``MATLAB_class``), ``char`` variables as uint16 code units.

A file with neither header is refused with the header's first bytes in the
message. ``opt_pos`` is not used (the HDF5 reader does not use it either).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputDataError
from ...recording import Recording
from ..broad import broad_recording
from . import MAT_V5_HEADER, MAT_V73_HEADER, hdf5_offset

__all__ = ["mat_version", "read_broad_mat", "read_mat_variables"]

_VARIABLES = ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement", "sampling_rate", "info")
_VECTORS = ("movement",)


def mat_version(path: str | os.PathLike[str]) -> str:
    """``"5"`` or ``"7.3"`` from a MAT-file's header.

    Raises
    ------
    InputDataError
        If the file does not start with a MATLAB 5.0 or 7.3 header.
    """
    where = str(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(2056)
    except OSError as exc:
        raise InputDataError(f"cannot read the file ({exc})", where=where) from exc
    if head.startswith(MAT_V5_HEADER):
        return "5"
    if head.startswith(MAT_V73_HEADER):
        if hdf5_offset(head) is None:
            raise InputDataError(
                "header says MATLAB 7.3 but no HDF5 signature follows at byte 512", where=where
            )
        return "7.3"
    shown = head[:40].decode("latin-1").split("\x00")[0]
    raise InputDataError(
        f"not a MATLAB v5 or v7.3 MAT-file: byte 0 starts {shown!r}, expected "
        f"{MAT_V5_HEADER.decode()!r} or {MAT_V73_HEADER.decode()!r}",
        where=where,
        hint="MATLAB v4 files are not supported; re-save with save(..., '-v7')",
    )


def _text(value: Any) -> str:
    if isinstance(value, str):
        return value
    arr = np.asarray(value)
    if arr.dtype.kind in "US":
        return "".join(str(x) for x in arr.ravel())
    if arr.dtype.kind in "ui" and arr.size:  # v7.3 char: uint16 code units
        return "".join(map(chr, arr.ravel().tolist()))
    return ""


def _v5_variables(path: Path, where: str) -> dict[str, Any]:
    import scipy.io

    try:
        raw = scipy.io.loadmat(path, variable_names=list(_VARIABLES))
    except (ValueError, TypeError, OSError, NotImplementedError) as exc:
        raise InputDataError(f"cannot read the MATLAB v5 file ({exc})", where=where) from exc
    out: dict[str, Any] = {k: v for k, v in raw.items() if not k.startswith("__")}
    if "info" in out:
        out["info"] = _text(out["info"])
    return out


def _v73_variables(path: Path, where: str) -> dict[str, Any]:
    import h5py

    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise InputDataError(
            f"cannot read the MATLAB v7.3 (HDF5) file ({exc})", where=where
        ) from exc
    out: dict[str, Any] = {}
    with h5:
        for name in _VARIABLES:
            if name not in h5 or not isinstance(h5[name], h5py.Dataset):
                continue
            ds = h5[name]
            cls = ds.attrs.get("MATLAB_class", b"")
            cls = cls.decode() if isinstance(cls, bytes) else str(cls)
            value = np.asarray(ds[()])
            if cls == "char":
                out[name] = _text(value.T)
                continue
            value = value.T  # column-major MATLAB array back to its MATLAB shape
            if cls == "logical":
                value = value.astype(bool)
            out[name] = value
    return out


def read_mat_variables(path: str | os.PathLike[str]) -> tuple[dict[str, Any], str]:
    """The BROAD variables of a MAT-file, in their MATLAB shapes, and the file version.

    Returns
    -------
    (variables, version):
        The variables found among ``imu_gyr``, ``imu_acc``, ``imu_mag``,
        ``opt_quat``, ``movement``, ``sampling_rate``, ``info`` (text), and
        ``"5"`` or ``"7.3"``.
    """
    file = Path(path)
    where = str(file)
    if not file.is_file():
        raise InputDataError("MAT-file not found", where=where)
    version = mat_version(file)
    reader = _v5_variables if version == "5" else _v73_variables
    return reader(file, where), version


def read_broad_mat(path: str | os.PathLike[str]) -> Recording:
    """Load one BROAD trial from a MATLAB ``.mat`` file (v5 or v7.3).

    Returns
    -------
    Recording
        As :func:`fusionlab.sources.broad.load_broad_trial` returns for the HDF5
        file of the same trial; ``meta["format"]`` is ``"broad-mat"`` and
        ``meta["mat_version"]`` is ``"5"`` or ``"7.3"``.

    Raises
    ------
    InputDataError
        Not a MAT-file, a missing variable or one of the wrong shape; the message
        names the file and the variable.
    """
    file = Path(path)
    where = str(file)
    variables, version = read_mat_variables(file)
    data: dict[str, Any] = {}
    for name in ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement"):
        if name not in variables:
            raise InputDataError(
                f"variable {name!r} is missing (found: {', '.join(sorted(variables)) or 'none'})",
                where=where,
                hint="is this a BROAD trial file?",
            )
        value = np.asarray(variables[name])
        if name in _VECTORS and value.ndim == 2 and 1 in value.shape:
            value = value.reshape(-1)
        data[name] = value
    if "sampling_rate" not in variables:
        raise InputDataError("variable 'sampling_rate' is missing", where=where)
    return broad_recording(
        data,
        variables["sampling_rate"],
        str(variables.get("info", "")),
        file,
        source_format="broad-mat",
        item="variable",
        extra_meta={"mat_version": version},
    )
