"""The MTx emulator and the session layer over a real pseudo-terminal (no pyserial mocks).

The device runs on its own thread: tests wait for the device events they assert
(:meth:`Emulator.wait_until`, a fault's :meth:`~fusionlab.xbus.emulator.Fault.wait`)
and read until what a fault touched has passed, instead of sleeping or assuming how
many samples lie in between. Reply timeouts are generous where the device answers
and short only where a test expects no answer.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

serial = pytest.importorskip("serial")

from fusionlab.xbus import MID, Message, encode, set_period
from fusionlab.xbus.emulator import MTX_DID_BASE, XM_DID, Emulator
from fusionlab.xbus.session import DeviceError, DeviceTimeout, XbusSession

REPLY = 2.0  # seconds for an answer the device does give (only reached when it is wrong)
WAIT = 20.0  # bound on waiting for a device event

pytestmark = pytest.mark.timing


def _open(path: str, baudrate: int = 115200):
    return serial.serial_for_url(path, baudrate=baudrate, stopbits=serial.STOPBITS_TWO, timeout=0.02)


def _read_exact(port, n: int, timeout: float = WAIT) -> bytes:
    """``n`` bytes from ``port``, or fewer if ``timeout`` s pass first."""
    data = b""
    end = time.monotonic() + timeout
    while len(data) < n and time.monotonic() < end:
        data += port.read(n - len(data))
    return data


def _packets_past(packets, counter: int, limit: int = 100_000) -> list:
    """Packets up to and including the first whose counter is ``counter`` (uint16)."""
    got = []
    for p in packets:
        got.append(p)
        if p.counter == counter or len(got) >= limit:
            return got
    return got


@pytest.fixture
def device(request):
    """A started emulator and a host session on its port.

    By default the host opens the port after the device has given up waiting for a
    WakeUpAck and started measuring (so requests meet streaming data, as when a
    host connects to a running device). With ``answer_wakeup`` the host answers the
    WakeUp and the device never streams before the host asks it to.
    """
    kwargs = dict(getattr(request, "param", {}))
    answer = kwargs.pop("answer_wakeup", False)
    if answer:
        kwargs["wakeup_timeout"] = WAIT
    emu = Emulator(**{"realtime": False, "rate": 100.0, "wakeup_timeout": 0.1, **kwargs})
    port = _open(emu.open_pty())
    emu.start()
    session = XbusSession(port, timeout=REPLY)
    if answer:
        end = time.monotonic() + WAIT
        while session.wakeups == 0 and time.monotonic() < end:
            session._pump(0.05)
        assert emu.wait_until(lambda e: e.state == "config", WAIT)
    else:
        # the device ignores everything but a WakeUpAck while it waits for one
        assert emu.wait_until(lambda e: e.state == "measurement", WAIT)
    yield emu, session
    port.close()
    emu.stop()
    assert emu.exception is None


def test_wakeup_answered_keeps_device_in_config():
    # the device waits up to WAIT s for the WakeUpAck: the host answers within it
    # however loaded the machine, and the test takes only as long as the answer
    emu = Emulator(realtime=False, wakeup_timeout=WAIT)
    path = emu.open_pty()
    port = _open(path)  # host first, then power-up: the WakeUp reaches it
    try:
        emu.start()
        session = XbusSession(port, timeout=REPLY)
        end = time.monotonic() + WAIT
        while session.wakeups == 0 and time.monotonic() < end:
            session._pump(0.05)
        assert session.wakeups == 1
        assert emu.wait_until(lambda e: e.state == "config", WAIT)
        assert emu.sent_samples == []  # it never started measuring
        assert [m.mid for m in emu.received] == [MID.WakeUpAck]
    finally:
        port.close()
        emu.stop()


def test_discover_standalone(device):
    emu, session = device
    info = session.discover()  # the device was already streaming: GoToConfig amid data
    assert not info.is_xbus_master
    assert info.master_did == MTX_DID_BASE and info.sensor_dids == (MTX_DID_BASE,)
    assert info.product_code.startswith("MTx")
    assert info.firmware == (2, 5, 1)
    assert len(info.configuration.devices) == 1
    assert emu.state == "config"


@pytest.mark.parametrize("device", [{"sensors": 2}], indirect=True)
def test_discover_xbus_master(device):
    emu, session = device
    info = session.discover()
    assert info.is_xbus_master and info.master_did == XM_DID
    assert info.sensor_dids == tuple(d.did for d in emu.devices) and len(info.sensor_dids) == 2
    assert info.bids == (1, 2)
    assert all(c.startswith("MTx") for c in info.sensor_product_codes)
    conf = session.configure(100.0)
    assert [d.data_length for d in conf.devices] == [36, 36]  # calibrated, no per-MT counter
    assert conf.period == 1152


def test_error_replies_name_request_and_code(device):
    emu, session = device
    session.discover()
    session.configure(100.0)
    with pytest.raises(DeviceError) as exc:
        session.request(set_period(100))
    assert exc.value.code == 0x03 and exc.value.request == "SetPeriod"
    with pytest.raises(DeviceError) as exc:
        session.request(Message(0xFF, 0xC0, b""))  # MTData2 output configuration: not on an MTx
    assert exc.value.code == 0x04
    with pytest.raises(DeviceError) as exc:
        session.request(Message(0xFF, MID.SetBaudrate, b"\x0e"))
    assert exc.value.code == 0x20
    packets = session.measure()
    first = [next(packets) for _ in range(5)]
    with pytest.raises(DeviceError) as exc:
        session.request(set_period(1152))  # a Set in Measurement state
    err = exc.value
    assert err.code == 0x04 and err.request == "SetPeriod" and "SetPeriod" in str(err)
    assert "0x04" in str(err) and "\n" not in str(err)
    # the stream goes on, and data that arrived meanwhile were kept
    more = [next(packets) for _ in range(5)]
    counters = [p.counter for p in first + more]
    assert counters == list(range(counters[0], counters[0] + 10))
    session.go_to_config()
    assert emu.state == "config"


@pytest.mark.parametrize(
    "device", [{"counter_start": 65500, "realtime": True, "answer_wakeup": True}], indirect=True
)
def test_counter_wraps_and_gaps_are_counted(device):
    emu, session = device
    session.discover()
    session.configure(100.0)
    packets = session.measure()
    got = [next(packets).counter for _ in range(40)]
    assert got[0] == 65500  # nothing was sampled before measurement began
    assert 65535 in got and got.index(0) == got.index(65535) + 1  # wrapped within the stream
    drop = emu.drop_samples(3)
    assert drop.wait(WAIT)
    # the device may be ahead of the reader: read until the first sample after the gap
    assert emu.wait_until(lambda e: len(e.sent_samples) > drop.applied_at + 3, WAIT)
    after_gap = emu.sent_samples[drop.applied_at + 3].counter
    got += [p.counter for p in _packets_past(packets, after_gap)]
    steps = np.diff(got) % 65536
    assert sorted(steps.tolist()) == [1] * (len(steps) - 1) + [4]  # one gap of 3 samples
    assert session.counter.missing == 3
    assert session.counter.unwrapped == got[0] + len(got) - 1 + 3
    assert sum(s.dropped for s in emu.sent_samples) == 3


def test_checksum_burst_is_counted_not_fatal(device):
    emu, session = device
    session.discover()
    session.configure(100.0)
    packets = session.measure()
    before = [next(packets) for _ in range(5)]
    burst = emu.corrupt_checksums(7)
    garbage = emu.send_garbage(bytes(range(0, 250, 3)))
    assert burst.wait(WAIT) and garbage.wait(WAIT)
    # the emulator runs ahead of the reader (realtime=False): read until the first
    # good frame after the burst (and the garbage, written with it) has arrived
    assert emu.wait_until(lambda e: len(e.sent_samples) > burst.applied_at + 7, WAIT)
    assert [s.corrupted for s in emu.sent_samples[burst.applied_at:burst.applied_at + 8]] == [True] * 7 + [False]
    after = _packets_past(packets, emu.sent_samples[burst.applied_at + 7].counter)
    after += [next(packets) for _ in range(20)]
    assert session.stats.checksum_errors == 7
    assert session.stats.bytes_skipped > 0
    assert session.counter.missing == 7  # the corrupted frames are lost samples
    sent = {s.counter: s.packet for s in emu.sent_samples}
    assert all(sent[p.counter] == p for p in before + after)


def test_device_that_never_answers_times_out_with_one_line():
    master, slave = os.openpty()
    path = os.ttyname(slave)
    port = _open(path)
    try:
        session = XbusSession(port, timeout=0.1, retries=1)
        with pytest.raises(DeviceTimeout) as exc:
            session.discover()
        text = str(exc.value)
        assert "\n" not in text and path in text
        assert "GoToConfig" in text and "powered" in text and "baud" in text and "cable" in text
    finally:
        port.close()
        os.close(master)
        os.close(slave)


def test_wrong_baud_rate_is_reported():
    with Emulator(realtime=True, rate=100.0, wakeup_timeout=0.05, baudrate=115200) as emu:
        port = _open(emu.path, baudrate=9600)
        try:
            # the device is streaming (garbled at the host's wrong rate) before the host asks
            assert emu.wait_until(lambda e: len(e.sent_samples) >= 5, WAIT)
            session = XbusSession(port, timeout=0.15, retries=1)
            with pytest.raises(DeviceTimeout) as exc:
                session.discover()
            assert "baud rate 9600 is probably wrong" in str(exc.value)
            assert session.stats.messages == 0 and session.stats.bytes_received > 0
        finally:
            port.close()


def test_emulator_frames_match_xbus_examples(device):
    _emu, session = device
    session.discover()
    # the stand-alone MTx answers GoToConfig with the exact frame of xbus.md §2.3
    # in Config state the device sends nothing unsolicited: what comes back is the answer
    port = session.port
    port.reset_input_buffer()
    port.write(encode(Message(0xFF, MID.GoToConfig)))
    ack = bytes.fromhex("FA FF 31 00 D0")
    assert _read_exact(port, len(ack)) == ack
    port.write(bytes.fromhex("FA FF 04 00 FD"))  # ReqPeriod
    period = bytes.fromhex("FA FF 05 02 04 80") + bytes([(-(0xFF + 0x05 + 0x02 + 0x04 + 0x80)) & 0xFF])
    assert _read_exact(port, len(period)) == period
    assert port.read(100) == b""  # and nothing after it
