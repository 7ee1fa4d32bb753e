"""Xbus framing: exact bytes of xbus.md §2.3, checksum rule, extended length, payload helpers."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusionlab.xbus import (
    BID_MASTER,
    MID,
    Configuration,
    DeviceConfig,
    FrameError,
    Message,
    XbusError,
    baud_code,
    baud_from_code,
    checksum,
    decode_frame,
    describe,
    encode,
    error_message,
    go_to_config,
    go_to_measurement,
    init_bus,
    parse_device_id,
    parse_error,
    parse_firmware_rev,
    parse_init_bus_results,
    parse_product_code,
    parse_u16,
    parse_u32,
    period_from_rate,
    rate_from_period,
    req_baudrate,
    req_configuration,
    req_did,
    req_fw_rev,
    req_output_mode,
    req_period,
    req_product_code,
    reset,
    reset_orientation,
    restore_factory_defaults,
    set_baudrate,
    set_output_mode,
    set_output_settings,
    set_period,
    wake_up_ack,
)


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# Every frame of xbus.md §2.3 with the builder (or plain Message) that must produce it.
FRAMES = [
    ("FA FF 30 00 D1", go_to_config()),
    ("FA FF 31 00 D0", Message(0xFF, MID.GoToConfigAck)),
    ("FA FF 10 00 F1", go_to_measurement()),
    ("FA FF 11 00 F0", Message(0xFF, MID.GoToMeasurementAck)),
    ("FA FF 00 00 01", req_did()),
    ("FA FF 01 04 00 30 0A 1B A7", Message(0xFF, MID.DeviceID, h("00300A1B"))),
    ("FA FF 3E 00 C3", Message(0xFF, MID.WakeUp)),
    ("FA FF 3F 00 C2", wake_up_ack()),
    ("FA FF 40 00 C1", reset()),
    ("FA FF 41 00 C0", Message(0xFF, MID.ResetAck)),
    ("FA FF 0C 00 F5", req_configuration()),
    ("FA FF 1C 00 E5", req_product_code()),
    ("FA FF 12 00 EF", req_fw_rev()),
    ("FA FF 04 00 FD", req_period()),
    ("FA FF 04 02 04 80 77", set_period(1152)),
    ("FA FF 05 00 FC", Message(0xFF, MID.SetPeriodAck)),
    ("FA FF D0 00 31", req_output_mode()),
    ("FA FF D0 02 00 06 29", set_output_mode(0x0006)),
    ("FA FF D1 00 30", Message(0xFF, MID.SetOutputModeAck)),
    ("FA FF D2 04 00 00 00 01 2A", set_output_settings(0x00000001)),
    ("FA FF 18 00 E9", req_baudrate()),
    ("FA FF 18 01 02 E6", set_baudrate(0x02)),
    ("FA FF 18 01 80 68", set_baudrate(baud_code(921600))),
    ("FA FF 0E 00 F3", restore_factory_defaults()),
    ("FA FF A4 02 00 01 5A", reset_orientation(1)),
    ("FA FF 42 01 04 BA", error_message(0x04)),
    ("FA 01 D0 02 00 06 27", set_output_mode(0x0006, bid=1)),
    ("FA 02 D2 04 00 00 00 00 28", set_output_settings(0, bid=2)),
    ("FA FF 02 00 FF", init_bus()),
]


@pytest.mark.parametrize("text, message", FRAMES, ids=[f[0] for f in FRAMES])
def test_documented_frames_encode_and_decode_exactly(text, message):
    frame = h(text)
    assert encode(message) == frame
    assert decode_frame(frame) == message
    assert sum(frame[1:]) & 0xFF == 0


def test_checksum_rule_on_hand_checked_frame():
    # FF + 30 + 00 = 0x12F; 0x100 - 0x2F = 0xD1 (xbus.md §2.2/§2.3).
    assert checksum(h("FF 30 00")) == 0xD1
    # SetPeriod 1152: FF+04+02+04+80 = 0x189 -> 0x100 - 0x89 = 0x77
    assert checksum(h("FF 04 02 04 80")) == 0x77
    assert checksum(b"") == 0


def test_extended_length_header_of_300_byte_mtdata():
    data = bytes(range(256)) + bytes(44)
    frame = encode(Message(0xFF, MID.MTData, data))
    assert frame[:6] == h("FA FF 32 FF 01 2C")
    assert len(frame) == 6 + 300 + 1
    # checksum sums the marker and both length *bytes*
    assert frame[-1] == (-(0xFF + 0x32 + 0xFF + 0x01 + 0x2C + sum(data))) & 0xFF
    assert decode_frame(frame) == Message(0xFF, MID.MTData, data)


@pytest.mark.parametrize(
    "n, extended", [(254, False), (255, True), (256, True), (1056, True), (8192, True)]
)
def test_extended_form_exactly_from_255_bytes(n, extended):
    data = bytes((i * 7) & 0xFF for i in range(n))
    frame = encode(Message(0x01, 0x91, data))
    assert (frame[3] == 0xFF) is extended
    assert len(frame) == n + (7 if extended else 5)
    assert decode_frame(frame).data == data


def test_decode_accepts_extended_header_with_short_length():
    body = h("FF 32 FF 00 02 AA BB")
    frame = b"\xfa" + body + bytes((checksum(body),))
    assert decode_frame(frame) == Message(0xFF, 0x32, h("AA BB"))


@pytest.mark.parametrize(
    "frame, pattern, offset",
    [
        (h("FA FF 30"), "too short", 3),
        (h("FB FF 30 00 D1"), "preamble", 0),
        (h("FA FF 30 00 D2"), r"bad checksum: byte 0xD2, expected 0xD1", 4),
        (
            h("FA FF 04 02 04 77"),
            "truncated: length field says 2 payload bytes, so 7 frame bytes, got 6",
            6,
        ),
        (h("FA FF 30 00 D1 00"), "trailing bytes", 5),
        (h("FA FF 32 FF 01"), "extended-length frame too short", 5),
    ],
)
def test_decode_errors_are_precise(frame, pattern, offset):
    with pytest.raises(FrameError, match=pattern) as info:
        decode_frame(frame, where="test")
    assert info.value.offset == offset
    assert str(info.value).startswith("test: ")


def test_message_validation():
    with pytest.raises(XbusError, match="bid"):
        Message(256, 0)
    with pytest.raises(XbusError, match="mid"):
        Message(0, -1)
    with pytest.raises(XbusError, match="65535"):
        Message(0, 0, bytes(65536))
    assert Message(1, 2, bytearray(b"ab")).data == b"ab"


def test_builders_reject_out_of_range_values():
    with pytest.raises(XbusError, match="period"):
        set_period(70000)
    with pytest.raises(XbusError, match="baud-rate code"):
        set_baudrate(0x42)
    with pytest.raises(XbusError, match="baud rate 12345"):
        baud_code(12345)
    with pytest.raises(XbusError, match="settings"):
        set_output_settings(-1)


def test_payload_parsers():
    assert parse_device_id(h("00 30 0A 1B")) == 0x00300A1B
    assert parse_u16(h("04 80")) == 1152
    assert parse_u32(h("00 00 00 01")) == 1
    assert parse_product_code(b"MTi-30-2A8G4" + b" " * 8) == "MTi-30-2A8G4"
    assert parse_firmware_rev(h("02 05 01")) == (2, 5, 1)
    assert parse_error(h("04")) == (4, None)
    assert parse_error(h("04 02")) == (4, 2)
    assert parse_init_bus_results(h("00300A1B 00300A1C")) == (0x00300A1B, 0x00300A1C)
    with pytest.raises(XbusError, match="uint16 payload must be 2 bytes, got 3"):
        parse_u16(b"abc")
    assert baud_from_code(0x80) == 921600 and baud_from_code(0x0A) == 921600
    assert "error 0x04" in describe(error_message(4))


@pytest.mark.parametrize(
    "hz, period",
    [
        (10, 11520),
        (25, 4608),
        (50, 2304),
        (100, 1152),
        (128, 900),
        (200, 576),
        (256, 450),
        (450, 256),
        (512, 225),
    ],
)
def test_period_table(hz, period):
    assert period_from_rate(hz) == period
    assert rate_from_period(period) == pytest.approx(hz)


def test_configuration_payload_round_trip_and_layout():
    conf = Configuration(
        master_did=0x00100123,
        period=1152,
        skip_factor=0,
        syncin_mode=0x0010,
        devices=(
            DeviceConfig(0x00300A1B, 52, 0x0006, 0x00000000),
            DeviceConfig(0x00300A1C, 16, 0x0004, 0x00000000, reserved=b"reserved"),
        ),
    )
    payload = conf.to_payload()
    assert len(payload) == 98 + 2 * 20
    assert (
        payload[0:4] == h("00100123") and payload[4:6] == h("0480") and payload[8:10] == h("0010")
    )
    assert payload[96:98] == h("0002")
    assert payload[98:110] == h("00300A1B 0034 0006 00000000")
    assert payload[130:138] == b"reserved"
    back = Configuration.from_payload(payload)
    assert back == conf and back.is_xbus_master and back.rate == pytest.approx(100.0)
    msg = conf.to_message()
    assert decode_frame(encode(msg)) == msg
    with pytest.raises(XbusError, match="declares 2 devices, so 138 bytes, but has 137"):
        Configuration.from_payload(payload[:-1])


@settings(max_examples=150, deadline=None, derandomize=True)
@given(bid=st.integers(0, 255), mid=st.integers(0, 255), data=st.binary(max_size=600))
def test_encode_decode_round_trip(bid, mid, data):
    m = Message(bid, mid, data)
    frame = encode(m)
    assert decode_frame(frame) == m
    assert frame[0] == 0xFA and sum(frame[1:]) & 0xFF == 0
    assert BID_MASTER == 0xFF
