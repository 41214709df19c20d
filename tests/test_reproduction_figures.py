"""Figures of the paper reproduction: every run drawn in its own style, legends beside the data."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgba

from baselines.reproduction.figures import controllers_figure, run_styles
from baselines.reproduction.scenario_runs import ScenarioRun


def _run(offset: float) -> ScenarioRun:
    t = np.linspace(0.0, 10.0, 101)
    desired = np.stack([np.cos(t), np.sin(t), np.ones_like(t)], axis=1)
    return ScenarioRun(
        t=t,
        q=np.zeros((101, 7)),
        joint_velocity=np.zeros((101, 7)),
        end_effector=desired + 1e-3 * offset,
        desired=desired,
        clearance=np.full((101, 3, 2), 0.1 + 0.01 * offset),
        wall_time=0.0,
        evaluations=0,
        success=True,
        message="",
    )


def _lines_style(ax) -> list[tuple]:
    return [(to_rgba(line.get_color()), line.get_marker()) for line in ax.lines if line.get_label() != "$d_T$"]


def test_the_controllers_figure_gives_every_run_its_own_colour_and_marker():
    runs = {f"run{k}": (f"controller {k}", "ode", _run(k), 0.0) for k in range(13)}
    fig = controllers_figure(runs, 0.05)
    fig.canvas.draw()
    for ax in fig.axes:
        styles = _lines_style(ax)
        assert len(styles) == 13
        assert len({colour for colour, _ in styles}) == 13  # distinct colours
        assert len({marker for _, marker in styles}) == 13  # distinct markers
        assert all(line.get_markevery() is not None for line in ax.lines if line.get_marker() not in ("", "None"))
    (legend,) = fig.legends
    assert [text.get_text() for text in legend.get_texts()][:13] == [f"controller {k}" for k in range(13)]
    box = legend.get_window_extent()
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent())  # the legend lies outside every axes


def test_run_styles_are_pairwise_distinct_and_the_count_is_checked():
    styles = run_styles(260)
    assert len({(s["color"], s["marker"]) for s in styles}) == 260
    assert len({s["color"] for s in styles[:20]}) == 20
    for bad in (0, 261):
        with pytest.raises(ValueError, match=r"count must be in 1\.\.260"):
            run_styles(bad)
