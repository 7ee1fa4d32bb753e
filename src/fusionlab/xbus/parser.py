"""Incremental Xbus stream parser: bytes in any chunking, messages out, losses counted.

:class:`StreamParser` is the one parser behind the live source, the ``.mtb`` reader
and the emulator. Rules (xbus.md §8):

* Synchronise on the preamble 0xFA alone (any BID, not only ``FA FF``).
* Read BID, MID, LEN (and the 16-bit extended length after LEN = 0xFF); a length
  above ``max_payload`` or rejected by the optional per-message ``length_check`` is
  implausible.
* Wait for the whole frame, then verify the checksum.
* On a bad checksum or an implausible length drop **only the false preamble** and
  resume the search at the next byte, so a good frame that starts inside the
  rejected bytes is still found.
* Trust a frame whose length is not the configured one (:attr:`StreamParser.configured_lengths`:
  the MTData length the last Configuration message in the stream announced) only
  if the next header follows it: a false preamble inside a corrupted frame can
  claim a length that swallows good frames and still pass the 8-bit checksum
  (1 in 256), but is then followed by a preamble only by chance (another 1 in
  256). A frame that ends exactly where the bytes received so far end is accepted
  (waiting could hold a device's last reply forever). Before any Configuration,
  nothing is configured and every frame with a valid checksum is trusted.
* Keep at most one maximal frame in the buffer (``max_payload + 6`` bytes between
  feeds), so garbage cannot grow memory.

Every byte fed ends up in exactly one place: in a decoded message, counted as
skipped, or (still) in the buffer::

    stats.bytes_received == stats.bytes_in_messages + stats.bytes_skipped + parser.buffered

Each problem is also recorded as a :class:`Problem` with its stream byte offset
(the most recent ``max_problems`` are kept).

Speed: back-to-back frames with one header (the clean stream of a measuring
device) are taken together: counted by comparing the header bytes at the frame
stride, their checksums verified with one vectorised sum, their messages built in
one loop without re-validating the fields the frame bytes already guarantee.
Anything else — garbage, a bad checksum, an implausible or unconfirmed length, an
incomplete frame — goes through the one-step rules above, so the results are those
of the rules alone (``benchmarks/parser.py`` measures the speed).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .codec import (
    EXTENDED_LENGTH,
    MAX_PAYLOAD_LENGTH,
    MID,
    PREAMBLE,
    Configuration,
    Message,
    XbusError,
)

__all__ = [
    "LocatedMessage",
    "ParserStats",
    "Problem",
    "StreamParser",
    "Truncation",
    "standard_length_check",
]

LengthCheck = Callable[[int, int, int], bool]
"""``length_check(bid, mid, payload_length) -> bool``: False marks the length implausible.

