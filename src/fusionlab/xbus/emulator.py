"""A software MTx / Xbus Master speaking the real Xbus protocol on a pseudo-terminal.

:class:`Emulator` opens a pseudo-terminal (``os.openpty``); a client opens the
printed path like a serial port (``serial.serial_for_url(path)``) and talks to it
exactly as to hardware (``/work/shared/docs/xbus.md`` §3, §4, §6, §10):

* power-up: WakeUp (0x3E); a WakeUpAck within ``wakeup_timeout`` keeps the device
  in Config state, otherwise it sends its Configuration (0x0D) and starts measuring;
* GoToConfig (both states, acknowledged after ``ack_delay_samples`` more MTData so
  data interleave before the Ack as on real devices), GoToMeasurement, Reset
  (then a new wake-up; a SetBaudrate takes effect here), RestoreFactoryDef;
* Req/Set (same MID, reply MID + 1, empty Ack to a set) of period, output mode,
  output settings, skip factor, baud rate, error mode; ReqDID, ReqProductCode,
  ReqFWRev, ReqConfiguration, ReqDataLength, ReqData (polling with skip 0xFFFF);
  InitBus (Xbus Master);
* Error (0x42) replies: 0x04 for unknown or unsupported MIDs (e.g. 0xC0) and for
  configuration messages in Measurement state, 0x03 for a bad period, 0x21 for bad
  output settings, 0x20 for a bad baud code, 0x1A when an Xbus Master's data would
  exceed 255 bytes; through an Xbus Master the payload is ``[code, bid]``;
* MTData (0x32) at ``115200 / (period · (skip + 1))`` Hz in Measurement state, paced
  in real time (``realtime=True``) or as fast as the client reads
  (``realtime=False``), with a uint16 sample counter that wraps 65535 → 0.

Motion: the synthetic arm (:mod:`fusionlab.sources.synthetic`), ``motion`` at the
configured rate with the ``sensor_model`` error preset (seeded), looped every
``loop_duration`` seconds. One sensor is the forearm; two are upper arm (BID 1)
and forearm (BID 2); more repeat that pair. Values are sent in the MTx's units and
frames: acc m/s², gyr rad/s, magnetometer in arbitrary units normalised to the
earth field (µT / ``field_ut``), orientation q_GS in the MTx's global frame G
(x magnetic north, y west, z up — ENU rotated by −90° about z), Euler in degrees.
The orientation sent is the simulation's true orientation (a perfect on-board filter).

Everything actually sent is kept in :attr:`Emulator.sent_samples` (counter, the
float64 values before encoding and the packet decoded from the exact bytes), so
tests can compare what a client decoded. Fault injection for tests:
:meth:`drop_samples`, :meth:`corrupt_checksums`, :meth:`send_garbage`,
:meth:`stall`, :meth:`pull_cable` — each optionally at a given sample index.

The device runs on its own thread, so a test never assumes an order between that
thread and its own: each fault injection returns a :class:`Fault` whose
:meth:`Fault.wait` returns once the device has applied it (a pulled cable: once the
port is closed), :meth:`Emulator.wait_closed` waits for the port to close, and
:meth:`Emulator.wait_until` waits for any condition on the device's state or on
what it has sent (it is re-checked after every state change and every sample).
"""

from __future__ import annotations

import errno
import math
import os
import select
import struct
import termios
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Self

import numpy as np

from .. import quaternion as quat
from ..errors import ParameterError
from ..validation import check_bool, check_number, check_positive
from .codec import (
    BAUD_CODES,
    BID_MASTER,
    MID,
    Configuration,
    DeviceConfig,
    ErrorCode,
    Message,
    encode,
    error_message,
    period_from_rate,
    rate_from_period,
)
from .mtdata import (
    MtDataPacket,
    OutputConfig,
    SensorSample,
    decode_mtdata,
    encode_mtdata,
    mtdata_length,
)
from .parser import StreamParser

__all__ = ["Q_DEVICE_FROM_ENU", "EmulatedDevice", "Emulator", "Fault", "SentSample"]

Q_DEVICE_FROM_ENU = quat.from_rotvec([0.0, 0.0, -math.pi / 2])
"""(4,) rotation from ENU to the MTx global frame (x north, y west, z up)."""

