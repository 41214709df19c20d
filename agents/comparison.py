"""``pa10-gym compare``: train (or load) agents, score them with every controller, write the results document.

Layout under ``runs``: one training run folder per agent (``runs/<agent>/``, see
:mod:`agents.training`) and the cached scores ``runs/scores/<policy>/<suite>/`` (``episodes.csv``,
``summary.json``). A second invocation loads finished models and cached scores, so the document
can be regenerated without retraining; an interrupted training resumes from its last checkpoint.
The document (``comparison.md``) and its figures go to ``docs``.
"""

from __future__ import annotations

import csv
import json
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.config import ALGORITHMS, MODES, TEST_SEED, TrainConfig
from agents.evaluation import SUITES, SuiteResult, evaluate_policy, write_suite_result
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_figure, write_text

__all__ = ["AgentSpec", "ComparisonConfig", "parse_agent", "run_comparison"]


@dataclass(frozen=True)
class AgentSpec:
    """One agent of the comparison.

    Args:
        algo: ``"ppo"``, ``"sac"`` or ``"td3"``.
        mode: ``"scratch"`` or ``"residual"``.
        total_steps: training env steps, >= 1.
    """

    algo: str
    mode: str
    total_steps: int

    def __post_init__(self) -> None:
        if self.algo not in ALGORITHMS:
            raise ConfigurationError(f"agent algo must be one of {ALGORITHMS}, got {self.algo!r}")
        if self.mode not in MODES:
            raise ConfigurationError(f"agent mode must be one of {MODES}, got {self.mode!r}")
        if isinstance(self.total_steps, bool) or not isinstance(self.total_steps, int) or self.total_steps < 1:
            raise ConfigurationError(f"agent total_steps must be an integer >= 1, got {self.total_steps!r}")

    @property
    def name(self) -> str:
        """``<algo>-<mode>``, also the run folder's name."""
        return f"{self.algo}-{self.mode}"


def parse_agent(text: str) -> AgentSpec:
    """``ALGO-MODE:STEPS`` (e.g. ``ppo-residual:200000``) as an :class:`AgentSpec`."""
    try:
        name, steps = text.split(":")
        algo, mode = name.split("-")
        return AgentSpec(algo, mode, int(steps))
    except ValueError as error:
        raise ConfigurationError(
            f"agent must look like ALGO-MODE:STEPS (e.g. ppo-residual:200000), got {text!r}: {error}"
        ) from error


