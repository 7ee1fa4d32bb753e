"""StreamParser: resynchronisation, rejection without losing the next frame, exact loss counts."""

from __future__ import annotations

import itertools
import random

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fusionlab.xbus import (
    MID,
    Message,
    StreamParser,
    decode_frame,
    encode,
    set_period,
    standard_length_check,
)

A = Message(0xFF, MID.GoToConfigAck)
B = set_period(1152)
C = Message(0x02, MID.MTData, bytes(range(40)))
EXT = Message(0xFF, MID.MTData, bytes((i * 31) & 0xFF for i in range(300)))


def frames(*messages):
    return b"".join(encode(m) for m in messages)


def invariant(p: StreamParser):
    s = p.stats
    assert s.bytes_received == s.bytes_in_messages + s.bytes_skipped + p.buffered


def test_garbage_before_and_between_frames_is_counted():
    stream = b"\x00\x11\x22" + encode(A) + b"\x99" * 7 + encode(B) + encode(C) + b"\x01"
    p = StreamParser()
    assert p.feed(stream) == [A, B, C]
    assert p.stats.bytes_skipped == 3 + 7 + 1
    assert p.stats.messages == 3 and p.stats.checksum_errors == 0
    garbage = [(pr.offset, pr.size) for pr in p.problems if pr.kind == "garbage"]
    assert garbage == [(0, 3), (3 + 5, 7)]  # the trailing byte is still a pending run
    invariant(p)
    p.finish()
    assert [(pr.offset, pr.size) for pr in p.problems if pr.kind == "garbage"][-1] == (
        len(stream) - 1,
        1,
    )


def test_flipped_bit_fails_checksum_and_next_frame_survives():
    bad = bytearray(encode(C))
    bad[10] ^= 0x04
    p = StreamParser()
    assert p.feed(bytes(bad) + encode(A) + encode(B)) == [A, B]
    assert p.stats.checksum_errors == 1
    assert p.stats.bytes_skipped == len(bad)
    checks = [pr for pr in p.problems if pr.kind == "checksum"]
    assert [(c.offset, c.size) for c in checks] == [(0, len(bad))]
    invariant(p)


def test_a_preamble_inside_a_corrupted_frame_is_not_a_second_checksum_error():
    # one corrupted MTData message whose payload happens to hold a plausible header (seen
    # in the emulator's --corrupt-checksums session: 5 errors counted for 4 messages)
    frames = _mtdata_frames(6)
    bad = bytearray(frames[2])
    bad[10:14] = bytes([0xFA, 0xFF, MID.MTData, DATA_LENGTH])  # a false header, the configured length
    bad[-1] ^= 0x01
    stream = b"".join(frames[:2]) + bytes(bad) + b"".join(frames[3:])
    false_start = 2 * 59 + 10
    assert sum(stream[false_start + 1 : false_start + 59]) & 0xFF  # its own checksum fails too
    p = StreamParser(length_check=standard_length_check)
    p.configured_lengths = {MID.MTData: DATA_LENGTH}
    assert p.feed(stream) == [decode_frame(f) for i, f in enumerate(frames) if i != 2]
    assert p.stats.checksum_errors == 1 and p.stats.messages == 5
    assert p.stats.bytes_skipped == 59
    checks = [(c.offset, "not counted again" in c.detail) for c in p.problems if c.kind == "checksum"]
    assert checks == [(2 * 59, False), (false_start, True)]
    invariant(p)
    # a second corrupted frame after it is counted again
    p.feed(bytes(bad))
    assert p.stats.checksum_errors == 2


def test_corrupted_frames_back_to_back_count_one_each_whatever_their_payloads_claim():
    # a false header inside the first corrupted frame claims a length reaching over the
    # next two corrupted frames: they still count (seen in the emulator's checksum burst)
    frames = _mtdata_frames(8)
    bad = [bytearray(f) for f in frames[2:5]]
    bad[0][10:14] = bytes([0xFA, 0xFF, MID.MTData, 200])  # 205 bytes: past frames 3 and 4
    for b in bad:
        b[-1] ^= 0x01
    stream = b"".join(frames[:2]) + b"".join(bytes(b) for b in bad) + b"".join(frames[5:])
    p = StreamParser(length_check=standard_length_check)
    p.configured_lengths = {MID.MTData: DATA_LENGTH}
    assert p.feed(stream) == [decode_frame(f) for i, f in enumerate(frames) if i not in (2, 3, 4)]
    assert p.stats.checksum_errors == 3 and p.stats.bytes_skipped == 3 * 59
    invariant(p)


