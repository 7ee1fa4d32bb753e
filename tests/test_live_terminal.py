"""The live readout (fusionlab.cli.live): drawn in a real pseudo-terminal and read back.

The pseudo-terminal tests run a child process in real time, so nothing here asserts
how fast it ran: redraw counts are checked against the cap (``refresh_per_second``
draws per second of the host clock, measured around the child) and deadlines are
generous bounds that a passing run never reaches.
"""

from __future__ import annotations

import io
import os
import re
import select
import subprocess
import sys
import time

import pytest
from rich.console import Console

from fusionlab.cli.live import run_live
from fusionlab.errors import InputDataError
from fusionlab.estimators.strapdown import Strapdown
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.upper_limb import UpperLimb
from fusionlab.live import LivePipeline
from fusionlab.recording_io import save_recording
from fusionlab.sources.synthetic.source import SyntheticArmSource
from fusionlab.stream import stream_from_recording

from .child_signals import restore_interrupts

ANSI = re.compile(r"\x1b\[[0-9;?]*[ -/]*[@-~]|\x1b\][^\x07\x1b]*(\x07|\x1b\\)|\x1b[=>()][0-9A-Za-z]?")
HEADER = "fusionlab live ·"
REFRESH_PER_SECOND = 4  # the CLI's cap on redraws (fusionlab.cli.live.run_live's default)

pytestmark = pytest.mark.timing


def assert_redraws_capped(draws: int, seconds: float) -> None:
    """At most ``REFRESH_PER_SECOND`` draws per second of ``seconds``, plus the first draw,
    the final frame and rich's redraw when the display stops."""
    assert 1 <= draws <= REFRESH_PER_SECOND * seconds + 3, (draws, seconds)


def strip_ansi(text: str) -> str:
    return ANSI.sub("", text).replace("\r", "")


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("live")
    short = next(SyntheticArmSource(duration=6, rate=25).recordings([3]))
    long = next(SyntheticArmSource(duration=30, rate=25).recordings([4]))
    return short, save_recording(short, d / "short.npz"), save_recording(long, d / "long.npz")


# -- in process ---------------------------------------------------------------------


def test_redraws_are_capped_by_the_host_clock(recordings):
    rec = recordings[0]
    ticks = iter(i * 0.01 for i in range(100_000))  # a frame every 10 ms of host time
    out = io.StringIO()
    console = Console(file=out, force_terminal=True, width=140, height=60, color_system=None)
    frames = LivePipeline({"kf": ZhouHuKF(), "strapdown": Strapdown()}, UpperLimb()).run(
        stream_from_recording(rec))
    summary = run_live(frames, console, refresh_per_second=4, clock=lambda: next(ticks))
    text = strip_ansi(out.getvalue())
    # 200 frames (50 calibrating + 150 running) over 2 s of host time: a draw at
    # t = 0, 0.25, …, 1.75 (8), the final frame (1), and rich's own redraw on stop (1)
    assert text.count(HEADER) == 10
    assert summary.samples == 150 and not summary.interrupted
    assert "counter 149" in text and "summary (stream ended): 150 samples" in text


def test_plain_mode_prints_a_line_every_n_seconds(recordings):
    rec = recordings[0]
    out = io.StringIO()
    console = Console(file=out, force_terminal=False, width=300)
    frames = LivePipeline({"kf": ZhouHuKF()}, UpperLimb()).run(stream_from_recording(rec))
    summary = run_live(frames, console, every_seconds=1.5)
    lines = out.getvalue().splitlines()
    stamps = [line.split()[0] for line in lines if line.startswith("t=")]
    assert stamps == ["t=0.00s", "t=1.52s", "t=3.00s", "t=4.52s"]
    assert "calibrating" in lines[0] and "kf: upper_arm=(" in lines[2] and "elbow=(" in lines[2]
    assert summary.samples == 150


def test_keyboard_interrupt_stops_cleanly_with_a_summary(recordings):
    rec = recordings[0]

    def frames():
        for k, f in enumerate(LivePipeline({"kf": ZhouHuKF()}, None).run(stream_from_recording(rec))):
            if k == 120:
                raise KeyboardInterrupt
            yield f

    out = io.StringIO()
    summary = run_live(frames(), Console(file=out, force_terminal=True, width=140, height=60))
    assert summary.interrupted and summary.samples == 70  # 50 calibrating + 70 running frames seen
    assert "summary (interrupted): 70 samples" in strip_ansi(out.getvalue())


