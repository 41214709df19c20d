"""The figures of ``benchmarks/training.py`` and ``scripts/learnability.py``: each run in its own colour and
marker, legends outside the axes, and a figure title, clear of legend and axes, that says what is drawn."""

from __future__ import annotations

import json
from pathlib import Path

from matplotlib.colors import to_rgba
from repo_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]


def _module(path: str):
    return load_script(path, Path(path).stem + "_figures")


def _legends_and_title_clear(fig) -> list:
    fig.canvas.draw()
    legends = [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend() is not None)]
    assert legends
    title = fig._suptitle.get_window_extent()
    for legend in legends:
        box = legend.get_window_extent()
        assert not any(box.overlaps(ax.get_window_extent()) for ax in fig.axes)  # outside every axes
        assert not title.overlaps(box)
    assert not any(title.overlaps(ax.get_window_extent()) for ax in fig.axes)
    return legends


def test_the_training_curve_has_its_legend_beside_the_axes_and_says_what_it_shows():
    rows = [{"timesteps": str(1000 * k), "return_mean": str(100.0 * k)} for k in range(1, 11)]
    fig = _module("benchmarks/training.py").curve_figure(rows, zero=50.0, dann=900.0)
    (legend,) = _legends_and_title_clear(fig)
    assert [t.get_text() for t in legend.get_texts()] == [
        "ppo (parallel)",
        "zero velocity (held-out seeds)",
        "DANN (held-out seeds)",
    ]
    assert "mean episode return on the validation scenarios during training" in fig.get_suptitle()


def test_the_learnability_figure_gives_every_seed_its_own_colour_and_marker():
    result = json.loads((ROOT / "docs" / "results" / "learnability.json").read_text())
    fig = _module("scripts/learnability.py").learnability_figure(result)
    legends = _legends_and_title_clear(fig)
    assert len(legends) == 2  # one below each task's panel
    assert "(R - R_zero) / (R_dann - R_zero)" in fig.get_suptitle()
    for ax in fig.axes:
        styles = [
            (to_rgba(line.get_color()), line.get_marker()) for line in ax.lines if line.get_label().startswith("seed")
        ]
        assert len(styles) == 3
        assert len({c for c, _ in styles}) == 3 and len({m for _, m in styles}) == 3
