"""The study's figures on made-up results: every policy in its own colour and marker, one legend beside the
panels (clear of every axes), and a figure title, clear of the legend and the axes, that says what is drawn."""

from __future__ import annotations

from dataclasses import replace

import pytest
from matplotlib.colors import to_rgba
from test_study_analysis import _results, _study

from agents.study.analysis import SweepRow, analyse
from agents.study.figures import FIGURES, draw_figures, write_figures
from agents.study.statistics import Interval
from pa10_gym.suites import HANDICAP_SWEEPS


@pytest.fixture(scope="module")
def figures():
    return draw_figures(analyse(_study(), _results()))


def _clear_of_each_other(fig) -> None:
    fig.canvas.draw()
    assert all(ax.get_legend() is None for ax in fig.axes)  # no legend over the data
    title = fig._suptitle.get_window_extent()
    boxes = [ax.get_window_extent() for ax in fig.axes]
    for legend in fig.legends:
        box = legend.get_window_extent()
        assert not any(box.overlaps(ax) for ax in boxes)
        assert not title.overlaps(box)
    assert not any(title.overlaps(ax) for ax in boxes)


def test_every_study_figure_has_a_title_and_its_legend_outside_the_panels(figures):
    assert list(figures) == list(FIGURES)
    titles = {name: fig.get_suptitle().replace("\n", " ") for name, fig in figures.items()}
    assert titles["score_norm.png"].startswith("Normalised score (mean return - zero's) / (dann's - zero's)")
    assert titles["paired_diff.png"].startswith("Paired difference of mean episode return: policy minus dann")
    assert "fraction of episodes whose return exceeds tau" in titles["profiles.png"]
    assert "against env steps (left) and training wall time (right)" in titles["learning_curves.png"]
    assert "against mean danger time [s] per episode" in titles["return_cost.png"]
    assert titles["sweeps.png"].startswith("Handicap sweeps: normalised score")
    for fig in figures.values():
        _clear_of_each_other(fig)
    for name in ("profiles.png", "learning_curves.png", "return_cost.png"):
        assert len(figures[name].legends) == 1


def _styles(ax) -> dict[str, tuple]:
    """``{label: (colour, marker)}`` of the labelled lines and error bars of ``ax``."""
    handles, labels = ax.get_legend_handles_labels()
    styles = {}
    for handle, label in zip(handles, labels, strict=True):
        line = handle[0] if isinstance(handle, tuple) or hasattr(handle, "lines") else handle
        line = line.lines[0] if hasattr(line, "lines") else line
        styles[label] = (to_rgba(line.get_color()), line.get_marker())
    return styles


def test_every_policy_has_its_own_colour_and_marker_the_same_in_every_figure(figures):
    policies = ["dann", "zero", "ppo-residual", "ppo"]
    seen: dict[str, tuple] = {}
    for name in ("profiles.png", "return_cost.png"):
        (ax,) = figures[name].axes
        styles = _styles(ax)
        assert set(policies) <= set(styles)
        assert len({styles[p] for p in policies}) == len(policies)  # colour and marker pairs differ
        assert len({styles[p][0] for p in policies}) == len(policies)  # and so do the colours
        assert len({styles[p][1] for p in policies}) == len(policies)  # and the markers
        for p in policies:
            assert seen.setdefault(p, styles[p]) == styles[p]  # the same style in both figures
    legend = figures["learning_curves.png"].legends[0]
    assert [t.get_text() for t in legend.get_texts()] == [
        "ppo-residual (mean of 2 seeds)",
        "ppo (mean of 2 seeds)",
        "dann (same scenarios)",
        "zero (same scenarios)",
    ]
    (points,) = figures["score_norm.png"].axes
    markers = {line.get_marker() for line in points.lines if line.get_marker() not in ("", "None", "|", "_")}
    assert len(markers) >= 3  # the policies with a score (the reference's interval may be degenerate)


def test_write_figures_writes_every_figure(tmp_path):
    paths = write_figures(analyse(_study(), _results()), tmp_path)
    assert [p.name for p in paths] == list(FIGURES)
    assert all(p.stat().st_size > 0 for p in paths)


def test_the_sweeps_figure_gives_every_controller_its_own_colour_and_marker_and_its_legend_beside_the_panels():
    base = analyse(_study(), _results())
    interval = Interval(0.5, 0.4, 0.6)

    def rows(scale: float, sizes) -> list[SweepRow]:
        return [SweepRow(size, Interval(scale * k, scale * k - 0.1, scale * k + 0.1), interval, interval, interval,
                         0.5, 0.004) for k, size in enumerate(sizes)]  # fmt: skip

    sweeps = {
        handicap: {
            "dann": rows(-0.2, HANDICAP_SWEEPS[handicap].sizes),
            "zero": rows(0.0, HANDICAP_SWEEPS[handicap].sizes),
        }
        for handicap in ("latency", "sensor-noise")
    }
    fig = draw_figures(replace(base, sweeps=sweeps))["sweeps.png"]
    _clear_of_each_other(fig)
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [
        "dann",
        "zero",
        "score 1: dann without handicap",
        "score 0: zero without handicap",
    ]
    assert [ax.get_xlabel() for ax in fig.axes] == ["action_latency [control periods]", "sensor_noise [m and rad]"]
    for ax in fig.axes:
        styles = [
            (to_rgba(line.get_color()), line.get_marker()) for line in ax.lines if line.get_label() in ("dann", "zero")
        ]
        assert len(styles) == 2 and styles[0][0] != styles[1][0] and styles[0][1] != styles[1][1]