def test_a_stream_error_prints_the_summary_then_propagates(recordings):
    rec = recordings[0]

    def frames():
        for k, f in enumerate(LivePipeline({"kf": ZhouHuKF()}, None).run(stream_from_recording(rec))):
            if k == 110:
                raise InputDataError("serial port closed", where="/dev/ttyUSB0")
            yield f

    out = io.StringIO()
    with pytest.raises(InputDataError, match="serial port closed"):
        run_live(frames(), Console(file=out, force_terminal=False, width=200))
    assert "summary (stopped by an error): 60 samples" in out.getvalue()
    assert "stream ended" not in out.getvalue()


def test_cli_errors_are_one_line_with_exit_code_2(tmp_path, capsys):
    from fusionlab.cli.main import main

    assert main(["replay", str(tmp_path / "missing.npz")]) == 2
    assert "missing.npz: no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a recording")
    assert main(["replay", str(bad), "--estimator", "no-such-filter"]) == 2
    assert "unknown estimator 'no-such-filter'" in capsys.readouterr().err


def test_cli_replay_plain_when_piped(recordings, capsys):
    from fusionlab.cli.main import main

    _, short, _ = recordings
    assert main(["replay", str(short), "--estimator", "strapdown", "--body-model", "upper-limb",
                 "--duration", "3", "--every", "0.5"]) == 0
    out = capsys.readouterr().out
    stamps = [line.split()[0] for line in out.splitlines() if line.startswith("t=")]
    assert stamps == ["t=0.00s", "t=0.52s", "t=1.00s", "t=1.52s", "t=2.00s", "t=2.52s"]
    assert "summary (stream ended): 75 samples" in out and "strapdown: upper_arm=(" in out


# -- in a pseudo-terminal -----------------------------------------------------------


def _child_setup() -> None:
    """In the child before exec: a terminal session as a user's shell would give it.

    The pty becomes the controlling terminal (so Ctrl-C typed into it is a SIGINT
    to the child), and SIGINT/SIGQUIT get their default action back
    (:func:`restore_interrupts`).
    """
    import fcntl
    import termios

    restore_interrupts()
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


def _spawn(args: list[str]) -> tuple[subprocess.Popen, int]:
    master, slave = os.openpty()
    env = {k: v for k, v in os.environ.items()
           if k not in ("NO_COLOR", "FORCE_COLOR", "TTY_COMPATIBLE", "TTY_INTERACTIVE", "COLUMNS", "LINES")}
    env.update(TERM="xterm", COLUMNS="150", LINES="60", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "fusionlab.cli.main", *args], stdin=slave, stdout=slave, stderr=slave,
        env=env, start_new_session=True, close_fds=True,
        preexec_fn=_child_setup,  # noqa: PLW1509
    )
    os.close(slave)
    return proc, master


def _read(master: int, buf: bytearray, until: float, stop=None) -> None:
    """Read into ``buf`` until EOF, ``until`` (monotonic) or ``stop(text so far)`` is true."""
    while time.monotonic() < until:
        r, _, _ = select.select([master], [], [], 0.1)
        if not r:
            continue
        try:
            chunk = os.read(master, 65536)
        except OSError:  # EIO: the child has closed the terminal
            return
        if not chunk:
            return
        buf += chunk
        if stop is not None and stop(strip_ansi(buf.decode("utf-8", "replace"))):
            return


def _finish(proc: subprocess.Popen, master: int, buf: bytearray, deadline: float) -> int:
    _read(master, buf, deadline)
    try:
        return proc.wait(timeout=max(1.0, deadline - time.monotonic()))
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)