def test_truncated_message_followed_by_good_ones():
    # The cut frame claims 40 payload bytes; the good frames that follow lie inside its claimed
    # extent, so they are only found because the search resumes right after the false preamble.
    cut = encode(C)[:20]
    p = StreamParser()
    out = p.feed(cut + encode(A) + encode(B) + encode(C))
    assert out == [A, B, C]
    assert p.stats.checksum_errors == 1 and p.stats.bytes_skipped == 20
    invariant(p)


def test_false_preamble_inside_garbage():
    garbage = bytes([0x13, 0xFA, 0xFF, 0x05, 0x10, 0x77])  # 0xFA claims a 16-byte payload
    p = StreamParser()
    out = p.feed(garbage + encode(A) + encode(EXT) + encode(B))
    assert out == [A, EXT, B]
    assert p.stats.bytes_skipped == len(garbage)
    assert p.stats.checksum_errors == 1


def test_implausible_length_rejected_without_waiting():
    # 0xFA FF 01 FF 20 00 claims 8192 bytes ok, 0x2001 > 8192 is implausible
    p = StreamParser()
    out = p.feed(bytes([0xFA, 0xFF, 0x32, 0xFF, 0x20, 0x01]) + encode(A))
    assert out == [A]
    assert p.stats.bad_lengths == 1
    assert [pr.kind for pr in p.problems][:1] == ["length"]
    # per-MID check: an Error message with a 7-byte payload is rejected at once
    p = StreamParser(length_check=standard_length_check)
    assert p.feed(bytes([0xFA, 0xFF, 0x42, 0x07]) + encode(B)) == [B]
    assert p.stats.bad_lengths == 1 and p.stats.bytes_skipped == 4


def test_small_max_payload():
    p = StreamParser(max_payload=100)
    assert p.feed(encode(EXT) + encode(A)) == [A]
    assert p.stats.bad_lengths == 1 and p.stats.bytes_skipped == len(encode(EXT))


@pytest.mark.parametrize("message", [A, B, C, EXT], ids=["ack", "period", "bus-mt", "extended"])
def test_every_split_point_and_bytewise(message):
    stream = frames(A, message, B)
    for cut in range(len(stream) + 1):
        p = StreamParser()
        assert p.feed(stream[:cut]) + p.feed(stream[cut:]) == [A, message, B], cut
    p = StreamParser()
    out = []
    for i in range(len(stream)):
        out += p.feed(stream[i : i + 1])
    assert out == [A, message, B]
    assert p.stats.bytes_skipped == 0 and p.buffered == 0


def test_offsets_of_located_messages():
    stream = b"\x00" * 5 + encode(A) + encode(EXT)
    p = StreamParser()
    located = p.feed_located(stream[:3]) + p.feed_located(stream[3:])
    assert [(m.offset, m.size) for m in located] == [(5, 5), (10, 307)]
    assert decode_frame(stream[10:317]) == EXT


def test_finish_reports_truncation_and_recovers_trailing_frames():
    p = StreamParser()
    body = encode(EXT)
    assert p.feed(encode(A) + body[:100]) == [A]
    assert p.finish() == []
    t = p.truncation
    assert (t.offset, t.expected, t.available, t.mid) == (5, 307, 100, MID.MTData)
    assert "byte 5" in t.describe() and "307" in t.describe()
    assert p.stats.truncated == 1
    # a false preamble near the end of a stream must not swallow the good frames after it
    p = StreamParser()
    assert p.feed(bytes([0xFA, 0x01, 0x02, 0x40]) + encode(A) + encode(B)) == []
    assert [m.message for m in p.finish()] == [A, B]
    assert p.truncation is None
    # truncated inside the header
    p = StreamParser()
    p.feed(encode(A) + bytes([0xFA, 0xFF]))
    p.finish()
    assert p.truncation.expected is None and p.truncation.available == 2


def test_reset_clears_everything():
    p = StreamParser()
    p.feed(b"\x01\x02" + encode(A)[:3])
    p.reset()
    assert p.buffered == 0 and p.stats.bytes_received == 0 and not p.problems


