"""Figures of the paper reproduction: every run drawn in its own style, legends beside the data, titles
that say what is drawn."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_rgba

from baselines.reproduction.figures import (
    JOINT_RUNS,
    controllers_figure,
    distance_figure,
    error_figure,
    gamma_sweep_figure,
    joint_series_figure,
    motion_figure,
    optimality_figure,
    slow_mode_figure,
    without_figure,
)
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
    _assert_legend_outside_the_axes(fig)  # and the title clear of both
    assert "distance d from link 2 to obstacle 2" in fig.get_suptitle()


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


def _metrics() -> dict:
    t = np.linspace(0.0, 10.0, 101).tolist()
    ramp = np.linspace(0.0, 1.0, 101)
    optimum = {"series": {"t": t, "distance": ramp.tolist(), "u_norm": (ramp + 0.1).tolist(),
                          "optimum_norm": (ramp + 0.2).tolist()}}  # fmt: skip
    slow = {"t": t[:50], "lambda": (1e-3 + ramp[:50]).tolist(), "tau": (1.0 / (1e-3 + ramp[:50])).tolist()}
    sweep = [{"gamma": g, "max_penetration": 0.01 / g, "final_joint_speed": 0.1 * k, "joint_travel": [0.2 * k] * 7}
             for k, g in enumerate((1.0, 10.0, 100.0))]  # fmt: skip
    return {
        "encounter": (6.0, 6.7),
        "runs": {key: {"optimum": optimum} for key, _ in JOINT_RUNS},
        "slow_mode": {
            "dann": {"series": slow},
            "dann-eq10": {"series": slow},
            "dann-floor": {"series": {**slow, "t_all": t, "null_rate": ramp.tolist()}},
        },
        "gamma_sweep": sweep,
        "floor_sweep": [{**sweep[1], "floor": 1e-5}, {**sweep[1], "floor": 1e-6}],
        "network": {"floor_variant": {"floor": 1e-5}},
    }


def _other_figures() -> dict:
    run = _run(0.0)
    runs = {"dann": ("eq. (11)", "ode", run, 0.0), "dann-floor": ("eq. (11) + floor", "ode", _run(3.0), 0.0)}
    metrics = _metrics()
    return {
        "motion": motion_figure(run, 0.05),
        "joint angles": joint_series_figure(runs, velocity=False),
        "joint velocities": joint_series_figure(runs, velocity=True),
        "optimality": optimality_figure(metrics),
        "slow mode": slow_mode_figure(metrics),
        "gamma sweep": gamma_sweep_figure(metrics),
    }


def test_the_other_reproduction_figures_have_legends_outside_the_data_and_titles_that_say_what_is_drawn():
    figures = _other_figures()
    titles = {name: fig.get_suptitle().replace("\n", " ") for name, fig in figures.items()}
    assert titles["motion"].startswith("Fig. 2: motion of the PA10 tracking the circle, positions in m")
    assert titles["joint angles"].startswith("Joint angles $q_j$ (deg) with their limits")
    assert titles["joint velocities"].startswith("Joint velocities $\\dot q_j$ (rad/s) with their limits")
    assert "to the exact optimum x* of eq. (9)" in titles["optimality"]
    assert "its eigenvalue" in titles["slow mode"] and "time constant" in titles["slow mode"]
    assert "largest penetration of the danger zone (left)" in titles["gamma sweep"]
    for fig in figures.values():
        _assert_legend_outside_the_axes(fig)
    labels = {name: [t.get_text() for t in fig.legends[0].get_texts()] for name, fig in figures.items()}
    assert labels["joint angles"] == ["eq. (11)", "eq. (11) + floor", "joint limit (deg)"]
    assert labels["joint velocities"][-1] == "joint limit (rad/s)"
    assert labels["slow mode"] == ["eq. (11)", "eq. (10)", "eq. (11) + floor",
                                   "eq. (11) + floor: null-space rate $\\alpha (p + f)$"]  # fmt: skip
    assert len(labels["gamma sweep"]) == 6  # both panels' lines, each once
    assert len(labels["optimality"]) == 4  # three norms and the encounter, once for both panels


def test_every_line_of_the_other_reproduction_figures_has_its_own_colour_and_marker():
    figures = _other_figures()
    for name in ("joint angles", "joint velocities", "optimality", "slow mode"):
        for ax in figures[name].axes:
            styles = [(to_rgba(line.get_color()), line.get_marker()) for line in ax.lines
                      if line.get_marker() not in ("", "None")]  # fmt: skip
            assert len(styles) >= 2 and len(set(styles)) == len(styles), name
            assert len({colour for colour, _ in styles}) == len(styles), name
    sweep = figures["gamma sweep"]
    styles = [(to_rgba(line.get_color()), line.get_marker()) for ax in sweep.axes for line in ax.lines
              if line.get_marker() not in ("", "None")]  # fmt: skip
    assert len(styles) == 5 and len(set(styles)) == 5
