"""Orientation estimators: one sensor's gyro/acc(/mag) samples in, orientation out."""

from .base import Estimator

__all__ = ["Estimator"]