def test_buffer_bounded_on_endless_preambles():
    p = StreamParser()
    # each 0xFA FF 32 FF 20 00 claims 8192 bytes: the parser must keep waiting but stay bounded
    chunk = bytes([0xFA, 0xFF, 0x32, 0xFF, 0x20, 0x00]) * 1000
    for _ in range(10):
        p.feed(chunk)
        assert p.buffered <= p.max_buffer
    invariant(p)
    assert p.stats.bytes_skipped > 50000


def test_seeded_soak_of_noisy_stream():
    rng = random.Random(1234)
    messages, stream, dropped = [], bytearray(), 0
    for i in range(300):
        m = Message(
            rng.choice([0xFF, 1, 2]),
            rng.choice([0x32, 0x31, 0x0D]),
            bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 60))),
        )
        frame = bytearray(encode(m))
        if i % 10 == 3:
            frame[rng.randrange(1, len(frame))] ^= 1 << rng.randrange(
                8
            )  # corrupt: must be rejected
            dropped += len(frame)
        else:
            messages.append(m)
        stream += frame
        if i % 7 == 0:
            junk = bytes(rng.choice([0x00, 0x55, 0xA5]) for _ in range(rng.randint(1, 9)))
            stream += junk
            dropped += len(junk)
    p = StreamParser()
    out = []
    pos = 0
    while pos < len(stream):
        n = rng.randint(1, 50)
        out += p.feed(bytes(stream[pos : pos + n]))
        pos += n
    assert out == messages
    # every corrupted frame fails (a 0xFA inside a payload can add more candidates)
    assert p.stats.checksum_errors + p.stats.bad_lengths >= 30
    assert p.stats.bytes_skipped + p.buffered == dropped
    invariant(p)


# --------------------------------------------------------------------------- property-based

messages_st = st.builds(
    Message,
    bid=st.integers(0, 255),
    mid=st.integers(0, 255),
    data=st.binary(max_size=300),
)
garbage_st = st.binary(max_size=40).map(lambda b: bytes(x for x in b if x != 0xFA))


@settings(max_examples=150, deadline=None, derandomize=True)
@given(data=st.binary(max_size=3000), cuts=st.lists(st.integers(0, 3000), max_size=8))
def test_random_streams_never_crash_and_stay_bounded(data, cuts):
    p = StreamParser(max_payload=600)
    points = sorted({c for c in cuts if c <= len(data)} | {0, len(data)})
    for a, b in itertools.pairwise(points):
        for lm in p.feed_located(data[a:b]):
            assert data[lm.offset : lm.offset + lm.size] == encode(lm.message)
        assert p.buffered <= p.max_buffer
        invariant(p)
    p.finish()
    assert p.buffered == 0
    invariant(p)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    items=st.lists(st.tuples(garbage_st, messages_st), max_size=12),
    tail=garbage_st,
    chunk=st.integers(1, 64),
)
def test_messages_interleaved_with_garbage_are_all_recovered(items, tail, chunk):
    stream = b"".join(g + encode(m) for g, m in items) + tail
    p = StreamParser()
    out = []
    for i in range(0, len(stream), chunk):
        out += p.feed(stream[i : i + chunk])
    out += [m.message for m in p.finish()]
    assert out == [m for _, m in items]
    assert p.stats.bytes_skipped == sum(len(g) for g, _ in items) + len(tail)
    assert p.stats.checksum_errors == 0 and p.truncation is None


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    items=st.lists(messages_st, min_size=1, max_size=6),
    garbage=st.binary(min_size=1, max_size=30),
    where=st.integers(0, 6),
)
def test_garbage_with_preambles_loses_no_message(items, garbage, where):
    """Arbitrary garbage (0xFA allowed) between frames: every message is still recovered,
    unless the garbage happens to contain a valid frame, which is then decoded too."""
    where = min(where, len(items))
    head = b"".join(encode(m) for m in items[:where])
    rest = b"".join(encode(m) for m in items[where:])
    p = StreamParser()
    located = p.feed_located(head + garbage + rest) + p.finish()
    genuine = {len(head) + len(garbage) + o for o in _offsets(items[where:])} | set(
        _offsets(items[:where])
    )
    # An accidental valid frame that starts in the garbage and runs into a genuine frame (checksum
    # passing by chance) is indistinguishable from a real one; such draws are excluded.
    assume(
        all(
            lm.offset in genuine or lm.offset + lm.size <= len(head) + len(garbage)
            for lm in located
        )
    )
    got = [lm for lm in located if lm.offset in genuine]
    assert [lm.message for lm in got] == items
    for lm in located:
        if lm.offset not in genuine:  # an accidental frame must lie inside the garbage
            assert len(head) <= lm.offset and lm.offset + lm.size <= len(head) + len(garbage)


