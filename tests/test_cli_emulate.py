"""`fusionlab emulate mtx` fault flags and the live session's configurable data timeout."""

from __future__ import annotations

import queue
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip("serial")

from fusionlab.cli.main import _fault_plan, _parser, main
from fusionlab.errors import ParameterError
from fusionlab.sources.mtx import MtxSource
from fusionlab.xbus.emulator import Emulator
from fusionlab.xbus.session import ConnectionLost, DeviceTimeout

from .child_signals import restore_interrupts

pytestmark = pytest.mark.timing


#: Generous bound for an event of the emulator's thread, s (a loaded 2-core machine).
WAIT = 60.0


def _session(emu: Emulator, flags, n: int, **source):
    """At least ``n`` samples of a session, the fault flags armed after its first 5
    samples (SAMPLE counted from the next sample the emulator makes, as the command
    counts them from a session's first), and read on until the session has read the
    first sample after every drop, corruption and garbage fault: with ``realtime=False``
    the emulator runs ahead of the reader by as much as the pseudo-terminal holds
    (about 70 frames), so ``n`` samples alone may all predate the faults."""
    stream = MtxSource(emu.path, rate=50.0, timeout=0.3, **source).stream()
    try:
        samples = [next(stream) for _ in range(5)]
        base = len(emu.sent_samples)  # every later index is still to come
        plan = _fault_plan(_parser().parse_args(["emulate", "mtx", *flags]))
        faults = [register(emu, base) for register, _ in plan]
        samples += [next(stream) for _ in range(n - 5)]
        watched = [f for f in faults if f.kind in ("drop", "corrupt", "garbage")]
        for f in watched:
            assert f.wait(WAIT), f"the emulator did not apply its {f.kind} fault"
        if watched:
            first = min(f.applied_at for f in watched)
            spoilt = sum(f.arg for f in watched if f.kind in ("drop", "corrupt"))
            # the first sample sent intact after the faults have dropped or corrupted
            # every sample they were to (they may overlap and shift one another)
            clean = emu.wait_until(lambda e: _first_clean(e.sent_samples, first, spoilt) is not None, WAIT)
            assert clean, "the emulator did not send an intact sample after its faults"
            counter = emu.sent_samples[_first_clean(emu.sent_samples, first, spoilt)].counter
            for _ in range(100_000):
                if any(s.counter == counter for s in samples[5:]):
                    break
                samples.append(next(stream))
            else:
                raise AssertionError(f"the session never read the sample with counter {counter}")
    finally:
        stream.close()
    return samples, [line for _, line in plan]


def _first_clean(sent, first: int, spoilt: int) -> int | None:
    """Index of the first sample from ``first`` on that was sent intact after ``spoilt``
    dropped or corrupted ones, or ``None`` if it has not been sent yet."""
    hits = 0
    for i in range(first, len(sent)):
        if sent[i].dropped or sent[i].corrupted:
            hits += 1
        elif hits >= spoilt:
            return i
    return None


def test_drop_and_checksum_flags_reach_the_session():
    with Emulator(sensors=1, realtime=False, wakeup_timeout=0.05) as emu:
        samples, lines = _session(emu, ["--drop", "24@10", "--corrupt-checksums", "4"], 60)
    assert lines == ["drop 24 samples at sample 10 of the session",
                     "corrupt the checksums of 4 data messages at the session's start"]
    last = samples[-1].status
    assert last.checksum_errors == 4
    assert last.dropped_samples == 24 + 4  # a corrupted message is a lost sample too
    assert samples[-1].counter - samples[0].counter == len(samples) - 1 + 28


def test_garbage_flag_is_skipped_and_counted():
    with Emulator(sensors=1, realtime=False, wakeup_timeout=0.05) as emu:
        samples, lines = _session(emu, ["--garbage", "300@3", "--seed", "7"], 40)
    assert lines == ["send 300 random bytes at sample 3 of the session"]
    assert samples[-1].status.bytes_skipped >= 250  # the random bytes minus any they happen to frame
    assert samples[-1].status.dropped_samples == 0
    assert [s.counter for s in samples] == list(range(samples[0].counter, samples[0].counter + len(samples)))


