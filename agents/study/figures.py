"""The figures of a study, drawn from a :class:`~agents.study.analysis.StudyAnalysis` (nothing is computed here).

- ``score_norm.png``: per suite, the normalised score of every policy with its 95 % interval;
- ``paired_diff.png``: per suite, the paired difference of mean return against the reference;
- ``profiles.png``: per suite, the performance profiles with their bootstrap bands (controllers dashed);
- ``learning_curves.png``: per training distribution (and trainer), validation return against env
  steps and against training wall time, the mean over seeds and the band from the lowest to the
  highest seed, with the reference's (dashed) and the anchor's (dotted) level on the same scenarios;
- ``return_cost.png``: per suite, mean return against mean danger time, both with their intervals;
- ``sweeps.png``: per swept handicap, the normalised score of each controller against the size.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

from agents.study.analysis import StudyAnalysis
from pa10_gym.files import write_figure
from pa10_gym.plotting import legend_beside, new_figure, run_styles
from pa10_gym.scoring import METRICS
from pa10_gym.suites import HANDICAP_SWEEPS

__all__ = ["FIGURES", "draw_figures", "write_figures"]

#: File names of the figures, in the document's order.
FIGURES: tuple[str, ...] = (
    "score_norm.png",
    "paired_diff.png",
    "profiles.png",
    "learning_curves.png",
    "return_cost.png",
    "sweeps.png",
)
#: Panels per row.
_COLUMNS = 4
_RETURN, _COST = METRICS["episode_return"], METRICS["danger_time"]
Styles = dict[str, dict[str, Any]]


def _styles(names: list[str]) -> Styles:
    """Each policy's own colour, marker and line style (:func:`pa10_gym.plotting.run_styles`), the same in
    every figure."""
    return dict(zip(names, run_styles(len(names)), strict=True)) if names else {}


def _grid(n: int, width: float = 4.8, height: float = 3.8, columns: int = _COLUMNS):
    """``n`` panels in rows of ``columns``; ``(figure, the n axes)`` (spare axes removed)."""
    n = max(1, n)
    cols = min(columns, n)
    rows = math.ceil(n / cols)
    fig = new_figure(width * cols + 2.5, height * rows + 0.6)
    flat = list(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax in flat[n:]:
        ax.remove()
    return fig, flat[:n]


def _finish(fig, axes, title: str):
    """``fig`` with ``title`` above its panels (:func:`_title`) and one legend of ``axes`` beside them."""
    _title(fig, title)
    legend_beside(fig, *axes, fontsize=7)
    return fig


def _title(fig, text: str, fontsize: float = 10) -> None:
    """``text`` as the figure's title, wrapped to the figure's width."""
    width = fig.get_figwidth() * 72 / (0.55 * fontsize)  # characters that fit [1]
    fig.suptitle(textwrap.fill(text, max(30, int(width))), fontsize=fontsize)


def _err(interval) -> list[list[float]]:
    """Matplotlib's asymmetric error bar of an interval: ``[[value - low], [high - value]]``."""
    return [[interval.value - interval.low], [interval.high - interval.value]]


def _per_suite(analysis: StudyAnalysis, draw, height: float = 3.8):
    suites = [s for s, _ in analysis.config.suites]
    fig, axes = _grid(len(suites), height=height)
    for ax, suite in zip(axes, suites, strict=True):
        draw(ax, suite)
        ax.set_title(f"suite {suite}", fontsize=9)
        ax.grid(alpha=0.3)
    return fig, axes


def _points(analysis: StudyAnalysis, styles: Styles, value, title: str, xlabel: str, zero_line: float | None):
    def draw(ax, suite: str) -> None:
        names = list(analysis.rows[suite])
        for k, name in enumerate(names):
            interval = value(analysis.rows[suite][name])
            if interval is not None:
                style = styles[name]
                ax.errorbar(interval.value, k, xerr=_err(interval), fmt=style["marker"], color=style["color"],
                            markersize=7, capsize=3)  # fmt: skip
        ax.set_yticks(range(len(names)), names, fontsize=7)
        ax.invert_yaxis()
        if zero_line is not None:
            ax.axvline(zero_line, color="black", linewidth=0.8, linestyle="--")
        ax.set_xlabel(xlabel, fontsize=8)

    longest = max(len(rows) for rows in analysis.rows.values())
    fig = _per_suite(analysis, draw, height=0.3 * longest + 1.5)[0]
    _title(fig, title)
    return fig