def _offsets(items):
    out, pos = [], 0
    for m in items:
        out.append(pos)
        pos += len(encode(m))
    return out


# --------------------------------------------------------------------------- configured length

DATA_LENGTH = 54  # calibrated data + quaternion + counter of one MTx: 59-byte frames


def _mtdata_frames(n: int) -> list[bytes]:
    """n MTData frames whose payloads contain no 0xFA (so the only preambles are planted)."""
    return [
        encode(Message(0xFF, MID.MTData, bytes((k * 31 + i * 7) % 250 for i in range(DATA_LENGTH))))
        for k in range(n)
    ]


def _false_frame_stream():
    """Ten MTData frames; frame 2 corrupted so that a false preamble inside it claims a
    241-byte MTData payload with a valid checksum, spanning frames 3-5 and ending in
    the middle of frame 6 (so no header follows it)."""
    frames = _mtdata_frames(10)
    bad = bytearray(frames[2])
    j = 10  # the false frame starts at byte 2 * 59 + 10 = 128 and ends at 6 * 59 + 20
    bad[j : j + 4] = bytes([0xFA, 0xFF, MID.MTData, 241])
    stream = bytearray(b"".join(frames[:2]) + bad + b"".join(frames[3:]))
    start, end = 2 * 59 + j, 6 * 59 + 20
    assert end - start == 4 + 241 + 1
    fix = 2 * 59 + 20  # a payload byte of frame 2, inside the false frame: make its sum 0
    stream[fix] = (stream[fix] - sum(stream[start + 1 : end])) & 0xFF
    assert sum(stream[start + 1 : end]) & 0xFF == 0 and stream[end] != 0xFA
    assert sum(stream[2 * 59 + 1 : 3 * 59]) & 0xFF  # frame 2 itself fails its checksum
    return bytes(stream), frames, start


def test_a_false_frame_with_a_valid_checksum_does_not_swallow_good_frames():
    stream, frames, false_start = _false_frame_stream()
    expected = [decode_frame(f) for i, f in enumerate(frames) if i != 2]
    for chunk in (len(stream), 64, 7):
        p = StreamParser(length_check=standard_length_check)
        p.configured_lengths = {MID.MTData: DATA_LENGTH}
        out = []
        for i in range(0, len(stream), chunk):
            out += p.feed(stream[i : i + chunk])
        out += [m.message for m in p.finish()]
        assert out == expected, chunk  # frames 3-6 are not swallowed
        assert p.stats.unconfirmed == 1 and p.stats.checksum_errors == 1
        assert p.stats.bytes_skipped == 59  # frame 2 only
        assert [(pr.kind, pr.offset) for pr in p.problems if pr.kind == "unconfirmed"] == [
            ("unconfirmed", false_start)
        ]
        invariant(p)


def test_without_a_configured_length_the_false_frame_is_decoded():
    # the rule needs the configuration: a parser that does not know it keeps the old
    # behaviour, and the false frame takes frames 3-6 with it
    stream, _, false_start = _false_frame_stream()
    located = StreamParser(length_check=standard_length_check).feed_located(stream)
    assert [m.offset for m in located] == [0, 59, false_start, 7 * 59, 8 * 59, 9 * 59]


def test_a_frame_with_another_length_needs_the_next_header_only_then():
    ack = encode(A)  # GoToConfigAck: not the configured MTData length
    p = StreamParser(length_check=standard_length_check)
    p.configured_lengths = {MID.MTData: DATA_LENGTH}
    data = _mtdata_frames(2)
    # followed by a header, or by nothing yet (a device's last reply): accepted
    assert p.feed(ack + data[0] + ack) == [A, decode_frame(data[0]), A]
    # followed by garbage: rejected (its bytes are skipped and counted), the data frame is kept
    assert p.feed(ack + b"\x00" + data[1]) == [decode_frame(data[1])]
    assert p.stats.unconfirmed == 1 and p.stats.bytes_skipped == len(ack) + 1
    invariant(p)


