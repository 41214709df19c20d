"""The figures of a study, drawn from a :class:`~agents.study.analysis.StudyAnalysis` (nothing is computed here).

- ``iqm.png``: per suite, the IQM of the return of every policy with its 95 % CI;
- ``profiles.png``: per suite, the performance profiles with their bootstrap bands (controllers
  dashed);
- ``learning_curves.png``: validation return against env steps, the mean over seeds and the
  band from the lowest to the highest seed;
- ``return_cost.png``: per suite, IQM of the return against the mean cost (danger time), both
  with their 95 % CIs.
"""

from __future__ import annotations

from pathlib import Path

from agents.study.analysis import StudyAnalysis
from pa10_gym.files import write_figure
from pa10_gym.scoring import METRICS

__all__ = ["FIGURES", "write_figures"]

#: File names of the figures, in the document's order.
FIGURES: tuple[str, ...] = ("iqm.png", "profiles.png", "learning_curves.png", "return_cost.png")


def _colours(names: list[str]) -> dict[str, tuple]:
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]  # the dark shades first, then the light ones
    return {name: cmap((2 * k) % 20 + (k // 10) % 2) for k, name in enumerate(names)}


def _subplots(n: int, width: float = 4.8, height: float = 3.8):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, n, figsize=(width * n, height), squeeze=False)
    return fig, list(axes[0])


def _err(interval) -> list[list[float]]:
    """Matplotlib's asymmetric error bar of an interval: ``[[value - low], [high - value]]``."""
    return [[interval.value - interval.low], [interval.high - interval.value]]


_RETURN, _COST = METRICS["episode_return"], METRICS["danger_time"]


def _per_suite(analysis: StudyAnalysis, draw, height: float = 3.8):
    """One panel per suite, side by side: ``draw(ax, suite)`` on each, then its grid; ``(figure, axes)``."""
    suites = [s for s, _ in analysis.config.suites]
    fig, axes = _subplots(len(suites), height=height)
    for ax, suite in zip(axes, suites, strict=True):
        draw(ax, suite)
        ax.grid(alpha=0.3)
    return fig, axes


def _iqm(analysis: StudyAnalysis, names: list[str], colours):
    def draw(ax, suite: str) -> None:
        for k, name in enumerate(names):
            ret = analysis.rows[suite][name].ret
            ax.errorbar(ret.value, k, xerr=_err(ret), fmt="o", color=colours[name], capsize=3)
        ax.set_yticks(range(len(names)), names)
        ax.invert_yaxis()
        ax.set_title(f"{suite}: IQM of the {_RETURN.title}, 95 % CI")

    return _per_suite(analysis, draw, height=0.35 * len(names) + 1.5)[0]


def _profiles(analysis: StudyAnalysis, names: list[str], colours):
    def draw(ax, suite: str) -> None:
        taus = analysis.profiles[suite]["taus"]
        for name in names:
            profile, band = analysis.profiles[suite][name]
            style = "-" if analysis.config.agent(name).learned else "--"
            ax.plot(taus, profile, style, color=colours[name], label=name)
            ax.fill_between(taus, band[0], band[1], color=colours[name], alpha=0.2)
        ax.set_xlabel(f"{_RETURN.title} threshold tau")
        ax.set_ylabel(f"fraction of episodes with {_RETURN.title} > tau")
        ax.set_title(f"{suite}: performance profiles")

    fig, axes = _per_suite(analysis, draw)
    axes[-1].legend(fontsize=7, loc="lower left")
    return fig


def _curves(analysis: StudyAnalysis, colours):
    fig, axes = _subplots(1, width=7.0, height=4.5)
    ax = axes[0]
    for name, curve in analysis.curves.items():
        steps, returns = curve["timesteps"], curve["returns"]
        ax.plot(steps, returns.mean(axis=0), color=colours[name], label=f"{name} ({returns.shape[0]} seeds)")
        ax.fill_between(steps, returns.min(axis=0), returns.max(axis=0), color=colours[name], alpha=0.2)
    if analysis.reference_validation is not None:
        ax.axhline(
            analysis.reference_validation,
            color="black",
            linestyle="--",
            linewidth=1.0,
            label=f"{analysis.config.reference} (same validation scenarios)",
        )
    ax.set_xlabel("env steps")
    ax.set_ylabel(f"validation {_RETURN.title} (mean over seeds; band: min-max)")
    ax.set_title(f"learning curves on {analysis.config.training_env}")
    ax.grid(alpha=0.3)
    if analysis.curves:
        ax.legend(fontsize=7)
    return fig


def _return_cost(analysis: StudyAnalysis, names: list[str], colours):
    def draw(ax, suite: str) -> None:
        for name in names:
            row = analysis.rows[suite][name]
            ax.errorbar(row.cost.value, row.ret.value, xerr=_err(row.cost), yerr=_err(row.ret), fmt="o",
                        color=colours[name], label=name, capsize=2)  # fmt: skip
        ax.set_xlabel(f"mean cost: {_COST.label()}")
        ax.set_ylabel(f"IQM of the {_RETURN.title}")
        ax.set_title(f"{suite}: {_RETURN.title} against cost (95 % CIs)")

    fig, axes = _per_suite(analysis, draw)
    axes[-1].legend(fontsize=7)
    return fig


def write_figures(analysis: StudyAnalysis, folder: Path) -> list[Path]:
    """Draw :data:`FIGURES` into ``folder``; their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [a.name for a in analysis.config.agents]
    colours = _colours(names)
    figures = (
        _iqm(analysis, names, colours),
        _profiles(analysis, names, colours),
        _curves(analysis, colours),
        _return_cost(analysis, names, colours),
    )
    paths = []
    for name, fig in zip(FIGURES, figures, strict=True):
        fig.tight_layout()
        paths.append(write_figure(Path(folder) / name, fig, dpi=110))
        plt.close(fig)
    return paths