def _profiles(analysis: StudyAnalysis, styles: Styles):
    def draw(ax, suite: str) -> None:
        taus = analysis.profiles[suite]["taus"]
        every = max(1, len(taus) // 10)
        for k, name in enumerate(analysis.rows[suite]):
            profile, band = analysis.profiles[suite][name]
            style = {**styles[name], "linestyle": "-" if analysis.config.policy(name).learned else "--"}
            ax.plot(taus, profile, label=name, markersize=4, markevery=(k % every, every), **style)
            ax.fill_between(taus, band[0], band[1], color=style["color"], alpha=0.2)
        ax.set_xlabel(f"{_RETURN.title} threshold tau")
        ax.set_ylabel(f"fraction of episodes with {_RETURN.title} > tau")

    return _finish(
        *_per_suite(analysis, draw),
        f"Performance profiles: fraction of episodes whose {_RETURN.title} exceeds tau, with its 95 % bootstrap "
        "band (learned policies solid, controllers dashed)",
    )


def _curves(analysis: StudyAnalysis, styles: Styles):
    groups: dict[str, list] = {}
    for curve in analysis.curves.values():
        groups.setdefault(curve.validation, []).append(curve)
    fig, axes = _grid(2 * max(1, len(groups)), width=5.5, height=4.0, columns=2)
    for k, (name, curves) in enumerate(groups.items()):
        for ax, axis in zip(axes[2 * k : 2 * k + 2], ("steps", "wall"), strict=True):
            for c in curves:
                mean, low, high = c.returns.mean(axis=0), c.returns.min(axis=0), c.returns.max(axis=0)
                x = c.timesteps if axis == "steps" else c.wall_s.mean(axis=0)
                style = styles[c.policy]
                ax.plot(x, mean, label=f"{c.policy} (mean of {c.returns.shape[0]} seeds)", markersize=4, **style)
                ax.fill_between(x, low, high, color=style["color"], alpha=0.2)
            level = curves[0]
            if level.reference_level is not None:
                ax.axhline(level.reference_level, color="black", linestyle="--", linewidth=1.0,
                           label=f"{analysis.config.reference} (same scenarios)")  # fmt: skip
                ax.axhline(level.anchor_level, color="grey", linestyle=":", linewidth=1.0,
                           label=f"{analysis.config.anchor} (same scenarios)")  # fmt: skip
            ax.set_xlabel("env steps" if axis == "steps" else "training wall time [s] (mean over seeds)")
            ax.set_ylabel(f"mean validation {_RETURN.title}")
            ax.set_title(name.removeprefix("validation:"), fontsize=9)
            ax.grid(alpha=0.3)
    if not groups:
        for ax in axes:
            ax.set_title("no learning curves")
    return _finish(
        fig,
        axes,
        f"Learning curves: mean validation {_RETURN.title} over the seeds (band: lowest to highest seed) against "
        "env steps (left) and training wall time (right)",
    )


def _return_cost(analysis: StudyAnalysis, styles: Styles):
    def draw(ax, suite: str) -> None:
        for name, row in analysis.rows[suite].items():
            style = styles[name]
            ax.errorbar(row.danger_time.value, row.return_mean.value, xerr=_err(row.danger_time),
                        yerr=_err(row.return_mean), fmt=style["marker"], color=style["color"], label=name, markersize=7,
                        capsize=2)  # fmt: skip
        ax.set_xlabel(f"mean {_COST.label()}")
        ax.set_ylabel(f"mean {_RETURN.label()}")

    return _finish(
        *_per_suite(analysis, draw),
        f"Mean episode {_RETURN.title} against mean {_COST.label()} per episode, both with their 95 % intervals",
    )


def _sweeps(analysis: StudyAnalysis, styles: Styles):
    handicaps = list(analysis.sweeps)
    fig, axes = _grid(len(handicaps))
    reference, anchor = analysis.config.reference, analysis.config.anchor
    for ax, handicap in zip(axes[: len(handicaps)], handicaps, strict=True):  # one panel drawn for none
        sweep = HANDICAP_SWEEPS[handicap]
        labels = [repr(s) for s in sweep.sizes]
        for name, rows in analysis.sweeps[handicap].items():
            values = [r.score_norm.value if r.score_norm is not None else float("nan") for r in rows]
            ax.plot(range(len(rows)), values, color=styles[name]["color"], marker=styles[name]["marker"], label=name)
        ax.set_xticks(range(len(labels)), labels)
        ax.axhline(1.0, color="black", linestyle="--", linewidth=0.8, label=f"score 1: {reference} without handicap")
        ax.axhline(0.0, color="grey", linestyle=":", linewidth=0.8, label=f"score 0: {anchor} without handicap")
        ax.set_xlabel(f"{sweep.argument}" + (f" [{sweep.unit}]" if sweep.unit else ""))
        ax.set_ylabel("normalised score")
        ax.set_title(f"{handicap} on suite {sweep.base}", fontsize=9)
        ax.grid(alpha=0.3)
    if not handicaps:
        axes[0].set_title("no handicap sweeps")
    return _finish(
        fig,
        axes,
        f"Handicap sweeps: normalised score (mean {_RETURN.title} - {anchor}'s) / ({reference}'s - {anchor}'s) "
        "against the handicap's size",
    )


def draw_figures(analysis: StudyAnalysis) -> dict[str, Any]:
    """The figures of :data:`FIGURES`, ``{file name: matplotlib Figure}`` (off-screen, not saved)."""
    styles = _styles([p.name for p in analysis.config.policies])
    reference, anchor = analysis.config.reference, analysis.config.anchor
    score = f"(mean {_RETURN.title} - {anchor}'s) / ({reference}'s - {anchor}'s)"
    figures = (
        _points(
            analysis,
            styles,
            lambda r: r.score_norm,
            f"Normalised score {score} with its 95 % interval (1: {reference}, 0: {anchor})",
            "normalised score",
            1.0,
        ),
        _points(
            analysis,
            styles,
            lambda r: r.diff_return,
            f"Paired difference of mean episode {_RETURN.title}: policy minus {reference}, same scenarios, "
            "with its 95 % interval",
            f"{_RETURN.title} difference to {reference}",
            0.0,
        ),
        _profiles(analysis, styles),
        _curves(analysis, styles),
        _return_cost(analysis, styles),
        _sweeps(analysis, styles),
    )
    return dict(zip(FIGURES, figures, strict=True))


def write_figures(analysis: StudyAnalysis, folder: Path) -> list[Path]:
    """Draw :data:`FIGURES` into ``folder``; their paths."""
    return [write_figure(Path(folder) / name, fig, dpi=100) for name, fig in draw_figures(analysis).items()]