DEFAULT_MODE = 0x0004
DEFAULT_SETTINGS = 0x00000001
DEFAULT_PERIOD = 1152
XM_DID = 0x00120A31
"""Xbus Master DID (type nibble 0x1 = Xbus Master, xbus.md §4.1)."""
MTX_DID_BASE = 0x00300A1B
"""First emulated MTx DID (type nibble 0x3 = MTi/MTx, RS-232 family 0x30)."""
_MTX_PRODUCT = "MTx-28A53G25"
_XM_PRODUCT = "XM-B-XB3"
_MTX_FIRMWARE = (2, 5, 1)
_XM_FIRMWARE = (2, 3, 0)
_TERMIOS_BAUD = {
    getattr(termios, f"B{b}"): b
    for b in (4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)
    if hasattr(termios, f"B{b}")
}
_ALWAYS_ALLOWED = {MID.GoToConfig, MID.Reset, MID.ReqData, MID.WakeUpAck}
_SENSOR_ORDER_TWO = ("upper_arm", "forearm")


@dataclass(frozen=True)
class SentSample:
    """One MTData message the emulator sent (or dropped on purpose).

    Attributes
    ----------
    index:
        Sample index since the emulator started (0, 1, …; not wrapped).
    counter:
        The uint16 sample counter sent.
    values:
        Per sensor (bus order) the float64 values before encoding: ``acc`` (m/s²),
        ``gyr`` (rad/s), ``mag`` (a.u.), ``quaternion`` (q_GS, device frame).
    packet:
        The packet decoded from the exact payload bytes that were written.
    dropped:
        True if a fault injection suppressed it (the counter still advanced).
    corrupted:
        True if it was sent with a wrong checksum byte (:meth:`Emulator.corrupt_checksums`).
    """

    index: int
    counter: int
    values: tuple[dict[str, np.ndarray], ...]
    packet: MtDataPacket
    dropped: bool = False
    corrupted: bool = False


@dataclass
class EmulatedDevice:
    """Settings of one emulated MT (bus position ``bid``)."""

    bid: int
    did: int
    segment: str
    mode: int = DEFAULT_MODE
    settings: int = DEFAULT_SETTINGS

    @property
    def output(self) -> OutputConfig:
        return OutputConfig(self.mode, self.settings)


@dataclass(eq=False)
class Fault:
    """A fault injected into an :class:`Emulator`, and when the device applied it.

    Attributes
    ----------
    kind:
        ``"drop"``, ``"corrupt"``, ``"garbage"``, ``"stall"`` or ``"pull"``.
    at_sample:
        The sample index it was scheduled at (``None``: the next loop of the device).
    applied_at:
        The device's sample index (:attr:`SentSample.index` of the next sample it
        produces) when it applied the fault; ``None`` until then.
    """

    at_sample: int | None
    kind: str
    arg: Any = None
    applied_at: int | None = None
    _done: threading.Event = field(default_factory=threading.Event, repr=False)

    @property
    def applied(self) -> bool:
        """True once the device has applied the fault (a pulled cable: closed the port)."""
        return self._done.is_set()

    def wait(self, timeout: float) -> bool:
        """Block until the fault is applied or ``timeout`` s pass; True if it was applied."""
        return self._done.wait(timeout)


@dataclass
class _Motion:
    """Looped synthetic-arm samples in device units, per segment."""

    rate: float
    acc: dict[str, np.ndarray] = field(default_factory=dict)
    gyr: dict[str, np.ndarray] = field(default_factory=dict)
    mag: dict[str, np.ndarray] = field(default_factory=dict)
    q: dict[str, np.ndarray] = field(default_factory=dict)
    n: int = 0