def test_replay_readout_in_a_pseudo_terminal(recordings):
    _, short, _ = recordings
    start = time.monotonic()
    proc, master = _spawn(["replay", str(short), "--estimator", "zhou-hu-kf", "--estimator", "strapdown",
                           "--body-model", "upper-limb", "--pace", "--speed", "3"])
    buf = bytearray()
    rc = _finish(proc, master, buf, time.monotonic() + 120)
    seconds = time.monotonic() - start
    raw = buf.decode("utf-8", "replace")
    text = strip_ansi(raw)
    assert rc == 0, text[-2000:]
    assert "\x1b[" in raw  # it drew as a terminal, with cursor movement, not plain lines
    assert "t=" not in text
    for needle in ("zhou-hu-kf", "strapdown", "sensor upper_arm", "sensor forearm", "orientation (Euler ZYX, °)",
                   "roll (x)", "pitch (y)", "yaw (z)", "joint positions (m", "elbow", "wrist",
                   "rate 25.0 Hz", "dropped 0", "checksum errors 0", "hold still in the starting pose",
                   "counter 149", "summary (stream ended): 150 samples, 5.96 s"):
        assert needle in text, needle
    # Euler angles and joint positions are drawn as numbers in the table cells
    assert re.search(r"roll \(x\)\s+[+-]\d+\.\d\d\s+[+-]\d+\.\d\d", text)
    assert re.search(r"elbow\s+[+-]0\.\d{3} [+-]0\.\d{3} [+-]0\.\d{3}\s+[+-]0\.\d{3}", text)
    # 200 frames paced at 3x real time take at least 200 / 75 s: at most 4 draws a
    # second of however long it took, and at least a few (pacing sets a floor on the time)
    draws = text.count(HEADER)
    counters = [int(c) for c in re.findall(r"counter (\d+)", text)]
    assert_redraws_capped(draws, seconds)
    assert draws >= 3
    assert counters[-1] == 149 and max(counters) == 149 and len(set(counters)) >= 3


def test_ctrl_c_in_a_pseudo_terminal_prints_the_summary(recordings):
    _, _, long = recordings
    proc, master = _spawn(["replay", str(long), "--estimator", "zhou-hu-kf", "--body-model", "upper-limb",
                           "--pace"])
    buf = bytearray()
    deadline = time.monotonic() + 120
    # wait until it is running (past the 2 s still period), then type Ctrl-C
    _read(master, buf, deadline,
          stop=lambda text: any(int(c) >= 60 for c in re.findall(r"counter (\d+)", text)))
    assert proc.poll() is None, strip_ansi(buf.decode("utf-8", "replace"))[-2000:]
    os.write(master, b"\x03")
    rc = _finish(proc, master, buf, deadline)
    text = strip_ansi(buf.decode("utf-8", "replace"))
    assert rc == 130, text[-2000:]
    assert "Traceback" not in text and "KeyboardInterrupt" not in text
    m = re.search(r"summary \(interrupted\): (\d+) samples, ([\d.]+) s, last counter (\d+)", text)
    assert m, text[-2000:]
    samples, counter = int(m.group(1)), int(m.group(3))
    # interrupted after the counter reached 60 and before the recording's end (750 samples);
    # how many more it read before the signal arrived depends on the machine
    assert 60 <= samples < 750 and counter == samples - 1
    assert re.search(r"zhou-hu-kf\s+upper_arm \([+-]\d", text)


def test_live_readout_against_the_emulator_in_a_pty():
    """`fusionlab live` in a pseudo-terminal, reading the emulated Xbus Master, draws the readout."""
    from fusionlab.xbus.emulator import Emulator

    with Emulator(sensors=2, realtime=True, wakeup_timeout=0.05, seed=9) as emu:
        assert emu.wait_until(lambda e: e.state == "measurement", 20)
        start = time.monotonic()
        proc, master = _spawn(["live", "--port", emu.path, "--rate", "25", "--duration", "4",
                               "--body-model", "upper-limb", "--estimator", "zhou-hu-kf",
                               "--estimator", "strapdown"])
        buf = bytearray()
        try:
            _read(master, buf, time.monotonic() + 120)
            code = proc.wait(timeout=60)
            seconds = time.monotonic() - start
        finally:
            os.close(master)
            if proc.poll() is None:
                proc.kill()
    text = strip_ansi(buf.decode("utf-8", "replace"))
    assert code == 0, text[-2000:]
    assert HEADER in text and "rate 25.0 Hz" in text and "dropped 0" in text
    assert "sensor upper_arm" in text and "sensor forearm" in text
    assert "zhou-hu-kf" in text and "strapdown" in text and "elbow" in text and "wrist" in text
    # about 4 redraws a second, not one per sample (100 samples of each sensor in 4 s)
    drawn = text.count(HEADER)
    assert drawn >= 2
    assert_redraws_capped(drawn, seconds)
    assert "summary (stream ended)" in text
