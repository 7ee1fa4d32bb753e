"""File formats the replay source reads, and how it tells them apart.

======================  =====================  ==============================================
format                  suffixes               recognised by its content as
======================  =====================  ==============================================
``npz``                 ``.npz``               a zip archive (``PK\\x03\\x04`` at byte 0)
``broad-mat``           ``.mat``               ``MATLAB 5.0 MAT-file`` or ``MATLAB 7.3
                                               MAT-file`` at byte 0 (v7.3 is HDF5 inside)
``broad-hdf5``          ``.hdf5``, ``.h5``     the HDF5 signature at byte 0, 512, 1024 or 2048
``xsens-ascii``         ``.txt``               ``//`` comment lines, then a tab-separated
                                               header row with ``PacketCounter`` or
                                               ``Counter``
``csv``                 ``.csv``, ``.tsv``,    UTF-8 text with a delimiter or line breaks
                        ``.txt``
======================  =====================  ==============================================

:func:`detect_format` decides by content first (in the order of the table) and by
suffix only when the content matches no format: then a binary format's own reader
runs and explains what is wrong with the file (``"cannot read the file as
HDF5"``). When neither content nor suffix tells, an
:class:`~fusionlab.errors.InputDataError` names the file and lists every format
tried with what it looked for.
"""

from __future__ import annotations

import os
from pathlib import Path

from ...errors import InputDataError
from .timing import ReplayTimingWarning, TimingResult, check_timing

__all__ = [
    "FORMATS",
    "FORMAT_SUFFIXES",
    "ReplayFormatWarning",
    "ReplayTimingWarning",
    "TimingResult",
    "check_timing",
    "detect_format",
    "looks_like_xsens_ascii",
]

#: Formats :func:`detect_format` can return.
FORMATS = ("npz", "broad-mat", "broad-hdf5", "xsens-ascii", "csv")
#: File suffixes of each format (also what a directory is searched for).
FORMAT_SUFFIXES: dict[str, tuple[str, ...]] = {
    "npz": (".npz",),
    "broad-mat": (".mat",),
    "broad-hdf5": (".hdf5", ".h5"),
    "xsens-ascii": (".txt",),
    "csv": (".csv", ".tsv", ".txt"),
}

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
MAT_V5_HEADER = b"MATLAB 5.0 MAT-file"
MAT_V73_HEADER = b"MATLAB 7.3 MAT-file"
ZIP_SIGNATURE = b"PK\x03\x04"
_HEAD_BYTES = 8192

# what each format's content check looks for, for the "cannot tell" message
_LOOKED_FOR = {
    "npz": "a zip archive signature 'PK\\x03\\x04' at byte 0",
    "broad-mat": "'MATLAB 5.0 MAT-file' or 'MATLAB 7.3 MAT-file' at byte 0",
    "broad-hdf5": "the HDF5 signature '\\x89HDF\\r\\n\\x1a\\n' at byte 0, 512, 1024 or 2048",
    "xsens-ascii": "'//' comment lines followed by a tab-separated header row naming "
    "'PacketCounter' or 'Counter'",
    "csv": "UTF-8 text with line breaks or a ',', ';' or tab delimiter",
}


class ReplayFormatWarning(UserWarning):
    """A replayed file that was read, with a caveat (a truncated last row, an ignored setting)."""


def hdf5_offset(head: bytes) -> int | None:
    """Byte offset of the HDF5 signature in a file's first bytes, or ``None``."""
    for offset in (0, 512, 1024, 2048):
        if head[offset : offset + len(HDF5_SIGNATURE)] == HDF5_SIGNATURE:
            return offset
    return None


def _text(head: bytes) -> str | None:
    if not head or b"\x00" in head:
        return None
    try:
        return head.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        # a multi-byte character cut by the read is still text
        if exc.start > len(head) - 4:
            return head[: exc.start].decode("utf-8-sig")
        return None


def looks_like_xsens_ascii(text: str) -> bool:
    """True if ``text`` opens like an MT Manager ASCII export.

    That is: blank lines aside, one or more ``//`` comment lines, then a
    tab-separated header row whose fields include ``PacketCounter`` or ``Counter``.
    """
    seen_comment = False
    for line in text.splitlines():
        s = line.strip()
        if not s:
            continue
        if s.startswith("//"):
            seen_comment = True
            continue
        fields = [f.strip() for f in line.split("\t")]
        return seen_comment and bool({"PacketCounter", "Counter"} & set(fields))
    return False


def detect_format(path: str | os.PathLike[str]) -> str:
    """The format of a replay file (one of :data:`FORMATS`), by content, then suffix.

    Raises
    ------
    InputDataError
        If the file cannot be read, is empty, or matches no format; the message
        names the file and lists the formats tried and what each looked for.
    """
    f = Path(path)
    where = str(f)
    try:
        with open(f, "rb") as fh:
            head = fh.read(_HEAD_BYTES)
    except OSError as exc:
        raise InputDataError(f"cannot read the file ({exc})", where=where) from exc
    if not head:
        raise InputDataError("the file is empty", where=where)
    if head.startswith(ZIP_SIGNATURE):
        return "npz"
    if head.startswith((MAT_V5_HEADER, MAT_V73_HEADER)):
        return "broad-mat"
    if hdf5_offset(head) is not None:
        return "broad-hdf5"
    text = _text(head)
    if text is not None:
        if looks_like_xsens_ascii(text):
            return "xsens-ascii"
        if "\n" in text or any(c in text for c in ",;\t"):
            return "csv"
    suffix = f.suffix.lower()
    for fmt in ("npz", "broad-mat", "broad-hdf5"):
        if suffix in FORMAT_SUFFIXES[fmt]:
            return fmt  # its reader says what is wrong with the file
    tried = "; ".join(f"{fmt}: {what}" for fmt, what in _LOOKED_FOR.items())
    raise InputDataError(
        f"cannot tell the file's format from its suffix {suffix or '(none)'!r} or its content "
        f"(tried {tried})",
        where=where,
        hint="set format = 'npz', 'csv', 'broad-hdf5', 'broad-mat' or 'xsens-ascii'",
    )
