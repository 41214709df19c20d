"""Figures of the paper reproduction: every run drawn in its own style, legends beside the data, titles
that say what is drawn."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_rgba

from baselines.reproduction.figures import controllers_figure, distance_figure, error_figure, without_figure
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
    return [
        (to_rgba(line.get_color()), line.get_marker()) for line in ax.lines if not line.get_label().startswith("$d_T$")
    ]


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


def _assert_legend_outside_the_axes(fig) -> None:
    fig.canvas.draw()
    (legend,) = fig.legends
    assert all(ax.get_legend() is None for ax in fig.axes)
    for ax in fig.axes:
        assert not legend.get_window_extent().overlaps(ax.get_window_extent())
    title = fig._suptitle
    if title is not None:  # the figure's title runs over neither the legend nor the axes
        for box in [legend, *fig.axes]:
            assert not title.get_window_extent().overlaps(box.get_window_extent())


def _paper_figures():
    run = _run(0.0)
    runs = {"dann": ("eq. (11)", "ode", run, 0.0), "dann-no-avoidance": ("no avoidance", "ode", _run(3.0), 0.0)}
    return {
        3: error_figure(run),
        4: distance_figure(run, 0, 4, 0.05),
        5: distance_figure(run, 1, 5, 0.05),
        6: distance_figure(run, 2, 6, 0.05),
        7: without_figure(runs, 0.05),
    }


def test_figs_3_to_7_have_their_legends_outside_the_data_and_titles_that_say_what_is_drawn():
    figures = _paper_figures()
    titles = {n: fig.get_suptitle() for n, fig in figures.items()}  # above the axes and the legend
    assert "position error, desired minus actual, per coordinate" in titles[3]
    for n, link in ((4, 1), (5, 2), (6, 3)):
        assert f"Fig. {n}: distance d from link {link} (a segment) to each obstacle (a point)" in titles[n]
    assert "link 2 to obstacle 2, with and without obstacle avoidance" in titles[7]
    for n, fig in figures.items():
        assert titles[n].startswith(f"Fig. {n}: ")
        _assert_legend_outside_the_axes(fig)
        (ax,) = fig.axes
        styles = _lines_style(ax)
        lines = [line for line in ax.lines if line.get_marker() not in ("", "None")]
        assert len(lines) == len(styles) >= 2 and len(set(styles)) == len(styles)  # own colour and marker each
        assert all(line.get_markevery() is not None for line in lines)
    labels = [t.get_text() for t in figures[4].legends[0].get_texts()]
    assert labels == ["obstacle 1", "obstacle 2", "$d_T$ = 0.05 m (danger distance)"]
