"""Legacy MTData: the worked examples of xbus.md §5.4/§6.2, the size table, round trips, counters."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from fusionlab.errors import ParameterError
from fusionlab.xbus import (
    MID,
    CounterTracker,
    Message,
    MtDataError,
    MtDataPacket,
    OutputConfig,
    SensorSample,
    decode_frame,
    decode_mtdata,
    encode,
    encode_mtdata,
    mtdata_length,
    unwrap_counter,
)

CALIB_FRAME = bytes.fromhex(
    "FA FF 32 26"
    "00 00 00 00 00 00 00 00 41 1C F5 C3"
    "00 00 00 00 00 00 00 00 00 00 00 00"
    "3F 00 00 00 00 00 00 00 BF 4C CC CD"
    "12 34 6B"
)
BUS_FRAME = bytes.fromhex(
    "FA FF 32 22 01 02 3F 80 00 00 00 00 00 00 00 00 00 00 00 00 00 00 "
    "3F 35 04 F4 00 00 00 00 00 00 00 00 3F 35 04 F4 13"
)


def f32(x):
    return struct.unpack(">f", struct.pack(">f", x))[0]


def test_worked_example_calibrated_with_counter():
    msg = decode_frame(CALIB_FRAME)
    config = OutputConfig(0x0002, 0x00000001)
    packet = decode_mtdata(msg.data, config)
    (s,) = packet.samples
    assert s.acc == (0.0, 0.0, f32(9.81)) and s.gyr == (0.0, 0.0, 0.0)
    assert s.mag == (0.5, 0.0, f32(-0.8))
    assert s.counter == 0x1234 and packet.counter == 0x1234 and packet.bus_counter is None
    assert s.quaternion is None and s.temperature is None
    assert encode(Message(0xFF, MID.MTData, encode_mtdata(packet, config))) == CALIB_FRAME


def test_worked_example_calibrated_quaternion_with_counter():
    config = OutputConfig(0x0006, 0x00000001)
    sample = SensorSample(
        acc=(0, 0, 9.81), gyr=(0, 0, 0), mag=(0.5, 0, -0.8), quaternion=(1, 0, 0, 0), counter=0x1234
    )
    frame = encode(Message(0xFF, MID.MTData, encode_mtdata(sample, config)))
    assert frame[3] == 0x36 and frame[-1] == 0x9C
    assert frame[4:40] == CALIB_FRAME[4:40]
    assert frame[40:56] == bytes.fromhex("3F800000 00000000 00000000 00000000")
    assert frame[56:58] == b"\x12\x34"
    back = decode_mtdata(decode_frame(frame).data, config).samples[0]
    assert back.quaternion == (1.0, 0.0, 0.0, 0.0) and back.counter == 0x1234


def test_worked_example_bus_data_two_sensors():
    msg = decode_frame(BUS_FRAME)
    configs = [OutputConfig(0x0004, 0), OutputConfig(0x0004, 0)]
    packet = decode_mtdata(msg.data, configs, bus=True)
    assert packet.bus_counter == 0x0102 and packet.counter == 0x0102
    assert packet.samples[0].quaternion == (1.0, 0.0, 0.0, 0.0)
    c = f32(0.70710683)
    assert packet.samples[1].quaternion == (c, 0.0, 0.0, c)
    assert all(s.counter is None for s in packet.samples)
    assert encode(Message(0xFF, MID.MTData, encode_mtdata(packet, configs, bus=True))) == BUS_FRAME


@pytest.mark.parametrize(
    "mode, settings, size",
    [
        (0x0004, 0x00000001, 18),
        (0x0002, 0x00000001, 38),
        (0x0006, 0x00000001, 54),
        (0x0006, 0x00000005, 50),
        (0x0006, 0x00000009, 74),
        (0x0007, 0x00000001, 58),
        (0x4000, 0x00000001, 22),
        (0x0002, 0x00000041, 26),
        # without counter, fixed point (same sizes), single triples, aux inputs
        (0x0004, 0x00000000, 16),
        (0x0004, 0x00000004, 12),
        (0x0004, 0x00000008, 36),
        (0x0002, 0x00000000, 36),
        (0x0006, 0x00000000, 52),
        (0x0006, 0x00000101, 54),
        (0x0002, 0x00000030, 12),
        (0x0002, 0x00000070, 0),
        (0x0008, 0x00000000, 4),
        (0x0008, 0x00000401, 4),
        (0x0008, 0x00000C00, 0),
        (0x0001, 0x00000000, 4),
        (0x4000, 0x00000000, 20),
    ],
)
def test_payload_sizes_match_table(mode, settings, size):
    config = OutputConfig(mode, settings)
    assert config.payload_size == size
    assert mtdata_length(config) == size
    assert mtdata_length([config, config], bus=True) == 2 + 2 * size


def _sample_for(config: OutputConfig, rng: np.random.Generator, counter: int) -> SensorSample:
    values = {}
    for name, n in config.fields:
        if name in ("raw", "aux"):
            values[name] = tuple(int(v) for v in rng.integers(0, 65536, n))
        elif name == "counter":
            values[name] = counter
        elif name == "temperature":
            values[name] = float(rng.uniform(-20, 60))
        elif name == "matrix":
            values[name] = tuple(tuple(float(v) for v in row) for row in rng.uniform(-1, 1, (3, 3)))
        else:
            scale = {"acc": 20.0, "gyr": 10.0, "mag": 1.5, "quaternion": 1.0, "euler": 180.0}[name]
            values[name] = tuple(float(v) for v in rng.uniform(-scale, scale, n))
    return SensorSample(**values)


COMBOS = [
    (mode, orient | counter | fmt | dis)
    for mode in (0x0002, 0x0004, 0x0006, 0x0007, 0x000F)
    for orient in (0x0, 0x4, 0x8)
    for counter in (0x0, 0x1)
    for fmt in (0x000, 0x100)
    for dis in (0x00, 0x40)
] + [(0x4000, 0), (0x4000, 1)]


@pytest.mark.parametrize("mode, settings", COMBOS, ids=[f"{m:04X}-{s:08X}" for m, s in COMBOS])
def test_round_trip_to_format_precision(mode, settings):
    config = OutputConfig(mode, settings)
    rng = np.random.default_rng(mode * 7919 + settings)
    sample = _sample_for(config, rng, counter=65535)
    payload = encode_mtdata(sample, config)
    assert len(payload) == config.payload_size
    back = decode_mtdata(payload, config).samples[0]
    tol = 2.0**-21 if config.fixed_point else None
    for name, _ in config.fields:
        a, b = getattr(sample, name), getattr(back, name)
        if name in ("raw", "aux", "counter"):
            assert a == b
            continue
        a, b = np.asarray(a, float), np.asarray(b, float)
        if tol is None:
            np.testing.assert_array_equal(b, a.astype(np.float32))
        else:
            assert np.max(np.abs(a - b)) <= tol
            np.testing.assert_array_equal(b * 2**20, np.round(b * 2**20))
    for name in (
        "acc",
        "gyr",
        "mag",
        "temperature",
        "quaternion",
        "euler",
        "matrix",
        "aux",
        "raw",
        "counter",
    ):
        if name not in dict(config.fields):
            assert getattr(back, name) is None
    # decoding is exact: re-encoding gives the same bytes
    assert encode_mtdata(back, config) == payload


def test_fixed_point_bytes_and_matrix_column_order():
    config = OutputConfig(0x0002, 0x00000160)  # acc only, fixed 12.20
    payload = encode_mtdata(SensorSample(acc=(0.0, -1.0, 9.81)), config)
    assert payload == bytes.fromhex("00000000 FFF00000 009CF5C3")
    config = OutputConfig(0x0004, 0x00000008)
    m = ((1.0, 2.0, 3.0), (4.0, 5.0, 6.0), (7.0, 8.0, 9.0))  # rows of R_GS
    payload = encode_mtdata(SensorSample(matrix=m), config)
    assert struct.unpack(">9f", payload) == (1.0, 4.0, 7.0, 2.0, 5.0, 8.0, 3.0, 6.0, 9.0)
    assert decode_mtdata(payload, config).samples[0].matrix == m


def test_length_mismatch_error_names_offset_and_lengths():
    config = OutputConfig(0x0006, 0x00000001)
    with pytest.raises(
        MtDataError, match=r"is 53 bytes but the configured output needs 54"
    ) as info:
        decode_mtdata(bytes(53), config)
    assert info.value.offset == 53
    with pytest.raises(MtDataError, match=r"needs 38 = 2 \(bus counter\) \+ 18"):
        decode_mtdata(bytes(40), [OutputConfig(4, 1), OutputConfig(4, 1)], bus=True)
    with pytest.raises(Exception, match="pass bus=True"):
        decode_mtdata(bytes(36), [OutputConfig(4, 0), OutputConfig(4, 0)])


def test_encode_errors():
    config = OutputConfig(0x0006, 0x00000001)
    with pytest.raises(MtDataError, match="needs 'quaternion'"):
        encode_mtdata(SensorSample(acc=(0, 0, 0), gyr=(0, 0, 0), mag=(0, 0, 0), counter=1), config)
    with pytest.raises(MtDataError, match="12.20 fixed-point range"):
        encode_mtdata(SensorSample(acc=(3000.0, 0, 0)), OutputConfig(2, 0x160))
    with pytest.raises(MtDataError, match="bus_counter"):
        encode_mtdata(
            MtDataPacket((SensorSample(quaternion=(1, 0, 0, 0)),)), OutputConfig(4, 0), bus=True
        )
    with pytest.raises(MtDataError, match="65535"):
        encode_mtdata(SensorSample(quaternion=(1, 0, 0, 0), counter=65536), OutputConfig(4, 1))


@pytest.mark.parametrize(
    "mode, settings, pattern",
    [
        (0x0010, 0, "MTi-G only"),
        (0x4002, 0, "raw inertial data"),
        (0x0004, 0x2, "UTC"),
        (0x0004, 0xC, "orientation mode 3"),
        (0x0004, 0x200, "fixed 16.32"),
        (0x0004, 0x300, "float64"),
        (0x0004, 0x80000000, "reserved or unsupported bits 0x80000000"),
        (0x0100, 0, "unknown bits 0x0100"),
        (-1, 0, "output mode"),
    ],
)
def test_invalid_configurations_rejected(mode, settings, pattern):
    with pytest.raises(ParameterError, match=pattern):
        OutputConfig(mode, settings)


def test_counter_unwrap_and_gaps():
    counters = [65533, 65534, 65535, 0, 1, 4, 4, 5, 65535 - 65535 + 6]
    report = unwrap_counter(counters)
    np.testing.assert_array_equal(
        report.unwrapped, [65533, 65534, 65535, 65536, 65537, 65540, 65540, 65541, 65542]
    )
    assert report.gaps == ((5, 2),) and report.repeats == (6,) and report.missing == 2
    # a gap across the wrap
    report = unwrap_counter([65534, 2])
    assert report.gaps == ((1, 3),) and list(report.unwrapped) == [65534, 65538]
    tracker = CounterTracker()
    lost = [tracker.update(c) for c in counters]
    assert lost == [0, 0, 0, 0, 0, 2, 0, 0, 0]
    assert (
        tracker.missing == 2
        and tracker.repeats == 1
        and tracker.unwrapped == 65542
        and tracker.received == 9
    )
    assert unwrap_counter([]).gaps == ()


def test_bus_packet_two_sensors_mixed_configs():
    configs = [OutputConfig(0x0006, 0x00000000), OutputConfig(0x0002, 0x00000041)]
    rng = np.random.default_rng(5)
    packet = MtDataPacket(
        (_sample_for(configs[0], rng, 0), _sample_for(configs[1], rng, 7)), bus_counter=65535
    )
    payload = encode_mtdata(packet, configs, bus=True)
    assert len(payload) == 2 + 52 + 26 and payload[:2] == b"\xff\xff"
    back = decode_mtdata(payload, configs, bus=True)
    assert back.bus_counter == 65535 and back.samples[1].counter == 7
    assert encode_mtdata(back, configs, bus=True) == payload
