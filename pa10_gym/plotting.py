"""Figures of episodes: tracking error and link clearances over time (headless, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pa10_gym.scoring import EpisodeRecord

__all__ = ["new_figure", "plot_timeseries", "timeseries_figure"]


def new_figure(width: float, height: float):
    """A matplotlib ``Figure`` on an off-screen Agg canvas (no pyplot state, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def timeseries_figure(record: EpisodeRecord, danger_distance: float, title: str = ""):
    """The tracking error and every link's smallest clearance over time, as a matplotlib ``Figure``.

    The legend stands to the right of the axes, so it covers no data.

    Args:
        record: the episode.
        danger_distance: ``d_T`` [m], drawn as a line.
        title: figure title.
    """
    fig = new_figure(10.5, 6.0)
    ax_err, ax_clear = fig.subplots(2, 1, sharex=True)
    ax_err.plot(record.time, 1e3 * record.tracking_error, color="tab:blue")
    ax_err.set_ylabel("tracking error (mm)")
    ax_err.grid(alpha=0.3)
    present = np.isfinite(record.clearance).any(axis=(0, 1))
    for link in range(record.clearance.shape[1]):
        for obstacle in np.flatnonzero(present):
            ax_clear.plot(
                record.time, record.clearance[:, link, obstacle], label=f"link {link + 1} / obstacle {obstacle + 1}"
            )
    ax_clear.axhline(danger_distance, color="tab:red", linestyle="--", linewidth=1, label="danger distance")
    ax_clear.set_xlabel("t (s)")
    ax_clear.set_ylabel("clearance (m)")
    ax_clear.grid(alpha=0.3)
    if present.any():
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
