"""Xsens ``.mtb`` binary logs: read them through the stream parser, write them message by message.

An ``.mtb`` file is a plain concatenation of Xbus frames exactly as on the wire,
with no file header (xbus.md §9.1). MT Manager expects the Configuration message
(0x0D) first, then (optionally) eMTS (0x91) and a filter state (0x98), then the
data messages. Legacy MTData (0x32) cannot be decoded without the output mode and
settings, which come from the Configuration's per-device blocks.

:class:`MtbReader` reads a file in chunks through :class:`~fusionlab.xbus.parser.StreamParser`
(so garbage is skipped and counted exactly as on a serial line) and yields one
:class:`MtbRecord` per MTData message. A file cut off in the middle of a message
yields every complete message first; then :attr:`MtbReader.truncation` says where
the cut message starts and how many bytes its header announced (with
``strict=True`` a :class:`TruncatedLogError` is raised after the last record).

:class:`MtbWriter` appends raw frames and flushes after each one, so a crash loses
at most the message in flight.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Self

from .codec import MID, Configuration, Message, XbusError, decode_frame, encode
from .mtdata import MtDataError, MtDataPacket, OutputConfig, decode_mtdata
from .parser import ParserStats, Problem, StreamParser, Truncation, standard_length_check

__all__ = [
    "MtbError",
    "MtbLog",
    "MtbReader",
    "MtbRecord",
    "MtbWriter",
    "TruncatedLogError",
    "read_mtb",
]


class MtbError(XbusError):
    """An ``.mtb`` file that cannot be read as a log (``where`` names file and byte offset)."""


class TruncatedLogError(MtbError):
    """The log ends in the middle of a message (raised only with ``strict=True``)."""


@dataclass(frozen=True)
class MtbRecord:
    """One MTData message of a log.

    Attributes
    ----------
    offset:
        File byte offset of the message's preamble.
    message:
        The raw message (for byte-exact re-recording).
    packet:
        Its decoded payload.
    """

    offset: int
    message: Message
    packet: MtDataPacket


class MtbReader:
    """Iterate over the MTData messages of an ``.mtb`` log.

    Parameters
    ----------
    path:
        The log file.
    strict:
        Raise :class:`TruncatedLogError` (after yielding every complete record)
        when the file ends inside a message; default False: set :attr:`truncation`.
    chunk_size:
        Bytes read per call, default 65536.

    Attributes (valid after iterating)
    ----------------------------------
    configuration:
        The last :class:`~fusionlab.xbus.codec.Configuration` read (``None`` before the first).
    output_configs:
        One :class:`~fusionlab.xbus.mtdata.OutputConfig` per device in bus order.
    bus:
        True when the log comes from an Xbus Master (leading bus counter in MTData).
    stats, problems:
        The parser's counters and recent :class:`~fusionlab.xbus.parser.Problem` records.
    truncation:
        :class:`~fusionlab.xbus.parser.Truncation` if the file ends inside a message.
    other_messages:
        Count of non-MTData, non-Configuration messages by MID (eMTS, 0x98, DeviceID, …).

    Raises
    ------
    MtbError
        MTData before any Configuration; a Configuration whose output settings are
        invalid or whose data lengths contradict its own modes.
    MtDataError
        An MTData payload that does not match the configuration (``where`` names the file offset).
    """

    def __init__(
        self, path: str | os.PathLike[str], *, strict: bool = False, chunk_size: int = 65536
    ):
        self.path = Path(path)
        self.strict = strict
        self.chunk_size = chunk_size
        self.configuration: Configuration | None = None
        self.output_configs: tuple[OutputConfig, ...] = ()
        self.bus = False
        self.truncation: Truncation | None = None
        self.other_messages: Counter[int] = Counter()
        self._parser = StreamParser(length_check=standard_length_check)

    @property
    def stats(self) -> ParserStats:
        """The parser's counters."""
        return self._parser.stats

    @property
    def problems(self) -> tuple[Problem, ...]:
        """Recent problems the parser recorded (garbage, checksum, length, truncated)."""
        return tuple(self._parser.problems)

    def _where(self, offset: int) -> str:
        return f"{self.path} byte {offset}"

    def _use_configuration(self, offset: int, data: bytes) -> None:
        try:
            conf = Configuration.from_payload(data)
        except XbusError as exc:
            raise MtbError(
                f"unreadable Configuration message: {exc.message}", where=self._where(offset)
            ) from exc
        if not conf.devices:
            raise MtbError("Configuration message lists no devices", where=self._where(offset))
        configs = []
        for i, dev in enumerate(conf.devices):
            try:
                oc = OutputConfig(dev.output_mode, dev.output_settings)
            except ValueError as exc:
                raise MtbError(
                    f"device {i + 1} (DID 0x{dev.did:08X}): {exc}", where=self._where(offset)
                ) from exc
            if oc.payload_size != dev.data_length:
                raise MtbError(
                    f"device {i + 1} (DID 0x{dev.did:08X}): data length field says {dev.data_length} bytes "
                    f"but {oc!r} gives {oc.payload_size}",
                    where=self._where(offset),
                    hint="this may be a mark-IV device log, whose legacy fields are meaningless",
                )
            configs.append(oc)
        self.configuration = conf
        self.output_configs = tuple(configs)
        self.bus = conf.is_xbus_master or len(configs) > 1

    def _handle(self, offset: int, message: Message) -> MtbRecord | None:
        if message.mid == MID.Configuration:
            self._use_configuration(offset, message.data)
            return None
        if message.mid == MID.MTData:
            if self.configuration is None:
                raise MtbError(
                    "MTData message before any Configuration message; legacy MTData cannot be decoded without it",
                    where=self._where(offset),
                    hint="an .mtb log starts with the Configuration (0x0D) message",
                )
            try:
                packet = decode_mtdata(message.data, self.output_configs, bus=self.bus)
            except MtDataError as exc:
                raise MtDataError(
                    exc.message, offset=offset, where=self._where(offset), hint=exc.hint
                ) from exc
            return MtbRecord(offset, message, packet)
        self.other_messages[message.mid] += 1
        return None

    def __iter__(self) -> Iterator[MtbRecord]:
        self._parser.reset()
        self.configuration = None
        self.output_configs = ()
        self.truncation = None
        self.other_messages.clear()
        with open(self.path, "rb") as fh:
            while True:
                chunk = fh.read(self.chunk_size)
                if not chunk:
                    break
                for located in self._parser.feed_located(chunk):
                    record = self._handle(located.offset, located.message)
                    if record is not None:
                        yield record
        for located in self._parser.finish():
            record = self._handle(located.offset, located.message)
            if record is not None:
                yield record
        self.truncation = self._parser.truncation
        if self.strict and self.truncation is not None:
            raise TruncatedLogError(
                self.truncation.describe(),
                offset=self.truncation.offset,
                where=str(self.path),
                hint="every message before it was read; the recording was probably interrupted",
            )


