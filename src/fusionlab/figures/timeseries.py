"""Fig. 3 style: orientation over time, truth against each estimator."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from .. import quaternion as quat
from ..analysis import metrics
from ..errors import InputDataError
from . import (
    TRUTH_COLOR,
    FigureData,
    Margins,
    color_for,
    legend_below,
    legend_columns,
    legend_height,
    line_style_for,
    new_figure,
    suptitle_top,
    text_height,
)

#: The y label of each panel: the ZYX Euler angle and the axis it turns about (short
#: enough for a third of the figure's height).
_AXES = ("roll, about x", "pitch, about y", "yaw, about z")


def _time(time: ArrayLike) -> np.ndarray:
    t = np.asarray(time, dtype=float)
    if t.ndim != 1:
        raise InputDataError(f"time must have shape (N,), got {t.shape}")
    return t


def _quats(name: str, q: ArrayLike, n: int) -> np.ndarray:
    arr = np.asarray(q, dtype=float)
    if arr.shape != (n, 4):
        raise InputDataError(f"{name} must have shape ({n}, 4) to match time, got {arr.shape}")
    return arr


def orientation_over_time(
    time: ArrayLike,
    q_true: ArrayLike,
    estimates: Mapping[str, ArrayLike],
    reference: ArrayLike | None = None,
    *,
    valid: ArrayLike | None = None,
    motion: str | None = None,
    segment: str | None = None,
    title: str | None = None,
) -> FigureData:
    """ZYX Euler angles over time, truth against each estimator (the paper's Fig. 3).

    The angles are those of the rotation from ``reference`` to each orientation, in
    world axes (``q ⊗ conj(reference)``, :func:`fusionlab.analysis.metrics.euler_angles`,
    unwrapped along time) — the same angles the Euler-angle metrics compare. One
    panel per axis (about x, y, z), degrees against seconds.

    Parameters
    ----------
    time:
        (N,) seconds.
    q_true:
        (N, 4) true orientations (w, x, y, z), frame→world (ENU).
    estimates:
        label -> (N, 4) estimated orientations of the same frame; labels name the
        estimators in the legend, in the order given.
    reference:
        (4,) reference orientation, e.g. the segment's starting-pose orientation
        (:meth:`fusionlab.kinematics.upper_limb.UpperLimb.starting_orientations`);
        ``None`` = identity (absolute angles of the frame in ENU).
    valid:
        (N,) booleans: samples where the truth is valid (e.g. ``GroundTruth.valid``;
        optical dropouts). The truth's angles are computed and unwrapped over the
        valid samples only and are NaN (a gap in the line) elsewhere. Default: all.
    motion, segment:
        Named in the title (e.g. ``"elevation"``, ``"upper arm"``).
    title:
        Replaces the generated title.

    Returns
    -------
    :class:`~fusionlab.figures.FigureData` named ``"orientation_over_time"`` with
    ``time`` (N,) s, ``truth`` (N, 3) deg and ``estimate/<label>`` (N, 3) deg; the
    columns are the angles about x, y, z.
    """
    t = _time(time)
    n = t.shape[0]
    q_ref = _quats("q_true", q_true, n)
    if not estimates:
        raise InputDataError("estimates is empty: give at least one label -> (N, 4) array")
    ref0 = quat.IDENTITY if reference is None else np.asarray(reference, dtype=float)
    ok = np.ones(n, dtype=bool) if valid is None else np.asarray(valid)
    if ok.shape != (n,) or ok.dtype != bool:
        raise InputDataError(f"valid must be a boolean array of shape ({n},), got {ok.dtype} {ok.shape}")
    truth = np.full((n, 3), np.nan)
    # unwrapping runs along time, so one NaN sample would spoil every later one
    truth[ok] = np.degrees(metrics.euler_angles(q_ref[ok], ref0))
    data: dict[str, np.ndarray] = {"time": t, "truth": truth}
    for label, q in estimates.items():
        data[f"estimate/{label}"] = np.degrees(
            metrics.euler_angles(_quats(f"estimates[{label!r}]", q, n), ref0)
        )

    labels = ["truth", *estimates]
    # the legend goes below the plots, where no line runs, in as many columns as fit
    # the figure's width (small font: 10 pt / 1.2)
    ncols = legend_columns(labels, 8.6, 10 / 1.2, most=7)
    legend_rows = -(-len(labels) // ncols)
    # 10 pt type; y tick labels up to "−1000" (unwrapped angles); 12 pt two-line title
    margins = Margins(left=1.05, right=0.25, top=0.06 + text_height(12, 2) + 0.15,
                      bottom=legend_height(10 / 1.2, legend_rows, frame=True) + 0.55, hspace=0.15)
    fig = new_figure(9.0, 7.0, margins, grid=(3, 1))
    axes = fig.subplots(3, 1, sharex=True)
    for i, ax in enumerate(axes):
        # drawn first (first in the legend) but on top, so it stays visible under many estimators
        ax.plot(t, data["truth"][:, i], color=TRUTH_COLOR, lw=2.0, label="truth", zorder=2.5)
        for j, label in enumerate(estimates):
            ax.plot(t, data[f"estimate/{label}"][:, i], color=color_for(j), ls=line_style_for(j), lw=1.2,
                    label=label)
        ax.set_ylabel(f"{_AXES[i]} (°)")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    handles, _ = axes[0].get_legend_handles_labels()
    legend_below(fig, handles, labels, ncols=ncols, fontsize="small", framealpha=0.8)
    if title is None:
        what = f"{segment} orientation" if segment else "Orientation"
        during = f" during {motion}" if motion else ""
        start = "from the starting pose" if reference is not None else "absolute"
        what = what[0].upper() + what[1:]
        title = f"{what}{during}: one trial (n = 1)\nZYX Euler angles {start}, world ENU axes"
    suptitle_top(fig, title)
    return FigureData("orientation_over_time", fig, data)