@dataclass(frozen=True)
class ComparisonConfig:
    """What ``compare`` trains, scores and writes.

    Args:
        agents: the agents to train (or load).
        controllers: controller names to score (``baselines.policy``), plus ``"zero"`` if wanted.
        env_id: training env id of every agent.
        suites: suite names (keys of :data:`~agents.evaluation.SUITES`).
        episodes: scoring episodes on the random suites, >= 1.
        paper_episodes: scoring episodes on the deterministic paper suite, >= 1.
        seed: run seed of every agent.
        test_seed: first scenario seed of the scoring suites.
        runs: folder of the run folders and cached scores.
        docs: folder of the document and figures.
        train: train missing agents (otherwise a missing model is an error).
        rescore: score again even where cached scores exist.
        eval_every, checkpoint_every: env steps between validation evaluations and between
            checkpoints of each agent's training; 0: a tenth and a fifth of its steps.
        command: the command line that ran the comparison (written into the document).
    """

    agents: tuple[AgentSpec, ...]
    controllers: tuple[str, ...]
    env_id: str = "PA10AvoidRandom-v1"
    suites: tuple[str, ...] = ("paper", "random", "moving")
    episodes: int = 20
    paper_episodes: int = 1
    seed: int = 0
    test_seed: int = TEST_SEED
    runs: str = "runs/comparison"
    docs: str = "docs/results"
    train: bool = True
    rescore: bool = False
    eval_every: int = 0
    checkpoint_every: int = 0
    command: str = ""

    def __post_init__(self) -> None:
        unknown = set(self.suites) - set(SUITES)
        if unknown or not self.suites:
            raise ConfigurationError(f"suites must be a non-empty subset of {tuple(SUITES)}, got {self.suites}")
        for name in ("episodes", "paper_episodes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigurationError(f"{name} must be an integer >= 1, got {value!r}")
        names = [a.name for a in self.agents]
        if len(set(names)) != len(names):
            raise ConfigurationError(f"agents must be distinct algo-mode pairs, got {names}")

    def agent_config(self, spec: AgentSpec) -> TrainConfig:
        """The training configuration of ``spec``."""
        return TrainConfig(
            algo=spec.algo,
            mode=spec.mode,
            env_id=self.env_id,
            total_steps=spec.total_steps,
            seed=self.seed,
            out=str(Path(self.runs) / spec.name),
            eval_every=self.eval_every or max(1, spec.total_steps // 10),
            checkpoint_every=self.checkpoint_every or max(1, spec.total_steps // 5),
            progress_bar=False,
        )

    def episodes_of(self, suite: str) -> int:
        """Scoring episodes of ``suite``."""
        return self.paper_episodes if suite == "paper" else self.episodes


# ----------------------------------------------------------------------------------------------
def _trained_steps(out: Path) -> int:
    record = out / "training.json"
    return int(json.loads(record.read_text())["timesteps"]) if record.exists() else 0


def _ensure_agent(config: ComparisonConfig, spec: AgentSpec, log) -> Path:
    """Train, resume or load the agent of ``spec``; the path of its final model."""
    from agents.training import latest_checkpoint, train

    train_config = config.agent_config(spec)
    out = Path(train_config.out)
    model = out / "model.zip"
    if model.exists() and _trained_steps(out) >= spec.total_steps:
        log(f"{spec.name}: loading {model} ({_trained_steps(out)} steps)")
        return model
    if not config.train:
        raise ConfigurationError(f"{spec.name}: no finished model in {out} and training is off (--no-train)")
    resume = latest_checkpoint(out) is not None and (out / "config.json").exists()
    log(f"{spec.name}: {'resuming' if resume else 'training'} to {spec.total_steps} steps in {out}")
    result = train(train_config, resume=resume, overwrite=not resume)  # a run that never reached a checkpoint
    log(f"{spec.name}: {result.timesteps} steps in {result.wall_time_s:.0f} s")
    return result.model_path


def _score(config: ComparisonConfig, label: str, policy_name: str, suite: str, log) -> dict:
    """The cached or freshly computed summary of one policy on one suite."""
    folder = Path(config.runs) / "scores" / label / suite
    summary_path = folder / "summary.json"
    episodes = config.episodes_of(suite)
    if summary_path.exists() and not config.rescore:
        data = json.loads(summary_path.read_text())
        fresh = Path(policy_name).suffix != ".zip" or summary_path.stat().st_mtime >= Path(policy_name).stat().st_mtime
        if data["episodes"] == episodes and data["first_seed"] == config.test_seed and fresh:
            return data
    start = time.time()
    result: SuiteResult = evaluate_policy(policy_name, suite, episodes, config.test_seed)
    wall = time.time() - start
    write_suite_result(result, folder)
    data = json.loads(summary_path.read_text())
    data["wall_time_s"] = wall
    write_text(summary_path, json.dumps(data, indent=2) + "\n")
    log(f"scored {label} on {suite}: {_episodes(episodes)} in {wall:.0f} s")
    return data


def _validation_reference(config: ComparisonConfig, spec: AgentSpec, controller: str) -> dict[str, float] | None:
    """``controller``'s score on the agents' validation seeds (a reference line in the learning curves)."""
    from agents.training import evaluate_agent

    cache = Path(config.runs) / "scores" / controller / "validation.json"
    seeds = config.agent_config(spec).validation_seeds()
    if cache.exists():
        data = json.loads(cache.read_text())
        if data.get("seeds") == seeds and data.get("env_id") == config.env_id:
            return data["scores"]
    import gymnasium as gym

    from agents.registry import make_named_policy

    env = gym.make(config.env_id)
    scores = evaluate_agent(make_named_policy(controller, env), config.env_id, seeds)
    write_text(cache, json.dumps({"seeds": seeds, "env_id": config.env_id, "scores": scores}, indent=2) + "\n")
    return scores


def run_comparison(config: ComparisonConfig, log=print) -> Path:
    """Train or load the agents, score everything on the suites, write the document; its path."""
    start = time.time()
    models = {spec.name: _ensure_agent(config, spec, log) for spec in config.agents}
    policies = {name: name for name in config.controllers} | {name: str(path) for name, path in models.items()}
    scores = {
        label: {suite: _score(config, label, name, suite, log) for suite in config.suites}
        for label, name in policies.items()
    }
    references = {}
    if config.agents and "dann" in config.controllers:
        references["dann"] = _validation_reference(config, config.agents[0], "dann")
    docs = Path(config.docs)
    docs.mkdir(parents=True, exist_ok=True)
    figures = _write_figures(config, scores, references, docs)
    path = docs / "comparison.md"
    write_text(path, _document(config, scores, figures, time.time() - start))
    for suite in config.suites:
        log(f"\nsuite {suite} ({SUITES[suite]}, {_episodes(config.episodes_of(suite))})\n{_table(scores, suite)}")
    for line in _verdicts(config, scores):
        log(line)
    log(f"wrote {path}")
    return path


# ----------------------------------------------------------------------------------------------
#: (summary key, column title, statistic, factor, format)
_COLUMNS = (
    ("episode_return", "return", "mean", 1.0, "{:.1f}"),
    ("rms_tracking_error", "RMS error [mm]", "mean", 1e3, "{:.2f}"),
    ("max_tracking_error", "max error [mm] (worst)", "worst", 1e3, "{:.1f}"),
    ("min_clearance", "min clearance [mm] (worst)", "worst", 1e3, "{:.1f}"),
    ("collision_rate", "collision rate", "mean", 1.0, "{:.2f}"),
    ("danger_time", "danger time [s]", "mean", 1.0, "{:.2f}"),
    ("joint_limit_hits", "joint-limit hits", "mean", 1.0, "{:.1f}"),
    ("action_smoothness", "smoothness", "mean", 1.0, "{:.4f}"),
    ("compute_time_per_step", "compute [ms/step]", "mean", 1e3, "{:.2f}"),
)

#: Metrics of the bar charts: (summary key, title, statistic, factor).
_BARS = (
    ("episode_return", "return (mean)", "mean", 1.0),
    ("rms_tracking_error", "RMS tracking error [mm] (mean)", "mean", 1e3),
    ("min_clearance", "min clearance [mm] (worst)", "worst", 1e3),
    ("collision_rate", "collision rate", "mean", 1.0),
    ("danger_time", "time in danger zone [s] (mean)", "mean", 1.0),
)


def _value(summary: dict, key: str, stat: str) -> float:
    return float(summary["summary"][key][stat])


def _cell(summary: dict, key: str, stat: str, factor: float, fmt: str) -> str:
    value = _value(summary, key, stat) * factor
    text = fmt.format(value) if np.isfinite(value) else "-"
    if key == "episode_return":
        std = _value(summary, key, "std")
        text += f" ± {std:.1f}"
    return text


def _table(scores: dict, suite: str) -> str:
    head = "| policy | " + " | ".join(c[1] for c in _COLUMNS) + " |"
    rule = "|---|" + "---:|" * len(_COLUMNS)
    rows = [
        f"| {label} | " + " | ".join(_cell(per_suite[suite], *c[:1], *c[2:]) for c in _COLUMNS) + " |"
        for label, per_suite in scores.items()
    ]
    return "\n".join([head, rule, *rows])


def _read_curve(path: Path) -> list[dict[str, float]]:
    if not path.exists():
        return []
    with path.open() as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def _write_figures(config: ComparisonConfig, scores: dict, references: dict, docs: Path) -> dict[str, str]:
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
            values = [_value(scores[label][suite], key, stat) * factor for label in labels]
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
                curve = _read_curve(Path(config.runs) / spec.name / "evaluations.csv")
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


def _episode_values(config: ComparisonConfig, label: str, suite: str, key: str) -> np.ndarray:
    """One metric per episode of a cached score, in seed order."""
    with (Path(config.runs) / "scores" / label / suite / "episodes.csv").open() as handle:
        return np.array([float(row[key]) for row in csv.DictReader(handle)])


def _verdicts(config: ComparisonConfig, scores: dict) -> list[str]:
    """Factual comparisons of each agent with the DANN on each suite (computed, not written by hand).

    Policies are scored on the same scenarios, so the return is also compared episode by episode:
    the mean paired difference, its standard error, and the episodes where the agent did better.
    """
    if "dann" not in scores:
        return []
    lines = []
    for spec in config.agents:
        for suite in config.suites:
            agent, dann = scores[spec.name][suite], scores["dann"][suite]
            ret_a, ret_d = _value(agent, "episode_return", "mean"), _value(dann, "episode_return", "mean")
            col_a, col_d = _value(agent, "collision_rate", "mean"), _value(dann, "collision_rate", "mean")
            err_a, err_d = _value(agent, "rms_tracking_error", "mean"), _value(dann, "rms_tracking_error", "mean")
            risk_a, risk_d = _value(agent, "danger_time", "mean"), _value(dann, "danger_time", "mean")
            diff = _episode_values(config, spec.name, suite, "episode_return") - _episode_values(
                config, "dann", suite, "episode_return"
            )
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


def _episodes(count: int) -> str:
    return f"{count} episode" if count == 1 else f"{count} episodes"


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


def _document(config: ComparisonConfig, scores: dict, figures: dict[str, str], wall_s: float) -> str:
    lines = [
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
        "## Setup",
        "",
        f"- Suites: {', '.join(f'`{s}` ({SUITES[s]}, {_episodes(config.episodes_of(s))})' for s in config.suites)};",
        f"  episode `k` uses scenario seed `{config.test_seed} + k`, the same for every policy, disjoint from",
        "  training seeds (run seed `S` trains on `S * 10^6 + k`) and from the validation seeds of the",
        "  learning curves.",
        f"- Agents: trained on `{config.env_id}` with run seed {config.seed}, stable-baselines3 `MlpPolicy` and",
        "  the per-algorithm defaults of `agents.config` (hyper-parameters, network sizes, parallel envs; each",
        "  run's `config.json` holds all of them), observations normalised by running statistics.",
        *_residual_setup(config),
        f"- Machine: {platform.processor() or platform.machine()}, shared 2-core CPU, torch with 1 thread.",
        "",
        "## Training budget",
        "",
        "| agent | env steps | wall time [min] | steps/s |",
        "|---|---:|---:|---:|",
    ]
    total_wall = 0.0
    for spec in config.agents:
        record_path = Path(config.runs) / spec.name / "training.json"
        if record_path.exists():
            record = json.loads(record_path.read_text())
            wall = float(record["wall_time_s"])
            total_wall += wall
            steps = int(record["timesteps"])
            lines.append(f"| {spec.name} | {steps} | {wall / 60:.1f} | {steps / max(wall, 1e-9):.0f} |")
    lines += [
        "",
        f"Training wall time in all: {total_wall / 60:.1f} min (including the periodic validation episodes).",
        f"Scoring every policy on the suites took {_scoring_wall_time(scores) / 60:.1f} min; this invocation of",
        f"`compare` took {wall_s / 60:.1f} min (training not already done plus scoring not cached).",
        "",
        "## Results",
        "",
        "Return: mean ± std over episodes. Errors and clearances in mm; `worst` columns are the worst episode.",
        "Danger time: time with any link inside the 0.05 m danger zone (the safety cost). Smoothness: mean norm",
        "of the change of action between steps. Compute: time in `predict` per step on this machine.",
        "",
    ]
    for suite in config.suites:
        lines += [
            f"### Suite `{suite}` ({SUITES[suite]}, {_episodes(config.episodes_of(suite))})",
            "",
            _table(scores, suite),
            "",
        ]
    verdicts = _verdicts(config, scores)
    if verdicts:
        lines += ["## Agents against the DANN (computed from the tables)", "", *verdicts, ""]
    lines += ["## Figures", "", f"![Main metrics per suite]({figures['bars']})", ""]
    if "curves" in figures:
        lines += [
            "Learning curves: the periodic evaluation during training on validation seeds of the training env;",
            "the dashed line is the DANN on the same seeds.",
            "",
            f"![Learning curves]({figures['curves']})",
            "",
        ]
    return "\n".join(lines)
