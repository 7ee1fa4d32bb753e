"""Legacy MTData (MID 0x32) payloads of an MTx and of an Xbus Master (xbus.md §5, §6.2).

A legacy MTData payload is not self-describing: its layout follows from the output
mode (uint16) and output settings (uint32) the device was configured with.
:class:`OutputConfig` holds that pair, validates it for an MTi/MTx and computes the
per-sensor layout and size; :func:`decode_mtdata` turns a payload into an
:class:`MtDataPacket` of :class:`SensorSample`; :func:`encode_mtdata` is its exact
inverse (an emulator produces byte-exact packets with it).

Values are returned **as the device delivers them** — no conversion to fusionlab's
frames or units happens here (that is the source layer's job):

* ``acc`` — specific force, m/s², sensor frame S (≈ +9.81 on z when level at rest).
* ``gyr`` — rate of turn, rad/s, sensor frame S.
* ``mag`` — magnetic field in the MTx's **arbitrary units, normalised to the
  earth-field strength at calibration** (|mag| ≈ 1 where calibrated); there is no
  defined µT conversion.
* ``temperature`` — °C (the standard assumption; unit not confirmed by a source).
* ``quaternion`` — ``(q0, q1, q2, q3)``, scalar first, exactly as sent: q_GS, rotating
  sensor-frame vectors into the device's global frame G. G is the MTx's own
  earth frame (MT0100P: x towards local magnetic north, z up; not ENU).
* ``euler`` — (roll, pitch, yaw) in **degrees**, aerospace sequence (yaw about Z,
  pitch about Y', roll about X'').
* ``matrix`` — R_GS as 3 rows. The device sends the 9 values column by column
  (a, b, c, d, … = R[0][0], R[1][0], R[2][0], R[0][1], …); decoding transposes
  that into rows and encoding transposes back.
* ``aux`` — analog inputs (uint16 each), ``raw`` — 10 uint16 ADC counts
  (acc xyz, gyr xyz, mag xyz, temperature), ``counter`` — uint16 sample counter.

Numbers come out as Python floats equal to the transmitted float32 (or 12.20
fixed-point) value; encoding rounds to float32 (or to the nearest 2^-20).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import IntFlag

import numpy as np

from ..errors import ParameterError
from .codec import XbusError

__all__ = [
    "FIXED_POINT_SCALE",
    "CounterReport",
    "CounterTracker",
    "MtDataError",
    "MtDataPacket",
    "OutputConfig",
    "OutputMode",
    "OutputSettings",
    "SensorSample",
    "decode_mtdata",
    "encode_mtdata",
    "mtdata_length",
    "unwrap_counter",
]

FIXED_POINT_SCALE = 1 << 20
"""12.20 fixed point: value = int32 / 2^20."""


class OutputMode(IntFlag):
    """SetOutputMode bits (xbus.md §5.1) that an MTi/MTx supports."""

    TEMPERATURE = 0x0001
    CALIBRATED = 0x0002
    ORIENTATION = 0x0004
    AUXILIARY = 0x0008
    RAW = 0x4000


class OutputSettings(IntFlag):
    """SetOutputSettings bits (xbus.md §5.2) that an MTi/MTx supports."""

    SAMPLE_COUNTER = 0x00000001
    EULER = 0x00000004
    MATRIX = 0x00000008
    NO_ACC = 0x00000010
    NO_GYR = 0x00000020
    NO_MAG = 0x00000040
    FIXED_POINT = 0x00000100
    NO_AIN1 = 0x00000400
    NO_AIN2 = 0x00000800


_MODE_KNOWN_UNSUPPORTED = {
    0x0010: "position (MTi-G only)",
    0x0020: "velocity (MTi-G only)",
    0x0800: "status (MTi-G only)",
    0x1000: "raw GPS/pressure (MTi-G only)",
    0x8000: "MT9 compatibility mode",
}


class MtDataError(XbusError):
    """An MTData payload that does not match the configured output (``offset`` in the payload)."""


@dataclass(frozen=True)
class OutputConfig:
    """Output mode and settings of one MT, validated for an MTi/MTx.

    Parameters
    ----------
    mode:
        SetOutputMode value (uint16): bits 0 temperature, 1 calibrated, 2 orientation,
        3 auxiliary, 14 raw (raw excludes every other output).
    settings:
        SetOutputSettings value (uint32): bits 1–0 timestamp (0 none, 1 sample counter),
        3–2 orientation (0 quaternion, 1 Euler, 2 matrix), 4/5/6 disable acc/gyr/mag,
        9–8 data format (0 float32, 1 fixed 12.20), 10/11 disable AIN1/AIN2.

    Raises
    ------
    ParameterError
        Unknown, reserved or MTi-G-only bits; raw combined with other outputs;
        UTC time stamps, orientation mode 3, 16.32 or double formats (not on an MTx).
    """

    mode: int
    settings: int

    def __post_init__(self) -> None:
        mode, settings = self.mode, self.settings
        if isinstance(mode, bool) or not isinstance(mode, int) or not 0 <= mode <= 0xFFFF:
            raise ParameterError(f"output mode must be an integer in [0, 0xFFFF], got {mode!r}")
        if (
            isinstance(settings, bool)
            or not isinstance(settings, int)
            or not 0 <= settings <= 0xFFFFFFFF
        ):
            raise ParameterError(
                f"output settings must be an integer in [0, 0xFFFFFFFF], got {settings!r}"
            )
        for bit, what in _MODE_KNOWN_UNSUPPORTED.items():
            if mode & bit:
                raise ParameterError(
                    f"output mode 0x{mode:04X}: bit 0x{bit:04X} ({what}) is not supported on an MTx"
                )
        unknown = mode & ~int(sum(OutputMode))
        if unknown:
            raise ParameterError(f"output mode 0x{mode:04X} has unknown bits 0x{unknown:04X}")
        if mode & OutputMode.RAW and mode & ~OutputMode.RAW:
            raise ParameterError(
                f"output mode 0x{mode:04X}: raw inertial data (0x4000) cannot be combined with other outputs"
            )
        ts = settings & 0x3
        if ts == 2:
            raise ParameterError(
                f"output settings 0x{settings:08X}: UTC time stamps are MTi-G only"
            )
        if ts == 3:
            raise ParameterError(f"output settings 0x{settings:08X}: timestamp mode 3 is undefined")
        if (settings >> 2) & 0x3 == 3:
            raise ParameterError(
                f"output settings 0x{settings:08X}: orientation mode 3 is undefined"
            )
        fmt = (settings >> 8) & 0x3
        if fmt > 1:
            raise ParameterError(
                f"output settings 0x{settings:08X}: data format {fmt} "
                f"({'fixed 16.32' if fmt == 2 else 'float64'}) is not supported on an MTx"
            )
        unknown = settings & ~int(sum(OutputSettings))
        if unknown:
            raise ParameterError(
                f"output settings 0x{settings:08X} has reserved or unsupported bits 0x{unknown:08X}"
            )

    # ------------------------------------------------------------------ layout

    @property
    def sample_counter(self) -> bool:
        """True when a uint16 sample counter ends the block."""
        return bool(self.settings & OutputSettings.SAMPLE_COUNTER)

    @property
    def fixed_point(self) -> bool:
        """True for 12.20 fixed point, False for float32."""
        return bool(self.settings & OutputSettings.FIXED_POINT)

    @property
    def orientation_mode(self) -> str | None:
        """``"quaternion"``, ``"euler"``, ``"matrix"`` or ``None`` (no orientation output)."""
        if not self.mode & OutputMode.ORIENTATION:
            return None
        return ("quaternion", "euler", "matrix")[(self.settings >> 2) & 0x3]

    @property
    def fields(self) -> tuple[tuple[str, int], ...]:
        """The block layout: ``(field name, number of values)`` in transmission order.

        Names: ``raw`` (10 uint16), ``temperature`` (1), ``acc``/``gyr``/``mag`` (3),
        ``quaternion`` (4), ``euler`` (3), ``matrix`` (9), ``aux`` (1–2 uint16),
        ``counter`` (1 uint16).
        """
        out: list[tuple[str, int]] = []
        m, s = self.mode, self.settings
        if m & OutputMode.RAW:
            out.append(("raw", 10))
        if m & OutputMode.TEMPERATURE:
            out.append(("temperature", 1))
        if m & OutputMode.CALIBRATED:
            for name, bit in (
                ("acc", OutputSettings.NO_ACC),
                ("gyr", OutputSettings.NO_GYR),
                ("mag", OutputSettings.NO_MAG),
            ):
                if not s & bit:
                    out.append((name, 3))
        orient = self.orientation_mode
        if orient is not None:
            out.append((orient, {"quaternion": 4, "euler": 3, "matrix": 9}[orient]))
        if m & OutputMode.AUXILIARY:
            n = int(not s & OutputSettings.NO_AIN1) + int(not s & OutputSettings.NO_AIN2)
            if n:
                out.append(("aux", n))
        if self.sample_counter:
            out.append(("counter", 1))
        return tuple(out)

    @property
    def payload_size(self) -> int:
        """Bytes this MT contributes to an MTData payload (4 per real value, 2 per uint16)."""
        return sum(n * (2 if name in ("raw", "aux", "counter") else 4) for name, n in self.fields)

    def __repr__(self) -> str:
        return f"OutputConfig(mode=0x{self.mode:04X}, settings=0x{self.settings:08X})"


_Vec = tuple[float, ...]


@dataclass(frozen=True)
class SensorSample:
    """One MT's block of an MTData message, in the device's units and frames (see module docstring).

    Fields absent from the configured output are ``None``.

    Attributes
    ----------
    acc:
        (3,) m/s², sensor frame.
    gyr:
        (3,) rad/s, sensor frame.
    mag:
        (3,) arbitrary units normalised to the earth field, sensor frame.
    temperature:
        °C.
    quaternion:
        (4,) q_GS scalar first (w, x, y, z), sensor → device global frame.
    euler:
        (3,) roll, pitch, yaw in degrees.
    matrix:
        (3, 3) R_GS as a tuple of rows.
    aux:
        Analog inputs (uint16), AIN1 first.
    raw:
        (10,) uint16 ADC counts: acc xyz, gyr xyz, mag xyz, temperature.
    counter:
        uint16 sample counter.
    """

    acc: _Vec | None = None
    gyr: _Vec | None = None
    mag: _Vec | None = None
    temperature: float | None = None
    quaternion: _Vec | None = None
    euler: _Vec | None = None
    matrix: tuple[_Vec, _Vec, _Vec] | None = None
    aux: tuple[int, ...] | None = None
    raw: tuple[int, ...] | None = None
    counter: int | None = None


@dataclass(frozen=True)
class MtDataPacket:
    """A decoded MTData message.

    Attributes
    ----------
    samples:
        One :class:`SensorSample` per MT, in bus order (one for a stand-alone MTx).
    bus_counter:
        The Xbus Master's leading uint16 sample counter (``None`` for a stand-alone MT).
    """

    samples: tuple[SensorSample, ...]
    bus_counter: int | None = None

    @property
    def counter(self) -> int | None:
        """The packet's sample counter: the bus counter, else the first sensor's counter."""
        if self.bus_counter is not None:
            return self.bus_counter
        return self.samples[0].counter if self.samples else None


def _configs(configs: OutputConfig | Sequence[OutputConfig], bus: bool) -> tuple[OutputConfig, ...]:
    if isinstance(configs, OutputConfig):
        configs = (configs,)
    configs = tuple(configs)
    if not configs:
        raise XbusError("at least one OutputConfig is needed")
    for c in configs:
        if not isinstance(c, OutputConfig):
            raise XbusError(f"expected OutputConfig, got {type(c).__name__}")
    if not bus and len(configs) != 1:
        raise XbusError(
            f"{len(configs)} output configurations given for a stand-alone MT; pass bus=True for Xbus Master data"
        )
    return configs


def mtdata_length(configs: OutputConfig | Sequence[OutputConfig], *, bus: bool = False) -> int:
    """Expected MTData payload length: the block size, or 2 + Σ block sizes for Xbus Master data."""
    cs = _configs(configs, bus)
    return (2 if bus else 0) + sum(c.payload_size for c in cs)


def _decode_block(
    data: bytes, pos: int, config: OutputConfig, index: int
) -> tuple[SensorSample, int]:
    real = ">%di" if config.fixed_point else ">%df"
    values: dict[str, object] = {}
    for name, n in config.fields:
        if name in ("raw", "aux", "counter"):
            vals = struct.unpack_from(f">{n}H", data, pos)
            pos += 2 * n
            values[name] = vals[0] if name == "counter" else tuple(vals)
            continue
        raw = struct.unpack_from(real % n, data, pos)
        pos += 4 * n
        vals = tuple(v / FIXED_POINT_SCALE for v in raw) if config.fixed_point else tuple(raw)
        if name == "temperature":
            values[name] = vals[0]
        elif name == "matrix":
            values[name] = tuple(tuple(vals[col * 3 + row] for col in range(3)) for row in range(3))
        else:
            values[name] = vals
    return SensorSample(**values), pos  # type: ignore[arg-type]


def decode_mtdata(
    data: bytes, configs: OutputConfig | Sequence[OutputConfig], *, bus: bool = False
) -> MtDataPacket:
    """Decode a legacy MTData payload.

    Parameters
    ----------
    data:
        The MTData (0x32) payload.
    configs:
        The output configuration of the MT (stand-alone), or of each MT in bus
        order (``bus=True``).
    bus:
        Xbus Master data: a leading uint16 counter, then one block per MT.

    Raises
    ------
    MtDataError
        The payload length is not the one the configuration implies; the message
        names the expected and actual length and the byte offset where they part.
    """
    cs = _configs(configs, bus)
    data = bytes(data)
    expected = mtdata_length(cs, bus=bus)
    if len(data) != expected:
        layout = " + ".join(
            (["2 (bus counter)"] if bus else []) + [f"{c.payload_size} ({c!r})" for c in cs]
        )
        raise MtDataError(
            f"MTData payload is {len(data)} bytes but the configured output needs {expected} = {layout}; "
            f"mismatch from payload byte {min(len(data), expected)}",
            offset=min(len(data), expected),
            hint="the device configuration changed or is not the one assumed; re-read the Configuration",
        )
    pos = 0
    bus_counter = None
    if bus:
        (bus_counter,) = struct.unpack_from(">H", data, 0)
        pos = 2
    samples = []
    for i, c in enumerate(cs):
        s, pos = _decode_block(data, pos, c, i)
        samples.append(s)
    return MtDataPacket(tuple(samples), bus_counter)


def _encode_real(name: str, values: Iterable[float], fixed: bool, index: int) -> bytes:
    vals = [float(v) for v in values]
    if fixed:
        ints = []
        for v in vals:
            if not np.isfinite(v):
                raise MtDataError(
                    f"sensor {index}: {name} value {v!r} cannot be sent as 12.20 fixed point"
                )
            i = round(v * FIXED_POINT_SCALE)
            if not -(2**31) <= i < 2**31:
                raise MtDataError(
                    f"sensor {index}: {name} value {v!r} is outside the 12.20 fixed-point range [-2048, 2048)"
                )
            ints.append(i)
        return struct.pack(f">{len(ints)}i", *ints)
    try:
        return struct.pack(f">{len(vals)}f", *vals)
    except OverflowError:
        raise MtDataError(f"sensor {index}: {name} values {vals!r} overflow float32") from None


def _encode_block(sample: SensorSample, config: OutputConfig, index: int) -> bytes:
    parts = []
    for name, n in config.fields:
        value = getattr(sample, name)
        if value is None:
            raise MtDataError(
                f"sensor {index}: the configured output {config!r} needs '{name}', the sample has none"
            )
        if name == "counter" or name == "temperature":
            value = (value,)
        elif name == "matrix":
            rows = [tuple(r) for r in value]
            if len(rows) != 3 or any(len(r) != 3 for r in rows):
                raise MtDataError(f"sensor {index}: matrix must be 3×3")
            value = tuple(rows[row][col] for col in range(3) for row in range(3))
        value = tuple(value)
        if len(value) != n:
            raise MtDataError(f"sensor {index}: '{name}' needs {n} values, got {len(value)}")
        if name in ("raw", "aux", "counter"):
            try:
                parts.append(struct.pack(f">{n}H", *(int(v) for v in value)))
            except struct.error:
                raise MtDataError(
                    f"sensor {index}: '{name}' values {value!r} must be integers in [0, 65535]"
                ) from None
        else:
            parts.append(_encode_real(name, value, config.fixed_point, index))
    return b"".join(parts)


def encode_mtdata(
    packet: MtDataPacket | SensorSample,
    configs: OutputConfig | Sequence[OutputConfig],
    *,
    bus: bool = False,
) -> bytes:
    """The MTData payload for ``packet`` under ``configs`` — the inverse of :func:`decode_mtdata`.

    Parameters
    ----------
    packet:
        An :class:`MtDataPacket` (or a single :class:`SensorSample` for a stand-alone MT).
        With ``bus=True`` its ``bus_counter`` must be set; fields not in the
        configured output are ignored, fields in it must be present.
    configs, bus:
        As for :func:`decode_mtdata`.

    Raises
    ------
    MtDataError
        A configured field missing, a wrong number of samples or values, a value
        out of the format's range.
    """
    cs = _configs(configs, bus)
    if isinstance(packet, SensorSample):
        packet = MtDataPacket((packet,))
    if len(packet.samples) != len(cs):
        raise MtDataError(
            f"{len(packet.samples)} sensor samples for {len(cs)} output configurations"
        )
    head = b""
    if bus:
        if packet.bus_counter is None:
            raise MtDataError("Xbus Master data needs the packet's bus_counter")
        if not 0 <= packet.bus_counter <= 0xFFFF:
            raise MtDataError(f"bus_counter must be in [0, 65535], got {packet.bus_counter!r}")
        head = struct.pack(">H", packet.bus_counter)
    return head + b"".join(
        _encode_block(s, c, i) for i, (s, c) in enumerate(zip(packet.samples, cs))
    )


# --------------------------------------------------------------------------- sample counters


@dataclass(frozen=True)
class CounterReport:
    """Result of :func:`unwrap_counter`.

    Attributes
    ----------
    unwrapped:
        (N,) int64, the counters made monotonic across 65535 → 0 wraps (first = as received).
    gaps:
        ``(index, missing)`` pairs: before sample ``index`` this many samples were lost.
    repeats:
        Indices of samples whose counter equals the previous one (duplicates).
    """

    unwrapped: np.ndarray
    gaps: tuple[tuple[int, int], ...]
    repeats: tuple[int, ...]

    @property
    def missing(self) -> int:
        """Total number of lost samples."""
        return sum(m for _, m in self.gaps)


def unwrap_counter(counters: Sequence[int], *, modulus: int = 65536) -> CounterReport:
    """Unwrap a uint16 sample-counter sequence and report gaps.

    Consecutive counters are assumed to advance by 1 … ``modulus - 1`` (a
    forward step modulo ``modulus``); a step of k > 1 means k - 1 lost samples, a
    step of 0 a repeat. A loss of a whole multiple of ``modulus`` samples cannot
    be seen from the counter alone.
    """
    c = np.asarray(counters, dtype=np.int64)
    if c.ndim != 1:
        raise XbusError("counters must be a 1-D sequence")
    if c.size and (c.min() < 0 or c.max() >= modulus):
        raise XbusError(f"counters must be in [0, {modulus - 1}]")
    if c.size == 0:
        return CounterReport(c.copy(), (), ())
    steps = np.diff(c) % modulus
    unwrapped = np.concatenate(([c[0]], c[0] + np.cumsum(steps)))
    gaps = tuple((int(i) + 1, int(steps[i]) - 1) for i in np.flatnonzero(steps > 1))
    repeats = tuple(int(i) + 1 for i in np.flatnonzero(steps == 0))
    return CounterReport(unwrapped, gaps, repeats)


class CounterTracker:
    """Streaming version of :func:`unwrap_counter` for live data.

    :meth:`update` takes each received counter and returns how many samples
    were lost just before it; :attr:`missing`, :attr:`repeats` and
    :attr:`received` accumulate.
    """

    def __init__(self, modulus: int = 65536):
        self.modulus = modulus
        self.last: int | None = None
        self.unwrapped: int | None = None
        self.missing = 0
        self.repeats = 0
        self.received = 0

    def update(self, counter: int) -> int:
        """Register one counter; return the number of samples lost before it (0 for a repeat)."""
        if not 0 <= counter < self.modulus:
            raise XbusError(f"counter must be in [0, {self.modulus - 1}], got {counter!r}")
        self.received += 1
        if self.last is None:
            self.last = self.unwrapped = counter
            return 0
        step = (counter - self.last) % self.modulus
        self.last = counter
        if step == 0:
            self.repeats += 1
            return 0
        self.unwrapped = (self.unwrapped or 0) + step
        self.missing += step - 1
        return step - 1
