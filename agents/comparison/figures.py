"""The figures of ``pa10-gym compare``: bar charts of the main metrics and the agents' learning curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.comparison.compute import ComparisonResults, summary_value
from agents.comparison.config import ComparisonConfig
from pa10_gym.files import write_figure

__all__ = ["write_figures"]

#: Metrics of the bar charts: (summary key, title, statistic, factor).
_BARS = (
    ("episode_return", "return (mean)", "mean", 1.0),
    ("rms_tracking_error", "RMS tracking error [mm] (mean)", "mean", 1e3),
    ("min_clearance", "min clearance [mm] (worst)", "worst", 1e3),
    ("collision_rate", "collision rate", "mean", 1.0),
    ("danger_time", "time in danger zone [s] (mean)", "mean", 1.0),
)


def write_figures(config: ComparisonConfig, results: ComparisonResults, docs: Path) -> dict[str, str]:
    """Write the bar charts (every policy, every suite) and, with agents, the learning curves into ``docs``.

    Returns:
        Figure key (``bars``, ``curves``) -> file name in ``docs``.
    """
    scores, references = results.scores, results.references
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = {}
    labels = list(scores)
    colors = plt.get_cmap("tab20")(np.linspace(0, 1, max(len(labels), 2)))
    fig, axes = plt.subplots(len(_BARS), len(config.suites), figsize=(4.2 * len(config.suites), 2.6 * len(_BARS)))
    axes = np.atleast_2d(axes).reshape(len(_BARS), len(config.suites))
    for i, (key, title, stat, factor) in enumerate(_BARS):
        for j, suite in enumerate(config.suites):
            ax = axes[i, j]
            values = [summary_value(scores[label][suite], key, stat) * factor for label in labels]
            values = [v if np.isfinite(v) else np.nan for v in values]
            ax.bar(range(len(labels)), values, color=colors[: len(labels)])
            if key == "episode_return":
                finite = [v for v in values if np.isfinite(v)]
                if finite and min(finite) < 0:
                    ax.set_yscale("symlog", linthresh=10.0)
            ax.set_xticks(range(len(labels)), labels, rotation=60, ha="right", fontsize=7)
            ax.set_title(f"{suite}: {title}", fontsize=9)
            ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    bars = docs / "comparison_bars.png"
    write_figure(bars, fig, dpi=110)
    plt.close(fig)
    figures["bars"] = bars.name

    if config.agents:
        fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
        panels = (
            ("return_mean", "validation return (mean)"),
            ("rms_tracking_error_mean", "validation RMS tracking error [m] (mean)"),
            ("collision_rate", "validation collision rate"),
        )
        for ax, (key, title) in zip(axes, panels, strict=True):
            for spec in config.agents:
                curve = results.curves[spec.name]
                if curve:
                    ax.plot([r["timesteps"] for r in curve], [r[key] for r in curve], marker="o", ms=3, label=spec.name)
            for name, ref in references.items():
                if ref is not None:
                    ax.axhline(ref[key], color="k", ls="--", lw=1, label=f"{name} (same seeds)")
            ax.set_xlabel("training env steps")
            ax.ticklabel_format(axis="x", style="sci", scilimits=(3, 3))
            ax.set_title(title, fontsize=9)
            ax.grid(alpha=0.3)
            if key == "return_mean":
                ax.set_yscale("symlog", linthresh=10.0)
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        curves = docs / "learning_curves.png"
        write_figure(curves, fig, dpi=110)
        plt.close(fig)
        figures["curves"] = curves.name
    return figures