class Emulator:
    """A software MTx (``sensors=1``) or Xbus Master with ``sensors`` MTx, on a pseudo-terminal.

    Parameters
    ----------
    sensors:
        1 = stand-alone MTx (BID 0xFF); N ≥ 2 = an Xbus Master (BID 0xFF) with N MTx
        at BIDs 1…N (at most 15).
    motion:
        Synthetic-arm motion name (``"elevation"``, ``"sinusoid"``, ``"static"``, …).
    seed:
        Seed of the sensor-error realisation.
    rate:
        Power-up sample rate, Hz (period = 115200 / rate ticks, rounded).
    realtime:
        Pace MTData in real time (True) or send as fast as the client reads (False).
    sensor_model:
        Error preset of the simulated sensors (``"mtx"`` or ``"ideal"``).
    loop_duration:
        Seconds of motion simulated (at the current rate) before it repeats.
    field_ut:
        Earth field strength of the simulation, µT; the magnetometer sends µT / field_ut.
    wakeup_timeout:
        Seconds the device waits for WakeUpAck after WakeUp (500 ms on hardware).
    ack_delay_samples:
        MTData messages still sent in Measurement state between receiving GoToConfig
        and sending its Ack (2, as in a real legacy device log).
    counter_start:
        First sample counter (to reach the 65535 → 0 wrap quickly in tests).
    session_counter:
        If given, the sample counter of the first sample of the first measurement a
        client asks for (see :attr:`session_start`): a test bench's way to place the
        65535 → 0 wrap at a known sample of a session, however many samples the device
        measured before the client took over (a number that depends on the host's load).
    baudrate:
        The device's baud rate. When the client's port is set to another rate the
        emulator garbles what it sends and ignores what it receives, as a real
        serial link would.
    """

    def __init__(
        self,
        sensors: int = 1,
        motion: str = "elevation",
        seed: int = 0,
        rate: float = 100.0,
        realtime: bool = True,
        sensor_model: str = "mtx",
        loop_duration: float = 30.0,
        field_ut: float = 49.0,
        wakeup_timeout: float = 0.5,
        ack_delay_samples: int = 2,
        counter_start: int = 0,
        session_counter: int | None = None,
        baudrate: int = 115200,
    ) -> None:
        self.sensors = sensors
        self.motion = motion
        self.seed = seed
        self.rate = rate
        self.realtime = realtime
        self.sensor_model = sensor_model
        self.loop_duration = loop_duration
        self.field_ut = field_ut
        self.wakeup_timeout = wakeup_timeout
        self.ack_delay_samples = ack_delay_samples
        self.counter_start = counter_start
        self.session_counter = session_counter
        self.baudrate = baudrate

    # ------------------------------------------------------------------ setup

    def _validate(self) -> None:
        if isinstance(self.sensors, bool) or not isinstance(self.sensors, int) or not 1 <= self.sensors <= 15:
            raise ParameterError(f"sensors must be an integer in 1..15, got {self.sensors!r}")
        check_positive("rate", self.rate)
        if not 1.76 <= self.rate <= 512:
            raise ParameterError(f"rate must be in [1.76, 512] Hz, got {self.rate!r}")
        check_bool("realtime", self.realtime)
        check_positive("loop_duration", self.loop_duration)
        check_positive("field_ut", self.field_ut)
        check_number("wakeup_timeout", self.wakeup_timeout)
        if not isinstance(self.counter_start, int) or not 0 <= self.counter_start <= 0xFFFF:
            raise ParameterError(f"counter_start must be in 0..65535, got {self.counter_start!r}")
        if self.session_counter is not None and (
                not isinstance(self.session_counter, int) or not 0 <= self.session_counter <= 0xFFFF):
            raise ParameterError(f"session_counter must be in 0..65535 or None, got {self.session_counter!r}")
        if not isinstance(self.ack_delay_samples, int) or self.ack_delay_samples < 0:
            raise ParameterError(f"ack_delay_samples must be an integer >= 0, got {self.ack_delay_samples!r}")
        if self.baudrate not in set(BAUD_CODES.values()):
            raise ParameterError(f"baudrate {self.baudrate!r} has no Xbus code")

    def open_pty(self) -> str:
        """Create the pseudo-terminal; return the path a client opens (idempotent)."""
        if getattr(self, "_master", None) is not None:
            return self._path
        self._validate()
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master: int | None = master
        self._slave: int | None = slave
        self._path = os.ttyname(slave)
        self._init_state()
        return self._path

    @property
    def path(self) -> str:
        """The pseudo-terminal path (after :meth:`open_pty`)."""
        return self._path

    def _init_state(self) -> None:
        self._lock = threading.Lock()
        self._faults: list[Fault] = []
        self._stop = threading.Event()
        self._changed = threading.Condition()
        self._closed_event = threading.Event()
        self._thread: threading.Thread | None = None
        self.sent_samples: list[SentSample] = []
        self.received: list[Message] = []
        self.errors_sent: list[tuple[int, int, int]] = []  # (request mid, bid, code)
        self.state = "off"
        self.closed = False
        self.exception: BaseException | None = None
        self._parser = StreamParser()
        self._out = bytearray()
        self._index = 0
        self._motion_start = 0
        self._counter = self.counter_start
        self._pending_baud = self.baudrate
        self._drop = 0
        self._corrupt = 0
        self._stall_until = 0.0
        self._pending_config_ack: int | None = None
        #: Sample index (as in ``at_sample``) at which the first measurement a client
        #: asked for (GoToMeasurement) began; ``None`` before.
        self.session_start: int | None = None
        self._motion_cache: dict[float, _Motion] = {}
        n = self.sensors
        if n == 1:
            self.devices = [EmulatedDevice(BID_MASTER, MTX_DID_BASE, "forearm")]
        else:
            self.devices = [
                EmulatedDevice(i + 1, MTX_DID_BASE + 0x11 * (i + 1), _SENSOR_ORDER_TWO[i % 2])
                for i in range(n)
            ]
        self.master_did = MTX_DID_BASE if n == 1 else XM_DID
        self._factory_defaults()

    def _factory_defaults(self) -> None:
        self.period = period_from_rate(self.rate)
        self.skip_factor = 0
        self.error_mode = 1
        for d in self.devices:
            d.mode = DEFAULT_MODE
            # behind an Xbus Master the MTs carry no counter of their own (the XM adds one)
            d.settings = DEFAULT_SETTINGS if self.sensors == 1 else 0

    @property
    def is_xbus_master(self) -> bool:
        return self.sensors > 1

    # ------------------------------------------------------------------ motion

    def _get_motion(self) -> _Motion:
        rate = rate_from_period(self.period)
        m = self._motion_cache.get(rate)
        if m is not None:
            return m
        from ..sources.synthetic import apply_sensor_model, make_motion, simulate_ideal

        ideal = simulate_ideal(
            make_motion(self.motion), rate=rate, duration=self.loop_duration, field_ut=self.field_ut
        )
        rec = apply_sensor_model(ideal, self.sensor_model, np.random.default_rng(self.seed))
        m = _Motion(rate=rate, n=rec.n_samples)
        for seg, imu in rec.sensors.items():
            m.acc[seg] = imu.acc
            m.gyr[seg] = imu.gyr
            m.mag[seg] = imu.mag / self.field_ut
            m.q[seg] = quat.canonical(
                quat.multiply(Q_DEVICE_FROM_ENU, rec.truth.sensor_orientations[seg])
            )
        self._motion_cache[rate] = m
        return m

    def _sample_values(self, dev: EmulatedDevice, k: int) -> tuple[SensorSample, dict[str, np.ndarray]]:
        m = self._get_motion()
        i = k % m.n
        seg = dev.segment
        acc, gyr, mag, q = m.acc[seg][i], m.gyr[seg][i], m.mag[seg][i], m.q[seg][i]
        values = {"acc": acc, "gyr": gyr, "mag": mag, "quaternion": q}
        r = quat.to_matrix(q)
        euler = np.degrees(quat.to_euler_zyx(q))
        raw = tuple(
            int(np.clip(32768 + v * s, 0, 65535))
            for v, s in zip(np.concatenate([acc, gyr, mag, [25.0]]), [400] * 3 + [2000] * 3 + [8000] * 3 + [100])
        )
        sample = SensorSample(
            acc=tuple(acc), gyr=tuple(gyr), mag=tuple(mag), temperature=25.0,
            quaternion=tuple(q), euler=tuple(euler), matrix=tuple(tuple(row) for row in r),
            aux=(0, 0), raw=raw, counter=self._counter,
        )
        return sample, values

    def _mtdata_payload(self) -> tuple[bytes, tuple[dict[str, np.ndarray], ...]]:
        samples, values = [], []
        for d in self.devices:
            s, v = self._sample_values(d, self._index - self._motion_start)
            samples.append(s)
            values.append(v)
        configs = [d.output for d in self.devices]
        bus = self.is_xbus_master
        packet = MtDataPacket(tuple(samples), self._counter if bus else None)
        return encode_mtdata(packet, configs, bus=bus), tuple(values)

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> Self:
        """Open the pty if needed and run the device (power-up included) on a background thread."""
        self.open_pty()
        if self._thread is not None:
            return self
        self._get_motion()  # simulate before power-up so pacing starts on time
        self._thread = threading.Thread(target=self._run, name="xbus-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the device thread and close the pseudo-terminal (idempotent)."""
        if getattr(self, "_master", None) is None and getattr(self, "_thread", None) is None:
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        self._close_fds()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _close_fds(self) -> None:
        for name in ("_master", "_slave"):
            fd = getattr(self, name, None)
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
                setattr(self, name, None)
        self.closed = True
        self._closed_event.set()
        self._notify()

    def _notify(self) -> None:
        with self._changed:
            self._changed.notify_all()

    def _set_state(self, state: str) -> None:
        self.state = state
        self._notify()

    def wait_closed(self, timeout: float) -> bool:
        """Block until the port is closed (stopped, or the cable pulled); True if it is."""
        return self._closed_event.wait(timeout)

    def wait_until(self, condition: Callable[[Emulator], bool], timeout: float) -> bool:
        """Block until ``condition(self)`` is true or ``timeout`` s pass; its last value.

        The condition is evaluated on the caller's thread after every state change,
        every sample produced and the port closing, so it may read :attr:`state`,
        :attr:`sent_samples`, :attr:`closed`, … (e.g. ``lambda e: e.state == "config"``).
        """
        with self._changed:
            return self._changed.wait_for(lambda: condition(self), timeout)

    # ------------------------------------------------------------------ fault injection

    def _add_fault(self, kind: str, arg: Any, at_sample: int | None) -> Fault:
        fault = Fault(at_sample, kind, arg)
        with self._lock:
            self._faults.append(fault)
        return fault

    def drop_samples(self, n: int, *, at_sample: int | None = None) -> Fault:
        """Do not send the next ``n`` samples (their counters are skipped, as a lost sample would be)."""
        return self._add_fault("drop", n, at_sample)

    def corrupt_checksums(self, n: int, *, at_sample: int | None = None) -> Fault:
        """Send the next ``n`` MTData frames with a wrong checksum byte."""
        return self._add_fault("corrupt", n, at_sample)

    def send_garbage(self, data: bytes, *, at_sample: int | None = None) -> Fault:
        """Write ``data`` raw onto the line."""
        return self._add_fault("garbage", bytes(data), at_sample)

    def stall(self, seconds: float, *, at_sample: int | None = None) -> Fault:
        """Neither send nor answer for ``seconds`` (sampling goes on: counters skip)."""
        return self._add_fault("stall", float(seconds), at_sample)

    def pull_cable(self, *, at_sample: int | None = None) -> Fault:
        """Close the pseudo-terminal, as an unplugged cable (the client's reads fail).

        What is pending on the line is flushed first (for up to 1 s); the returned
        fault counts as applied once the port is closed.
        """
        return self._add_fault("pull", None, at_sample)

    def _apply_faults(self) -> bool:
        """Apply due faults; False when the cable was pulled."""
        with self._lock:
            due = [f for f in self._faults if f.at_sample is None or f.at_sample <= self._index]
            self._faults = [f for f in self._faults if f not in due]
        for f in due:
            f.applied_at = self._index
            if f.kind == "drop":
                self._drop += f.arg
            elif f.kind == "corrupt":
                self._corrupt += f.arg
            elif f.kind == "garbage":
                self._out += f.arg
            elif f.kind == "stall":
                self._stall_until = time.monotonic() + f.arg
            elif f.kind == "pull":
                self._flush(timeout=1.0)
                self._close_fds()
                f._done.set()
                return False
            f._done.set()
        return True

    # ------------------------------------------------------------------ I/O

    def _client_baud(self) -> int | None:
        try:
            attrs = termios.tcgetattr(self._slave)
        except (termios.error, TypeError):
            return None
        return _TERMIOS_BAUD.get(attrs[5])

    def _baud_mismatch(self) -> bool:
        b = self._client_baud()
        return b is not None and b != self.baudrate

    def _send(self, message: Message, *, corrupt: bool = False) -> None:
        frame = bytearray(encode(message))
        if corrupt:
            frame[-1] ^= 0x5A
        if self._baud_mismatch():
            # bytes clocked at the wrong rate arrive as different bytes; never a valid frame
            frame = bytearray((b * 7 + 3) & 0xFF for b in frame)
            frame = bytearray(0xFB if b == 0xFA else b for b in frame)
        self._out += frame

    def _flush(self, timeout: float = 0.0) -> None:
        """Write pending output; wait up to ``timeout`` s for room."""
        end = time.monotonic() + timeout
        while self._out and self._master is not None:
            try:
                n = os.write(self._master, self._out)
                del self._out[:n]
            except BlockingIOError:
                left = end - time.monotonic()
                if left <= 0:
                    return
                select.select([], [self._master], [], min(left, 0.05))
            except OSError:
                self._out.clear()
                return

    def _read_input(self, timeout: float) -> list[Message]:
        if self._master is None:
            return []
        rlist = [self._master]
        wlist = [self._master] if self._out else []
        try:
            r, _, _ = select.select(rlist, wlist, [], max(timeout, 0.0))
        except (OSError, ValueError):
            return []
        if not r:
            return []
        try:
            data = os.read(self._master, 4096)
        except BlockingIOError:
            return []
        except OSError as exc:
            if exc.errno == errno.EIO:
                return []
            raise
        if self._baud_mismatch():
            return []  # the device cannot make sense of bytes at the wrong rate
        msgs = self._parser.feed(data)
        self.received.extend(msgs)
        return msgs

    # ------------------------------------------------------------------ main loop

    def _run(self) -> None:
        try:
            self._power_up()
            next_t = time.monotonic()
            while not self._stop.is_set() and self._master is not None:
                if not self._apply_faults():
                    return
                now = time.monotonic()
                if now < self._stall_until:
                    time.sleep(min(0.01, self._stall_until - now))
                    if self.state == "measurement" and self.realtime:
                        # sampling continues during a stall: counters skip
                        while next_t <= time.monotonic():
                            self._advance(send=False)
                            next_t += self._out_period
                    continue
                streaming = self.state == "measurement" and self.skip_factor != 0xFFFF
                if streaming and self.realtime:
                    wait = next_t - time.monotonic()
                elif streaming:
                    wait = 0.0 if not self._out else 0.01
                else:
                    wait = 0.02
                for msg in self._read_input(wait):
                    self._handle(msg)
                if self._master is None:
                    return
                if self.state == "measurement" and self.skip_factor != 0xFFFF:
                    if not self.realtime:
                        if not self._out:
                            self._advance(send=True)
                    elif time.monotonic() >= next_t:
                        self._advance(send=True)
                        next_t += self._out_period
                        if next_t < time.monotonic() - 1.0:
                            next_t = time.monotonic()
                else:
                    next_t = time.monotonic()
                self._flush(timeout=0.0 if self.realtime else 0.05)
        except BaseException as exc:  # pragma: no cover - surfaced to tests via .exception
            self.exception = exc
        finally:
            if self._stop.is_set():
                self._flush(timeout=0.2)

    @property
    def _out_period(self) -> float:
        return 1.0 / rate_from_period(self.period, self.skip_factor)

    def _power_up(self) -> None:
        self.baudrate = self._pending_baud
        self._set_state("wakeup")
        self._send(Message(BID_MASTER, MID.WakeUp))
        self._flush(timeout=0.2)
        end = time.monotonic() + self.wakeup_timeout
        while time.monotonic() < end and not self._stop.is_set():
            for msg in self._read_input(end - time.monotonic()):
                if msg.mid == MID.WakeUpAck:
                    self._set_state("config")
                    return
        # no WakeUpAck: send the Configuration, then measure with the stored settings
        self._send(self._configuration().to_message())
        self._enter_measurement()

    def _enter_measurement(self) -> None:
        self._set_state("measurement")
        self._get_motion()
        # the motion restarts with its still period whenever measurement starts, as
        # a subject holds the starting pose when a recording begins
        self._motion_start = self._index

    def _advance(self, *, send: bool) -> None:
        """Produce one sample (and send it unless dropped)."""
        payload, values = self._mtdata_payload()
        configs = [d.output for d in self.devices]
        packet = decode_mtdata(payload, configs, bus=self.is_xbus_master)
        dropped = not send or self._drop > 0
        if send and self._drop > 0:
            self._drop -= 1
        corrupt = not dropped and self._corrupt > 0
        if not dropped:
            if corrupt:
                self._corrupt -= 1
            self._send(Message(BID_MASTER, MID.MTData, payload), corrupt=corrupt)
        self.sent_samples.append(SentSample(self._index, self._counter, values, packet, dropped, corrupt))
        self._index += 1
        self._counter = (self._counter + 1) & 0xFFFF
        if self._pending_config_ack is not None and not dropped:
            self._pending_config_ack -= 1
            if self._pending_config_ack <= 0:
                self._pending_config_ack = None
                self.state = "config"
                self._send(Message(BID_MASTER, MID.GoToConfigAck))
        self._notify()

    # ------------------------------------------------------------------ protocol

    def _configuration(self) -> Configuration:
        devs = tuple(
            DeviceConfig(d.did, d.output.payload_size, d.mode, d.settings) for d in self.devices
        )
        return Configuration(master_did=self.master_did, period=self.period,
                             skip_factor=self.skip_factor, devices=devs)

    def _error(self, request: Message, code: int) -> None:
        self.errors_sent.append((request.mid, request.bid, code))
        if self.is_xbus_master:
            self._send(error_message(code, BID_MASTER, failing_bid=request.bid))
        else:
            self._send(error_message(code, BID_MASTER))

    def _ack(self, request: Message, data: bytes = b"") -> None:
        self._send(Message(request.bid, (request.mid + 1) & 0xFF, data))

    def _device(self, bid: int) -> EmulatedDevice | None:
        for d in self.devices:
            if d.bid == bid:
                return d
        return None

    def _handle(self, msg: Message) -> None:
        mid, bid, _data = msg.mid, msg.bid, msg.data
        if self.state == "wakeup":
            return
        if mid == MID.WakeUpAck:
            return
        if mid == MID.GoToConfig:
            if self.state == "measurement" and self.skip_factor != 0xFFFF and self.ack_delay_samples:
                if self._pending_config_ack is None:
                    self._pending_config_ack = self.ack_delay_samples
            else:
                self._set_state("config")
                self._ack(msg)
            return
        if mid == MID.Reset:
            self._ack(msg)
            self._flush(timeout=0.2)
            self._pending_config_ack = None
            self._power_up()
            return
        if self.state == "measurement" and mid not in _ALWAYS_ALLOWED:
            self._error(msg, ErrorCode.InvalidMessage)
            return
        if mid == MID.ReqData:
            if self.state != "measurement":
                self._error(msg, ErrorCode.InvalidMessage)
            else:
                self._advance(send=True)
            return
        master = bid == BID_MASTER
        dev = self._device(bid)
        if not master and dev is None:
            self._error(msg, ErrorCode.InvalidMessage)
            return
        # messages for the master (stand-alone MT or the Xbus Master itself)
        if master:
            if self._handle_master(msg):
                return
            if self.is_xbus_master:
                self._error(msg, ErrorCode.InvalidMessage)
                return
            dev = self.devices[0]
        if dev is None or not self._handle_mt(msg, dev):
            self._error(msg, ErrorCode.InvalidMessage)

    def _handle_master(self, msg: Message) -> bool:
        """Messages addressed to BID 0xFF; False if it is an MT-level message."""
        mid, data = msg.mid, msg.data
        xm = self.is_xbus_master
        if mid == MID.GoToMeasurement:
            if xm and mtdata_length([d.output for d in self.devices], bus=True) > 255:
                self._error(msg, ErrorCode.DataTooLong)
                return True
            self._get_motion()
            self._ack(msg)
            self._enter_measurement()
            if self.session_start is None:
                self.session_start = self._index
                if self.session_counter is not None:
                    self._counter = self.session_counter
        elif mid == MID.ReqDID:
            self._ack(msg, struct.pack(">I", self.master_did))
        elif mid == MID.ReqProductCode and xm:
            self._ack(msg, _XM_PRODUCT.ljust(20).encode())
        elif mid == MID.ReqFWRev and xm:
            self._ack(msg, bytes(_XM_FIRMWARE))
        elif mid == MID.InitBus:
            if not xm:
                self._error(msg, ErrorCode.InvalidMessage)
            else:
                self._ack(msg, b"".join(struct.pack(">I", d.did) for d in self.devices))
        elif mid == MID.ReqConfiguration:
            self._ack(msg, self._configuration().to_payload())
        elif mid == MID.ReqPeriod:
            if not data:
                self._ack(msg, struct.pack(">H", self.period))
            elif len(data) != 2:
                self._error(msg, ErrorCode.InvalidParameter)
            else:
                (p,) = struct.unpack(">H", data)
                if p < 225:
                    self._error(msg, ErrorCode.InvalidPeriod)
                else:
                    self.period = p
                    self._ack(msg)
        elif mid == MID.ReqOutputSkipFactor:
            if xm:
                self._error(msg, ErrorCode.InvalidMessage)  # the XM has no skip factor
            elif not data:
                self._ack(msg, struct.pack(">H", self.skip_factor))
            elif len(data) != 2:
                self._error(msg, ErrorCode.InvalidParameter)
            else:
                (self.skip_factor,) = struct.unpack(">H", data)
                self._ack(msg)
        elif mid == MID.ReqBaudrate:
            if not data:
                code = next(c for c, b in BAUD_CODES.items() if b == self._pending_baud)
                self._ack(msg, bytes((code,)))
            elif len(data) != 1 or data[0] not in BAUD_CODES or data[0] in (0x03, 0x06, 0x08):
                self._error(msg, ErrorCode.BaudrateOutOfRange)
            else:
                self._pending_baud = BAUD_CODES[data[0]]
                self._ack(msg)
        elif mid == MID.ReqErrorMode:
            if not data:
                self._ack(msg, struct.pack(">H", self.error_mode))
            elif len(data) != 2 or struct.unpack(">H", data)[0] > 3:
                self._error(msg, ErrorCode.InvalidParameter)
            else:
                (self.error_mode,) = struct.unpack(">H", data)
                self._ack(msg)
        elif mid == MID.RestoreFactoryDef:
            self._factory_defaults()
            self._pending_baud = 115200
            self._ack(msg)
        elif mid == MID.ReqDataLength and xm:
            self._ack(msg, struct.pack(">H", mtdata_length([d.output for d in self.devices], bus=True)))
        else:
            return False
        return True

    def _handle_mt(self, msg: Message, dev: EmulatedDevice) -> bool:
        mid, data = msg.mid, msg.data
        if mid == MID.ReqDID:
            self._ack(msg, struct.pack(">I", dev.did))
        elif mid == MID.ReqProductCode:
            self._ack(msg, _MTX_PRODUCT.ljust(20).encode())
        elif mid == MID.ReqFWRev:
            self._ack(msg, bytes(_MTX_FIRMWARE))
        elif mid == MID.ReqDataLength:
            self._ack(msg, struct.pack(">H", dev.output.payload_size))
        elif mid == MID.ReqOutputMode:
            if not data:
                self._ack(msg, struct.pack(">H", dev.mode))
            elif len(data) != 2 or not self._valid_output(struct.unpack(">H", data)[0], dev.settings):
                self._error(msg, ErrorCode.InvalidParameter)
            else:
                (dev.mode,) = struct.unpack(">H", data)
                self._ack(msg)
        elif mid == MID.ReqOutputSettings:
            if not data:
                self._ack(msg, struct.pack(">I", dev.settings))
            elif len(data) != 4 or not self._valid_output(dev.mode, struct.unpack(">I", data)[0]):
                self._error(msg, ErrorCode.InvalidParameter)
            else:
                (dev.settings,) = struct.unpack(">I", data)
                self._ack(msg)
        else:
            return False
        return True

    @staticmethod
    def _valid_output(mode: int, settings: int) -> bool:
        try:
            OutputConfig(mode, settings)
        except ParameterError:
            return False
        return True
