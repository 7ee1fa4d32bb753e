"""Figs. 5, 7, 8 style: estimated against true joint trajectories."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputDataError
from ..kinematics.base import Pose
from ..recording import GroundTruth
from . import TRUTH_COLOR, FigureData, color_for, new_figure

_AXIS_NAMES = ("x (east, forward)", "y (north, left)", "z (up)")
#: (horizontal axis, vertical axis, title) of the two plane views.
_VIEWS = ((0, 2, "sagittal plane (x–z)"), (0, 1, "horizontal plane (x–y)"))

Positions = Mapping[str, ArrayLike] | Pose | GroundTruth


def _joint_map(name: str, value: Positions) -> Mapping[str, ArrayLike]:
    if isinstance(value, (Pose, GroundTruth)):
        return value.joint_positions
    if isinstance(value, Mapping):
        return value
    raise InputDataError(
        f"{name} must be a mapping joint -> (N, 3) positions, a Pose or a GroundTruth, "
        f"got {type(value).__name__}"
    )


def _positions(name: str, p: ArrayLike, n: int) -> np.ndarray:
    arr = np.asarray(p, dtype=float)
    if arr.shape != (n, 3):
        raise InputDataError(f"{name} must have shape ({n}, 3) to match time, got {arr.shape}")
    return arr


def joint_trajectories(
    time: ArrayLike,
    true_positions: Positions,
    estimated: Mapping[str, Positions],
    *,
    joints: Sequence[str] | None = None,
    motion: str | None = None,
    title: str | None = None,
) -> FigureData:
    """Estimated vs true joint paths and positions over time (the paper's Figs. 5, 7, 8).

    One row per joint: the path in the sagittal plane (x–z) and in the horizontal
    plane (x–y), equal axis scales, and the three position coordinates over time.
    World frame ENU, shoulder at the origin, metres; the simulated subject faces +x.

    Parameters
    ----------
    time:
        (N,) seconds.
    true_positions:
        joint -> (N, 3) true positions, metres, world frame — or a
        :class:`~fusionlab.recording.GroundTruth` / :class:`~fusionlab.kinematics.Pose`
        whose ``joint_positions`` are used.
    estimated:
        label -> (joint -> (N, 3) positions, or a :class:`~fusionlab.kinematics.Pose`);
        labels name the estimators in the legend, in the order given.
    joints:
        Joints to draw, in order; default: those of ``true_positions`` among
        ``("elbow", "wrist")`` that every estimate has, else every joint they share.
    motion:
        Named in the title.
    title:
        Replaces the generated title.

    Returns
    -------
    :class:`~fusionlab.figures.FigureData` named ``"joint_trajectories"`` with
    ``time`` (N,) s, ``truth/<joint>`` (N, 3) m and ``estimate/<label>/<joint>``
    (N, 3) m — the positions as plotted (columns x, y, z).
    """
    t = np.asarray(time, dtype=float)
    if t.ndim != 1:
        raise InputDataError(f"time must have shape (N,), got {t.shape}")
    n = t.shape[0]
    truth = _joint_map("true_positions", true_positions)
    if not estimated:
        raise InputDataError("estimated is empty: give at least one label -> joint positions")
    est = {label: _joint_map(f"estimated[{label!r}]", v) for label, v in estimated.items()}
    if joints is None:
        shared = [j for j in truth if all(j in e for e in est.values())]
        preferred = [j for j in ("elbow", "wrist") if j in shared]
        joints = preferred or shared
    joints = list(joints)
    if not joints:
        raise InputDataError("no joint is present in both the truth and every estimate")
    data: dict[str, np.ndarray] = {"time": t}
    for j in joints:
        if j not in truth:
            raise InputDataError(f"true_positions has no joint {j!r} (has {', '.join(truth)})")
        data[f"truth/{j}"] = _positions(f"true_positions[{j!r}]", truth[j], n)
        for label, e in est.items():
            if j not in e:
                raise InputDataError(f"estimated[{label!r}] has no joint {j!r}")
            data[f"estimate/{label}/{j}"] = _positions(f"estimated[{label!r}][{j!r}]", e[j], n)

    fig = new_figure(14.0, 4.4 * len(joints) + 0.8)
    grid = fig.add_gridspec(3 * len(joints), 3, width_ratios=(1.0, 1.0, 1.6))
    for r, j in enumerate(joints):
        rows = slice(3 * r, 3 * r + 3)
        p_true = data[f"truth/{j}"]
        for c, (h, v, view) in enumerate(_VIEWS):
            ax = fig.add_subplot(grid[rows, c])
            ax.plot(p_true[:, h], p_true[:, v], color=TRUTH_COLOR, lw=2.0, label="truth")
            for k, label in enumerate(est):
                p = data[f"estimate/{label}/{j}"]
                ax.plot(p[:, h], p[:, v], color=color_for(k), lw=1.0, label=label)
            ax.plot(0.0, 0.0, marker="o", color="0.4", ls="none", label="shoulder")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel(f"{_AXIS_NAMES[h]} (m)")
            ax.set_ylabel(f"{_AXIS_NAMES[v]} (m)")
            ax.set_title(f"{j}: {view}", fontsize="medium")
            ax.grid(True, alpha=0.3)
            if r == 0 and c == 0:
                ax.legend(loc="best", fontsize="small", framealpha=0.8)
        first_ax = None
        for i in range(3):
            ax = fig.add_subplot(grid[3 * r + i, 2], sharex=first_ax)
            first_ax = first_ax or ax
            ax.plot(t, p_true[:, i], color=TRUTH_COLOR, lw=2.0)
            for k, label in enumerate(est):
                ax.plot(t, data[f"estimate/{label}/{j}"][:, i], color=color_for(k), lw=1.0)
            ax.set_ylabel(f"{j} {'xyz'[i]} (m)")
            ax.grid(True, alpha=0.3)
            if i == 0:
                ax.set_title(f"{j}: position over time", fontsize="medium")
            if i < 2:
                ax.tick_params(labelbottom=False)
            else:
                ax.set_xlabel("time (s)")
    if title is None:
        during = f" during {motion}" if motion else ""
        title = (f"Joint positions{during}: estimated vs true "
                 f"({', '.join(joints)}), world ENU, shoulder at origin\n"
                 "truth vs " + ", ".join(est))
    fig.suptitle(title)
    return FigureData("joint_trajectories", fig, data)
