""".mtb logs: write with MtbWriter, read back identically, truncation and garbage handling."""

from __future__ import annotations

import numpy as np
import pytest

from fusionlab.xbus import (
    MID,
    Configuration,
    DeviceConfig,
    FrameError,
    Message,
    MtbError,
    MtbReader,
    MtbWriter,
    MtDataError,
    MtDataPacket,
    OutputConfig,
    SensorSample,
    TruncatedLogError,
    encode,
    encode_mtdata,
    read_mtb,
)

CONFIG = OutputConfig(0x0006, 0x00000001)  # calibrated + quaternion + counter, 54 bytes


def _packets(n: int, seed: int = 3) -> list[MtDataPacket]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        v = rng.uniform(-5, 5, 13)
        out.append(
            MtDataPacket(
                (
                    SensorSample(
                        acc=tuple(v[0:3]),
                        gyr=tuple(v[3:6]),
                        mag=tuple(v[6:9]),
                        quaternion=tuple(v[9:13]),
                        counter=(65530 + i) % 65536,
                    ),
                )
            )
        )
    return out


def _write_log(path, n=12, extra=()):
    conf = Configuration(
        0x00300A1B, 1152, devices=(DeviceConfig(0x00300A1B, 54, CONFIG.mode, CONFIG.settings),)
    )
    messages = [conf.to_message(), *extra]
    packets = _packets(n)
    messages += [Message(0xFF, MID.MTData, encode_mtdata(p, CONFIG)) for p in packets]
    with MtbWriter(path) as w:
        for m in messages:
            w.write(m)
    return conf, messages, packets


def _decoded(packets):
    # what the device would deliver: float32-rounded values
    return [MtDataPacket(tuple(_roundtrip(s) for s in p.samples), p.bus_counter) for p in packets]


def _roundtrip(sample):
    from fusionlab.xbus import decode_mtdata

    return decode_mtdata(encode_mtdata(sample, CONFIG), CONFIG).samples[0]


def test_write_and_read_back_identically(tmp_path):
    path = tmp_path / "MT_00300A1B_001.mtb"
    conf, messages, packets = _write_log(path, extra=[Message(0xFF, MID.EMTSData, bytes(1056))])
    raw = path.read_bytes()
    assert raw == b"".join(encode(m) for m in messages)
    log = read_mtb(path)
    assert log.configuration == conf and log.output_configs == (CONFIG,) and not log.bus
    assert list(log.packets) == _decoded(packets)
    assert [r.message for r in log.records] == messages[2:]
    assert [r.offset for r in log.records] == [raw.index(encode(m)) for m in messages[2:]]
    assert log.truncation is None and log.stats.bytes_skipped == 0
    assert log.other_messages == {MID.EMTSData: 1}
    counters = [p.counter for p in log.packets]
    assert counters[5:7] == [65535, 0]


def test_writer_flushes_each_message_and_refuses_to_overwrite(tmp_path):
    path = tmp_path / "a.mtb"
    w = MtbWriter(path)
    w.write(Message(0xFF, MID.WakeUp))
    assert path.read_bytes() == bytes.fromhex("FA FF 3E 00 C3")  # visible before close
    w.write(bytes.fromhex("FA FF 31 00 D0"))
    assert w.messages_written == 2 and w.bytes_written == 10
    with pytest.raises(FrameError, match="bad checksum"):
        w.write(bytes.fromhex("FA FF 31 00 D1"))
    w.close()
    assert w.closed and path.stat().st_size == 10
    with pytest.raises(MtbError, match="file exists"):
        MtbWriter(path)
    with MtbWriter(path, append=True) as w2:
        w2.write(Message(0xFF, MID.GoToConfig))
    assert path.stat().st_size == 15


