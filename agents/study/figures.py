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
from pathlib import Path

from agents.study.analysis import StudyAnalysis
from pa10_gym.files import write_figure
from pa10_gym.scoring import METRICS
from pa10_gym.suites import HANDICAP_SWEEPS

__all__ = ["FIGURES", "write_figures"]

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


def _colours(names: list[str]) -> dict[str, tuple]:
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]  # the dark shades first, then the light ones
    return {name: cmap((2 * k) % 20 + (k // 10) % 2) for k, name in enumerate(names)}


def _grid(n: int, width: float = 4.8, height: float = 3.8, columns: int = _COLUMNS):
    """``n`` panels in rows of ``columns``; ``(figure, the n axes)`` (spare axes hidden)."""
    import matplotlib.pyplot as plt

    n = max(1, n)
    cols = min(columns, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def _err(interval) -> list[list[float]]:
    """Matplotlib's asymmetric error bar of an interval: ``[[value - low], [high - value]]``."""
    return [[interval.value - interval.low], [interval.high - interval.value]]


def _per_suite(analysis: StudyAnalysis, draw, height: float = 3.8):
    suites = [s for s, _ in analysis.config.suites]
    fig, axes = _grid(len(suites), height=height)
    for ax, suite in zip(axes, suites, strict=True):
        draw(ax, suite)
        ax.grid(alpha=0.3)
    return fig, axes


def _points(analysis: StudyAnalysis, colours, value, title: str, zero_line: float | None):
    def draw(ax, suite: str) -> None:
        names = list(analysis.rows[suite])
        for k, name in enumerate(names):
            interval = value(analysis.rows[suite][name])
            if interval is not None:
                ax.errorbar(interval.value, k, xerr=_err(interval), fmt="o", color=colours[name], capsize=3)
        ax.set_yticks(range(len(names)), names, fontsize=7)
        ax.invert_yaxis()
        if zero_line is not None:
            ax.axvline(zero_line, color="black", linewidth=0.8, linestyle="--")
        ax.set_title(f"{suite}: {title}", fontsize=9)

    longest = max(len(rows) for rows in analysis.rows.values())
    return _per_suite(analysis, draw, height=0.3 * longest + 1.5)[0]


def _profiles(analysis: StudyAnalysis, colours):
    def draw(ax, suite: str) -> None:
        taus = analysis.profiles[suite]["taus"]
        for name in analysis.rows[suite]:
            profile, band = analysis.profiles[suite][name]
            style = "-" if analysis.config.policy(name).learned else "--"
            ax.plot(taus, profile, style, color=colours[name], label=name)
            ax.fill_between(taus, band[0], band[1], color=colours[name], alpha=0.2)
        ax.set_xlabel(f"{_RETURN.title} threshold tau")
        ax.set_ylabel(f"fraction of episodes with {_RETURN.title} > tau")
        ax.set_title(f"{suite}: performance profiles", fontsize=9)
        ax.legend(fontsize=6, loc="lower left")

    return _per_suite(analysis, draw)[0]


def _curves(analysis: StudyAnalysis, colours):
    groups: dict[str, list] = {}
    for curve in analysis.curves.values():
        groups.setdefault(curve.validation, []).append(curve)
    fig, axes = _grid(2 * max(1, len(groups)), width=5.5, height=4.0, columns=2)
    for k, (name, curves) in enumerate(groups.items()):
        for ax, axis in zip(axes[2 * k : 2 * k + 2], ("steps", "wall"), strict=True):
            for c in curves:
                mean, low, high = c.returns.mean(axis=0), c.returns.min(axis=0), c.returns.max(axis=0)
                x = c.timesteps if axis == "steps" else c.wall_s.mean(axis=0)
                ax.plot(x, mean, color=colours[c.policy], label=f"{c.policy} ({c.returns.shape[0]} seeds)")
                ax.fill_between(x, low, high, color=colours[c.policy], alpha=0.2)
            level = curves[0]
            if level.reference_level is not None:
                ax.axhline(level.reference_level, color="black", linestyle="--", linewidth=1.0,
                           label=f"{analysis.config.reference} (same scenarios)")  # fmt: skip
                ax.axhline(level.anchor_level, color="grey", linestyle=":", linewidth=1.0,
                           label=f"{analysis.config.anchor} (same scenarios)")  # fmt: skip
            ax.set_xlabel("env steps" if axis == "steps" else "training wall time [s] (mean over seeds)")
            ax.set_ylabel(f"validation {_RETURN.title}")
            ax.set_title(name.removeprefix("validation:"), fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
    if not groups:
        for ax in axes:
            ax.set_title("no learning curves")
    return fig


def _return_cost(analysis: StudyAnalysis, colours):
    def draw(ax, suite: str) -> None:
        for name, row in analysis.rows[suite].items():
            ax.errorbar(row.danger_time.value, row.return_mean.value, xerr=_err(row.danger_time),
                        yerr=_err(row.return_mean), fmt="o", color=colours[name], label=name, capsize=2)  # fmt: skip
        ax.set_xlabel(f"mean {_COST.label()}")
        ax.set_ylabel(f"mean {_RETURN.title}")
        ax.set_title(f"{suite}: {_RETURN.title} against danger time", fontsize=9)
        ax.legend(fontsize=6)

    return _per_suite(analysis, draw)[0]


def _sweeps(analysis: StudyAnalysis, colours):
    handicaps = list(analysis.sweeps)
    fig, axes = _grid(len(handicaps))
    for ax, handicap in zip(axes[: len(handicaps)], handicaps, strict=True):  # one panel drawn for none
        sweep = HANDICAP_SWEEPS[handicap]
        labels = [repr(s) for s in sweep.sizes]
        for name, rows in analysis.sweeps[handicap].items():
            values = [r.score_norm.value if r.score_norm is not None else float("nan") for r in rows]
            ax.plot(range(len(rows)), values, "o-", color=colours[name], label=name)
        ax.set_xticks(range(len(labels)), labels)
        ax.axhline(1.0, color="black", linestyle="--", linewidth=0.8)
        ax.axhline(0.0, color="grey", linestyle=":", linewidth=0.8)
        ax.set_xlabel(f"{sweep.argument}" + (f" [{sweep.unit}]" if sweep.unit else ""))
        ax.set_ylabel("normalised score")
        ax.set_title(f"{handicap} on {sweep.base}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    if not handicaps:
        axes[0].set_title("no handicap sweeps")
    return fig


def write_figures(analysis: StudyAnalysis, folder: Path) -> list[Path]:
    """Draw :data:`FIGURES` into ``folder``; their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = _colours([p.name for p in analysis.config.policies])
    figures = (
        _points(analysis, colours, lambda r: r.score_norm, "normalised score, 95 % CI", 1.0),
        _points(analysis, colours, lambda r: r.diff_return, f"mean {_RETURN.title} minus the reference's", 0.0),
        _profiles(analysis, colours),
        _curves(analysis, colours),
        _return_cost(analysis, colours),
        _sweeps(analysis, colours),
    )
    paths = []
    for name, fig in zip(FIGURES, figures, strict=True):
        fig.tight_layout()
        paths.append(write_figure(Path(folder) / name, fig, dpi=100))
        plt.close(fig)
    return paths
