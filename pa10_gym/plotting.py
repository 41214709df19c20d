"""Figures of episodes: tracking error and link clearances over time (headless, Agg), and the line
styles that tell many runs apart in one axes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pa10_gym.scoring import EpisodeRecord

__all__ = [
    "MAX_RUN_STYLES",
    "legend_beside",
    "marks_along",
    "new_figure",
    "plot_timeseries",
    "run_styles",
    "timeseries_figure",
]

#: Markers of :func:`run_styles` (13, coprime with the 20 colours).
_MARKERS = ("o", "s", "^", "v", "D", "P", "X", "<", ">", "*", "h", "p", "d")
#: Line styles of :func:`run_styles`, one per 260 runs.
_LINESTYLES = ("-", "--", "-.", ":")
#: Most runs :func:`run_styles` tells apart: 20 colours x 13 markers x 4 line styles.
MAX_RUN_STYLES = 20 * len(_MARKERS) * len(_LINESTYLES)


def run_styles(count: int) -> list[dict[str, Any]]:
    """Pairwise distinct line styles for ``count`` runs drawn in one axes.

    Colours come from matplotlib's qualitative ``tab20`` palette, the 10 dark shades first and then
    the 10 light ones, so the first 20 runs have 20 colours; markers from a list of 13, so the first
    13 have 13 markers. Colour and marker advance together, and as 20 and 13 are coprime the pair
    repeats only after 260 runs; the line style (solid, dashed, dash-dot, dotted) then changes, so
    every run of up to :data:`MAX_RUN_STYLES` (1040) has its own (colour, marker, line style).

    Args:
        count: number of runs, in 1..1040.

    Returns:
        ``count`` keyword dicts for ``Axes.plot`` (``color``, ``marker``, ``linestyle``); pass
        ``markevery`` from :func:`marks_along` so the markers do not hide the lines.

    Raises:
        ValueError: for a count outside 1..1040.
    """
    from matplotlib import colormaps

    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not 1 <= count <= MAX_RUN_STYLES:
        raise ValueError(f"count must be an integer in 1..{MAX_RUN_STYLES}, got {count!r}")
    colours = colormaps["tab20"].colors
    order = [*colours[0::2], *colours[1::2]]  # tab20 pairs a dark and a light shade of each hue
    pairs = len(order) * len(_MARKERS)
    return [
        {
            "color": order[i % len(order)],
            "marker": _MARKERS[i % len(_MARKERS)],
            "linestyle": _LINESTYLES[i // pairs],
        }
        for i in range(count)
    ]


def marks_along(run: int, length: int, marks: int = 12) -> tuple[int, int]:
    """``markevery`` for the ``run``-th line of ``length`` points: about ``marks`` markers, offset
    per run (by the golden ratio of the spacing) so that the markers of lines that lie on top of
    each other do not stack.

    Args:
        run: the line's index among the lines of the axes, >= 0.
        length: number of points of the line.
        marks: markers wanted per line.
    """
    every = max(1, length // marks)
    return int(run * every * 0.6180339887) % every, every


def legend_beside(fig, *axes, loc: str = "outside right center", fontsize: float = 8, ncol: int = 1) -> None:
    """One figure legend of every labelled artist of ``axes`` (each label once), outside the axes.

    Args:
        fig: a figure with the constrained layout (:func:`new_figure`), which makes room for an
            ``"outside ..."`` legend.
        axes: the axes whose labelled artists the legend lists, in order.
        loc: where the legend goes (``"outside right center"``: beside the axes, level with their middle).
        fontsize: its font size [pt].
        ncol: its columns.
    """
    handles, labels = [], []
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    if handles:
        fig.legend(handles, labels, loc=loc, fontsize=fontsize, ncol=ncol)


def new_figure(width: float, height: float):
    """A matplotlib ``Figure`` on an off-screen Agg canvas (no pyplot state, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def timeseries_figure(record: EpisodeRecord, danger_distance: float, title: str = ""):
    """The tracking error and every link's clearance to every obstacle over time, as a ``Figure``.

    Each link-obstacle pair has its own colour, marker and line style (:func:`run_styles`); the
    legend stands to the right of the axes, so it covers no data.

    Args:
        record: the episode.
        danger_distance: ``d_T`` [m], drawn as a line.
        title: figure title (what was run).
    """
    fig = new_figure(10.5, 6.0)
    ax_err, ax_clear = fig.subplots(2, 1, sharex=True)
    ax_err.plot(record.time, 1e3 * record.tracking_error, color="tab:blue")
    ax_err.set_ylabel("tracking error (mm)")
    ax_err.set_title("tracking error: distance from the end effector to the desired point of the path", fontsize=9)
    ax_err.grid(alpha=0.3)
    present = np.isfinite(record.clearance).any(axis=(0, 1))
    pairs = [(link, obstacle) for link in range(record.clearance.shape[1]) for obstacle in np.flatnonzero(present)]
    styles = run_styles(len(pairs)) if pairs else []
    for n, ((link, obstacle), style) in enumerate(zip(pairs, styles, strict=True)):
        ax_clear.plot(
            record.time,
            record.clearance[:, link, obstacle],
            label=f"link {link + 1} / obstacle {obstacle + 1}",
            markersize=4,
            linewidth=1,
            markevery=marks_along(n, len(record.time)),
            **style,
        )
    ax_clear.axhline(
        danger_distance, color="black", linestyle="--", linewidth=1, label=f"danger distance {danger_distance:g} m"
    )
    ax_clear.set_xlabel("t (s)")
    ax_clear.set_ylabel("clearance (m)")
    ax_clear.set_title("clearance: gap between each link's surface and each obstacle's (0: contact)", fontsize=9)
    ax_clear.grid(alpha=0.3)
    if pairs:
        fig.legend(*ax_clear.get_legend_handles_labels(), loc="outside right lower", fontsize=7)
    if title:
        fig.suptitle(title)
    return fig


def plot_timeseries(record: EpisodeRecord, path: str | Path, danger_distance: float, title: str = "") -> Path:
    """Write :func:`timeseries_figure` as a PNG.

    Args:
        record: the episode.
        path: output file.
        danger_distance: ``d_T`` [m], drawn as a line.
        title: figure title.
    """
    path = Path(path)
    timeseries_figure(record, danger_distance, title).savefig(path, format="png")
    return path