It must be a pure function of its arguments: the parser caches its answers."""

# answers of the length check kept at most (garbage can make many distinct headers)
_PLAUSIBLE_CACHE_SIZE = 4096


@dataclass(frozen=True)
class Problem:
    """One thing the parser dropped.

    Attributes
    ----------
    kind:
        ``"garbage"`` (bytes before a preamble or that could not start a frame),
        ``"checksum"`` (a complete candidate frame whose checksum failed),
        ``"length"`` (a candidate with an implausible length), ``"unconfirmed"``
        (a candidate with a valid checksum and a length that is not the configured
        one, not followed by a preamble) or ``"truncated"`` (a candidate frame cut
        off by the end of the stream, see :meth:`StreamParser.finish`).
    offset:
        Stream byte offset where it starts (0 = first byte ever fed).
    size:
        Bytes dropped (``garbage``), claimed frame size (``checksum``, ``length``,
        ``truncated``).
    detail:
        One line of explanation.
    """

    kind: str
    offset: int
    size: int
    detail: str


@dataclass
class ParserStats:
    """Counters of a :class:`StreamParser` (all since construction or :meth:`StreamParser.reset`)."""

    bytes_received: int = 0
    bytes_in_messages: int = 0
    bytes_skipped: int = 0
    messages: int = 0
    #: Candidate frames whose checksum failed, not counting those that start inside the
    #: last counted one (a preamble within a corrupted message's bytes is the same damage).
    checksum_errors: int = 0
    bad_lengths: int = 0
    unconfirmed: int = 0
    truncated: int = 0


@dataclass(frozen=True)
class Truncation:
    """A frame cut off by the end of the stream.

    Attributes
    ----------
    offset:
        Stream byte offset of its preamble.
    expected:
        Frame size in bytes its header announces (``None`` when even the header
        is incomplete; then ``header_expected`` says how many header bytes were needed).
    available:
        Bytes of it present.
    header_expected:
        4 or 6, the header size needed to know the length.
    mid:
        Its MID if the header got that far, else ``None``.
    """

    offset: int
    expected: int | None
    available: int
    header_expected: int
    mid: int | None

    def describe(self) -> str:
        """One line: where, what was expected, what was there."""
        what = ""
        if self.mid is not None:
            try:
                what = f" ({MID(self.mid).name})"
            except ValueError:
                what = f" (MID 0x{self.mid:02X})"
        if self.expected is None:
            return (
                f"message{what} at byte {self.offset} is truncated inside its header: "
                f"{self.available} of {self.header_expected} header bytes present"
            )
        return (
            f"message{what} at byte {self.offset} is truncated: its header announces "
            f"{self.expected} bytes, only {self.available} present"
        )


class LocatedMessage(NamedTuple):
    """A decoded message with the stream offset of its preamble and its frame size."""

    offset: int
    size: int
    message: Message


_new_object = object.__new__
_new_tuple = tuple.__new__


def _located(offset: int, size: int, bid: int, mid: int, data: bytes) -> LocatedMessage:
    """A :class:`LocatedMessage` of a frame that passed the checks, built without running
    ``Message``'s field validation again (per message, the parser's hottest line): BID
    and MID are bytes of the frame and the payload at most 65535 bytes by the length
    field's width, which is all it checks."""
    message = _new_object(Message)
    fields = message.__dict__
    fields["bid"], fields["mid"], fields["data"] = bid, mid, data
    return _new_tuple(LocatedMessage, (offset, size, message))


_FIXED_LENGTHS: dict[int, tuple[int, ...]] = {
    MID.WakeUp: (0,),
    MID.WakeUpAck: (0,),
    MID.GoToConfig: (0,),
    MID.GoToConfigAck: (0,),
    MID.GoToMeasurement: (0,),
    MID.GoToMeasurementAck: (0,),
    MID.Reset: (0,),
    MID.ResetAck: (0,),
    MID.ReqDID: (0,),
    MID.DeviceID: (4,),
    MID.ReqConfiguration: (0,),
    MID.ReqProductCode: (0,),
    MID.ProductCode: tuple(range(21)),
    MID.ReqFWRev: (0,),
    MID.FirmwareRev: (3, 11),
    MID.ReqPeriod: (0, 2),
    MID.ReqPeriodAck: (0, 2),
    MID.ReqOutputMode: (0, 2),
    MID.ReqOutputModeAck: (0, 2),
    MID.ReqOutputSettings: (0, 4),
    MID.ReqOutputSettingsAck: (0, 4),
    MID.ReqOutputSkipFactor: (0, 2),
    MID.ReqOutputSkipFactorAck: (0, 2),
    MID.ReqBaudrate: (0, 1),
    MID.ReqBaudrateAck: (0, 1),
    MID.ReqDataLength: (0,),
    MID.DataLength: (2,),
    MID.ReqErrorMode: (0, 2),
    MID.ReqErrorModeAck: (0, 2),
    MID.Error: (1, 2),
    MID.ReqData: (0,),
    MID.RestoreFactoryDef: (0,),
    MID.RestoreFactoryDefAck: (0,),
    MID.InitBus: (0,),
}


def _byte_sums(data: bytes) -> np.ndarray:
    """``s[i]`` = sum of ``data[:i]``: a frame's checksum test is one subtraction."""
    return np.concatenate(([0], np.cumsum(np.frombuffer(data, dtype=np.uint8), dtype=np.int64)))


def standard_length_check(bid: int, mid: int, length: int) -> bool:
    """Per-MID plausibility of a payload length (xbus.md §8 rule 3).

    Fixed sizes for requests and acknowledgements (e.g. DeviceID 4, Error 1–2,
    Req/Set period 0 or 2), 98 + 20·N for Configuration, a multiple of 4 for
    InitBusResults; any length ≤ 8192 for other MIDs (MTData is checked against
    the configuration by the decoder, not here).
    """
    fixed = _FIXED_LENGTHS.get(mid)
    if fixed is not None:
        return length in fixed
    if mid == MID.Configuration:
        return length >= 98 and (length - 98) % 20 == 0
    if mid == MID.InitBusResults:
        return length % 4 == 0
    return length <= MAX_PAYLOAD_LENGTH