@dataclass(frozen=True)
class MtbLog:
    """A whole log read into memory by :func:`read_mtb`."""

    configuration: Configuration | None
    output_configs: tuple[OutputConfig, ...]
    bus: bool
    records: tuple[MtbRecord, ...]
    stats: ParserStats
    problems: tuple[Problem, ...]
    truncation: Truncation | None
    other_messages: dict[int, int]

    @property
    def packets(self) -> tuple[MtDataPacket, ...]:
        """The decoded MTData packets in file order."""
        return tuple(r.packet for r in self.records)


def read_mtb(path: str | os.PathLike[str], *, strict: bool = False) -> MtbLog:
    """Read an ``.mtb`` log completely (see :class:`MtbReader` for the rules and errors)."""
    reader = MtbReader(path, strict=strict)
    records = tuple(reader)
    return MtbLog(
        configuration=reader.configuration,
        output_configs=reader.output_configs,
        bus=reader.bus,
        records=records,
        stats=reader.stats,
        problems=reader.problems,
        truncation=reader.truncation,
        other_messages=dict(reader.other_messages),
    )


class MtbWriter:
    """Append Xbus frames to an ``.mtb`` file, flushing after each one.

    Write the Configuration message first (MT Manager and :class:`MtbReader`
    need it to decode legacy MTData).

    Parameters
    ----------
    path:
        The log file.
    append:
        Append to an existing file instead of creating a new one.
    overwrite:
        Replace an existing file (default: refuse, so a recording is never lost).
    fsync:
        Also ``os.fsync`` after each message (survives a power loss, slower).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        append: bool = False,
        overwrite: bool = False,
        fsync: bool = False,
    ):
        self.path = Path(path)
        self.append = append
        self.overwrite = overwrite
        self.fsync = fsync
        mode = "ab" if append else ("wb" if overwrite else "xb")
        try:
            self._fh: BinaryIO = open(self.path, mode)  # noqa: SIM115 - closed in close()
        except FileExistsError:
            raise MtbError(
                "file exists",
                where=str(self.path),
                hint="choose another name, or pass overwrite=True / append=True",
            ) from None
        self.messages_written = 0
        self.bytes_written = 0

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._fh.closed

    def write(self, message: Message | bytes) -> int:
        """Append one message (a :class:`Message` or its exact frame bytes); return bytes written.

        Raw bytes must be exactly one valid frame (checked with
        :func:`~fusionlab.xbus.codec.decode_frame`), so the log always parses.
        """
        if isinstance(message, Message):
            frame = encode(message)
        else:
            frame = bytes(message)
            decode_frame(frame, where=f"frame {self.messages_written} written to {self.path}")
        self._fh.write(frame)
        self._fh.flush()
        if self.fsync:
            os.fsync(self._fh.fileno())
        self.messages_written += 1
        self.bytes_written += len(frame)
        return len(frame)

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