def test_stall_flag_and_the_data_timeout():
    """A 2 s stall ends a session with the default timeout (1 s) and not one with 10 s."""
    with (Emulator(sensors=1, realtime=True, rate=50.0, wakeup_timeout=0.05) as emu,
          pytest.raises(DeviceTimeout, match="no data from the device .* for 1.0 s")):
        _session(emu, ["--stall", "2@0"], 400)
    with Emulator(sensors=1, realtime=True, rate=50.0, wakeup_timeout=0.05) as emu:
        samples, lines = _session(emu, ["--stall", "2@0"], 60, data_timeout=10.0)
    assert lines == ["stall for 2 s at sample 0 of the session"]
    assert samples[-1].status.dropped_samples > 0  # sampling went on inside the stalled device


def test_pull_cable_flag_ends_the_session():
    with Emulator(sensors=1, realtime=False, wakeup_timeout=0.05) as emu:
        with pytest.raises(ConnectionLost, match="lost the connection"):
            _session(emu, ["--pull-cable", "5"], 10_000)
        # the client may see the port go before the emulator's thread has marked it closed
        assert emu.wait_closed(60.0)


@pytest.mark.parametrize(("flag", "value"), [("--drop", "x"), ("--drop", "0"), ("--stall", "2@-1"),
                                             ("--garbage", "3@y")])
def test_bad_fault_flags_are_one_line_errors(flag, value, capsys):
    assert main(["emulate", "mtx", flag, value, "--duration", "0"]) == 2
    err = capsys.readouterr().err
    assert f"--{flag.lstrip('-')} {value!r}" in err and "Traceback" not in err


def test_data_timeout_flag_is_checked_by_the_source(capsys):
    assert main(["live", "--port", "/dev/null-port", "--data-timeout", "0"]) == 2
    assert "data_timeout must be" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="data_timeout"):
        next(MtxSource("/dev/null-port", data_timeout=-1.0).stream())


def _first_lines(stream, n: int, *, timeout: float) -> list[str]:
    """The first ``n`` lines of a child's text pipe, or fewer if ``timeout`` s pass first.

    Read on a thread: ``select`` on the pipe cannot see lines already taken into the
    text wrapper's buffer by an earlier ``readline`` (several lines arriving in one
    write would leave all but the first unseen).
    """
    lines: queue.Queue[str] = queue.Queue()

    def read() -> None:
        for _ in range(n):
            line = stream.readline()
            if not line:
                break
            lines.put(line)

    threading.Thread(target=read, daemon=True).start()
    got: list[str] = []
    deadline = time.monotonic() + timeout
    while len(got) < n:
        try:
            got.append(lines.get(timeout=max(0.0, deadline - time.monotonic())))
        except queue.Empty:
            break
    return got


def test_emulate_command_with_faults_serves_a_live_session(capsys):
    """The command itself: it prints its pseudo-terminal and faults, arms the faults when
    a client starts measuring (SAMPLE counts the session's samples, however long the
    device measured before), and a live session sees them; SIGINT stops it cleanly."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "fusionlab.cli.main", "emulate", "mtx", "--drop", "24@50",
         "--corrupt-checksums", "4@100"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=restore_interrupts)  # noqa: PLW1509
    try:
        head = _first_lines(proc.stdout, 3, timeout=60.0)
        assert len(head) == 3, head
        assert head[0].startswith("emulating an MTx on /dev/"), head
        path = head[0].split(" on ", 1)[1].strip()
        assert head[1].strip() == "fault: drop 24 samples at sample 50 of the session"
        assert head[2].strip() == "fault: corrupt the checksums of 4 data messages at sample 100 of the session"
        time.sleep(1.0)  # the device measures on its own (no WakeUpAck in time): samples it sends now do not count
        # 24 lost samples are 1 s without data at 25 Hz: the default data timeout's limit
        assert main(["live", "--port", path, "--rate", "25", "--duration", "6", "--plain",
                     "--data-timeout", "30"]) == 0
        out = capsys.readouterr().out
        assert re.search(r"summary \(stream ended\): 122 samples, [\d.]+ s, last counter \d+, rate 25.0 Hz, "
                         r"dropped 28, checksum errors 4", out), out[-1500:]
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert re.search(r"a client started measuring at sample \d+: faults armed", out)
    assert "emulator stopped after" in out and "Traceback" not in err
