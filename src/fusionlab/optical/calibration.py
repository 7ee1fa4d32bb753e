"""Sensor-to-segment and world alignment against a measured reference, without peeking.

An estimator gives each sensor's orientation in its own world frame: ENU with the
heading of its initial orientation, which a 6D filter never corrects and which has
nothing to do with the optical lab's axes. The reference gives each segment's
orientation in the lab frame (z up). Two constant rotations per sensor relate
them, ``q_est(t) ≈ W ⊗ q_seg(t) ⊗ M``: ``W`` about the vertical (both frames share
it: gravity for the filter, the z-up lab for the markers) and the mount ``M``
(sensor → segment). Both are fitted by least squares
(:func:`fusionlab.analysis.alignment.align_frames`, ``world="heading"``) on a set of
samples, and kept fixed for the whole trial:

* ``"reference-window"`` — only the trial's declared calibration window
  (``recording.meta["calibration_window"]``: a static pose, or the first seconds of
  motion). This is what a lab can do: errors are scored after the window, on
  samples the fit never saw.
* ``"reference-trial"`` — every valid sample of the trial. The fit then sees the
  reference at every scored instant; the errors are **optimistic**, like the
  orientation-only ``reference_alignment``, and the tables say so.

The sensor estimates are turned into the lab's world, ``conj(W) ⊗ q_est``, and the
body model calibrates its mounts on the same samples against the measured segment
orientations (:meth:`fusionlab.kinematics.upper_limb.UpperLimb.calibrate` with
``segment_orientations``), which gives the same ``M`` (the least-squares mount
given ``W``). A still window leaves ``W`` and ``M`` entangled (one rotation about
the vertical can go in either): the fit then keeps ``W`` at the identity, and the
reported ``alignment_excitation`` (0 for no rotation, 1 for rotation about a
horizontal axis) says how well the window separated them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .. import quaternion as quat
from ..analysis.alignment import FrameAlignment, align_frames
from ..errors import InputDataError
from ..recording import Recording
from ..scenario.model import SEGMENT_CALIBRATIONS

FloatArray = NDArray[np.float64]

def resolve(mode: str, recording: Recording) -> str:
    """The calibration a run uses: ``"auto"`` is ``"reference-window"`` for a recording
    that declares a calibration window (an optical trial), else ``"starting-pose"``."""
    if mode not in SEGMENT_CALIBRATIONS:
        raise ValueError(f"unknown segment calibration {mode!r}")
    if mode == "auto":
        return "reference-window" if "calibration_window" in recording.meta else "starting-pose"
    return mode


@dataclass(frozen=True, eq=False)
class ReferenceCalibration:
    """What :func:`calibrate_to_reference` found.

    Attributes
    ----------
    mode:
        ``"reference-window"`` or ``"reference-trial"``.
    samples:
        (N,) the samples the rotations were fitted on.
    first:
        First scored sample (the end of the calibration window).
    sensor_orientations:
        sensor -> (N, 4) the estimate turned into the reference's world, ``conj(W) ⊗ q_est``.
    by_segment:
        segment -> the same, keyed by the sensor's segment.
    fits:
        sensor -> the :class:`~fusionlab.analysis.alignment.FrameAlignment`.
    seconds:
        Length of the fit samples' span, s.
    """

    mode: str
    samples: NDArray[np.bool_]
    first: int
    sensor_orientations: Mapping[str, FloatArray]
    by_segment: Mapping[str, FloatArray]
    fits: Mapping[str, FrameAlignment] = field(default_factory=dict)
    seconds: float = 0.0


def calibration_samples(recording: Recording, mode: str) -> tuple[NDArray[np.bool_], int]:
    """(samples to fit on, first scored sample) of a recording for ``mode``."""
    n = recording.n_samples
    window = recording.meta.get("calibration_window")
    if window is not None:
        if (not isinstance(window, (list, tuple)) or len(window) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in window)
                or not 0 <= window[0] < window[1] <= n):
            raise InputDataError(f"recording {recording.name!r}: meta['calibration_window'] must be "
                                 f"[first, stop] sample indices within 0..{n}, got {window!r}")
        start, stop = int(window[0]), int(window[1])
    elif mode == "reference-window":
        raise InputDataError(f"recording {recording.name!r} declares no calibration window "
                             "(meta['calibration_window'])",
                             hint="use segment_calibration = 'starting-pose' or 'reference-trial'")
    else:
        start, stop = 0, recording.static_samples
    samples = np.zeros(n, dtype=bool)
    if mode == "reference-window":
        samples[start:stop] = True
    else:
        samples[:] = True
    truth = recording.truth
    if truth is not None and truth.valid is not None:
        samples &= np.asarray(truth.valid, dtype=bool)
    return samples, max(stop, recording.static_samples)


def calibrate_to_reference(recording: Recording, sensor_q: Mapping[str, FloatArray],
                           mode: str) -> ReferenceCalibration:
    """Fit each sensor's world heading and mount to the reference (module docstring).

    Raises
    ------
    InputDataError
        No reference, a sensor whose segment the reference does not measure, or no
        sample in the calibration window with both.
    """
    truth = recording.truth
    if truth is None:
        raise InputDataError(f"recording {recording.name!r} has no reference to calibrate against")
    samples, first = calibration_samples(recording, mode)
    lab: dict[str, FloatArray] = {}
    by_segment: dict[str, FloatArray] = {}
    fits: dict[str, FrameAlignment] = {}
    for name, q in sensor_q.items():
        placement = recording.sensors[name].placement
        segment = placement.segment if placement is not None else name
        if segment not in truth.segment_orientations:
            have = ", ".join(map(repr, truth.segment_orientations)) or "none"
            raise InputDataError(f"sensor {name!r} is on segment {segment!r}, whose orientation the "
                                 f"reference of {recording.name!r} does not have (it has {have})")
        ref = np.asarray(truth.segment_orientations[segment], dtype=float)
        usable = samples & np.all(np.isfinite(ref), axis=1)
        if not usable.any():
            raise InputDataError(f"recording {recording.name!r}: no sample of the calibration window has a "
                                 f"reference orientation of segment {segment!r}")
        fit = align_frames(q, ref, usable, world="heading", sensor=True)
        turned = quat.multiply(quat.conjugate(fit.q_w), np.asarray(q, dtype=float))
        lab[name] = turned
        by_segment[segment] = turned
        fits[name] = fit
    used = np.flatnonzero(samples)
    seconds = float((used[-1] - used[0] + 1) / recording.rate) if used.size else 0.0
    return ReferenceCalibration(mode, samples, first, lab, by_segment, fits, seconds)
