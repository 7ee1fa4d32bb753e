"""Figs. 5, 7, 8 style: estimated against true joint trajectories."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputDataError
from ..kinematics.base import Pose
from ..recording import GroundTruth
from . import (
    PAGE_WIDTH,
    PAPER_STYLE,
    TRUTH_COLOR,
    FigureData,
    Margins,
    color_for,
    legend_below,
    legend_columns,
    legend_height,
    new_figure,
    paper_style,
    suptitle_top,
    text_height,
    wrap_label,
)

_SHORT_AXES = ("x, forward", "y, left", "z, up")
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
    window: tuple[float, float] | None = None,
    title: str | None = None,
) -> FigureData:
    """Estimated vs true joint paths (the paper's Figs. 5, 7, 8) as small multiples.

    Two rows per joint — the path in the sagittal plane (x–z) and in the horizontal
    plane (x–y) — and one column per estimator, the truth drawn in every panel, the
    same equal scales across a row: six estimators over a minute of motion stay
    apart and readable at a page's width (:data:`~fusionlab.figures.PAGE_WIDTH`).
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
    window:
        ``(start, end)`` seconds: draw only the samples in it (default: all).
    title:
        Replaces the generated title.

    Returns
    -------
    :class:`~fusionlab.figures.FigureData` named ``"joint_trajectories"`` with
    ``time`` (N,) s, ``truth/<joint>`` (N, 3) m and ``estimate/<label>/<joint>``
    (N, 3) m — the positions (columns x, y, z; the drawn ones are those inside
    ``window``, kept as ``window`` (2,) s when given).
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

    # small multiples: one panel per estimator and view, the truth in each, equal scales,
    # so that six estimators over a minute of motion stay readable at a page's width
    labels = list(est)
    shown = np.ones(n, dtype=bool) if window is None else (t >= window[0]) & (t <= window[1])
    if not shown.any():
        raise InputDataError(f"window {tuple(window)} s holds no sample (time runs {t[0]:g}–{t[-1]:g} s)")
    if window is not None:
        data["window"] = np.asarray(window, dtype=float)
    n_rows, n_cols = 2 * len(joints), len(labels)
    with paper_style():
        # panels of about 1.1-1.6 in, never wider than a page
        panel = min(1.6, (PAGE_WIDTH - 0.9) / n_cols)
        width = 0.9 + panel * n_cols
        legend_labels = ["truth", "shoulder", *labels]
        legend_cols = legend_columns(legend_labels, width - 0.2, PAPER_STYLE["legend.fontsize"])
        legend_rows = -(-len(legend_labels) // legend_cols)
        tick_pt, label_pt = PAPER_STYLE["xtick.labelsize"], PAPER_STYLE["axes.labelsize"]
        # a long chain ("zhou-hu-kf + ball-joint-acc + 2dof-heading") over several lines above its column
        titles = [wrap_label(label, panel - 0.05, label_pt) for label in labels]
        title_lines = max(t.count("\n") + 1 for t in titles)
        # under every row its x tick labels, under the first column's its x label too
        below_axes = text_height(tick_pt) + text_height(label_pt) + 0.12
        margins = Margins(left=0.75, right=0.12,
                          top=0.06 + text_height(PAPER_STYLE["figure.titlesize"], 3)
                          + text_height(label_pt, title_lines) + 0.1,
                          bottom=below_axes + legend_height(PAPER_STYLE["legend.fontsize"], legend_rows),
                          wspace=0.08, hspace=below_axes + 0.05)
        height = margins.top + margins.bottom + n_rows * panel + (n_rows - 1) * margins.hspace
        fig = new_figure(width, height, margins, grid=(n_rows, n_cols))
        grid = fig.subplots(n_rows, n_cols, squeeze=False)
        for r, j in enumerate(joints):
            p_true = data[f"truth/{j}"][shown]
            for v, (h, vert, view) in enumerate(_VIEWS):
                row = 2 * r + v
                every = np.vstack([p_true] + [data[f"estimate/{label}/{j}"][shown] for label in labels])
                finite = every[np.all(np.isfinite(every), axis=1)]
                lo = finite.min(axis=0) if finite.size else np.zeros(3)
                hi = finite.max(axis=0) if finite.size else np.ones(3)
                half = 0.55 * max(hi[h] - lo[h], hi[vert] - lo[vert], 1e-3)
                mid = (lo + hi) / 2
                for c, label in enumerate(labels):
                    ax = grid[row, c]
                    p = data[f"estimate/{label}/{j}"][shown]
                    ax.plot(p_true[:, h], p_true[:, vert], color=TRUTH_COLOR, lw=1.1, label="truth")
                    ax.plot(p[:, h], p[:, vert], color=color_for(c), lw=0.7, label=label)
                    ax.plot(0.0, 0.0, marker="o", color="0.4", ls="none", ms=2.5, label="shoulder")
                    ax.set_xlim(mid[h] - half, mid[h] + half)
                    ax.set_ylim(mid[vert] - half, mid[vert] + half)
                    ax.set_aspect("equal", adjustable="box")
                    ax.grid(True, alpha=0.3, lw=0.4)
                    if row == 0:
                        ax.set_title(titles[c])
                    if c == 0:
                        ax.set_ylabel(f"{j}, {view.split()[0]}\n{_SHORT_AXES[vert]} (m)")
                        ax.set_xlabel(f"{_SHORT_AXES[h]} (m)")
                    else:
                        ax.tick_params(labelleft=False)
        handles = [grid[0, 0].get_lines()[0], grid[0, 0].get_lines()[2]]
        handles += [grid[0, c].get_lines()[1] for c in range(n_cols)]
        legend_below(fig, handles, [h.get_label() for h in handles], ncols=legend_cols, frameon=False)
        if title is None:
            during = f" during {motion}" if motion else ""
            span = (f", {window[0]:g}–{window[1]:g} s" if window is not None else "")
            title = (f"Joint paths{during}{span}\none trial (n = 1), the truth in black in every panel\n"
                     "world ENU, shoulder at the origin, metres")
        suptitle_top(fig, title)
    return FigureData("joint_trajectories", fig, data)
