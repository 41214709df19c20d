"""The configuration of a training run, saved next to the model and read back by ``train --config``.

Scenario seeds are split into disjoint ranges so that no agent is ever scored on a scenario it
was trained on:

- training: ``[0, TRAINING_SEED_LIMIT)``; run seed ``S`` trains on ``S * SEEDS_PER_RUN + k``;
- validation (the periodic evaluation during training): from ``VALIDATION_SEED``;
- test (``pa10-gym evaluate`` and ``study`` by default): from ``TEST_SEED``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

import pa10_gym
from agents.envs.tasks import TRAINING_TASKS
from baselines.policy import CONTROLLER_NAMES
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import read_config_file, write_json

#: Values of ``normalization``: SB3's running ``VecNormalize``, or a kind of :mod:`agents.envs.normalization`.
NORMALIZATIONS: tuple[str, ...] = ("running", "floor", "bounds")

__all__ = [
    "ALGORITHMS",
    "ALGORITHM_DEFAULTS",
    "MAX_EVAL_EPISODES",
    "MAX_HIDDEN_PARAMETERS",
    "MAX_IMITATION_SAMPLES",
    "MAX_LAYER_WIDTH",
    "MAX_MAGNITUDE",
    "MAX_N_ENVS",
    "MAX_ROLLOUT_TRANSITIONS",
    "MAX_TORCH_THREADS",
    "MAX_TOTAL_STEPS",
    "MODES",
    "SEEDS_PER_RUN",
    "TEST_SEED",
    "TRAINING_SEED_LIMIT",
    "VALIDATION_SEED",
    "TrainConfig",
    "check_env_options",
    "config_from_dict",
    "config_to_dict",
    "hidden_parameter_count",
]

Algorithm = Literal["ppo", "sac", "td3"]
Mode = Literal["scratch", "residual"]

ALGORITHMS: tuple[str, ...] = ("ppo", "sac", "td3")
MODES: tuple[str, ...] = ("scratch", "residual")

#: Training scenario seeds per run seed.
SEEDS_PER_RUN = 1_000_000
#: Training scenario seeds lie below this.
TRAINING_SEED_LIMIT = 100 * SEEDS_PER_RUN
#: First scenario seed of the periodic evaluation during training.
VALIDATION_SEED = 100_000_000
#: First scenario seed of the scoring suites (``evaluate``, ``study``).
TEST_SEED = 200_000_000

#: Tuned hyper-parameters per algorithm (stable-baselines3 keyword arguments), for 1000-step
#: episodes at dt = 0.01 s on a small CPU. ``gamma = 0.99`` is a 1 s horizon.
ALGORITHM_DEFAULTS: dict[str, dict[str, Any]] = {
    "ppo": {
        "learning_rate": 3e-4,
        "n_steps": 128,
        "batch_size": 256,
        "n_epochs": 10,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "max_grad_norm": 0.5,
    },
    "sac": {
        "learning_rate": 3e-4,
        "buffer_size": 300_000,
        "learning_starts": 5_000,
        "batch_size": 256,
        "tau": 0.005,
        "gamma": 0.99,
        "train_freq": 1,
        "gradient_steps": 1,
    },
}
#: TD3: SAC's replay settings with a larger learning rate and a delayed actor.
ALGORITHM_DEFAULTS["td3"] = {**ALGORITHM_DEFAULTS["sac"], "learning_rate": 1e-3, "policy_delay": 2}

#: Default network sizes per algorithm (hidden layers of actor and critic).
NET_ARCH_DEFAULTS: dict[str, tuple[int, ...]] = {"ppo": (128, 128), "sac": (256, 256), "td3": (256, 256)}
#: Default number of parallel envs per algorithm.
#: PPO runs 64 envs of the native vector env (one batched simulation step for all), 128 steps
#: each per rollout: 8192 transitions per update.
N_ENVS_DEFAULTS: dict[str, int] = {"ppo": 64, "sac": 4, "td3": 4}


#: Widest hidden layer a configuration may ask for (a configuration file is untrusted input).
MAX_LAYER_WIDTH = 4096
#: Cap on the weights between hidden layers plus ``MAX_IO_WIDTH`` per first/last hidden unit, per network.
MAX_HIDDEN_PARAMETERS = 10_000_000
#: Observation/action width assumed in :data:`MAX_HIDDEN_PARAMETERS` (the env's is below it).
MAX_IO_WIDTH = 256
#: Most torch threads (``torch.set_num_threads`` with 100000 crashes the process).
MAX_TORCH_THREADS = 256
#: Most parallel training envs.
MAX_N_ENVS = 1024
#: Most env steps of a run. The training envs' action log a checkpoint keeps for the exact resume
#: holds 7 float32 per env step (2.8 GB at the cap) and is replayed on ``--resume`` (at most as many
#: env steps as the run trained, without network work): both stay well inside a 24 GiB machine.
MAX_TOTAL_STEPS = 100_000_000
#: Most validation episodes per evaluation: run seed ``S`` validates on ``VALIDATION_SEED + 1000 S + k``,
#: so more would reuse the next run seed's validation scenarios.
MAX_EVAL_EPISODES = 1000
#: Largest magnitude of a real-valued setting (hyper-parameters, method options, ``std_floor``): torch
#: holds them in float32, whose range ends at 3.4e38 (``learning_rate: 1e300`` failed in torch's optimiser).
MAX_MAGNITUDE = 1e6
#: Settings that are learning rates: at most 1.
_LEARNING_RATES = ("learning_rate", "cost_value_lr", "multiplier_lr")
#: Caps of integer hyper-parameters (buffers and work per update). A PPO rollout buffer of
#: ``n_steps * n_envs`` transitions (:data:`MAX_ROLLOUT_TRANSITIONS`) and a replay buffer of
#: ``buffer_size`` transitions hold about 0.5 kB (PPO) and 0.9 kB (SAC/TD3: observation and next
#: observation) each: 5 GB and 9 GB at the caps.
_HYPERPARAMETER_CAPS = {
    "buffer_size": 10_000_000,
    "n_steps": 1_000_000,
    "batch_size": 1_000_000,
    "n_epochs": 10_000,
    "gradient_steps": 10_000,
    "train_freq": 1_000_000,
    "policy_delay": 10_000,
    "learning_starts": MAX_TOTAL_STEPS,
}
#: Most transitions of a PPO rollout buffer, ``n_steps * n_envs``.
MAX_ROLLOUT_TRANSITIONS = 10_000_000
#: Most samples an imitation method collects (BC, DAgger: about ``total_steps``; PPO-BC:
#: ``steps * n_envs``), about 0.5 kB each: 5 GB at the cap.
MAX_IMITATION_SAMPLES = 10_000_000
#: Caps of integer method options (``agent_options``); every other integer option is capped at
#: :data:`MAX_TOTAL_STEPS`.
_OPTION_CAPS = {
    "steps": MAX_IMITATION_SAMPLES,
    "epochs": 10_000,
    "batch_size": 1_000_000,
    "rounds": 1000,
    "rampdown_rounds": 1000,
    "cost_value_batch": 1_000_000,
    "cost_value_epochs": 10_000,
}


def _check_int(name: str, value: Any, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigurationError(f"{name} must be an integer >= {low}, got {value!r}")
    if high is not None and value > high:
        raise ConfigurationError(f"{name} must be at most {high} (cap), got {_shown(value)}")
    return value


def hidden_parameter_count(arch: tuple[int, ...]) -> int:
    """Weights of an MLP with hidden layers ``arch`` and in/out widths :data:`MAX_IO_WIDTH` (a bound)."""
    inner = sum(a * b for a, b in itertools.pairwise(arch))
    return inner + MAX_IO_WIDTH * (arch[0] + arch[-1]) + sum(arch)


#: Hyper-parameters that may be zero; every other one must be positive.
_MAY_BE_ZERO = ("learning_starts", "ent_coef")
#: Hyper-parameters that are fractions, at most 1.
_FRACTIONS = ("gamma", "gae_lambda", "tau")


def _check_hyperparameter(algo: str, name: str, value: Any) -> None:
    """Check one entry of ``hyperparameters`` against the type and range of its default."""
    default = ALGORITHM_DEFAULTS[algo][name]
    low = 0 if name in _MAY_BE_ZERO else 1
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigurationError(f"hyperparameters[{name!r}] must be an integer >= {low}, got {value!r}")
        cap = _HYPERPARAMETER_CAPS[name]
        if value > cap:
            raise ConfigurationError(f"hyperparameters[{name!r}] must be at most {cap} (cap), got {_shown(value)}")
        return
    high = 1.0 if name in _FRACTIONS or name in _LEARNING_RATES else MAX_MAGNITUDE
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and _finite(value)
    if not ok or not (value >= 0 if low == 0 else value > 0) or value > high:
        bound = ">= 0" if low == 0 else "> 0"
        raise ConfigurationError(
            f"hyperparameters[{name!r}] must be a finite number {bound} and <= {high:g}, got {_shown(value)}"
        )


def _finite(value: int | float) -> bool:
    """Whether ``value`` is a finite real (an integer beyond float range is not)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _shown(value: Any) -> str:
    """``repr(value)``, or the digit count of a huge integer."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return f"an integer of {len(str(abs(value)))} digits"
    return repr(value)


def _check_agent_options(options: dict[str, Any]) -> None:
    """Caps on the method options of a named agent (their own classes check types and signs)."""
    for name, value in options.items():
        if isinstance(value, bool) or isinstance(value, str):
            continue
        if isinstance(value, int):
            cap = _OPTION_CAPS.get(name, MAX_TOTAL_STEPS)
            if value > cap:
                raise ConfigurationError(f"agent_options[{name!r}] must be at most {cap} (cap), got {_shown(value)}")
        elif isinstance(value, float):
            high = 1.0 if name in _LEARNING_RATES else MAX_MAGNITUDE
            if not _finite(value) or abs(value) > high:
                raise ConfigurationError(
                    f"agent_options[{name!r}] must be a finite number within +-{high:g}, got {value!r}"
                )
        elif isinstance(value, (list, tuple)) and all(isinstance(h, int) and not isinstance(h, bool) for h in value):
            _check_layers(f"agent_options[{name!r}]", tuple(value))


def _check_layers(name: str, arch: tuple[int, ...]) -> None:
    """Width and weight caps of hidden layers ``arch`` (:data:`MAX_LAYER_WIDTH`, :data:`MAX_HIDDEN_PARAMETERS`)."""
    if not arch:
        return
    if max(arch) > MAX_LAYER_WIDTH:
        raise ConfigurationError(f"{name} layers must be at most {MAX_LAYER_WIDTH} wide (cap), got {list(arch)}")
    if hidden_parameter_count(arch) > MAX_HIDDEN_PARAMETERS:
        raise ConfigurationError(
            f"{name} must have at most {MAX_HIDDEN_PARAMETERS} weights (cap), got "
            f"{hidden_parameter_count(arch)} for {list(arch)}"
        )


def check_env_options(env_id: str, options: Any) -> None:
    """Validate ``options``, further keyword arguments of ``env_id``'s training and validation envs.

    They must be a dict of JSON scalars (a handicap's settings, reward weights such as
    ``clearance_weight``; not ``task``, which ``training_task`` sets) that ``gym.make(env_id)``
    accepts and that keep the plain env's observation and action spaces (a saved model is loaded on
    the plain env).

    Raises:
        ConfigurationError: naming the offending options.
    """
    if not isinstance(options, dict) or any(not isinstance(k, str) for k in options):
        raise ConfigurationError(f"env_options must be a dict of keyword arguments, got {options!r}")
    bad = {k: v for k, v in options.items() if not isinstance(v, (bool, int, float, str)) or k == "task"}
    if bad:
        raise ConfigurationError(
            f"env_options values must be JSON scalars (obstacle_count / training_task set the task), got {bad}"
        )
    if not options:
        return
    import gymnasium as gym

    try:
        env = gym.make(env_id, **options)
    except (TypeError, ValueError) as error:
        raise ConfigurationError(f"env_options must be keyword arguments of {env_id}: {error}") from error
    plain = gym.make(env_id)
    same = env.observation_space == plain.observation_space and env.action_space == plain.action_space
    env.close()
    plain.close()
    if not same:
        raise ConfigurationError(
            f"env_options must keep {env_id}'s observation and action spaces (a saved model is loaded on "
            f"the plain env), got {options}"
        )


def _check_float(name: str, value: Any, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (_finite(value) and low <= value <= high):
        raise ConfigurationError(f"{name} must be a number in [{low}, {high}], got {_shown(value)}")
    return float(value)


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run.

    Args:
        algo: ``"ppo"``, ``"sac"`` or ``"td3"``.
        mode: ``"scratch"`` (the agent's action is the env's action) or ``"residual"`` (the agent
            corrects ``base_policy`` through :class:`~pa10_gym.wrappers.ResidualActionWrapper`).
        env_id: registered env id to train on.
        total_steps: env steps to train for (summed over the parallel envs), >= 1.
        seed: run seed in [0, 100): seeds the networks and picks the training scenario seeds.
        n_envs: parallel training envs, >= 1 (``None``: the algorithm's default).
        out: output folder of the run.
        base_policy: controller name of the residual base (``baselines.policy``).
        residual_scale: residual factor (fraction of the velocity limits), in (0, 1].
        observe_base_action: in residual mode, append the base action to the observation.
        net_arch: hidden layer sizes of actor and critic (``None``: the algorithm's default), each
            at most :data:`MAX_LAYER_WIDTH`, with at most :data:`MAX_HIDDEN_PARAMETERS` weights
            (:func:`hidden_parameter_count`).
        residual_init_scale: in residual mode, factor on the initial weights of the policy's
            last layer, in (0, 1], so that the initial residual is near zero.
        log_std_init: initial log standard deviation of the Gaussian policy (PPO only);
            ``None``: -1.0 in residual mode, 0.0 from scratch.
        normalize_observation: running mean/std normalisation of observations.
        normalize_reward: scale rewards by a running return std (``None``: on for PPO only).
        eval_every: env steps between periodic evaluations (0: only at the end).
        eval_episodes: episodes per evaluation, on validation seeds.
        checkpoint_every: env steps between checkpoints (0: only at the end; ``None``: a tenth of
            ``total_steps``, so a killed run loses at most 10 % of it).
        torch_threads: threads of torch, in [1, :data:`MAX_TORCH_THREADS`].
        progress_bar: show a progress bar.
        hyperparameters: overrides of :data:`ALGORITHM_DEFAULTS`, each of its default's type (integer or
            finite number) and positive (``learning_starts``, ``ent_coef``: >= 0; ``gamma``, ``gae_lambda``,
            ``tau``: <= 1).
        env_options: further keyword arguments of the training and validation envs (``gym.make``): a
            handicap's settings, reward weights (``clearance_weight = 0`` switches the clearance
            shaping off); JSON scalars that keep the env's spaces (:func:`check_env_options`).
        agent: the agent's name (:data:`agents.agent_names.AGENT_NAMES`), which sets the training
            method; ``None``: plain stable-baselines3 training of ``algo``/``mode``. Its ``algo`` and
            ``mode`` must be these (:meth:`for_agent` builds a configuration from the name).
        agent_options: the method's own settings (:func:`agents.agent_names.method_options`).
        normalization: ``"running"`` (``VecNormalize``), ``"floor"`` or ``"bounds"``
            (:mod:`agents.envs.normalization`: a scale of at least ``std_floor`` per input).
        std_floor: the scale floor of ``"floor"``/``"bounds"`` and of BC's fixed statistics
            (observation units), > 0.
        training_task: ``"env"`` (the task of ``env_id``) or ``"mixed"`` (static and moving
            obstacles, :class:`agents.envs.tasks.MixedTask`); the periodic validation runs on the
            training distribution (``env_id`` with ``env_options`` and this task).
    """

    algo: Algorithm = "ppo"
    mode: Mode = "scratch"
    env_id: str = "PA10AvoidRandom-v1"
    total_steps: int = 200_000
    seed: int = 0
    n_envs: int | None = None
    out: str = "runs/ppo-scratch"
    base_policy: str = "dann"
    residual_scale: float = 0.2
    observe_base_action: bool = True
    net_arch: tuple[int, ...] | None = None
    residual_init_scale: float = 0.01
    log_std_init: float | None = None
    normalize_observation: bool = True
    normalize_reward: bool | None = None
    eval_every: int = 50_000
    eval_episodes: int = 4
    checkpoint_every: int | None = None
    torch_threads: int = 1
    progress_bar: bool = True
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    env_options: dict[str, Any] = field(default_factory=dict)
    agent: str | None = None
    agent_options: dict[str, Any] = field(default_factory=dict)
    normalization: str = "running"
    std_floor: float = 0.01
    training_task: str = "env"

    def __post_init__(self) -> None:
        if self.algo not in ALGORITHMS:
            raise ConfigurationError(f"algo must be one of {ALGORITHMS}, got {self.algo!r}")
        if self.mode not in MODES:
            raise ConfigurationError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.env_id not in pa10_gym.ENV_IDS:
            raise ConfigurationError(f"env_id must be one of {pa10_gym.ENV_IDS}, got {self.env_id!r}")
        _check_int("total_steps", self.total_steps, 1, MAX_TOTAL_STEPS)
        _check_int("seed", self.seed, 0)
        if self.seed >= TRAINING_SEED_LIMIT // SEEDS_PER_RUN:
            raise ConfigurationError(
                f"seed must be < {TRAINING_SEED_LIMIT // SEEDS_PER_RUN} (training seeds stay below the "
                f"validation range), got {self.seed}"
            )
        n_envs = N_ENVS_DEFAULTS[self.algo] if self.n_envs is None else _check_int("n_envs", self.n_envs, 1, MAX_N_ENVS)
        object.__setattr__(self, "n_envs", n_envs)
        if not isinstance(self.out, str) or not self.out:
            raise ConfigurationError(f"out must be a non-empty path string, got {self.out!r}")
        if self.base_policy not in CONTROLLER_NAMES:
            raise ConfigurationError(f"base_policy must be one of {CONTROLLER_NAMES}, got {self.base_policy!r}")
        object.__setattr__(self, "residual_scale", _check_float("residual_scale", self.residual_scale, 1e-6, 1.0))
        init = _check_float("residual_init_scale", self.residual_init_scale, 1e-9, 1.0)
        object.__setattr__(self, "residual_init_scale", init)
        if self.net_arch is not None and not isinstance(self.net_arch, (list, tuple)):
            raise ConfigurationError(
                f"net_arch must be a non-empty sequence of positive integers, got {self.net_arch!r}"
            )
        arch = NET_ARCH_DEFAULTS[self.algo] if self.net_arch is None else tuple(self.net_arch)
        if not arch or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in arch):
            raise ConfigurationError(f"net_arch must be a non-empty sequence of positive integers, got {self.net_arch}")
        _check_layers("net_arch", arch)
        object.__setattr__(self, "net_arch", arch)
        if self.log_std_init is None:
            object.__setattr__(self, "log_std_init", -1.0 if self.mode == "residual" else 0.0)
        object.__setattr__(self, "log_std_init", _check_float("log_std_init", self.log_std_init, -20.0, 2.0))
        if self.normalize_reward is None:
            object.__setattr__(self, "normalize_reward", self.algo == "ppo")
        for name in ("observe_base_action", "normalize_observation", "normalize_reward", "progress_bar"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigurationError(f"{name} must be a bool, got {getattr(self, name)!r}")
        _check_int("eval_every", self.eval_every, 0, MAX_TOTAL_STEPS)
        _check_int("eval_episodes", self.eval_episodes, 1, MAX_EVAL_EPISODES)
        if self.checkpoint_every is None:
            object.__setattr__(self, "checkpoint_every", max(1, self.total_steps // 10))
        _check_int("checkpoint_every", self.checkpoint_every, 0, MAX_TOTAL_STEPS)
        _check_int("torch_threads", self.torch_threads, 1, MAX_TORCH_THREADS)
        if not isinstance(self.hyperparameters, dict):
            raise ConfigurationError(f"hyperparameters must be a dict, got {type(self.hyperparameters).__name__}")
        unknown = set(self.hyperparameters) - set(ALGORITHM_DEFAULTS[self.algo])
        if unknown:
            raise ConfigurationError(
                f"hyperparameters keys must be among {sorted(ALGORITHM_DEFAULTS[self.algo])} for {self.algo}, "
                f"got unknown {sorted(unknown)}"
            )
        for name, value in self.hyperparameters.items():
            _check_hyperparameter(self.algo, name, value)
        if self.algo == "ppo" and self.algorithm_kwargs()["n_steps"] * self.n_envs > MAX_ROLLOUT_TRANSITIONS:
            raise ConfigurationError(
                f"n_steps * n_envs (the PPO rollout buffer) must be at most {MAX_ROLLOUT_TRANSITIONS} (cap), got "
                f"{self.algorithm_kwargs()['n_steps']} * {self.n_envs}"
            )
        if self.validation_seeds()[-1] >= TEST_SEED:
            raise ConfigurationError(f"eval_episodes must keep validation seeds below {TEST_SEED}")
        check_env_options(self.env_id, self.env_options)
        self._check_agent()

    def _check_agent(self) -> None:
        """Validate ``agent``, ``agent_options``, ``normalization``, ``std_floor`` and ``training_task``."""
        from agents.agent_names import AGENTS, method_options

        if self.normalization not in NORMALIZATIONS:
            raise ConfigurationError(f"normalization must be one of {NORMALIZATIONS}, got {self.normalization!r}")
        floor = self.std_floor
        if isinstance(floor, bool) or not isinstance(floor, (int, float)) or not (_finite(floor) and floor > 0):
            raise ConfigurationError(f"std_floor must be a finite number > 0, got {_shown(floor)}")
        if floor > MAX_MAGNITUDE:
            raise ConfigurationError(f"std_floor must be at most {MAX_MAGNITUDE:g}, got {floor!r}")
        if self.training_task not in TRAINING_TASKS:
            raise ConfigurationError(f"training_task must be one of {TRAINING_TASKS}, got {self.training_task!r}")
        if not isinstance(self.agent_options, dict):
            raise ConfigurationError(f"agent_options must be a dict, got {type(self.agent_options).__name__}")
        if self.agent is None:
            if self.agent_options:
                raise ConfigurationError(f"agent_options need an agent, got {sorted(self.agent_options)} without one")
            return
        if self.agent not in AGENTS:
            raise ConfigurationError(f"agent must be one of {tuple(AGENTS)}, got {self.agent!r}")
        spec = AGENTS[self.agent]
        if (spec.algo, spec.mode) != (self.algo, self.mode):
            raise ConfigurationError(
                f"agent {self.agent!r} is algo {spec.algo!r} in mode {spec.mode!r}, got algo {self.algo!r} "
                f"in mode {self.mode!r}"
            )
        _check_agent_options(self.agent_options)
        object.__setattr__(self, "agent_options", method_options(self.agent, self.agent_options))
        if spec.method in ("bc", "dagger") and self.total_steps > MAX_IMITATION_SAMPLES:
            raise ConfigurationError(
                f"total_steps of agent {self.agent!r} (about the samples it collects) must be at most "
                f"{MAX_IMITATION_SAMPLES} (cap), got {self.total_steps}"
            )
        steps = self.agent_options.get("steps")
        if spec.method == "ppo-bc" and steps is not None and steps * self.n_envs > MAX_IMITATION_SAMPLES:
            raise ConfigurationError(
                f"agent_options['steps'] * n_envs (the samples PPO-BC collects) must be at most "
                f"{MAX_IMITATION_SAMPLES} (cap), got {steps} * {self.n_envs}"
            )

    @classmethod
    def for_agent(cls, agent: str, **overrides: Any) -> TrainConfig:
        """The configuration of the named agent: its table values, updated by ``overrides`` (``None`` ignored).

        ``hyperparameters``, ``agent_options`` and ``env_options`` given in ``overrides`` update the agent's,
        key by key.
        """
        from agents.agent_names import AGENTS

        if agent not in AGENTS:
            raise ConfigurationError(f"agent must be one of {tuple(AGENTS)}, got {agent!r}")
        spec = AGENTS[agent]
        given = {k: v for k, v in overrides.items() if v is not None}
        if given.get("algo", spec.algo) != spec.algo or given.get("mode", spec.mode) != spec.mode:
            raise ConfigurationError(
                f"agent {agent!r} is algo {spec.algo!r} in mode {spec.mode!r}, got algo "
                f"{given.get('algo', spec.algo)!r} in mode {given.get('mode', spec.mode)!r}"
            )
        values: dict[str, Any] = {"algo": spec.algo, "mode": spec.mode, "out": f"runs/{agent}", **spec.config}
        for name in ("hyperparameters", "agent_options", "env_options"):
            given[name] = {**values.get(name, {}), **given.get(name, {})}
        values.update(given)
        return cls(agent=agent, **values)

    @classmethod
    def from_options(
        cls, options: dict[str, Any], agent: str | None = None, config_file: str | None = None, resume: bool = False
    ) -> TrainConfig:
        """The configuration that ``pa10-gym train``'s options describe (``None`` values are not given).

        - With ``config_file``: its values, overridden by ``options`` (and ``agent`` if given).
        - Otherwise the named agent ``agent``, or the one ``options["algo"]`` / ``options["mode"]``
          spell (:func:`agents.agent_names.agent_for`; ppo from scratch by default), updated by
          ``options``; a pair without a name (td3 residual) is plain stable-baselines3 training.
        - With ``resume`` and no ``config_file``: the ``config.json`` of the run folder ``out``,
          if there is one, overridden by ``options``.

        Raises:
            ConfigurationError: for a missing or malformed file, or any invalid value.
        """
        from agents.agent_names import agent_for

        if config_file:
            config = cls.load(Path(config_file)).with_overrides(**options, agent=agent)
        else:
            name = agent or agent_for(options.get("algo") or "ppo", options.get("mode") or "scratch")
            if name is None:
                config = cls(**{k: v for k, v in options.items() if v is not None})
            else:
                config = cls.for_agent(name, **options)
        saved = Path(config.out) / "config.json"
        if resume and not config_file and saved.exists():
            config = cls.load(saved).with_overrides(**options)
        return config

    @property
    def method(self) -> str:
        """The training method (:data:`agents.agent_names.METHODS`): ``"rl"`` without an agent."""
        from agents.agent_names import AGENTS

        return "rl" if self.agent is None else AGENTS[self.agent].method

    # ------------------------------------------------------------------------------------------
    @property
    def residual(self) -> bool:
        """Whether the agent learns a residual on a base policy."""
        return self.mode == "residual"

    def algorithm_kwargs(self) -> dict[str, Any]:
        """The stable-baselines3 keyword arguments: defaults updated by ``hyperparameters``."""
        return {**ALGORITHM_DEFAULTS[self.algo], **self.hyperparameters}

    def training_seed(self, env_index: int, episode: int) -> int:
        """Scenario seed of ``episode`` (0, 1, ...) of training env ``env_index``."""
        k = env_index + self.n_envs * episode
        if k >= SEEDS_PER_RUN:
            raise ConfigurationError(f"training episode index must stay below {SEEDS_PER_RUN}, got {k}")
        return self.seed * SEEDS_PER_RUN + k

    def validation_seeds(self) -> list[int]:
        """Scenario seeds of the periodic evaluation (the same at every evaluation)."""
        return [VALIDATION_SEED + self.seed * 1000 + k for k in range(self.eval_episodes)]

    def with_overrides(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes`` applied (``None`` values are ignored)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    # ------------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return config_to_dict(self, ("net_arch",))

    def save(self, path: Path) -> None:
        """Write the configuration as JSON (atomically)."""
        write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Build from :meth:`to_dict`'s output; unknown keys are an error."""
        return config_from_dict(cls, data, ("net_arch",))

    @classmethod
    def load(cls, path: Path) -> TrainConfig:
        """Read a configuration written by :meth:`save`."""
        return cls.from_dict(read_config_file(path, "configuration file"))


def config_to_dict(config, sequences: tuple[str, ...]) -> dict[str, Any]:
    """The fields of the dataclass ``config`` as a JSON-ready dict, its tuple fields ``sequences`` as lists.

    Args:
        config: a configuration dataclass (:class:`TrainConfig`, :class:`~agents.parallel.config.ParallelConfig`).
        sequences: the names of its fields that hold a tuple or ``None``.
    """
    data = asdict(config)
    for name in sequences:
        value = getattr(config, name)
        data[name] = None if value is None else list(value)
    return data


def config_from_dict(cls, data: dict[str, Any], sequences: tuple[str, ...]):
    """The configuration dataclass ``cls`` built from :func:`config_to_dict`'s output; unknown keys are an error.

    Args:
        cls: the configuration dataclass, which validates its fields.
        data: the dict (as read from JSON).
        sequences: the names of the fields whose lists become tuples.

    Raises:
        ConfigurationError: for ``data`` not a dict, or a key that is not a field of ``cls``.
    """
    if not isinstance(data, dict):
        raise ConfigurationError(f"configuration must be a JSON object (dict), got {type(data).__name__}")
    names = {f.name for f in fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ConfigurationError(f"configuration keys must be among {sorted(names)}, got unknown {sorted(unknown)}")
    data = dict(data)
    for name in sequences:
        if isinstance(data.get(name), list):
            data[name] = tuple(data[name])
    return cls(**data)
