"""Paper-style figures, rendered headless, with the numbers behind them kept as data.

Every figure function takes plain fusionlab data (time stamps, quaternions,
:class:`fusionlab.kinematics.Pose`, :class:`fusionlab.recording.GroundTruth`, the
tidy rows of :meth:`fusionlab.analysis.results.ScenarioResult.rows`) and returns a
:class:`FigureData`: the matplotlib :class:`~matplotlib.figure.Figure` and, as named
read-only numpy arrays, exactly the numbers that were drawn. Tests assert on those
arrays rather than on pixels; :meth:`FigureData.save` writes a PNG.

Figures are built on :class:`matplotlib.figure.Figure` with an explicit Agg canvas:
no pyplot, no global backend or style state, so they render on a machine without a
screen and do not interfere with an interactive session.

Figures (after Zhou & Hu, IEEE TIM 59(3), 2010):

* :func:`orientation_over_time` — Fig. 3: ZYX Euler angles over time, truth against
  each estimator.
* :func:`joint_trajectories` — Figs. 5, 7, 8: elbow and wrist paths in the sagittal
  (x–z) and horizontal (x–y) planes, and position over time per axis.
* :func:`error_bars` — Figs. 6, 9–13: mean RMS error / drift with 95 % CI error bars.
* :func:`error_histograms` — Fig. 4: histograms of position errors or ΔD/D.
* :func:`metric_against_parameter` — Table I as a picture: a metric (ΔD/D) against
  a swept parameter (noise level), means with 95 % CIs.

Figures of numbers over repetitions (bars, sweeps) are drawn at a journal column's
width (:data:`COLUMN_WIDTH`, 3.5 in) in :data:`PAPER_STYLE` type, their error bars
are bootstrap confidence intervals of the mean (never below zero for an RMS error),
and their titles state n.

:mod:`fusionlab.figures.scenario` chooses the figures that fit a scenario run
(:func:`scenario_figures`) and writes them (:func:`write_figures`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from ..errors import ParameterError

#: Resolution of saved PNGs, dots per inch.
DEFAULT_DPI = 150
#: Colour of the ground truth in every figure.
TRUTH_COLOR = "black"
#: Colours given to estimators / conditions in order: matplotlib's tab10, then the light
#: shades of tab20 in the same order, so that a comparison of up to 20 estimators (BROAD's
#: has 20) gives each its own colour.
PALETTE: tuple[str, ...] = (
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
    "#aec7e8", "#ff9896", "#98df8a", "#ffbb78", "#c5b0d5",
    "#c49c94", "#f7b6d2", "#c7c7c7", "#dbdb8d", "#9edae5",
)
#: Line styles of the successive rounds through :data:`PALETTE` in line plots (the light
#: shades dashed, so that they read against the white background).
LINE_STYLES: tuple[str, ...] = ("-", "--", ":", "-.")
#: Mean width of a character of label text, in font sizes (for legends and wrapped labels).
CHAR_WIDTH = 0.55
#: PNG file signature.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: A journal's column and page (two-column) widths, inches (88 mm and 183 mm).
COLUMN_WIDTH = 3.5
PAGE_WIDTH = 7.2
#: Font sizes (points) for figures drawn at their printed size: legible at 100 %.
PAPER_STYLE: Mapping[str, Any] = MappingProxyType({
    "font.size": 7.0, "axes.titlesize": 7.0, "axes.labelsize": 7.0, "xtick.labelsize": 6.5,
    "ytick.labelsize": 6.5, "legend.fontsize": 6.5, "legend.title_fontsize": 6.5,
    "figure.titlesize": 7.5, "lines.linewidth": 1.0, "axes.linewidth": 0.6,
    "xtick.major.width": 0.6, "ytick.major.width": 0.6, "lines.markersize": 3.0,
})


@dataclass(frozen=True, eq=False)
class FigureData:
    """A rendered figure and the numbers plotted in it.

    Attributes
    ----------
    name:
        Short identifier of the figure kind (``"orientation_over_time"``, …), also
        the default file stem.
    figure:
        The matplotlib figure (Agg canvas attached).
    data:
        Array name -> read-only numpy array: exactly what was drawn, in the units on
        the axes. Each figure function documents its keys.
    """

    name: str
    figure: Figure
    data: Mapping[str, NDArray[Any]]

    def __post_init__(self) -> None:
        frozen = {}
        for key, value in self.data.items():
            arr = np.array(value)
            arr.flags.writeable = False
            frozen[key] = arr
        object.__setattr__(self, "data", MappingProxyType(frozen))

    def __getitem__(self, key: str) -> NDArray[Any]:
        return self.data[key]

    def keys(self) -> list[str]:
        """Names of the data arrays, in the order they were added."""
        return list(self.data)

    def save(self, path: str | Path, *, dpi: float = DEFAULT_DPI) -> Path:
        """Write the figure as a PNG.

        Parameters
        ----------
        path:
            Output file; ``.png`` is appended when it has no suffix. Parent folders
            are created. Another suffix is a :class:`~fusionlab.errors.ParameterError`.
        dpi:
            Resolution, dots per inch (> 0). Default 150.

        Returns
        -------
        The path written. The bytes depend only on the figure (no time stamp is
        embedded), so saving the same figure twice gives identical files.
        """
        p = Path(path)
        if p.suffix == "":
            p = p.with_suffix(".png")
        if p.suffix.lower() != ".png":
            raise ParameterError(f"figures are written as PNG; got a path ending {p.suffix!r}: {p}")
        save_png(self.figure, p, dpi)
        return p


def save_png(figure: Figure, path: Path, dpi: float) -> None:
    """Draw ``figure`` into the PNG file ``path`` (folders created), without a time stamp."""
    if isinstance(dpi, bool) or not isinstance(dpi, (int, float)) or not dpi > 0:
        raise ParameterError(f"dpi must be a positive number, got {dpi!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, format="png", dpi=dpi, metadata={"Software": None})


@dataclass(frozen=True)
class Margins:
    """A fixed layout: the space around and between a figure's grid of axes, inches.

    Every figure kind here has a regular layout (a grid of axes, a title above, a
    legend below), so its margins follow from the figure size and the font sizes;
    setting them directly spares matplotlib's constrained-layout pass, which
    measures every tick label of every axes before the drawing and cost about
    40 % of each figure's drawing time.

    Attributes
    ----------
    left, right, top, bottom:
        Space between the figure's edges and the grid of axes (tick labels, axis
        labels, the title, a legend below the axes), inches.
    wspace, hspace:
        Gap between neighbouring axes, horizontally and vertically, inches.
    """

    left: float
    right: float
    top: float
    bottom: float
    wspace: float = 0.0
    hspace: float = 0.0


def text_height(points: float, lines: int = 1) -> float:
    """Height in inches of ``lines`` lines of text at ``points`` (matplotlib's 1.2 line spacing)."""
    return lines * 1.2 * points / 72.0


def legend_height(points: float, rows: int, *, title: bool = False, frame: bool = False) -> float:
    """Height in inches of a figure legend of ``rows`` rows at ``points`` (a row 1.25 font sizes
    high with its descenders, matplotlib's default label spacing 0.5, border padding 0.4 and axes
    padding 0.5, in font sizes), with a title row."""
    rows_in_font = rows * 1.25 + (rows - 1) * 0.5 + (1.25 + 0.5 if title else 0.0)
    return (rows_in_font + 2 * 0.4 + (0.3 if frame else 0.0) + 0.5) * points / 72.0


def new_figure(width: float, height: float, margins: Margins | None = None,
               grid: tuple[int, int] = (1, 1)) -> Figure:
    """A figure of ``width`` × ``height`` inches with an Agg canvas.

    With ``margins``, the axes that ``figure.subplots(*grid)`` then creates fill the
    figure inside them (a fixed layout, no layout engine); without, the figure uses
    matplotlib's constrained layout.
    """
    if margins is None:
        fig = Figure(figsize=(width, height), layout="constrained")
    else:
        fig = Figure(figsize=(width, height))
        rows, cols = grid
        inner_w = width - margins.left - margins.right
        inner_h = height - margins.top - margins.bottom
        if inner_w <= 0 or inner_h <= 0:
            raise ParameterError(f"margins {margins} leave no room for axes in a {width:g} × {height:g} in figure")
        # subplots_adjust takes the gaps as fractions of the mean axes width / height
        axes_w = (inner_w - (cols - 1) * margins.wspace) / cols
        axes_h = (inner_h - (rows - 1) * margins.hspace) / rows
        fig.subplots_adjust(left=margins.left / width, right=1.0 - margins.right / width,
                            bottom=margins.bottom / height, top=1.0 - margins.top / height,
                            wspace=margins.wspace / axes_w, hspace=margins.hspace / axes_h)
    FigureCanvasAgg(fig)
    return fig


def legend_below(fig: Figure, handles: Any, labels: Any, **kwargs: Any) -> Any:
    """A figure legend centred under the axes, its lower edge at the figure's bottom edge
    (the space of :func:`legend_height` kept free by the figure's :class:`Margins`)."""
    return fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.0), **kwargs)


