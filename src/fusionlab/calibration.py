"""Initial orientations for estimators.

By default every estimator in a comparison starts from the same orientation, the
one the trial's initial still period gives (the paper's "segmentation
calibration"): inclination from the mean accelerometer reading and heading from the
mean magnetometer reading over the still samples (TRIAD, ENU: the horizontal part
of the field points north). Without a magnetometer the heading is set to yaw 0.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from . import quaternion as quat
from .errors import InputDataError
from .recording import ImuData

FloatArray = NDArray[np.float64]


def static_orientation(imu: ImuData, n_static: int, *, use_magnetometer: bool = True) -> FloatArray:
    """Sensor→ENU orientation from the first ``n_static`` (still) samples.

    Parameters
    ----------
    imu:
        The sensor's data (acc m/s², mag µT).
    n_static:
        Number of still samples at the start (at least 1; 1 means "the first sample").
    use_magnetometer:
        Use the mean magnetometer reading for heading when the sensor has one.
    """
    if n_static < 1:
        raise InputDataError("a static calibration needs at least one sample")
    n = min(n_static, len(imu))
    up = imu.acc[:n].mean(axis=0)
    north = imu.mag[:n].mean(axis=0) if (use_magnetometer and imu.mag is not None) else None
    return quat.from_two_vectors(up, north)


def accelerometer_orientation(imu: ImuData) -> FloatArray:
    """Inclination from the first accelerometer sample alone, yaw 0."""
    return quat.from_two_vectors(imu.acc[0], None)
