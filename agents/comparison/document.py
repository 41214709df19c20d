"""The document of ``pa10-gym compare`` (``comparison.md``): commands, setup, budget, tables, verdicts, figures.

Every number comes from :class:`~agents.comparison.compute.ComparisonResults`; nothing here
computes a score or reads a run folder.
"""

from __future__ import annotations

import platform

import numpy as np

from agents.comparison.compute import ComparisonResults, episodes_text, summary_value
from agents.comparison.config import ComparisonConfig
from agents.evaluation import SUITES
from pa10_gym.state import DANGER_DISTANCE

__all__ = ["render_document", "table", "verdicts"]

#: (summary key, column title, statistic, factor, format)
_COLUMNS = (
    ("episode_return", "return", "mean", 1.0, "{:.1f}"),
    ("rms_tracking_error", "RMS error [mm]", "mean", 1e3, "{:.2f}"),
    ("max_tracking_error", "max error [mm] (worst)", "worst", 1e3, "{:.1f}"),
    ("min_clearance", "min clearance [mm] (worst)", "worst", 1e3, "{:.1f}"),
    ("collision_rate", "collision rate", "mean", 1.0, "{:.2f}"),
    ("danger_time", "danger time [s]", "mean", 1.0, "{:.2f}"),
    ("joint_limit_hits", "joint-limit hits", "mean", 1.0, "{:.1f}"),
    ("actions_clipped", "clipped action entries", "mean", 1.0, "{:.1f}"),
    ("action_smoothness", "smoothness", "mean", 1.0, "{:.4f}"),
    ("compute_time_per_step", "compute [ms/step]", "mean", 1e3, "{:.2f}"),
)


def _cell(summary: dict, key: str, stat: str, factor: float, fmt: str) -> str:
    value = summary_value(summary, key, stat) * factor
    text = fmt.format(value) if np.isfinite(value) else "-"
    if key == "episode_return":
        std = summary_value(summary, key, "std")
        text += f" ± {std:.1f}"
    return text


def table(scores: dict, suite: str) -> str:
    head = "| policy | " + " | ".join(c[1] for c in _COLUMNS) + " |"
    rule = "|---|" + "---:|" * len(_COLUMNS)
    rows = [
        f"| {label} | " + " | ".join(_cell(per_suite[suite], *c[:1], *c[2:]) for c in _COLUMNS) + " |"
        for label, per_suite in scores.items()
    ]
    return "\n".join([head, rule, *rows])


def verdicts(config: ComparisonConfig, results: ComparisonResults) -> list[str]:
    """Factual comparisons of each agent with the DANN on each suite (computed, not written by hand).

    Policies are scored on the same scenarios, so the return is also compared episode by episode:
    the mean paired difference, its standard error, and the episodes where the agent did better.
    """
    scores = results.scores
    if "dann" not in scores:
        return []
    lines = []
    for spec in config.agents:
        for suite in config.suites:
            agent, dann = scores[spec.name][suite], scores["dann"][suite]
            ret_a, ret_d = (summary_value(s, "episode_return", "mean") for s in (agent, dann))
            col_a, col_d = (summary_value(s, "collision_rate", "mean") for s in (agent, dann))
            err_a, err_d = (summary_value(s, "rms_tracking_error", "mean") for s in (agent, dann))
            risk_a, risk_d = (summary_value(s, "danger_time", "mean") for s in (agent, dann))
            diff = results.paired_returns[spec.name, suite]
            paired = f"{np.mean(diff):+.1f}"
            if len(diff) > 1:
                paired += f" ± {np.std(diff, ddof=1) / np.sqrt(len(diff)):.1f} (standard error)"
            collisions = "more" if col_a > col_d else ("fewer" if col_a < col_d else "the same")
            lines.append(
                f"- {spec.name} on {suite}: mean return {ret_a:.1f} vs DANN {ret_d:.1f}, paired difference "
                f"{paired}, better in {int(np.sum(diff > 0))} of {len(diff)} scenarios; collision rate "
                f"{col_a:.2f} vs {col_d:.2f} ({collisions}); danger time {risk_a:.2f} s vs {risk_d:.2f} s; "
                f"RMS tracking error {1e3 * err_a:.2f} mm vs {1e3 * err_d:.2f} mm."
            )
    return lines


def _from_nothing(command: str) -> list[str]:
    """The command that retrains and rescores from nothing, if ``command`` only reused saved results."""
    words = command.split()
    fresh = [w for w in words if w not in ("--no-train", "--rescore")]
    if not command or fresh == words:
        return []
    return [
        "from models that the same command without `--no-train`/`--rescore` trained; from nothing (after",
        "deleting the runs folder):",
        "",
        "```bash",
        " ".join(fresh),
        "```",
        "",
    ]


def _scoring_wall_time(scores: dict) -> float:
    return sum(float(s.get("wall_time_s", 0.0)) for per_suite in scores.values() for s in per_suite.values())


