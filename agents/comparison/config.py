"""What ``pa10-gym compare`` trains, scores and writes: the agents and the comparison's configuration."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from agents.config import ALGORITHMS, MODES, TEST_SEED, TrainConfig
from agents.evaluation import SUITES
from pa10_gym.errors import ConfigurationError

__all__ = ["AgentSpec", "ComparisonConfig", "parse_agent"]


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
