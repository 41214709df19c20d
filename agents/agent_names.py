"""The agent names used everywhere (CLI, configs, documents), each mapped to algorithm, mode and defaults.

=================  =========  ========  ================  ==========================================
name               algorithm  mode      method            what it is
=================  =========  ========  ================  ==========================================
``ppo``            PPO        scratch   ``rl``            PPO on the env's action, std 0.14 at start
``ppo-residual``   PPO        residual  ``rl``            PPO correcting the DANN (scale 0.05, base unseen)
``sac-residual``   SAC        residual  ``sac-residual``  SAC correcting the DANN, literature recipe
``bc``             PPO net    scratch   ``bc``            behaviour cloning of the DANN
``dagger``         PPO net    scratch   ``dagger``        DAgger with the DANN as the expert
``ppo-bc``         PPO        scratch   ``ppo-bc``        PPO started from the BC policy
``ppo-lagrangian`` PPO        scratch   ``lagrangian``    PPO-Lagrangian, shaping off, cost limit 206
``sac``            SAC        scratch   ``rl``            SAC on the env's action
``td3``            TD3        scratch   ``rl``            TD3 on the env's action
=================  =========  ========  ================  ==========================================

"Algorithm" is the stable-baselines3 class of the saved ``model.zip`` (BC and DAgger fit the
``ActorCriticPolicy`` of PPO, so their models load and evaluate as PPO models). Each
:class:`AgentSpec` holds ``config``, the :class:`~agents.config.TrainConfig` values the name
implies, and ``options``, the defaults of its method's own settings (:func:`method_options`
validates them with the method's configuration class). BC and DAgger collect about ``total_steps`` env
steps of data in all, in whole episodes (at least one per env and round); ``ppo-bc``
clones from ``steps`` vector-env steps of ``n_envs`` envs, then trains PPO for ``total_steps``.
``--algo``/``--mode`` remain a spelling
of the names: :func:`agent_for` maps a pair to its name.

This module imports nothing heavy; the method modules are imported when options are validated.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from pa10_gym.errors import ConfigurationError

__all__ = ["AGENTS", "AGENT_NAMES", "METHODS", "AgentSpec", "agent_for", "method_options"]

#: Training methods: plain stable-baselines3 training and the ones added to it.
METHODS: tuple[str, ...] = ("rl", "sac-residual", "bc", "dagger", "ppo-bc", "lagrangian")


@dataclass(frozen=True)
class AgentSpec:
    """One named agent.

    Args:
        name: the agent's name.
        algo: stable-baselines3 algorithm of its saved model (``"ppo"``, ``"sac"``, ``"td3"``).
        mode: ``"scratch"`` or ``"residual"``.
        method: how it is trained, one of :data:`METHODS`.
        summary: one line for tables and help texts.
        config: :class:`~agents.config.TrainConfig` values the name sets (other fields keep their defaults).
        options: defaults of the method's own settings (see :func:`method_options`).
    """

    name: str
    algo: str
    mode: str
    method: str
    summary: str
    config: dict[str, Any] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.algo not in ("ppo", "sac", "td3"):
            raise ConfigurationError(f"algo must be 'ppo', 'sac' or 'td3', got {self.algo!r}")
        if self.mode not in ("scratch", "residual"):
            raise ConfigurationError(f"mode must be 'scratch' or 'residual', got {self.mode!r}")
        if self.method not in METHODS:
            raise ConfigurationError(f"method must be one of {METHODS}, got {self.method!r}")


#: Every named agent normalises observations with a floor on the scale (:mod:`agents.envs.normalization`).
_FLOOR = {"normalization": "floor"}
#: SAC for a residual: one env and one gradient step per transition, a short warm-up.
_SAC_RESIDUAL_HYPERPARAMETERS = {"learning_starts": 1_000, "train_freq": 1, "gradient_steps": 1}

_SPECS = (
    AgentSpec("ppo", "ppo", "scratch", "rl", "PPO on the env's action", {"log_std_init": -2.0, **_FLOOR}),
    AgentSpec(
        "ppo-residual",
        "ppo",
        "residual",
        "rl",
        "PPO correcting the DANN",
        # Scale and observed base action chosen by scripts/residual_ablation.py
        # (docs/residual-ablation/residual-ablation.md): the best of {0.05, 0.1, 0.2} x {observed, not}.
        {"residual_scale": 0.05, "observe_base_action": False, "log_std_init": -1.0, **_FLOOR},
    ),
    AgentSpec(
        "sac-residual",
        "sac",
        "residual",
        "sac-residual",
        "SAC correcting the DANN: critic burn-in, warm-up from the base, small initial std",
        {"residual_scale": 0.1, "n_envs": 1, "hyperparameters": _SAC_RESIDUAL_HYPERPARAMETERS, **_FLOOR},
        {"burn_in_steps": 5_000, "warmup_noise": 0.1, "log_std_init": -3.0},
    ),
    AgentSpec(
        "bc",
        "ppo",
        "scratch",
        "bc",
        "behaviour cloning of the DANN (noise-injected rollouts)",
        {"log_std_init": -2.0, **_FLOOR},
        {"epochs": 20, "batch_size": 256, "learning_rate": 1e-3, "expert_noise": 0.05},
    ),
    AgentSpec(
        "dagger",
        "ppo",
        "scratch",
        "dagger",
        "DAgger with the DANN as the expert",
        # 16 envs: every round collects whole episodes of every env, so 64 envs would make a
        # round at least 64,000 transitions whatever the budget.
        {"log_std_init": -2.0, "n_envs": 16, **_FLOOR},
        {
            "epochs": 20,
            "batch_size": 256,
            "learning_rate": 1e-3,
            "expert_noise": 0.05,
            "rounds": 4,
            "rampdown_rounds": 2,
        },
    ),
    AgentSpec(
        "ppo-bc",
        "ppo",
        "scratch",
        "ppo-bc",
        "PPO initialised from the behaviour-cloned DANN",
        {"log_std_init": -2.5, **_FLOOR},
        {"steps": 1_000, "epochs": 20, "batch_size": 256, "learning_rate": 1e-3, "expert_noise": 0.05},
    ),
    AgentSpec(
        "ppo-lagrangian",
        "ppo",
        "scratch",
        "lagrangian",
        "PPO-Lagrangian on info['cost'] with the clearance shaping off, cost limit 206 steps per episode "
        "(the DANN's danger time)",
        # The shaping off (clearance_weight 0): the constraint alone keeps the arm off the obstacles.
        # The cost limit is the DANN's mean danger-zone steps per episode on the mixed training
        # scenarios (python scripts/danger_budget.py --task mixed --episodes 200: 206.0), so the
        # learner may spend as long near the obstacles as the reference does.
        {"log_std_init": -2.0, "env_options": {"clearance_weight": 0.0}, **_FLOOR},
        {"cost_limit": 206.0, "multiplier_lr": 0.035},
    ),
    AgentSpec("sac", "sac", "scratch", "rl", "SAC on the env's action", dict(_FLOOR)),
    AgentSpec("td3", "td3", "scratch", "rl", "TD3 on the env's action", dict(_FLOOR)),
)

#: The named agents.
AGENTS: dict[str, AgentSpec] = {spec.name: spec for spec in _SPECS}
#: Their names, in table order.
AGENT_NAMES: tuple[str, ...] = tuple(AGENTS)


def agent_for(algo: str, mode: str) -> str | None:
    """The name of the plain-RL agent spelled ``--algo algo --mode mode``, or ``None`` if none has it."""
    for spec in _SPECS:
        if spec.algo == algo and spec.mode == mode and spec.method in ("rl", "sac-residual"):
            return spec.name
    return None


def _option_classes(method: str) -> tuple[type, ...]:
    """The configuration classes whose fields are the method's options."""
    if method in ("bc", "ppo-bc"):
        from agents.methods.imitation_config import BCConfig

        return (BCConfig,)
    if method == "dagger":
        from agents.methods.imitation_config import BCConfig, DAggerConfig

        return (BCConfig, DAggerConfig)
    if method == "lagrangian":
        from agents.methods.lagrangian import LagrangianConfig

        return (LagrangianConfig,)
    if method == "sac-residual":
        from agents.methods.residual_sac import ResidualRLConfig

        return (ResidualRLConfig,)
    return ()