class StreamParser:
    """Incremental parser of an Xbus byte stream.

    Parameters
    ----------
    max_payload:
        Largest payload accepted, bytes (default 8192, the Xsens CMT limit).
        Also bounds the buffer: at most ``max_payload + 6`` bytes are kept between feeds.
    length_check:
        Optional ``(bid, mid, length) -> bool`` rejecting implausible lengths early
        (for example :func:`standard_length_check`); ``None`` checks ``max_payload`` only.
        A pure function: its answers are cached.
    max_problems:
        How many recent :class:`Problem` records to keep in :attr:`problems`.

    Attributes
    ----------
    configured_lengths:
        MID → the payload length the device is configured to send: the MTData length
        of the last Configuration message decoded (the sum of its devices' data
        lengths, plus the Xbus Master's 2-byte counter), or what was assigned (for a
        stream without its Configuration). Empty until then. A frame with another
        length is trusted only when the next header follows it (module docstring).

    Examples
    --------
    >>> from fusionlab.xbus import StreamParser, encode, go_to_config
    >>> p = StreamParser()
    >>> frame = encode(go_to_config())
    >>> p.feed(b"\\x00" + frame[:2]), p.feed(frame[2:])
    ([], [Message(bid=0xFF, mid=GoToConfig, data=-)])
    >>> p.stats.bytes_skipped
    1
    """

    def __init__(
        self,
        max_payload: int = MAX_PAYLOAD_LENGTH,
        length_check: LengthCheck | None = None,
        max_problems: int = 1000,
    ):
        self.max_payload = max_payload
        self.length_check = length_check
        self.max_problems = max_problems
        self.configured_lengths: dict[int, int] = {}
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget buffered bytes, counters and problems; offsets restart at 0."""
        if (
            isinstance(self.max_payload, bool)
            or not isinstance(self.max_payload, int)
            or not (0 <= self.max_payload <= 0xFFFF)
        ):
            raise XbusError(
                f"max_payload must be an integer in [0, 65535], got {self.max_payload!r}"
            )
        self._buf = b""  # bytes held back (immutable: one copy per feed, cheap slicing)
        self._base = 0  # stream offset of self._buf[0]
        self._garbage_start: int | None = None
        self._garbage_run = 0
        self._bad_end = 0  # stream offset just past the last counted frame whose checksum failed
        self.stats = ParserStats()
        self.problems: deque[Problem] = deque(maxlen=self.max_problems)
        self.truncation: Truncation | None = None
        self._plausible_cache: dict[int, bool] = {}

    @property
    def buffered(self) -> int:
        """Bytes held back waiting for the rest of a frame."""
        return len(self._buf)

    @property
    def offset(self) -> int:
        """Stream offset of the next byte to be fed (= bytes received)."""
        return self.stats.bytes_received

    @property
    def max_buffer(self) -> int:
        """Upper bound of :attr:`buffered` after any :meth:`feed`."""
        return self.max_payload + 6

    # ------------------------------------------------------------------ feeding

    def feed(self, data: bytes) -> list[Message]:
        """Add bytes from the stream; return the messages completed by them, in order."""
        return [m.message for m in self.feed_located(data)]

    def feed_located(self, data: bytes) -> list[LocatedMessage]:
        """Like :meth:`feed`, with each message's stream offset and frame size."""
        out: list[LocatedMessage] = []
        data = bytes(data)
        # Process in bounded chunks so a huge input cannot make the buffer huge.
        step = max(self.max_buffer + 1, 4096)
        for start in range(0, len(data), step):
            chunk = data if len(data) <= step else data[start : start + step]
            self._buf += chunk
            self.stats.bytes_received += len(chunk)
            self._scan(out, eof=False)
        return out

    def finish(self) -> list[LocatedMessage]:
        """Declare the end of the stream and drain the buffer.

        An incomplete candidate frame can no longer complete: its preamble is
        dropped and the rest rescanned (it might have been a false preamble in
        front of good frames). The last incomplete candidate after which no
        message was decoded is the stream's :attr:`truncation` (``None`` if the
        stream ended cleanly); it is also recorded as a ``"truncated"`` problem.
        Returns the messages decoded while draining. The parser can be fed again
        afterwards (offsets continue).
        """
        out: list[LocatedMessage] = []
        self.truncation = None
        self._scan(out, eof=True)
        self._flush_garbage()
        if self.truncation is not None:
            t = self.truncation
            self.stats.truncated += 1
            self.problems.append(
                Problem("truncated", t.offset, t.expected or t.header_expected, t.describe())
            )
        return out

    # ------------------------------------------------------------------ internals

    def _skip(self, pos: int, n: int) -> None:
        """Count ``n`` skipped bytes starting at buffer position ``pos`` (merged into runs)."""
        if n <= 0:
            return
        self.stats.bytes_skipped += n
        start = self._base + pos
        if self._garbage_start is not None and self._garbage_start + self._garbage_run == start:
            self._garbage_run += n
        else:
            self._flush_garbage()
            self._garbage_start = start
            self._garbage_run = n

    def _flush_garbage(self) -> None:
        if self._garbage_start is not None and self._garbage_run:
            self.problems.append(
                Problem(
                    "garbage",
                    self._garbage_start,
                    self._garbage_run,
                    f"{self._garbage_run} byte(s) skipped at byte {self._garbage_start}",
                )
            )
        self._garbage_start = None
        self._garbage_run = 0

    def _plausible(self, bid: int, mid: int, length: int) -> bool:
        """Whether a header's payload length is plausible (``max_payload``, ``length_check``)."""
        key = (bid << 24) | (mid << 16) | length
        ok = self._plausible_cache.get(key)
        if ok is None:
            ok = length <= self.max_payload and (
                self.length_check is None or bool(self.length_check(bid, mid, length))
            )
            if len(self._plausible_cache) >= _PLAUSIBLE_CACHE_SIZE:
                self._plausible_cache.clear()
            self._plausible_cache[key] = ok
        return ok

    def _scan(self, out: list[LocatedMessage], *, eof: bool) -> None:
        data = self._buf
        n = len(data)
        pos = 0
        base = self._base
        configured = self.configured_lengths
        stats = self.stats
        plausible = self._plausible_cache
        new_object, new_tuple = object.__new__, tuple.__new__
        prefix: np.ndarray | None = None  # running byte sums, for checksums of long frames
        while pos < n:
            if data[pos] != PREAMBLE:
                nxt = data.find(PREAMBLE, pos)
                if nxt < 0:
                    nxt = n
                self._skip(pos, nxt - pos)
                pos = nxt
                continue
            # -- frames with the header of the one at pos, back to back (a device's data):
            # counted on the header bytes at the frame stride, their checksums verified
            # together, their messages built in one loop
            if pos + 4 <= n:
                bid, mid, length, header = data[pos + 1], data[pos + 2], data[pos + 3], 4
                if length == EXTENDED_LENGTH:
                    header = 6
                    length = (data[pos + 4] << 8) | data[pos + 5] if pos + 6 <= n else -1
                size = header + length + 1
                count = (n - pos) // size if length >= 0 else 0
                if mid == MID.Configuration:
                    count = 0  # the rules below take it, and learn the configured length
                elif count:
                    ok = plausible.get((bid << 24) | (mid << 16) | length)
                    if not (ok or (ok is None and self._plausible(bid, mid, length))):
                        count = 0
                if count > 1:
                    limit = pos + count * size
                    for j in range(header):  # how many leading frames repeat header byte j
                        column = data[pos + j : limit : size]
                        count = min(count, len(column) - len(column.lstrip(column[:1])))
                    block = np.frombuffer(data, dtype=np.uint8, count=count * size, offset=pos)
                    # each frame's bytes sum to 0 mod 256 after the preamble: to 0xFA with it
                    sums = np.add.reduceat(block, np.arange(0, count * size, size), dtype=np.uint8)
                    bad = np.flatnonzero(sums != PREAMBLE)
                    good = int(bad[0]) if bad.shape[0] else count
                elif count:
                    good = 0 if sum(data[pos + 1 : pos + size]) & 0xFF else 1
                else:
                    good = 0
                end = pos + good * size
                if (good and good == count and configured and end < n and data[end] != PREAMBLE
                        and configured.get(mid) != length):
                    good -= 1  # the last has no header after it: the rules below decide
                    end -= size
                if good:
                    self._flush_garbage()
                    for q in range(pos, end, size):
                        message = new_object(Message)
                        fields = message.__dict__
                        fields["bid"] = bid
                        fields["mid"] = mid
                        fields["data"] = data[q + header : q + size - 1]
                        out.append(new_tuple(LocatedMessage, (base + q, size, message)))
                    stats.messages += good
                    stats.bytes_in_messages += end - pos
                    if eof:
                        self.truncation = None
                    pos = end
                    continue
            # -- one candidate frame at pos, by the rules of the module docstring
            avail = n - pos
            header = 4
            if avail >= 4 and data[pos + 3] == EXTENDED_LENGTH:
                header = 6
            if avail < header:
                if eof:
                    self._note_truncated(
                        pos, None, avail, header, data[pos + 2] if avail >= 3 else None
                    )
                    self._skip(pos, 1)
                    pos += 1
                    continue
                break
            bid, mid = data[pos + 1], data[pos + 2]
            length = (data[pos + 4] << 8) | data[pos + 5] if header == 6 else data[pos + 3]
            size = header + length + 1
            offset = base + pos
            if not self._plausible(bid, mid, length):
                self._reject(pos, "length", size,
                             f"implausible length {length} for MID 0x{mid:02X} at byte {offset}")
                stats.bad_lengths += 1
                pos += 1
                continue
            if avail < size:
                if eof:
                    self._note_truncated(pos, size, avail, header, mid)
                    self._skip(pos, 1)
                    pos += 1
                    continue
                break
            if prefix is None:
                prefix = _byte_sums(data)
            if int(prefix[pos + size] - prefix[pos + 1]) & 0xFF:
                if offset < self._bad_end:  # a preamble inside a corrupted frame: the same damage
                    self._reject(pos, "checksum", size, f"bad checksum in {size}-byte frame "
                                 f"(MID 0x{mid:02X}) at byte {offset}, inside the bad frame before it "
                                 "(not counted again)")
                else:
                    self._reject(pos, "checksum", size, f"bad checksum in {size}-byte frame "
                                 f"(MID 0x{mid:02X}) at byte {offset}")
                    stats.checksum_errors += 1
                    # only a counted frame sets the span: a false candidate inside it may claim
                    # a length reaching over the next (corrupted) frames, which count on their own
                    self._bad_end = offset + size
                pos += 1
                continue
            if (configured and configured.get(mid) != length and pos + size < n
                    and data[pos + size] != PREAMBLE):
                self._reject(pos, "unconfirmed", size,
                             f"{size}-byte frame (MID 0x{mid:02X}) at byte {offset} has a valid "
                             f"checksum but no header after it, and its length {length} is not "
                             "the configured one")
                stats.unconfirmed += 1
                pos += 1
                continue
            self._flush_garbage()
            out.append(_located(offset, size, bid, mid, data[pos + header : pos + size - 1]))
            if mid == MID.Configuration:
                self._learn_configuration(out[-1].message.data)
                configured = self.configured_lengths
            stats.messages += 1
            stats.bytes_in_messages += size
            if eof:
                self.truncation = None
            pos += size
        self._buf = data[pos:]
        self._base += pos

    def _learn_configuration(self, payload: bytes) -> None:
        """A Configuration message passed: its MTData length is the configured one from now."""
        try:
            conf = Configuration.from_payload(payload)
        except XbusError:
            return  # not a readable Configuration: nothing learned
        if conf.devices:
            bus = conf.is_xbus_master or len(conf.devices) > 1
            length = sum(d.data_length for d in conf.devices) + (2 if bus else 0)
            self.configured_lengths = {**self.configured_lengths, MID.MTData: length}

    def _reject(self, pos: int, kind: str, size: int, detail: str) -> None:
        """Record a rejected candidate frame at buffer position ``pos``; drop its preamble."""
        self._flush_garbage()
        self.problems.append(Problem(kind, self._base + pos, size, detail))
        self._skip(pos, 1)

    def _note_truncated(
        self, pos: int, expected: int | None, avail: int, header: int, mid: int | None
    ) -> None:
        if self.truncation is None:
            self.truncation = Truncation(self._base + pos, expected, avail, header, mid)
