"""Live streams: one instant of several sensors at a time.

A live source (the MTx hardware, its emulator, or a replay paced like hardware)
yields :class:`StreamSample` objects, one per sample instant, in order. Time comes
from the device's sample counter and configured period, not from host arrival
times; gaps are visible as jumps of ``counter`` and counted in ``status``.

Units: gyroscope rad/s, accelerometer m/s² (specific force), magnetometer µT when
the source can convert it, otherwise the device's own normalised units (the
source says which in ``magnetometer_unit``).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .recording import Recording

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SensorReading:
    """One sensor's sample: (3,) arrays in the sensor frame.

    ``orientation`` is the device's own (4,) orientation estimate (w, x, y, z,
    sensor→ENU) when it sends one, else ``None``.
    """

    gyr: FloatArray
    acc: FloatArray
    mag: FloatArray | None = None
    orientation: FloatArray | None = None


@dataclass(frozen=True)
class StreamStatus:
    """Running totals of a stream's health since it started."""

    rate: float
    dropped_samples: int = 0
    checksum_errors: int = 0
    bytes_skipped: int = 0
    magnetometer_unit: str = "uT"


@dataclass(frozen=True)
class StreamSample:
    """One instant: ``time`` (s since the first sample), the unwrapped sample
    ``counter``, the readings per sensor name, and the stream's status."""

    time: float
    counter: int
    sensors: Mapping[str, SensorReading]
    status: StreamStatus = field(default_factory=lambda: StreamStatus(rate=float("nan")))


def stream_from_recording(recording: Recording) -> Iterator[StreamSample]:
    """The samples of a recording as a stream (no pacing), e.g. to replay one live."""
    status = StreamStatus(rate=recording.rate)
    names = list(recording.sensors)
    for k in range(recording.n_samples):
        readings = {}
        for name in names:
            imu = recording.sensors[name]
            readings[name] = SensorReading(imu.gyr[k], imu.acc[k], None if imu.mag is None else imu.mag[k])
        yield StreamSample(float(recording.time[k] - recording.time[0]), k, readings, status)
