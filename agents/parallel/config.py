"""The configuration of a massively parallel training run (:func:`agents.parallel.train_parallel`).

The trainer is stable-baselines3 (chosen by measurement against rsl-rl-lib and skrl at the same
settings, ``BENCHMARKS-training.md``), run on thousands of batched envs with large-batch settings.
``hyperparameters`` are stable-baselines3 keyword arguments, the names of
:data:`agents.config.ALGORITHM_DEFAULTS`, so that a run's model loads through
:class:`~agents.config.TrainConfig` (:meth:`ParallelConfig.train_config`).

Defaults per agent (:data:`PARALLEL_DEFAULTS`), in the style of Isaac Lab / legged-gym on-policy
training and of FastTD3 / parallel SAC off-policy training, sized for a 2-core CPU:

- ``ppo``, ``ppo-residual``: 1024 envs x 32 steps per rollout (32768 transitions per update),
  4 minibatches of 8192, 5 epochs, fixed learning rate 1e-3 (rsl-rl-lib's starting rate; 3e-4
  learned more slowly on obstacle-free ``PA10AvoidRandom-v1``), gamma 0.99, GAE 0.95, clip 0.2,
  gradient norm 1.0; a (64, 64) tanh actor and critic (stable-baselines3's default network; a
  (128, 128) one halves the rate on 2 cores); truncations bootstrapped from the value of the last
  observation (``terminal_observation``, ``TimeLimit.truncated``). ``ppo`` starts at std
  ``exp(-3) = 0.05`` of the velocity limits, below the DANN's typical |action| on the first joints
  (issue 20); ``ppo-residual`` is the named agent's residual (scale 0.05, base unseen) at std
  ``exp(-1)``.
- ``ppo`` on v2 ids (``PA10Avoid*-v2``: the v2 reward and action curve, :data:`PARALLEL_V2_DEFAULTS`):
  16 steps per rollout (16384 transitions per update, minibatches of 4096: twice the updates per
  env step at the same compute per transition), gamma 0.8 and initial std ``exp(-0.5) = 0.61``
  (the v2 action curve's unit is 0.25 rad/s near zero, so v1's ``exp(-3)`` hardly explores). On
  obstacle-free ``PA10AvoidRandom-v2`` (seed 0, 1.5M steps, ``docs/learnability.md``) each change
  learned faster than the v1 defaults, which stayed at the zero policy's return for 2M steps:
  gamma 0.99 -> 0.9 -> 0.8 at std ``exp(-1)`` ended at RMS tracking errors of 82, 28 and 12 mm;
  std ``exp(-1.6)``, ``exp(-1)``, ``exp(-0.5)`` at gamma 0.8 (16 steps) at 93 (gamma 0.9), 1.0 and
  0.7 mm.
- ``sac``, ``td3``, ``sac-residual``: many envs and large batches, few updates per transition (the
  parallel form of FastTD3 and parallel SAC, scaled to what 2 CPU cores update): 256 envs, one
  gradient step on a batch of 1024 per vector step, i.e. an update-to-data ratio of 1/256
  gradient steps per transition, each transition drawn ``1024 / 256 = 4`` times on average while it
  is in the buffer; buffer 300,000, 10,000 warm-up steps, (128, 128) networks. More gradient
  steps per vector step (``gradient_steps``) trade env steps/s for updates (rates in ``BENCHMARKS-training.md``).

Observations are normalised with the project's floored statistics (``normalization="floor"``:
running mean and variance, the scale never below ``max(std_floor, 1 % of the bound range)``), rewards
by a running return scale for PPO (as ``VecNormalize``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from agents.config import (
    ALGORITHM_DEFAULTS,
    MAX_LAYER_WIDTH,
    MAX_N_ENVS,
    MAX_TORCH_THREADS,
    SEEDS_PER_RUN,
    TEST_SEED,
    TRAINING_SEED_LIMIT,
    VALIDATION_SEED,
    TrainConfig,
    check_env_options,
    config_from_dict,
    config_to_dict,
)
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import read_config_file, write_json

__all__ = [
    "MAX_PARALLEL_ENVS",
    "PARALLEL_AGENTS",
    "PARALLEL_DEFAULTS",
    "PARALLEL_V2_DEFAULTS",
    "PPO_MINIBATCHES",
    "ParallelConfig",
    "agent_defaults",
]

#: The agents the parallel trainer trains: name -> (stable-baselines3 algorithm, mode).
PARALLEL_AGENTS: dict[str, tuple[str, str]] = {
    "ppo": ("ppo", "scratch"),
    "ppo-residual": ("ppo", "residual"),
    "sac": ("sac", "scratch"),
    "td3": ("td3", "scratch"),
    "sac-residual": ("sac", "residual"),
}

#: Fields of :class:`ParallelConfig` that hold a tuple (or ``None``), a list in JSON.
_SEQUENCE_FIELDS = ("net_arch", "obstacle_count")

#: Attributes of :class:`ParallelConfig` that :meth:`~ParallelConfig.train_config` passes on as they are.
_TRAIN_CONFIG_FIELDS = (
    "agent", "algo", "env_id", "training_task", "total_steps", "seed", "net_arch", "log_std_init", "base_policy",
    "residual_scale", "observe_base_action", "normalize_reward", "eval_episodes", "torch_threads",
)  # fmt: skip

#: PPO's minibatches per epoch when ``batch_size`` is not given: ``batch_size = n_envs * n_steps // 4``.
PPO_MINIBATCHES = 4
#: Most parallel envs of a run.
MAX_PARALLEL_ENVS = 65_536

_PPO = {
    "learning_rate": 1e-3,
    "n_steps": 32,
    "n_epochs": 5,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "max_grad_norm": 1.0,
}
_OFF_POLICY = {
    "learning_rate": 3e-4,
    "buffer_size": 300_000,
    "learning_starts": 10_000,
    "batch_size": 1024,
    "tau": 0.005,
    "gamma": 0.99,
    "train_freq": 1,
    "gradient_steps": 1,
}

#: Per agent: ``n_envs``, ``net_arch``, ``log_std_init`` and the stable-baselines3 ``hyperparameters``.
PARALLEL_DEFAULTS: dict[str, dict[str, Any]] = {
    "ppo": {"n_envs": 1024, "net_arch": (64, 64), "log_std_init": -3.0, "hyperparameters": _PPO},
    "ppo-residual": {"n_envs": 1024, "net_arch": (64, 64), "log_std_init": -1.0, "hyperparameters": _PPO},
    "sac": {"n_envs": 256, "net_arch": (128, 128), "log_std_init": None, "hyperparameters": _OFF_POLICY},
    "td3": {
        "n_envs": 256,
        "net_arch": (128, 128),
        "log_std_init": None,
        "hyperparameters": {**_OFF_POLICY, "learning_rate": 1e-3, "policy_delay": 2},
    },
    "sac-residual": {"n_envs": 256, "net_arch": (128, 128), "log_std_init": None, "hyperparameters": _OFF_POLICY},
}

#: ``ppo``'s defaults on env ids of version 2 and later (their reward and action curve), replacing
#: :data:`PARALLEL_DEFAULTS`' entries: chosen by measurement on ``PA10AvoidRandom-v2`` (``docs/learnability.md``).
PARALLEL_V2_DEFAULTS: dict[str, dict[str, Any]] = {
    "ppo": {"log_std_init": -0.5, "hyperparameters": {"gamma": 0.8, "n_steps": 16}},
}
#: The first env version that :data:`PARALLEL_V2_DEFAULTS` apply to.
V2_DEFAULTS_FROM_VERSION = 2


def agent_defaults(agent: str, env_id: str) -> dict[str, Any]:
    """The defaults of ``agent`` on ``env_id``: :data:`PARALLEL_DEFAULTS`, with :data:`PARALLEL_V2_DEFAULTS` on v2 ids.

    Args:
        agent: one of :data:`PARALLEL_AGENTS`.
        env_id: a registered env id.
    """
    import gymnasium as gym

    defaults = dict(PARALLEL_DEFAULTS[agent])
    version = gym.spec(env_id).version
    if agent in PARALLEL_V2_DEFAULTS and version is not None and version >= V2_DEFAULTS_FROM_VERSION:
        changes = PARALLEL_V2_DEFAULTS[agent]
        defaults.update({k: v for k, v in changes.items() if k != "hyperparameters"})
        defaults["hyperparameters"] = {**defaults["hyperparameters"], **changes.get("hyperparameters", {})}
    return defaults


#: The residual settings of the named residual agents (``agents.agent_names``).
_RESIDUAL = {"ppo-residual": (0.05, False), "sac-residual": (0.1, False)}
#: ``sac-residual``'s own options (:class:`agents.residual_rl.ResidualRLConfig`), scaled to the parallel
#: envs' budget: burn-in of 50,000 env steps, warm-up noise 0.1, initial residual std exp(-3).
_SAC_RESIDUAL_OPTIONS = {"burn_in_steps": 50_000, "warmup_noise": 0.1, "log_std_init": -3.0}


def _check_int(name: str, value: Any, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
        bound = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise ConfigurationError(f"{name} must be an integer {bound}, got {value!r}")
    return value


def _check_number(name: str, value: Any, low: float, high: float) -> float:
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if not ok or not low <= value <= high:
        raise ConfigurationError(f"{name} must be a finite number in [{low}, {high}], got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ParallelConfig:
    """Everything that defines a parallel training run.

    Args:
        agent: one of :data:`PARALLEL_AGENTS`.
        env_id: registered env id to train on (any version; validation uses it too).
        total_steps: env steps to train for, summed over the envs, >= 1.
        seed: run seed in [0, 100): seeds the networks and picks the training scenarios
            (:func:`agents.parallel.vec.training_seed`).
        n_envs: parallel envs, in [1, :data:`MAX_PARALLEL_ENVS`] (``None``: the agent's default).
        obstacle_count: ``(low, high)`` obstacles per training and validation scenario, or ``None``
            for the env's own task (e.g. ``(0, 0)``: no obstacles).
        training_task: ``"env"`` or ``"mixed"`` (static and moving obstacles).
        env_options: further keyword arguments of the training and validation envs (``gym.make_vec``),
            JSON scalars: reward weights, ``max_episode_steps``, a later version's action settings. They
            must leave the observation and action spaces as the env's defaults (a saved model is
            loaded on the plain env).
        net_arch: hidden layers of actor and critic (``None``: the agent's default), each at most
            :data:`~agents.config.MAX_LAYER_WIDTH`.
        log_std_init: initial log std of PPO's Gaussian (``None``: the agent's default); unused by SAC/TD3.
        hyperparameters: overrides of the agent's stable-baselines3 keyword arguments
            (:data:`PARALLEL_DEFAULTS`), validated by :class:`~agents.config.TrainConfig`'s rules; PPO's
            ``batch_size`` defaults to ``n_envs * n_steps // PPO_MINIBATCHES`` and must divide ``n_envs * n_steps``.
        base_policy: the residual base's controller name (residual agents).
        residual_scale: residual factor (fraction of the velocity limits), in (0, 1] (``None``: the agent's).
        observe_base_action: whether a residual agent observes the base action (``None``: the agent's).
        agent_options: ``sac-residual``'s options (:class:`agents.residual_rl.ResidualRLConfig` fields).
        std_floor: floor of the observation normalisation scale (observation units), > 0.
        normalize_reward: scale rewards by a running return std (``None``: PPO only).
        eval_every: env steps between evaluations on the validation seeds (``None``: a tenth of
            ``total_steps``; 0: only at the end).
        eval_episodes: validation episodes per evaluation (one batched vector env), >= 1.
        checkpoint_every: env steps between resumable checkpoints (``None``: a tenth of
            ``total_steps``; 0: only at the end).
        torch_threads: torch threads of the updates, in [1, :data:`~agents.config.MAX_TORCH_THREADS`]
            (collection and evaluation run on one: their batches are too small to gain from more). On
            a machine whose cores are shared with other processes more threads slow the updates down
            (``BENCHMARKS-training.md``), hence the default of 1.
        device: ``"auto"`` (CUDA when present, else the CPU), ``"cpu"`` or ``"cuda"``.
    """

    agent: str = "ppo"
    env_id: str = "PA10AvoidRandom-v1"
    total_steps: int = 10_000_000
    seed: int = 0
    n_envs: int | None = None
    obstacle_count: tuple[int, int] | None = None
    training_task: str = "env"
    env_options: dict[str, Any] = field(default_factory=dict)
    net_arch: tuple[int, ...] | None = None
    log_std_init: float | None = None
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    base_policy: str = "dann"
    residual_scale: float | None = None
    observe_base_action: bool | None = None
    agent_options: dict[str, Any] = field(default_factory=dict)
    std_floor: float = 0.01
    normalize_reward: bool | None = None
    eval_every: int | None = None
    eval_episodes: int = 8
    checkpoint_every: int | None = None
    torch_threads: int = 1
    device: str = "auto"

    def __post_init__(self) -> None:
        import gymnasium as gym

        import pa10_gym  # noqa: F401  (registers the env ids)

        if self.agent not in PARALLEL_AGENTS:
            raise ConfigurationError(f"agent must be one of {tuple(PARALLEL_AGENTS)}, got {self.agent!r}")
        if not isinstance(self.env_id, str) or self.env_id not in gym.registry:
            raise ConfigurationError(f"env_id must be a registered env id, got {self.env_id!r}")
        defaults = agent_defaults(self.agent, self.env_id)
        _check_int("total_steps", self.total_steps, 1)
        _check_int("seed", self.seed, 0, TRAINING_SEED_LIMIT // SEEDS_PER_RUN - 1)
        n_envs = defaults["n_envs"] if self.n_envs is None else self.n_envs
        object.__setattr__(self, "n_envs", _check_int("n_envs", n_envs, 1, MAX_PARALLEL_ENVS))
        if self.obstacle_count is not None:
            count = self.obstacle_count
            if (
                not isinstance(count, (list, tuple))
                or len(count) != 2
                or any(isinstance(c, bool) or not isinstance(c, int) for c in count)
                or not 0 <= count[0] <= count[1]
            ):
                raise ConfigurationError(
                    f"obstacle_count must be None or integers (low, high), 0 <= low <= high, got {count!r}"
                )
            object.__setattr__(self, "obstacle_count", tuple(count))
        from agents.envs.tasks import TRAINING_TASKS

        if self.training_task not in TRAINING_TASKS:
            raise ConfigurationError(f"training_task must be one of {TRAINING_TASKS}, got {self.training_task!r}")
        if self.obstacle_count is not None and self.training_task != "env":
            raise ConfigurationError(f"obstacle_count needs training_task='env', got {self.training_task!r}")
        check_env_options(self.env_id, self.env_options)
        arch = defaults["net_arch"] if self.net_arch is None else self.net_arch
        if (
            not isinstance(arch, (list, tuple))
            or not arch
            or any(isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= MAX_LAYER_WIDTH for h in arch)
        ):
            raise ConfigurationError(
                f"net_arch must be a non-empty sequence of integers in [1, {MAX_LAYER_WIDTH}], got {self.net_arch!r}"
            )
        object.__setattr__(self, "net_arch", tuple(arch))
        if self.log_std_init is None:
            object.__setattr__(self, "log_std_init", defaults["log_std_init"])
        if self.log_std_init is not None:
            object.__setattr__(self, "log_std_init", _check_number("log_std_init", self.log_std_init, -20.0, 2.0))
        if not isinstance(self.hyperparameters, dict):
            raise ConfigurationError(f"hyperparameters must be a dict, got {type(self.hyperparameters).__name__}")
        merged = {**defaults["hyperparameters"], **self.hyperparameters}
        unknown = set(merged) - set(ALGORITHM_DEFAULTS[self.algo])
        if unknown:
            raise ConfigurationError(
                f"hyperparameters keys must be among {sorted(ALGORITHM_DEFAULTS[self.algo])} for {self.agent}, "
                f"got unknown {sorted(unknown)}"
            )
        if self.algo == "ppo" and "batch_size" not in merged:
            merged["batch_size"] = max(1, self.n_envs * merged["n_steps"] // PPO_MINIBATCHES)
        object.__setattr__(self, "hyperparameters", merged)
        if self.algo == "ppo" and (self.n_envs * merged["n_steps"]) % merged["batch_size"]:
            raise ConfigurationError(
                f"hyperparameters['batch_size'] must divide n_envs * n_steps = {self.n_envs * merged['n_steps']} "
                f"(whole minibatches), got {merged['batch_size']}"
            )
        scale, observed = _RESIDUAL.get(self.agent, (0.05, False))
        if self.residual_scale is None:
            object.__setattr__(self, "residual_scale", scale)
        object.__setattr__(self, "residual_scale", _check_number("residual_scale", self.residual_scale, 1e-6, 1.0))
        if self.observe_base_action is None:
            object.__setattr__(self, "observe_base_action", observed)
        for name in ("observe_base_action",):
            if not isinstance(getattr(self, name), bool):
                raise ConfigurationError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if not isinstance(self.agent_options, dict):
            raise ConfigurationError(f"agent_options must be a dict, got {type(self.agent_options).__name__}")
        if self.agent == "sac-residual":
            from agents.methods.residual_sac import ResidualRLConfig

            options = {**_SAC_RESIDUAL_OPTIONS, **self.agent_options}
            allowed = {f.name for f in fields(ResidualRLConfig)}
            if set(options) - allowed:
                raise ConfigurationError(
                    f"agent_options keys must be among {sorted(allowed)}, got unknown {sorted(set(options) - allowed)}"
                )
            ResidualRLConfig(**options)
            object.__setattr__(self, "agent_options", options)
        elif self.agent_options:
            raise ConfigurationError(
                f"agent_options are for sac-residual only, got {sorted(self.agent_options)} for {self.agent}"
            )
        floor = self.std_floor
        if isinstance(floor, bool) or not isinstance(floor, (int, float)) or not (math.isfinite(floor) and floor > 0):
            raise ConfigurationError(f"std_floor must be a finite number > 0, got {floor!r}")
        if self.normalize_reward is None:
            object.__setattr__(self, "normalize_reward", self.algo == "ppo")
        if not isinstance(self.normalize_reward, bool):
            raise ConfigurationError(f"normalize_reward must be a bool, got {self.normalize_reward!r}")
        for name in ("eval_every", "checkpoint_every"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, max(1, self.total_steps // 10))
            _check_int(name, getattr(self, name), 0)
        _check_int("eval_episodes", self.eval_episodes, 1, 10_000)
        _check_int("torch_threads", self.torch_threads, 1, MAX_TORCH_THREADS)
        if self.device not in ("auto", "cpu", "cuda"):
            raise ConfigurationError(f"device must be 'auto', 'cpu' or 'cuda', got {self.device!r}")
        self.train_config()  # the model's loading view must be valid too (network and hyper-parameter caps)

    # ------------------------------------------------------------------------------------------
    @property
    def algo(self) -> str:
        """The stable-baselines3 algorithm: ``"ppo"``, ``"sac"`` or ``"td3"``."""
        return PARALLEL_AGENTS[self.agent][0]

    @property
    def residual(self) -> bool:
        """Whether the agent learns a residual on ``base_policy``."""
        return PARALLEL_AGENTS[self.agent][1] == "residual"

    def validation_seeds(self) -> list[int]:
        """Scenario seeds of the periodic evaluation: ``VALIDATION_SEED + 1000 * seed + k`` (as ``TrainConfig``)."""
        seeds = [VALIDATION_SEED + self.seed * 1000 + k for k in range(self.eval_episodes)]
        if seeds[-1] >= TEST_SEED:
            raise ConfigurationError(f"eval_episodes must keep validation seeds below {TEST_SEED}")
        return seeds

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the training and validation envs (the task, where not the env's own)."""
        from agents.parallel.vec import env_task

        task = env_task(self.env_id, self.obstacle_count, self.training_task)
        return dict(self.env_options) if task is None else {**self.env_options, "task": task}

    def resolved_device(self) -> str:
        """``device`` with ``"auto"`` resolved: ``"cuda"`` when torch sees a GPU, else ``"cpu"``."""
        if self.device != "auto":
            return self.device
        import torch

        return "cuda" if torch.cuda.is_available() else "cpu"

    def train_config(self, out: str | Path = "runs/parallel") -> TrainConfig:
        """The :class:`~agents.config.TrainConfig` that loads this run's models (``config.json`` of the run).

        It holds what a loader needs (algorithm, mode, env, network, normalisation, residual,
        hyper-parameters). Its ``n_envs`` is capped at :data:`~agents.config.MAX_N_ENVS`: it only
        sizes stable-baselines3's buffers when a model is loaded to continue training elsewhere,
        never a prediction; the run's own count is in ``parallel.json``.
        """
        return TrainConfig(
            **{name: getattr(self, name) for name in _TRAIN_CONFIG_FIELDS},
            mode=PARALLEL_AGENTS[self.agent][1],
            n_envs=min(self.n_envs, MAX_N_ENVS),
            out=str(out),
            normalize_observation=True,
            progress_bar=False,
            hyperparameters=dict(self.hyperparameters),
            agent_options=dict(self.agent_options),
            normalization="floor",
            std_floor=float(self.std_floor),
        )

    def with_overrides(self, **changes: Any) -> ParallelConfig:
        """A copy with ``changes`` applied (``None`` values are ignored)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    # ------------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return config_to_dict(self, _SEQUENCE_FIELDS)

    def save(self, path: Path) -> None:
        """Write the configuration as JSON (atomically)."""
        write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ParallelConfig:
        """Build from :meth:`to_dict`'s output; unknown keys are an error."""
        return config_from_dict(cls, data, _SEQUENCE_FIELDS)

    @classmethod
    def load(cls, path: Path) -> ParallelConfig:
        """Read a configuration written by :meth:`save` (:func:`pa10_gym.files.read_config_file`)."""
        return cls.from_dict(read_config_file(path, "configuration file"))
