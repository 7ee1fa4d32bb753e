"""StreamParser: resynchronisation, rejection without losing the next frame, exact loss counts."""

from __future__ import annotations

import itertools
import random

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