#: Option names that come from the run's configuration, never from ``options``: the seed, the
#: number of envs, the normalisation floor, and for BC and DAgger the data size (``total_steps``).
_FROM_RUN = ("seed", "n_envs", "std_floor")
_FROM_RUN_IMITATION = ("steps",)


def method_options(name: str, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """The agent's options: its defaults updated by ``options``, validated by the method's classes.

    Raises:
        ConfigurationError: for an unknown agent, an unknown option, or an invalid value.
    """
    if name not in AGENTS:
        raise ConfigurationError(f"agent must be one of {AGENT_NAMES}, got {name!r}")
    spec = AGENTS[name]
    merged = {**spec.options, **(options or {})}
    classes = _option_classes(spec.method)
    from_run = set(_FROM_RUN) | (set(_FROM_RUN_IMITATION) if spec.method in ("bc", "dagger") else set())
    allowed = {f.name for cls in classes for f in fields(cls)} - from_run
    unknown = set(merged) - allowed
    if unknown:
        raise ConfigurationError(
            f"agent_options keys must be among {sorted(allowed)} for agent {name!r}, got unknown {sorted(unknown)}"
        )
    for cls in classes:
        names = {f.name for f in fields(cls)}
        cls(**{k: v for k, v in merged.items() if k in names})
    return merged