def test_the_configured_length_is_learned_from_the_configuration_message(tmp_path):
    from fusionlab.xbus import Configuration, DeviceConfig, MtbReader, MtbWriter

    stream, frames, _ = _false_frame_stream()
    conf = Configuration(
        0x00300A1B, 1152, devices=(DeviceConfig(0x00300A1B, DATA_LENGTH, 0x0006, 0x00000001),)
    )
    path = tmp_path / "log.mtb"
    with MtbWriter(path) as w:
        w.write(conf.to_message())
    path.write_bytes(path.read_bytes() + stream)
    reader = MtbReader(path)
    records = list(reader)  # the .mtb reader: Configuration and data in one chunk
    assert [r.message for r in records] == [decode_frame(f) for i, f in enumerate(frames)
                                            if i != 2]
    assert reader.stats.unconfirmed == 1
    p = StreamParser(length_check=standard_length_check)
    p.feed(encode(conf.to_message()))
    assert p.configured_lengths == {MID.MTData: DATA_LENGTH}
    # an Xbus Master's MTData: its 2-byte counter and each MT's block
    xm = Configuration(0x00010001, 1152, devices=(DeviceConfig(0x00300A1B, 52, 0x0006, 0),
                                                  DeviceConfig(0x00300A1C, 52, 0x0006, 0)))
    p.feed(encode(xm.to_message()))
    assert p.configured_lengths == {MID.MTData: 2 + 52 + 52}


def _corrupted_stream(n_frames: int, rate: float, seed: int):
    """Clean MTData of the simulated arm with each byte corrupted with probability ``rate``;
    returns (stream, frames, offsets, untouched flags)."""
    from fusionlab.sources.synthetic import apply_sensor_model, make_motion, simulate_ideal
    from fusionlab.xbus.mtdata import MtDataPacket, OutputConfig, SensorSample, encode_mtdata

    config = OutputConfig(0x0006, 0x00000001)
    rec = apply_sensor_model(simulate_ideal(make_motion("sinusoid"), rate=100.0, duration=20.0),
                             "mtx", np.random.default_rng(seed))
    imu = rec.sensors["forearm"]
    q = rec.truth.sensor_orientations["forearm"]
    frames = []
    for k in range(n_frames):
        i = k % rec.n_samples
        sample = SensorSample(acc=imu.acc[i], gyr=imu.gyr[i], mag=imu.mag[i] / 50.0,
                              quaternion=q[i], counter=k & 0xFFFF)
        payload = encode_mtdata(MtDataPacket((sample,)), config)
        frames.append(encode(Message(0xFF, MID.MTData, payload)))
    clean = b"".join(frames)
    rng = np.random.default_rng(seed)
    hit = rng.random(len(clean)) < rate
    noisy = np.frombuffer(clean, dtype=np.uint8).copy()
    noisy[hit] ^= rng.integers(1, 256, int(hit.sum()), dtype=np.uint8)  # a changed byte
    offsets = np.arange(n_frames) * len(frames[0])
    touched = np.add.reduceat(hit.astype(np.int64), offsets) > 0
    return noisy.tobytes(), frames, offsets, ~touched


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_under_one_percent_corruption_every_untouched_frame_is_recovered(seed):
    # 20 000 frames (1.2 MB) with 1 % of the bytes changed: about 45 % of the frames are
    # hit. Without the configured-length rule some false frames with a valid checksum
    # swallow good ones (about 1 in 1 000 frames); with it, none is lost.
    stream, frames, offsets, untouched = _corrupted_stream(20_000, 0.01, seed)
    p = StreamParser(length_check=standard_length_check)
    p.configured_lengths = {MID.MTData: DATA_LENGTH}  # as the stream's Configuration would set
    located = []
    for i in range(0, len(stream), 4096):
        located += p.feed_located(stream[i : i + 4096])
    located += p.finish()
    got = {m.offset: m.message for m in located}
    missing = [int(o) for o, ok in zip(offsets, untouched, strict=True) if ok and o not in got]
    assert missing == [], f"{len(missing)} untouched frames lost, first at byte {missing[:3]}"
    for o, ok, f in zip(offsets, untouched, frames, strict=True):
        if ok:
            assert encode(got[int(o)]) == f
    # the losses are counted: every byte is in a message, skipped or buffered, and the
    # messages beyond the untouched frames are few (hit frames whose changes cancel in
    # the checksum, false frames of the configured length)
    invariant(p)
    assert p.stats.messages == len(located)
    assert len(located) - int(untouched.sum()) < 0.002 * len(frames)
    assert p.stats.checksum_errors > 0.3 * len(frames)
