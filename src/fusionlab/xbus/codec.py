"""Xbus framing: messages, checksum, extended length, request builders, payloads.

The Xsens "Xbus" serial protocol (``/work/shared/docs/xbus.md`` §2–§4) frames
every message as::

    FA  BID  MID  LEN  DATA[LEN]  CS                 (LEN 0…254)
    FA  BID  MID  FF   LENH LENL  DATA[LEN]  CS      (LEN ≥ 255, extended form)

``CS`` makes the low byte of the sum of every byte after the preamble (BID, MID,
the length byte(s), the data and CS itself) zero. Multi-byte payload fields are
big-endian.

This module is pure: bytes in, typed values out, no I/O. :func:`encode` and
:func:`decode_frame` convert between :class:`Message` and its exact wire bytes;
the ``req_*``/``set_*``/… functions build the common requests; ``parse_*``
functions decode reply payloads; :class:`Configuration` is the 0x0D payload.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from enum import IntEnum

from ..errors import FusionlabError

__all__ = [
    "BAUD_CODES",
    "BID_MASTER",
    "CONFIGURATION_DEVICE_LENGTH",
    "CONFIGURATION_HEADER_LENGTH",
    "EXTENDED_LENGTH",
    "MAX_PAYLOAD_LENGTH",
    "MAX_SHORT_LENGTH",
    "MID",
    "PERIOD_CLOCK_HZ",
    "PREAMBLE",
    "Configuration",
    "DeviceConfig",
    "ErrorCode",
    "FrameError",
    "Message",
    "XbusError",
    "baud_code",
    "baud_from_code",
    "checksum",
    "decode_frame",
    "describe",
    "encode",
    "error_message",
    "frame_length",
    "go_to_config",
    "go_to_measurement",
    "header_length",
    "init_bus",
    "parse_device_id",
    "parse_error",
    "parse_firmware_rev",
    "parse_init_bus_results",
    "parse_product_code",
    "parse_u8",
    "parse_u16",
    "parse_u32",
    "period_from_rate",
    "rate_from_period",
    "req_baudrate",
    "req_configuration",
    "req_data",
    "req_data_length",
    "req_did",
    "req_fw_rev",
    "req_output_mode",
    "req_output_settings",
    "req_output_skip_factor",
    "req_period",
    "req_product_code",
    "reset",
    "reset_orientation",
    "restore_factory_defaults",
    "set_baudrate",
    "set_error_mode",
    "set_output_mode",
    "set_output_settings",
    "set_output_skip_factor",
    "set_period",
    "wake_up_ack",
]

PREAMBLE = 0xFA
"""First byte of every frame."""
BID_MASTER = 0xFF
"""Bus identifier of a stand-alone MT or of the Xbus Master itself."""
EXTENDED_LENGTH = 0xFF
"""LEN value announcing the extended (16-bit) length form."""
MAX_SHORT_LENGTH = 254
"""Longest payload expressible in the short form; longer payloads use the extended form."""
MAX_PAYLOAD_LENGTH = 8192
"""Sanity limit for payload lengths (Xsens CMT ``CMT_MAXDATALEN``), bytes."""
PERIOD_CLOCK_HZ = 115200
"""The sampling period is counted in ticks of 1/115200 s."""


class MID(IntEnum):
    """Message identifiers of an MTx / Xbus Master session (xbus.md §4, §6.1).

    Requests and sets of one setting share a MID (empty payload = request);
    both names are members (the second is an alias of the first). The reply
    is always MID + 1.
    """

    ReqDID = 0x00
    DeviceID = 0x01
    InitBus = 0x02
    InitBusResults = 0x03
    ReqPeriod = 0x04
    SetPeriod = 0x04
    ReqPeriodAck = 0x05
    SetPeriodAck = 0x05
    SetBID = 0x06
    SetBIDAck = 0x07
    BusPower = 0x08
    BusPowerAck = 0x09
    ReqDataLength = 0x0A
    DataLength = 0x0B
    ReqConfiguration = 0x0C
    Configuration = 0x0D
    RestoreFactoryDef = 0x0E
    RestoreFactoryDefAck = 0x0F
    GoToMeasurement = 0x10
    GoToMeasurementAck = 0x11
    ReqFWRev = 0x12
    FirmwareRev = 0x13
    ReqBaudrate = 0x18
    SetBaudrate = 0x18
    ReqBaudrateAck = 0x19
    SetBaudrateAck = 0x19
    ReqProductCode = 0x1C
    ProductCode = 0x1D
    GoToConfig = 0x30
    GoToConfigAck = 0x31
    MTData = 0x32
    ReqData = 0x34
    ReqDataAck = 0x35
    MTData2 = 0x36
    WakeUp = 0x3E
    WakeUpAck = 0x3F
    Reset = 0x40
    ResetAck = 0x41
    Error = 0x42
    XMPowerOff = 0x44
    ReqHeading = 0x82
    SetHeading = 0x82
    ReqHeadingAck = 0x83
    SetHeadingAck = 0x83
    ReqLocationID = 0x84
    SetLocationID = 0x84
    ReqLocationIDAck = 0x85
    SetLocationIDAck = 0x85
    ReqExtOutputMode = 0x86
    SetExtOutputMode = 0x86
    ReqExtOutputModeAck = 0x87
    SetExtOutputModeAck = 0x87
    ReqBatLevel = 0x88
    BatLevel = 0x89
    ReqEMTS = 0x90
    EMTSData = 0x91
    FilterState = 0x98
    ReqFilterSettings = 0xA0
    SetFilterSettings = 0xA0
    ReqFilterSettingsAck = 0xA1
    SetFilterSettingsAck = 0xA1
    ReqAMD = 0xA2
    SetAMD = 0xA2
    ReqAMDAck = 0xA3
    SetAMDAck = 0xA3
    ResetOrientation = 0xA4
    ResetOrientationAck = 0xA5
    ReqOutputConfiguration = 0xC0
    SetOutputConfiguration = 0xC0
    ReqOutputConfigurationAck = 0xC1
    SetOutputConfigurationAck = 0xC1
    ReqOutputMode = 0xD0
    SetOutputMode = 0xD0
    ReqOutputModeAck = 0xD1
    SetOutputModeAck = 0xD1
    ReqOutputSettings = 0xD2
    SetOutputSettings = 0xD2
    ReqOutputSettingsAck = 0xD3
    SetOutputSettingsAck = 0xD3
    ReqOutputSkipFactor = 0xD4
    SetOutputSkipFactor = 0xD4
    ReqOutputSkipFactorAck = 0xD5
    SetOutputSkipFactorAck = 0xD5
    ReqSyncInSettings = 0xD6
    SetSyncInSettings = 0xD6
    ReqSyncInSettingsAck = 0xD7
    SetSyncInSettingsAck = 0xD7
    ReqSyncOutSettings = 0xD8
    SetSyncOutSettings = 0xD8
    ReqSyncOutSettingsAck = 0xD9
    SetSyncOutSettingsAck = 0xD9
    ReqErrorMode = 0xDA
    SetErrorMode = 0xDA
    ReqErrorModeAck = 0xDB
    SetErrorModeAck = 0xDB
    ReqTransmitDelay = 0xDC
    SetTransmitDelay = 0xDC
    ReqTransmitDelayAck = 0xDD
    SetTransmitDelayAck = 0xDD


class ErrorCode(IntEnum):
    """Error codes carried by an Error (0x42) message (xbus.md §4.5)."""

    NoBusCommunication = 0x01
    BusNotInitialised = 0x02
    InvalidPeriod = 0x03
    InvalidMessage = 0x04
    BusInitFailed = 0x10
    BusInitWrongAnswer = 0x11
    BusInitMtsUndetected = 0x12
    SetBIDNoReply = 0x14
    SetBIDWrongReply = 0x15
    TimerOverflow = 0x18
    UnexpectedMtReply = 0x19
    DataTooLong = 0x1A
    BaudrateOutOfRange = 0x20
    InvalidParameter = 0x21
    OutputTooFast = 0x29


_ERROR_TEXT = {
    0x01: "no bus communication possible",
    0x02: "InitBus and/or SetBID not issued (Xbus Master)",
    0x03: "invalid period",
    0x04: "invalid, unknown or unsupported message, or not allowed in this state",
    0x10: "bus initialisation failed: a slave did not answer SetBID",
    0x11: "bus initialisation failed: wrong answer",
    0x12: "bus initialisation failed: MTs still undetected after 4 scans",
    0x14: "SetBID procedure failed: no reply",
    0x15: "SetBID procedure failed: reply other than SetBIDAck",
    0x18: "timer overflow: period too short to collect all MT data",
    0x19: "an MT replied with something other than its data",
    0x1A: "total MT data including the sample counter exceeds 255 bytes",
    0x1B: "timer overflow / no correct MT response during measurement",
    0x1C: "timer overflow / no correct MT response during measurement",
    0x1D: "timer overflow / no correct MT response during measurement",
    0x1E: "timer overflow / no correct MT response during measurement",
    0x20: "baud rate out of range",
    0x21: "invalid parameter",
    0x23: "transmit buffer full",
    0x29: "device produces more data than the link can carry (baud rate too low)",
}

BAUD_CODES: dict[int, int] = {
    0x80: 921600,
    0x0A: 921600,
    0x00: 460800,
    0x01: 230400,
    0x02: 115200,
    0x03: 76800,
    0x04: 57600,
    0x05: 38400,
    0x06: 28800,
    0x07: 19200,
    0x08: 14400,
    0x09: 9600,
    0x0B: 4800,
}
"""SetBaudrate code → baud rate (xbus.md §4.3). 921600 has two codes; 0x80 is the preferred one."""

_PREFERRED_BAUD_CODE = {baud: code for code, baud in reversed(list(BAUD_CODES.items()))}


class XbusError(FusionlabError, ValueError):
    """Bytes or values that violate the Xbus protocol.

    Attributes
    ----------
    offset:
        Byte offset of the problem (in the frame, payload or stream named by
        ``where``), or ``None``.
    """

    def __init__(
        self,
        message: str,
        *,
        offset: int | None = None,
        where: str | None = None,
        hint: str | None = None,
    ):
        super().__init__(message, where=where, hint=hint)
        self.offset = offset


class FrameError(XbusError):
    """A byte string that is not exactly one valid Xbus frame."""


@dataclass(frozen=True)
class Message:
    """One Xbus message.

    Parameters
    ----------
    bid:
        Bus identifier, 0…255 (0xFF = stand-alone MT or the Xbus Master).
    mid:
        Message identifier, 0…255 (see :class:`MID`).
    data:
        Payload, 0…65535 bytes (big-endian fields).
    """

    bid: int
    mid: int
    data: bytes = b""

    def __post_init__(self) -> None:
        for name in ("bid", "mid"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 255:
                raise XbusError(f"Message.{name} must be an integer in [0, 255], got {value!r}")
        if not isinstance(self.data, bytes):
            if isinstance(self.data, (bytearray, memoryview)):
                object.__setattr__(self, "data", bytes(self.data))
            else:
                raise XbusError(f"Message.data must be bytes, got {type(self.data).__name__}")
        if len(self.data) > 0xFFFF:
            raise XbusError(
                f"Message.data is {len(self.data)} bytes; the protocol allows at most 65535"
            )

    def __repr__(self) -> str:
        try:
            name = MID(self.mid).name
        except ValueError:
            name = f"0x{self.mid:02X}"
        return f"Message(bid=0x{self.bid:02X}, mid={name}, data={self.data.hex(' ') or '-'})"


def checksum(body: bytes) -> int:
    """Checksum byte for ``body`` = every frame byte after the preamble and before CS.

    Returns ``(0x100 - sum(body)) & 0xFF`` so that ``sum(body) + CS ≡ 0 (mod 256)``.
    """
    return (-sum(body)) & 0xFF


def header_length(length_byte: int) -> int:
    """Bytes before the payload: 4 in the short form, 6 when ``length_byte`` is 0xFF."""
    return 6 if length_byte == EXTENDED_LENGTH else 4


def frame_length(payload_length: int) -> int:
    """Total frame size in bytes for a payload of ``payload_length`` bytes."""
    return payload_length + (5 if payload_length <= MAX_SHORT_LENGTH else 7)


def encode(message: Message) -> bytes:
    """The exact wire bytes of ``message``; the extended form exactly when the payload has ≥ 255 bytes."""
    n = len(message.data)
    if n <= MAX_SHORT_LENGTH:
        body = bytes((message.bid, message.mid, n)) + message.data
    else:
        body = bytes((message.bid, message.mid, EXTENDED_LENGTH, n >> 8, n & 0xFF)) + message.data
    return bytes((PREAMBLE,)) + body + bytes((checksum(body),))


def decode_frame(frame: bytes, *, where: str | None = None) -> Message:
    """Decode exactly one complete frame.

    Parameters
    ----------
    frame:
        The frame bytes, preamble to checksum.
    where:
        Optional context for error messages (a file name, a stream position).

    Raises
    ------
    FrameError
        Too short, no preamble, a length field that disagrees with the number of
        bytes given (``offset`` = where the disagreement starts), or a bad
        checksum (``offset`` = the checksum byte). An extended-form header with
        a length below 255 is accepted (it is unambiguous).
    """
    frame = bytes(frame)
    if len(frame) < 5:
        raise FrameError(
            f"frame too short: {len(frame)} bytes, a frame has at least 5",
            offset=len(frame),
            where=where,
        )
    if frame[0] != PREAMBLE:
        raise FrameError(
            f"frame starts with 0x{frame[0]:02X}, expected the preamble 0xFA", offset=0, where=where
        )
    hlen = header_length(frame[3])
    if hlen == 6:
        if len(frame) < 7:
            raise FrameError(
                f"extended-length frame too short: {len(frame)} bytes, needs at least 7",
                offset=len(frame),
                where=where,
            )
        n = (frame[4] << 8) | frame[5]
    else:
        n = frame[3]
    expected = hlen + n + 1
    if len(frame) != expected:
        kind = "truncated" if len(frame) < expected else "has trailing bytes"
        raise FrameError(
            f"frame {kind}: length field says {n} payload bytes, so {expected} frame bytes, got {len(frame)}",
            offset=min(len(frame), expected),
            where=where,
        )
    total = sum(frame[1:]) & 0xFF
    if total != 0:
        want = checksum(frame[1:-1])
        raise FrameError(
            f"bad checksum: byte 0x{frame[-1]:02X}, expected 0x{want:02X}",
            offset=len(frame) - 1,
            where=where,
            hint="the frame was corrupted in transit",
        )
    return Message(frame[1], frame[2], frame[hlen:-1])


def describe(message: Message) -> str:
    """A one-line human-readable summary (for logs and error messages)."""
    try:
        name = MID(message.mid).name
    except ValueError:
        name = f"MID 0x{message.mid:02X}"
    text = f"{name} (BID 0x{message.bid:02X}, {len(message.data)} bytes)"
    if message.mid == MID.Error and message.data:
        code, bid = parse_error(message.data)
        text += f": error 0x{code:02X} {_ERROR_TEXT.get(code, 'unknown error code')}"
        if bid is not None:
            text += f" from BID 0x{bid:02X}"
    return text


# --------------------------------------------------------------------------- payload fields


def _u16(name: str, value: int) -> bytes:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFFFF:
        raise XbusError(f"{name} must be an integer in [0, 65535], got {value!r}")
    return struct.pack(">H", value)


def _u32(name: str, value: int) -> bytes:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFFFFFFFF:
        raise XbusError(f"{name} must be an integer in [0, 4294967295], got {value!r}")
    return struct.pack(">I", value)


def _u8(name: str, value: int) -> bytes:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFF:
        raise XbusError(f"{name} must be an integer in [0, 255], got {value!r}")
    return bytes((value,))


def _need(data: bytes, size: int, what: str) -> bytes:
    data = bytes(data)
    if len(data) != size:
        raise XbusError(
            f"{what} payload must be {size} bytes, got {len(data)}", offset=min(len(data), size)
        )
    return data


def parse_u8(data: bytes) -> int:
    """A 1-byte payload (e.g. a baud-rate code)."""
    return _need(data, 1, "uint8")[0]


def parse_u16(data: bytes) -> int:
    """A 2-byte big-endian payload (period, output mode, skip factor, data length, …)."""
    return struct.unpack(">H", _need(data, 2, "uint16"))[0]


def parse_u32(data: bytes) -> int:
    """A 4-byte big-endian payload (output settings, device ID)."""
    return struct.unpack(">I", _need(data, 4, "uint32"))[0]


def parse_device_id(data: bytes) -> int:
    """DeviceID (0x01) payload → DID (uint32)."""
    return parse_u32(data)


def parse_product_code(data: bytes) -> str:
    """ProductCode (0x1D) payload → text without the space/NUL padding."""
    return bytes(data).decode("ascii", errors="replace").rstrip(" \x00")


def parse_firmware_rev(data: bytes) -> tuple[int, int, int]:
    """FirmwareRev (0x13) payload → (major, minor, revision); 3-byte legacy or 11-byte newer form."""
    data = bytes(data)
    if len(data) not in (3, 11):
        raise XbusError(f"FirmwareRev payload must be 3 or 11 bytes, got {len(data)}")
    return data[0], data[1], data[2]


def parse_error(data: bytes) -> tuple[int, int | None]:
    """Error (0x42) payload → (code, BID of the failing MT or ``None``).

    A stand-alone MT sends 1 byte; through an Xbus Master a second byte names the BID.
    """
    data = bytes(data)
    if len(data) not in (1, 2):
        raise XbusError(f"Error payload must be 1 or 2 bytes, got {len(data)}")
    return data[0], (data[1] if len(data) == 2 else None)


def parse_init_bus_results(data: bytes) -> tuple[int, ...]:
    """InitBusResults (0x03) payload → DIDs of the MTs found, in bus order (BID 1, 2, …)."""
    data = bytes(data)
    if len(data) % 4:
        raise XbusError(f"InitBusResults payload must be a multiple of 4 bytes, got {len(data)}")
    return struct.unpack(f">{len(data) // 4}I", data)


def baud_code(baud: int) -> int:
    """SetBaudrate code for a baud rate (0x80 for 921600)."""
    try:
        return _PREFERRED_BAUD_CODE[baud]
    except KeyError:
        rates = ", ".join(str(b) for b in sorted(set(BAUD_CODES.values())))
        raise XbusError(f"baud rate {baud!r} has no Xbus code; supported: {rates}") from None


def baud_from_code(code: int) -> int:
    """Baud rate for a SetBaudrate code."""
    try:
        return BAUD_CODES[code]
    except KeyError:
        raise XbusError(f"unknown baud-rate code 0x{code:02X}") from None


def rate_from_period(period: int, skip_factor: int = 0) -> float:
    """Output rate in Hz: ``115200 / (period · (skip_factor + 1))``."""
    if period <= 0:
        raise XbusError(f"period must be positive, got {period!r}")
    return PERIOD_CLOCK_HZ / (period * (skip_factor + 1))


def period_from_rate(rate: float) -> int:
    """Period (ticks of 1/115200 s) for a sample rate in Hz, 1 … 512 Hz (rounded to the nearest tick).

    Exact for every rate Xsens lists (e.g. 100 Hz → 1152, 512 Hz → 225).
    """
    if not 115200 / 65535 <= rate <= 512:
        raise XbusError(f"sample rate must be in [1.76, 512] Hz, got {rate!r}")
    return round(PERIOD_CLOCK_HZ / rate)


# --------------------------------------------------------------------------- requests


def _msg(mid: int, data: bytes = b"", bid: int = BID_MASTER) -> Message:
    return Message(bid, int(mid), data)


def go_to_config(bid: int = BID_MASTER) -> Message:
    """GoToConfig (0x30), accepted in both states."""
    return _msg(MID.GoToConfig, bid=bid)


def go_to_measurement(bid: int = BID_MASTER) -> Message:
    """GoToMeasurement (0x10), accepted in Config state only."""
    return _msg(MID.GoToMeasurement, bid=bid)


def wake_up_ack(bid: int = BID_MASTER) -> Message:
    """WakeUpAck (0x3F): sent within 500 ms of WakeUp it keeps the device in Config state."""
    return _msg(MID.WakeUpAck, bid=bid)


def reset(bid: int = BID_MASTER) -> Message:
    """Reset (0x40); the device restarts and sends WakeUp."""
    return _msg(MID.Reset, bid=bid)


def req_did(bid: int = BID_MASTER) -> Message:
    """ReqDID (0x00), answered by DeviceID (0x01, uint32)."""
    return _msg(MID.ReqDID, bid=bid)


def req_product_code(bid: int = BID_MASTER) -> Message:
    """ReqProductCode (0x1C)."""
    return _msg(MID.ReqProductCode, bid=bid)


def req_fw_rev(bid: int = BID_MASTER) -> Message:
    """ReqFWRev (0x12)."""
    return _msg(MID.ReqFWRev, bid=bid)


def req_configuration(bid: int = BID_MASTER) -> Message:
    """ReqConfiguration (0x0C), answered by Configuration (0x0D, 98 + 20·N bytes)."""
    return _msg(MID.ReqConfiguration, bid=bid)


def req_period(bid: int = BID_MASTER) -> Message:
    """ReqPeriod (0x04, empty)."""
    return _msg(MID.ReqPeriod, bid=bid)


def set_period(period: int, bid: int = BID_MASTER) -> Message:
    """SetPeriod (0x04) with a uint16 period in ticks of 1/115200 s (1152 = 100 Hz)."""
    return _msg(MID.SetPeriod, _u16("period", period), bid)


def req_output_skip_factor(bid: int = BID_MASTER) -> Message:
    """ReqOutputSkipFactor (0xD4, empty)."""
    return _msg(MID.ReqOutputSkipFactor, bid=bid)


def set_output_skip_factor(skip_factor: int, bid: int = BID_MASTER) -> Message:
    """SetOutputSkipFactor (0xD4), uint16; 0xFFFF = poll with ReqData only."""
    return _msg(MID.SetOutputSkipFactor, _u16("skip_factor", skip_factor), bid)


def req_output_mode(bid: int = BID_MASTER) -> Message:
    """ReqOutputMode (0xD0, empty)."""
    return _msg(MID.ReqOutputMode, bid=bid)


def set_output_mode(mode: int, bid: int = BID_MASTER) -> Message:
    """SetOutputMode (0xD0) with the uint16 mode bits (see :mod:`fusionlab.xbus.mtdata`)."""
    return _msg(MID.SetOutputMode, _u16("mode", mode), bid)


def req_output_settings(bid: int = BID_MASTER) -> Message:
    """ReqOutputSettings (0xD2, empty)."""
    return _msg(MID.ReqOutputSettings, bid=bid)


def set_output_settings(settings: int, bid: int = BID_MASTER) -> Message:
    """SetOutputSettings (0xD2) with the uint32 settings bits."""
    return _msg(MID.SetOutputSettings, _u32("settings", settings), bid)


def req_baudrate(bid: int = BID_MASTER) -> Message:
    """ReqBaudrate (0x18, empty)."""
    return _msg(MID.ReqBaudrate, bid=bid)


def set_baudrate(code: int, bid: int = BID_MASTER) -> Message:
    """SetBaudrate (0x18) with a baud-rate code (:data:`BAUD_CODES`, :func:`baud_code`); applies after Reset."""
    if code not in BAUD_CODES:
        raise XbusError(
            f"unknown baud-rate code {code!r}", hint="use fusionlab.xbus.baud_code(baud)"
        )
    return _msg(MID.SetBaudrate, _u8("code", code), bid)


def req_data_length(bid: int = BID_MASTER) -> Message:
    """ReqDataLength (0x0A), answered by DataLength (0x0B, uint16)."""
    return _msg(MID.ReqDataLength, bid=bid)


def req_data(bid: int = BID_MASTER) -> Message:
    """ReqData (0x34): poll one MTData message (skip factor 0xFFFF)."""
    return _msg(MID.ReqData, bid=bid)


def restore_factory_defaults(bid: int = BID_MASTER) -> Message:
    """RestoreFactoryDef (0x0E)."""
    return _msg(MID.RestoreFactoryDef, bid=bid)


def reset_orientation(code: int, bid: int = BID_MASTER) -> Message:
    """ResetOrientation (0xA4), uint16 code: 0 store, 1 heading, 2 global, 3 object, 4 alignment reset."""
    return _msg(MID.ResetOrientation, _u16("code", code), bid)


def set_error_mode(mode: int, bid: int = BID_MASTER) -> Message:
    """SetErrorMode (0xDA), uint16 0…3 (xbus.md §4.6)."""
    if mode not in (0, 1, 2, 3):
        raise XbusError(f"error mode must be 0, 1, 2 or 3, got {mode!r}")
    return _msg(MID.SetErrorMode, _u16("mode", mode), bid)


def init_bus() -> Message:
    """InitBus (0x02) to the Xbus Master, answered by InitBusResults (4 bytes per MT)."""
    return _msg(MID.InitBus)


def error_message(code: int, bid: int = BID_MASTER, *, failing_bid: int | None = None) -> Message:
    """An Error (0x42) message as a device sends it (for emulators): ``[code]`` or ``[code, failing_bid]``."""
    data = _u8("code", code) + (b"" if failing_bid is None else _u8("failing_bid", failing_bid))
    return _msg(MID.Error, data, bid)


# --------------------------------------------------------------------------- Configuration (0x0D)

CONFIGURATION_HEADER_LENGTH = 98
"""Bytes of the Configuration payload before the per-device blocks."""
CONFIGURATION_DEVICE_LENGTH = 20
"""Bytes per device block in the Configuration payload."""


@dataclass(frozen=True)
class DeviceConfig:
    """One 20-byte device block of the Configuration message (bus position = index + 1).

    Parameters
    ----------
    did:
        Device ID (uint32).
    data_length:
        Bytes this device contributes to the MTData payload (uint16).
    output_mode, output_settings:
        The device's SetOutputMode (uint16) and SetOutputSettings (uint32) values.
    reserved:
        The 8 reserved bytes, kept for byte-exact round trips.
    """

    did: int
    data_length: int
    output_mode: int
    output_settings: int
    reserved: bytes = bytes(8)

    def to_bytes(self) -> bytes:
        """The 20-byte block."""
        if len(self.reserved) != 8:
            raise XbusError(f"DeviceConfig.reserved must be 8 bytes, got {len(self.reserved)}")
        return (
            _u32("did", self.did)
            + _u16("data_length", self.data_length)
            + _u16("output_mode", self.output_mode)
            + _u32("output_settings", self.output_settings)
            + bytes(self.reserved)
        )


@dataclass(frozen=True)
class Configuration:
    """The Configuration (0x0D) payload (xbus.md §4.4): 98 + 20·N bytes.

    Parameters
    ----------
    master_did:
        DID of the MT itself, or of the Xbus Master when one is used.
    period:
        Sampling period, ticks of 1/115200 s.
    skip_factor:
        Output skip factor.
    syncin_mode, syncin_skip_factor, syncin_offset:
        SyncIn settings (uint16, uint16, uint32).
    date, time:
        8 bytes each, format unconfirmed; kept verbatim.
    reserved_host, reserved_client:
        32 bytes each, kept verbatim.
    devices:
        One :class:`DeviceConfig` per MT in bus order.
    """

    master_did: int
    period: int
    skip_factor: int = 0
    syncin_mode: int = 0
    syncin_skip_factor: int = 0
    syncin_offset: int = 0
    date: bytes = bytes(8)
    time: bytes = bytes(8)
    reserved_host: bytes = bytes(32)
    reserved_client: bytes = bytes(32)
    devices: tuple[DeviceConfig, ...] = field(default_factory=tuple)

    @property
    def is_xbus_master(self) -> bool:
        """True when the master DID is not the first device's DID (an Xbus Master with its MTs)."""
        return bool(self.devices) and self.master_did != self.devices[0].did

    @property
    def rate(self) -> float:
        """Output rate in Hz from period and skip factor."""
        return rate_from_period(self.period, self.skip_factor)

    def to_payload(self) -> bytes:
        """The exact Configuration payload bytes."""
        for name, size in (
            ("date", 8),
            ("time", 8),
            ("reserved_host", 32),
            ("reserved_client", 32),
        ):
            if len(getattr(self, name)) != size:
                raise XbusError(
                    f"Configuration.{name} must be {size} bytes, got {len(getattr(self, name))}"
                )
        head = (
            _u32("master_did", self.master_did)
            + _u16("period", self.period)
            + _u16("skip_factor", self.skip_factor)
            + _u16("syncin_mode", self.syncin_mode)
            + _u16("syncin_skip_factor", self.syncin_skip_factor)
            + _u32("syncin_offset", self.syncin_offset)
            + bytes(self.date)
            + bytes(self.time)
            + bytes(self.reserved_host)
            + bytes(self.reserved_client)
            + _u16("number of devices", len(self.devices))
        )
        return head + b"".join(d.to_bytes() for d in self.devices)

    def to_message(self, bid: int = BID_MASTER) -> Message:
        """The Configuration (0x0D) message carrying this payload."""
        return Message(bid, MID.Configuration, self.to_payload())

    @classmethod
    def from_payload(cls, data: bytes) -> Configuration:
        """Parse a Configuration payload; the length must be exactly 98 + 20·N for the N it declares."""
        data = bytes(data)
        if len(data) < CONFIGURATION_HEADER_LENGTH:
            raise XbusError(
                f"Configuration payload too short: {len(data)} bytes, needs at least {CONFIGURATION_HEADER_LENGTH}",
                offset=len(data),
            )
        master, period, skip, sync_mode, sync_skip, sync_off = struct.unpack_from(
            ">IHHHHI", data, 0
        )
        (n,) = struct.unpack_from(">H", data, 96)
        want = CONFIGURATION_HEADER_LENGTH + CONFIGURATION_DEVICE_LENGTH * n
        if len(data) != want:
            raise XbusError(
                f"Configuration payload declares {n} devices, so {want} bytes, but has {len(data)}",
                offset=min(len(data), want),
            )
        devices = []
        for i in range(n):
            o = CONFIGURATION_HEADER_LENGTH + CONFIGURATION_DEVICE_LENGTH * i
            did, length, mode, settings = struct.unpack_from(">IHHI", data, o)
            devices.append(DeviceConfig(did, length, mode, settings, data[o + 12 : o + 20]))
        return cls(
            master_did=master,
            period=period,
            skip_factor=skip,
            syncin_mode=sync_mode,
            syncin_skip_factor=sync_skip,
            syncin_offset=sync_off,
            date=data[16:24],
            time=data[24:32],
            reserved_host=data[32:64],
            reserved_client=data[64:96],
            devices=tuple(devices),
        )