def _residual_setup(config: ComparisonConfig) -> list[str]:
    residual = [config.agent_config(spec) for spec in config.agents if spec.mode == "residual"]
    if not residual:
        return []
    c = residual[0]
    observed = "and observe its action" if c.observe_base_action else "without observing its action"
    return [
        f"- Residual agents correct `{c.base_policy}` (the DANN of eq. 11 for `dann`): applied action =",
        f"  clip(base + {c.residual_scale} * residual); they start with a near-zero residual (last layer",
        f"  scaled by {c.residual_init_scale}) {observed}.",
    ]


def _commands(config: ComparisonConfig) -> list[str]:
    return [
        "# Controllers and learned agents on the PA10-7C obstacle-avoidance suites",
        "",
        "Generated by `pa10-gym compare`; every number below is what that command computed. Re-running the",
        "command loads the saved models and cached scores (in the runs folder, not committed) and rewrites this",
        "file; deleting the runs folder retrains from nothing.",
        "",
        "## Commands",
        "",
        "This document was written by",
        "",
        "```bash",
        config.command or "pa10-gym compare",
        "```",
        "",
        *_from_nothing(config.command),
        "Single pieces: `pa10-gym train --algo ALGO --mode MODE --env ID --total-steps N --seed S --out DIR`,",
        "`pa10-gym evaluate --policy NAME_OR_MODEL --suite SUITE --episodes N --seed S --out DIR`.",
        "",
    ]


def _setup(config: ComparisonConfig) -> list[str]:
    suites = ", ".join(f"`{s}` ({SUITES[s]}, {episodes_text(config.episodes_of(s))})" for s in config.suites)
    return [
        "## Setup",
        "",
        f"- Suites: {suites};",
        f"  episode `k` uses scenario seed `{config.test_seed} + k`, the same for every policy, disjoint from",
        "  training seeds (run seed `S` trains on `S * 10^6 + k`) and from the validation seeds of the",
        "  learning curves.",
        f"- Agents: trained on `{config.env_id}` with run seed {config.seed}, stable-baselines3 `MlpPolicy` and",
        "  the per-algorithm defaults of `agents.config` (hyper-parameters, network sizes, parallel envs; each",
        "  run's `config.json` holds all of them), observations normalised by running statistics.",
        *_residual_setup(config),
        f"- Machine: {platform.processor() or platform.machine()}, shared 2-core CPU, torch with 1 thread.",
        "",
    ]


def _training_budget(results: ComparisonResults) -> list[str]:
    lines = ["## Training budget", "", "| agent | env steps | wall time [min] | steps/s |", "|---|---:|---:|---:|"]
    for record in results.training:
        rate = record.steps / max(record.wall_time_s, 1e-9)
        lines.append(f"| {record.agent} | {record.steps} | {record.wall_time_s / 60:.1f} | {rate:.0f} |")
    total_wall = sum(record.wall_time_s for record in results.training)
    scoring = _scoring_wall_time(results.scores)
    return [
        *lines,
        "",
        f"Training wall time in all: {total_wall / 60:.1f} min (including the periodic validation episodes).",
        f"Scoring every policy on the suites took {scoring / 60:.1f} min; this invocation of",
        f"`compare` took {results.wall_time_s / 60:.1f} min (training not already done plus scoring not cached).",
        "",
    ]


def _results(config: ComparisonConfig, results: ComparisonResults) -> list[str]:
    lines = [
        "## Results",
        "",
        "Return: mean ± std over episodes. Errors and clearances in mm; `worst` columns are the worst episode.",
        f"Danger time: time with any link inside the {DANGER_DISTANCE} m danger zone (the safety cost). "
        "Smoothness: mean norm",
        "of the change of action between steps. Clipped action entries: entries of the policy's action beyond",
        "[-1, 1] that the env clipped, per episode (a controller's excursion past its velocity limits).",
        "Compute: time in `predict` per step on this machine.",
        "",
    ]
    for suite in config.suites:
        title = f"### Suite `{suite}` ({SUITES[suite]}, {episodes_text(config.episodes_of(suite))})"
        lines += [title, "", table(results.scores, suite), ""]
    found = verdicts(config, results)
    if found:
        lines += ["## Agents against the DANN (computed from the tables)", "", *found, ""]
    return lines


def _figures(figures: dict[str, str]) -> list[str]:
    lines = ["## Figures", "", f"![Main metrics per suite]({figures['bars']})", ""]
    if "curves" in figures:
        lines += [
            "Learning curves: the periodic evaluation during training on validation seeds of the training env;",
            "the dashed line is the DANN on the same seeds.",
            "",
            f"![Learning curves]({figures['curves']})",
            "",
        ]
    return lines


def render_document(config: ComparisonConfig, results: ComparisonResults, figures: dict[str, str]) -> str:
    """``comparison.md``: the sections above, from the computed results and the figure files."""
    sections = (
        _commands(config),
        _setup(config),
        _training_budget(results),
        _results(config, results),
        _figures(figures),
    )
    return "\n".join(line for section in sections for line in section)