def suptitle_top(fig: Figure, title: str) -> Any:
    """The figure title, its top 0.06 in below the figure's top edge."""
    return fig.suptitle(title, y=1.0 - 0.06 / fig.get_size_inches()[1], va="top")


def paper_style() -> Any:
    """A context in which figures are drawn with :data:`PAPER_STYLE` (``with paper_style(): ...``)."""
    import matplotlib

    return matplotlib.rc_context(dict(PAPER_STYLE))


def mean_ci(values: NDArray[np.float64]) -> tuple[float, float]:
    """The 95 % bootstrap CI of the mean drawn as error bars (BCa, 9999 resamples, seed 0:
    the interval of the ``summary_<source>_ci`` tables); NaN bounds with fewer than 3 values."""
    from ..analysis.stats import bootstrap_mean_ci

    ci = bootstrap_mean_ci(values)
    return ci.low, ci.high


def color_for(index: int) -> str:
    """The palette colour of the ``index``-th estimator or condition (cycling)."""
    return PALETTE[index % len(PALETTE)]


def line_style_for(index: int) -> str:
    """The line style of the ``index``-th estimator in a line plot: solid for the first ten
    colours, then dashed (the light shades), dotted, dash-dotted."""
    return LINE_STYLES[(index // 10) % len(LINE_STYLES)]


def wrap_label(text: str, width: float, points: float) -> str:
    """``text`` broken at spaces into lines of at most ``width`` inches at ``points``
    (:data:`CHAR_WIDTH` font sizes per character; a word longer than a line keeps its own line).
    Estimator chains (``"zhou-hu-kf + ball-joint-acc + 2dof-heading"``) break after a ``+``."""
    chars = max(1, int(width / (CHAR_WIDTH * points / 72.0)))
    lines: list[str] = []
    for word in text.split(" "):
        if lines and len(lines[-1]) + 1 + len(word) <= chars:
            lines[-1] += " " + word
        elif lines and word == "+":
            lines[-1] += " +"
        else:
            lines.append(word)
    return "\n".join(lines)


def legend_columns(labels: Sequence[str], width: float, points: float, *, most: int = 8) -> int:
    """How many columns a legend of ``labels`` at ``points`` can have across ``width``
    inches (at most ``most``): a column is its longest label (:data:`CHAR_WIDTH` font sizes per
    character) plus the handle and the gaps (about 4.5 font sizes). The rows are then
    filled evenly (7 labels in 6 columns would leave one alone in the second row: 4 + 3)."""
    if not labels:
        return 1
    column = (CHAR_WIDTH * max(len(label) for label in labels) + 4.5) * points / 72.0
    fit = max(1, min(len(labels), most, int(width // column)))
    rows = -(-len(labels) // fit)
    return -(-len(labels) // rows)


# The figure modules import FigureData and the helpers above, so they come last.
from .bars import error_bars
from .histograms import error_histograms
from .scenario import ScenarioFigure, scenario_figures, write_figures
from .sweeps import metric_against_parameter
from .timeseries import orientation_over_time
from .trajectories import joint_trajectories

__all__ = [
    "COLUMN_WIDTH",
    "DEFAULT_DPI",
    "PAGE_WIDTH",
    "PAPER_STYLE",
    "PNG_SIGNATURE",
    "FigureData",
    "ScenarioFigure",
    "error_bars",
    "error_histograms",
    "joint_trajectories",
    "metric_against_parameter",
    "orientation_over_time",
    "scenario_figures",
    "write_figures",
]
