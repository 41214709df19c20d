"""The configuration of a study (``pa10-gym study --config FILE``), read from TOML and validated.

A study file looks like this (``configs/study.toml`` is the published one)::

    [study]
    name = "published"
    training_env = "PA10AvoidRandom-v1"   # every learned agent trains here (validation too)
    training_task = "mixed"               # "env", or static and moving obstacles (agents.envs.tasks)
    seeds = [0, 1, 2, 3, 4]               # training seeds of every learned agent
    test_seed = 200000000                 # first held-out scenario seed of every suite
    eval_every = 10000                    # env steps between points of the learning curves
    eval_episodes = 4                     # validation episodes per point
    bootstrap_reps = 2000                 # bootstrap resamples of every interval
    reference = "dann"                    # the controller everything is compared with
    score_batch = 50                      # envs of the vector env that scores a policy

    [suites]                              # suite -> held-out scenarios
    paper = 1
    random = 100
    moving = 100

    [controllers]
    names = ["dann", "dann-eq10", "qp", "jn", "pinv"]
    tuned = { dann-tuned = "configs/tuned/dann-PA10AvoidRandom-v1.json" }  # optional: NAME -> file

    [agents.ppo]                          # one table per learned agent (agents.agent_names)
    total_steps = 60000                   # its training budget, env steps per seed
    tuned = "configs/tuned/ppo-PA10AvoidRandom-v1.json"  # optional: a search's chosen values
    config = { n_envs = 8 }               # optional TrainConfig values (over the tuned ones)
    seeds = [0, 1, 2]                     # optional: other seeds than [study] seeds

A tuned controller is a controller configuration file (:func:`agents.registry.load_controller_config`,
as ``pa10-gym tune --agent dann`` writes it) under a name of its own; an agent's ``tuned`` file is a
:class:`~agents.config.TrainConfig` file of ``pa10-gym tune``, of which the searched values
(:data:`TUNED_FIELDS`) are taken. Both paths are relative to the working directory. The files'
contents, not their paths, enter the trials' keys.

A controller is a trial with the one "seed" 0; a learned agent has one trial per training seed
(:func:`agents.study.trials.study_trials`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from agents.agent_names import AGENT_NAMES
from agents.config import SEEDS_PER_RUN, TEST_SEED, TRAINING_SEED_LIMIT, TrainConfig
from agents.envs.tasks import TRAINING_TASKS
from agents.evaluation import SUITES
from agents.registry import load_controller_config
from baselines.policy import CONTROLLER_NAMES
from pa10_gym import ENV_IDS
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import read_config_file

__all__ = ["TUNED_FIELDS", "StudyAgent", "StudyConfig", "Trial", "load_study_config"]

_AGENT_KEYS = ("total_steps", "config", "seeds", "budget", "tuned")
#: The TrainConfig values a search chooses (``agents.tuning.sample_hyperparameters``), taken from a ``tuned``
#: file (``residual_scale`` only from the search of a residual agent).
TUNED_FIELDS = ("hyperparameters", "net_arch", "log_std_init", "residual_scale")
#: TrainConfig values a study sets itself (never from an agent's ``config`` table).
_SET_BY_STUDY = ("algo", "mode", "agent", "seed", "total_steps", "out", "progress_bar", "env_id")
#: Largest number of scenarios of a suite (a file is untrusted input).
MAX_EPISODES = 100_000
#: Largest bootstrap resamples.
MAX_REPS = 1_000_000


def _int(name: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigurationError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return value


def _seeds(name: str, value: Any) -> tuple[int, ...]:
    if not isinstance(value, list) or not value:
        raise ConfigurationError(f"{name} must be a non-empty list of integers, got {value!r}")
    high = TRAINING_SEED_LIMIT // SEEDS_PER_RUN - 1
    seeds = tuple(_int(f"{name} entries", s, 0, high) for s in value)
    if len(set(seeds)) != len(seeds):
        raise ConfigurationError(f"{name} must be distinct, got {list(seeds)}")
    return seeds


def _hash(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:12]


@dataclass(frozen=True)
class StudyAgent:
    """One policy of the study.

    Args:
        name: a controller name (``baselines.policy``) or an agent name (``agents.agent_names``).
        seeds: training seeds (a controller: ``(0,)``).
        total_steps: training env steps per seed (``None`` for a controller).
        config: further :class:`~agents.config.TrainConfig` values of the learned agent.
        budget: a line on how the budget was chosen (shown in the document).
        controller: a tuned controller's configuration (:func:`agents.registry.check_controller_config`);
            ``name`` is then a name of its own, neither a controller's nor an agent's.
        tuned: the file the tuned values came from (shown in the document).
    """

    name: str
    seeds: tuple[int, ...] = (0,)
    total_steps: int | None = None
    config: dict[str, Any] = field(default_factory=dict)
    budget: str = ""
    controller: dict[str, Any] | None = None
    tuned: str = ""

    def __post_init__(self) -> None:
        if self.controller is not None:
            if not isinstance(self.name, str) or not self.name or self.name in (*CONTROLLER_NAMES, *AGENT_NAMES):
                raise ConfigurationError(
                    f"a tuned controller's name must be new (not a controller or agent name), got {self.name!r}"
                )
        elif self.name not in CONTROLLER_NAMES and self.name not in AGENT_NAMES:
            raise ConfigurationError(
                f"agent name must be a controller {CONTROLLER_NAMES} or an agent {AGENT_NAMES}, got {self.name!r}"
            )
        if self.learned:
            _int(f"agents.{self.name}.total_steps", self.total_steps, 1, 10**9)
        elif self.total_steps is not None or self.config or self.seeds != (0,):
            raise ConfigurationError(f"controller {self.name!r} takes no total_steps, config or seeds")
        if not isinstance(self.config, dict):
            raise ConfigurationError(f"agents.{self.name}.config must be a table, got {self.config!r}")
        fixed = sorted(set(self.config) & set(_SET_BY_STUDY))
        if fixed:
            raise ConfigurationError(f"agents.{self.name}.config must not set {fixed} (the study sets them)")
        if not isinstance(self.budget, str):
            raise ConfigurationError(f"agents.{self.name}.budget must be a string, got {self.budget!r}")

    @property
    def learned(self) -> bool:
        """Whether this is a learned agent (trained), not a controller."""
        return self.name in AGENT_NAMES


@dataclass(frozen=True)
class Trial:
    """One unit of work: a policy with one training seed, trained (if learned) and scored on every suite.

    Attributes:
        agent: the policy's name.
        seed: training seed (0 for a controller).
        train_config: the :class:`~agents.config.TrainConfig` values without ``out`` (``None``: a controller).
        suites: (suite, scenarios) pairs.
        test_seed: first scenario seed of every suite.
        score_batch: envs of the scoring vector env.
        code: hash of the source code that trains and scores (:func:`agents.study.trials.code_hash`).
        controller: a tuned controller's configuration (``None``: the controller called ``agent``, or a learned agent).
        validation: scenario seeds of ``validation_env`` the policy is scored on besides the suites (the
            reference controller: the learned agents' validation seeds, the line of the learning curves).
        validation_env: the env id of ``validation``.
        key: hash of everything that determines the trial's result (all of the above but ``score_batch``).
    """

    agent: str
    seed: int
    train_config: dict[str, Any] | None
    suites: tuple[tuple[str, int], ...]
    test_seed: int
    score_batch: int
    code: str = ""
    controller: dict[str, Any] | None = None
    validation: tuple[int, ...] = ()
    validation_env: str = ""
    key: str = ""

    def __post_init__(self) -> None:
        identity = {
            "agent": self.agent,
            "seed": self.seed,
            "train_config": self.train_config,
            "suites": [list(s) for s in self.suites],
            "test_seed": self.test_seed,
            "code": self.code,
        }
        if self.controller is not None:
            identity["controller"] = self.controller
        if self.validation:
            identity["validation"] = [self.validation_env, list(self.validation)]
        object.__setattr__(self, "key", _hash(identity))

    @property
    def label(self) -> str:
        """``<agent>/seed-<seed>``."""
        return f"{self.agent}/seed-{self.seed}"

    def result_name(self) -> str:
        """The file name of the trial's result: ``<agent>/seed-<seed>-<key>.json``."""
        return f"{self.agent}/seed-{self.seed}-{self.key}.json"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (:meth:`from_dict` reads it back)."""
        return {
            "agent": self.agent,
            "seed": self.seed,
            "train_config": self.train_config,
            "suites": [list(s) for s in self.suites],
            "test_seed": self.test_seed,
            "score_batch": self.score_batch,
            "code": self.code,
            "controller": self.controller,
            "validation": list(self.validation),
            "validation_env": self.validation_env,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Trial:
        """The trial of :meth:`to_dict`'s output."""
        return cls(
            data["agent"],
            data["seed"],
            data["train_config"],
            tuple((s, n) for s, n in data["suites"]),
            data["test_seed"],
            data["score_batch"],
            data.get("code", ""),
            data.get("controller"),
            tuple(data.get("validation", ())),
            data.get("validation_env", ""),
        )


@dataclass(frozen=True)
class StudyConfig:
    """A whole study: its policies, suites and statistics settings.

    Args:
        name: the study's name.
        agents: the policies, controllers first.
        suites: (suite, held-out scenarios) pairs, suite names of :data:`~agents.evaluation.SUITES`.
        training_env: env id every learned agent trains on (and is validated on).
        training_task: ``"env"`` (the task of ``training_env``) or ``"mixed"`` (static and moving
            obstacles, :class:`agents.envs.tasks.MixedTask`), the ``training_task`` of every agent.
        test_seed: first scenario seed of every suite (the held-out range of :mod:`agents.config`).
        eval_every: env steps between points of the learning curves (0: only at the end).
        eval_episodes: validation episodes per point.
        bootstrap_reps: bootstrap resamples of every interval.
        reference: the controller every policy is compared with (probability of improvement).
        score_batch: envs of the vector env that scores a policy.
        description: free text shown in the document.
        source: the file it was read from.
    """

    name: str
    agents: tuple[StudyAgent, ...]
    suites: tuple[tuple[str, int], ...]
    training_env: str = "PA10AvoidRandom-v1"
    training_task: str = "env"
    test_seed: int = TEST_SEED
    eval_every: int = 10_000
    eval_episodes: int = 4
    bootstrap_reps: int = 2000
    reference: str = "dann"
    score_batch: int = 50
    description: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigurationError(f"study.name must be a non-empty string, got {self.name!r}")
        if not self.agents:
            raise ConfigurationError("a study needs at least one controller or agent, got none")
        names = [a.name for a in self.agents]
        if len(set(names)) != len(names):
            raise ConfigurationError(f"policy names must be distinct, got {names}")
        if self.reference not in names or self.reference not in CONTROLLER_NAMES:
            raise ConfigurationError(f"study.reference must be one of the study's controllers, got {self.reference!r}")
        if not self.suites:
            raise ConfigurationError("suites must name at least one suite, got none")
        for suite, episodes in self.suites:
            if suite not in SUITES:
                raise ConfigurationError(f"suites keys must be among {tuple(SUITES)}, got {suite!r}")
            _int(f"suites.{suite}", episodes, 1, MAX_EPISODES)
        if self.training_env not in ENV_IDS:
            raise ConfigurationError(f"study.training_env must be one of {ENV_IDS}, got {self.training_env!r}")
        if self.training_task not in TRAINING_TASKS:
            raise ConfigurationError(f"study.training_task must be one of {TRAINING_TASKS}, got {self.training_task!r}")
        _int("study.test_seed", self.test_seed, TEST_SEED, 2**31 - 1 - MAX_EPISODES)
        _int("study.eval_every", self.eval_every, 0, 10**9)
        _int("study.eval_episodes", self.eval_episodes, 1, 1000)
        _int("study.bootstrap_reps", self.bootstrap_reps, 100, MAX_REPS)
        _int("study.score_batch", self.score_batch, 1, 1024)
        if not isinstance(self.description, str):
            raise ConfigurationError(f"study.description must be a string, got {self.description!r}")

    # ------------------------------------------------------------------------------------------
    def agent(self, name: str) -> StudyAgent:
        """The policy called ``name``."""
        for agent in self.agents:
            if agent.name == name:
                return agent
        raise ConfigurationError(f"agent must be one of {[a.name for a in self.agents]}, got {name!r}")


#: Keys of the ``[study]`` table: the study's settings (``seeds``: the learned agents' default seeds).
_STUDY_KEYS = ("seeds", *(f.name for f in fields(StudyConfig) if f.name not in ("agents", "suites", "source")))


def _table(data: dict[str, Any], name: str, keys: tuple[str, ...]) -> dict[str, Any]:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ConfigurationError(f"[{name}] must be a table, got {table!r}")
    unknown = sorted(set(table) - set(keys)) if keys else []
    if unknown:
        raise ConfigurationError(f"[{name}] keys must be among {sorted(keys)}, got unknown {unknown}")
    return table


def _with_tuned(name: str, file: Any, config: dict[str, Any]) -> dict[str, Any]:
    """``config`` over the :data:`TUNED_FIELDS` of the search result ``file`` (hyper-parameters key by key)."""
    if not isinstance(file, str):
        raise ConfigurationError(f"agents.{name}.tuned must be a file path, got {file!r}")
    try:
        data = TrainConfig.load(Path(file)).to_dict()
    except ConfigurationError as error:
        raise ConfigurationError(f"agents.{name}.tuned: {error}") from error
    if data["agent"] != name:
        raise ConfigurationError(
            f"agents.{name}.tuned file {file} must be a tuned configuration of {name!r}, got {data['agent']!r}"
        )
    searched = [key for key in TUNED_FIELDS if key != "residual_scale" or data["mode"] == "residual"]
    values = {key: data[key] for key in searched if key in data}
    hyper = {**values.get("hyperparameters", {}), **config.get("hyperparameters", {})}
    return {**values, **config, "hyperparameters": hyper}


def load_study_config(path: str | Path) -> StudyConfig:
    """Read and validate a study file (see the module docstring).

    Raises:
        ConfigurationError: for a missing or malformed file, or any invalid value, naming it.
    """
    path = Path(path)
    data = read_config_file(path, "study config", "toml")
    unknown = sorted(set(data) - {"study", "suites", "controllers", "agents"})
    if unknown:
        raise ConfigurationError(f"study config tables must be among study, suites, controllers, agents; got {unknown}")
    study = _table(data, "study", _STUDY_KEYS)
    suites = _table(data, "suites", ())
    controllers = _table(data, "controllers", ("names", "tuned"))
    learned = _table(data, "agents", ())
    seeds = _seeds("study.seeds", study.get("seeds", [0]))
    names = controllers.get("names", [])
    if not isinstance(names, list):
        raise ConfigurationError(f"controllers.names must be a list of controller names, got {names!r}")
    agents = [StudyAgent(name) for name in names]
    tuned = controllers.get("tuned", {})
    if not isinstance(tuned, dict):
        raise ConfigurationError(f"controllers.tuned must be a table of name = file, got {tuned!r}")
    for name, file in tuned.items():
        if not isinstance(file, str):
            raise ConfigurationError(f"controllers.tuned.{name} must be a file path, got {file!r}")
        agents.append(StudyAgent(name, controller=load_controller_config(file), tuned=file))
    for name, table in learned.items():
        if not isinstance(table, dict):
            raise ConfigurationError(f"[agents.{name}] must be a table, got {table!r}")
        extra = sorted(set(table) - set(_AGENT_KEYS))
        if extra:
            raise ConfigurationError(f"[agents.{name}] keys must be among {sorted(_AGENT_KEYS)}, got unknown {extra}")
        if name not in AGENT_NAMES:
            raise ConfigurationError(f"[agents.{name}] must name an agent of {AGENT_NAMES}, got {name!r}")
        agent_seeds = _seeds(f"agents.{name}.seeds", table["seeds"]) if "seeds" in table else seeds
        config = table.get("config", {})
        if not isinstance(config, dict):
            raise ConfigurationError(f"agents.{name}.config must be a table, got {config!r}")
        file = table.get("tuned", "")
        if file:
            config = _with_tuned(name, file, config)
        agents.append(
            StudyAgent(name, agent_seeds, table.get("total_steps"), config, table.get("budget", ""), tuned=file)
        )
    options = {k: v for k, v in study.items() if k not in ("seeds",)}
    return StudyConfig(
        agents=tuple(agents),
        suites=tuple(suites.items()),
        source=str(path),
        **{"name": options.pop("name", path.stem), **options},
    )