def test_truncation_at_every_offset_inside_last_message(tmp_path):
    path = tmp_path / "full.mtb"
    _, messages, packets = _write_log(path, n=4)
    raw = path.read_bytes()
    last = len(raw) - len(encode(messages[-1]))
    expected = _decoded(packets)[:-1]
    for cut in range(last + 1, len(raw)):
        p = tmp_path / f"cut{cut}.mtb"
        p.write_bytes(raw[:cut])
        reader = MtbReader(p, chunk_size=17)
        got = [r.packet for r in reader]
        assert got == expected, cut
        t = reader.truncation
        assert t is not None and t.offset == last and t.available == cut - last, cut
        if cut - last >= 4:
            assert (
                t.expected == 59
                and f"announces 59 bytes, only {cut - last} present" in t.describe()
            )
        else:
            assert t.expected is None
        with pytest.raises(TruncatedLogError, match=f"at byte {last}") as info:
            list(MtbReader(p, strict=True))
        assert info.value.offset == last
        p.unlink()


def test_garbage_inside_file_is_skipped_and_counted(tmp_path):
    path = tmp_path / "noisy.mtb"
    _, messages, packets = _write_log(path, n=6)
    frames = [encode(m) for m in messages]
    junk = [b"\x00\x01\x02", bytes([0xFA, 0xFF, 0x32, 0x36]) + b"\x00" * 3, b"\xfa"]
    corrupted = bytearray(frames[3])
    corrupted[20] ^= 0x10
    noisy = (
        frames[0]
        + junk[0]
        + frames[1]
        + frames[2]
        + junk[1]
        + bytes(corrupted)
        + frames[4]
        + junk[2]
        + b"".join(frames[5:])
    )
    path.write_bytes(noisy)
    log = read_mtb(path)
    want = _decoded(packets)
    assert list(log.packets) == want[:2] + want[3:]
    assert log.stats.bytes_skipped == 3 + 7 + len(corrupted) + 1
    assert log.stats.checksum_errors >= 2 and log.truncation is None
    kinds = {p.kind for p in log.problems}
    assert {"garbage", "checksum"} <= kinds


def test_mtdata_before_configuration_and_mismatch_are_errors(tmp_path):
    path = tmp_path / "noconf.mtb"
    payload = encode_mtdata(_packets(1)[0], CONFIG)
    path.write_bytes(encode(Message(0xFF, MID.MTData, payload)))
    with pytest.raises(MtbError, match="before any Configuration") as info:
        read_mtb(path)
    assert "byte 0" in str(info.value)
    path = tmp_path / "mismatch.mtb"
    conf = Configuration(1, 1152, devices=(DeviceConfig(1, 54, CONFIG.mode, CONFIG.settings),))
    good = encode(conf.to_message()) + encode(Message(0xFF, MID.MTData, payload))
    path.write_bytes(good + encode(Message(0xFF, MID.MTData, payload[:-2])))
    reader = MtbReader(path)
    it = iter(reader)
    assert next(it).offset == len(encode(conf.to_message()))
    with pytest.raises(
        MtDataError, match=f"byte {len(good)}.*52 bytes but the configured output needs 54"
    ):
        next(it)
    path.write_bytes(
        encode(Configuration(1, 1152, devices=(DeviceConfig(1, 18, 6, 1),)).to_message())
    )
    with pytest.raises(MtbError, match="data length field says 18 bytes"):
        read_mtb(path)


def test_xbus_master_log_with_two_sensors(tmp_path):
    configs = (OutputConfig(0x0004, 0), OutputConfig(0x0006, 0))
    conf = Configuration(
        0x00100001,
        1152,
        devices=(DeviceConfig(0x00300001, 16, 4, 0), DeviceConfig(0x00300002, 52, 6, 0)),
    )
    packet = MtDataPacket(
        (
            SensorSample(quaternion=(1.0, 0.0, 0.0, 0.0)),
            SensorSample(
                acc=(0.0, 0.0, 9.5),
                gyr=(0.0, 0.0, 0.0),
                mag=(1.0, 0.0, 0.0),
                quaternion=(0.5, 0.5, 0.5, 0.5),
            ),
        ),
        bus_counter=9,
    )
    path = tmp_path / "xm.mtb"
    with MtbWriter(path) as w:
        w.write(conf.to_message())
        w.write(Message(0xFF, MID.MTData, encode_mtdata(packet, configs, bus=True)))
    log = read_mtb(path)
    assert log.bus and log.output_configs == configs
    assert log.packets == (packet,)
