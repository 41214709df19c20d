"""The configuration of a study (``pa10-gym study --config FILE``), read from TOML and validated.

A study file looks like this (``configs/study.toml`` is the published one)::

    [study]
    name = "published"
    version = 2                           # the MDP version of the suite names (pa10_gym.suites.SUITES)
    training = "mixed"                    # the default training distribution (a [training] table)
    seeds = [0, 1, 2, 3, 4]               # training seeds of every learned agent
    test_seed = 200000000                 # first held-out scenario seed of every suite
    eval_every = 10000                    # env steps between points of the learning curves
    eval_episodes = 4                     # validation episodes per point
    bootstrap_reps = 2000                 # bootstrap resamples of every interval
    reference = "dann"                    # the controller everything is compared with (score 1)
    anchor = "zero"                       # the controller of score 0 (the normalised score)
    score_batch = 50                      # envs of the vector env that scores a policy
    budgets = "final"                     # "provisional": the study refuses to run

    [suites]                              # suite (pa10_gym.suites, of `version`) -> held-out scenarios
    paper = 1
    random = 1000
    model-error = 500

    [sweeps]                              # optional: the controllers under every size of some handicaps
    handicaps = ["model-error"]           # keys of pa10_gym.suites.HANDICAP_SWEEPS
    episodes = 100                        # scenarios per size, on the handicap's base suite
    controllers = ["dann", "pinv", "zero"]  # default: every controller of the study

    [training.mixed]                      # a training distribution: a suite's env or an env id, and a task
    suite = "random"                      # its env id and settings (or: env = ID, settings = {...})
    task = "mixed"                        # "env" or "mixed" (static and moving obstacles, agents.envs.tasks)
    score_on = ["paper", "random"]        # optional: the suites its agents are scored on (default all)

    [training.model-error]
    suite = "model-error"                 # trains under the handicap of the suite of that name

    [controllers]
    names = ["dann", "pinv", "zero", "random"]
    tuned = { dann-tuned = "configs/tuned/dann-PA10AvoidRandom-v1.json" }  # optional: NAME -> file
    tuning = { dann-tuned = { trials = 40, steps_per_trial = 4000 } }     # optional: their searches

    [agents.ppo-residual]                 # one table per learned agent (agents.agent_names)
    total_steps = 60000                   # its training budget, env steps per seed
    train_on = ["mixed", "model-error"]   # optional: its training distributions (default [study] training)
    trainer = "sb3"                       # optional: agents.study.trainers.TRAINERS (default "sb3")
    tuned = "configs/tuned/ppo-PA10AvoidRandom-v1.json"  # optional: a search's chosen values
    tuning = { trials = 20, steps_per_trial = 100000 }  # optional: the search that chose them
    config = { n_envs = 8 }               # optional: the trainer's configuration values
    seeds = [0, 1, 2]                     # optional: other seeds than [study] seeds
    seeds_on = { model-error = [0, 1] }   # optional: other seeds on some of its training distributions
    cpus = 1                              # optional: CPUs each of its trials holds

A learned agent trained on distribution ``D`` is the policy ``<agent>`` where ``D`` is the default
training distribution, else ``<agent>@<D>``; it is scored on ``D``'s ``score_on`` suites. Every
controller is scored on every suite. A tuned controller is a controller configuration file
(:func:`agents.registry.load_controller_config`, as ``pa10-gym tune --agent dann`` writes it) under a
name of its own; an agent's ``tuned`` file is the chosen configuration of ``pa10-gym tune`` for its
trainer (a :class:`~agents.config.TrainConfig` file for ``sb3``, a
:class:`~agents.parallel.config.ParallelConfig` file for ``parallel``, as ``tune --trainer parallel``
writes it), of which the searched values (:data:`TUNED_FIELDS`) are taken. Both paths are relative to the
working directory; the files' contents, not their paths, enter the trials' keys.

Every name a path is built from (policies, training distributions, tuned controllers, the study) is
checked against :data:`NAME_PATTERN` (letters, digits, ``-`` and ``_``; no ``/``, no ``..``), and
:func:`inside` refuses any path that would leave its output folder.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

from agents.agent_names import AGENT_NAMES
from agents.config import SEEDS_PER_RUN, TEST_SEED, TRAINING_SEED_LIMIT, TrainConfig
from agents.envs.tasks import TRAINING_TASKS
from agents.registry import load_controller_config
from agents.study.trainers import TRAINERS
from baselines.policy import CONTROLLER_NAMES
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import OutputError, read_config_file
from pa10_gym.suites import HANDICAP_SWEEPS, SUITES

__all__ = [
    "BUDGETS",
    "NAME_PATTERN",
    "TUNED_FIELDS",
    "UNTRAINED",
    "StudyConfig",
    "StudyPolicy",
    "SweepPlan",
    "TrainingDistribution",
    "check_name",
    "inside",
    "load_study_config",
]

#: Names that a path is built from: a letter or digit, then letters, digits, ``-`` or ``_`` (at most 64).
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
#: Policies that are neither trained nor a controller of :mod:`baselines.policy`: uniform random actions.
UNTRAINED: tuple[str, ...] = ("random",)
#: Values of ``[study] budgets``: ``"provisional"`` budgets are placeholders, and such a study refuses to run.
BUDGETS: tuple[str, ...] = ("final", "provisional")
#: The values a search chooses (``agents.tuning``'s samplers), taken from a ``tuned`` file (``residual_scale``
#: only from the search of a residual agent; ``hyperparameters`` and ``agent_options`` key by key).
TUNED_FIELDS = ("hyperparameters", "net_arch", "log_std_init", "residual_scale", "agent_options")
_AGENT_KEYS = (
    "total_steps",
    "config",
    "seeds",
    "seeds_on",
    "budget",
    "tuned",
    "tuning",
    "train_on",
    "trainer",
    "cpus",
)
_TRAINING_KEYS = ("suite", "env", "settings", "task", "score_on")
#: Largest number of scenarios of a suite (a file is untrusted input).
MAX_EPISODES = 100_000
#: Largest bootstrap resamples.
MAX_REPS = 1_000_000
#: Largest training budget per seed [env steps].
MAX_STEPS = 10**10


def check_name(name: Any, what: str) -> str:
    """``name`` if it matches :data:`NAME_PATTERN`.

    Raises:
        ConfigurationError: naming ``what``, the pattern and ``name``.
    """
    if not isinstance(name, str) or NAME_PATTERN.fullmatch(name) is None:
        raise ConfigurationError(
            f"{what} must be 1-64 letters, digits, '-' or '_' (starting with a letter or digit), got {name!r}"
        )
    return name


def inside(root: str | Path, *parts: str) -> Path:
    """``root / parts...``, refused unless it stays inside ``root`` (after resolving ``..`` and links).

    Raises:
        OutputError: naming the path and the folder it would leave.
    """
    root = Path(root)
    path = root.joinpath(*parts)
    base = root.resolve()
    resolved = path.resolve()
    if resolved != base and base not in resolved.parents:
        raise OutputError(f"the path {path} built from the study file must stay inside {root}, got {resolved}")
    return path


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


def _settings(name: str, value: Any) -> dict[str, Any]:
    """Env keyword arguments: a table of JSON scalars (the handicaps)."""
    if not isinstance(value, Mapping):
        raise ConfigurationError(f"{name} must be a table of env keyword arguments, got {value!r}")
    for key, entry in value.items():
        ok = isinstance(entry, (bool, int, str)) or (isinstance(entry, float) and math.isfinite(entry))
        if not isinstance(key, str) or not ok or key == "task":
            raise ConfigurationError(
                f"{name} must map env keyword arguments (not 'task') to finite numbers, bools or strings, "
                f"got {key!r} = {entry!r}"
            )
    return dict(value)


@dataclass(frozen=True)
class TrainingDistribution:
    """What learned agents train on: an env id with its settings and a training task.

    Args:
        name: the distribution's name (:data:`NAME_PATTERN`).
        env_id: a registered env id.
        settings: env keyword arguments (handicaps), JSON scalars.
        task: ``"env"`` (the env's own task) or ``"mixed"`` (static and moving obstacles).
        score_on: the suites the agents trained here are scored on.
        suite: the suite its env and settings were taken from (``""``: given directly).
    """

    name: str
    env_id: str
    settings: Mapping[str, Any] = field(default_factory=dict)
    task: str = "env"
    score_on: tuple[str, ...] = ()
    suite: str = ""

    def __post_init__(self) -> None:
        check_name(self.name, "a training distribution's name")
        settings = _settings(f"training.{self.name}.settings", self.settings)
        object.__setattr__(self, "settings", MappingProxyType(settings))
        if self.task not in TRAINING_TASKS:
            raise ConfigurationError(f"training.{self.name}.task must be one of {TRAINING_TASKS}, got {self.task!r}")
        import gymnasium as gym

        import pa10_gym  # noqa: F401  (registers the ids)

        if not isinstance(self.env_id, str) or self.env_id not in gym.registry:
            raise ConfigurationError(f"training.{self.name}.env must be a registered env id, got {self.env_id!r}")
        try:
            gym.make(self.env_id, **self.env_kwargs()).close()
        except (ConfigurationError, TypeError, ValueError) as error:
            raise ConfigurationError(
                f"training.{self.name} must describe an env that can be built: {self.env_id} with "
                f"{dict(self.settings)} and task {self.task!r} gives: {error}"
            ) from error

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``gym.make``/``gym.make_vec``: the settings and the task."""
        from agents.envs.tasks import training_task

        task = training_task(self.task)
        return {**self.settings, **({"task": task} if task is not None else {})}

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (part of the trials' keys)."""
        return {"env_id": self.env_id, "settings": dict(self.settings), "task": self.task}


@dataclass(frozen=True)
class SweepPlan:
    """The controllers scored under every size of some handicaps (:data:`pa10_gym.suites.HANDICAP_SWEEPS`).

    Args:
        handicaps: keys of ``HANDICAP_SWEEPS``.
        episodes: scenarios per size, on the handicap's base suite, >= 1.
        controllers: the controllers swept (the study's reference and anchor among them).
    """

    handicaps: tuple[str, ...]
    episodes: int
    controllers: tuple[str, ...]

    def __post_init__(self) -> None:
        for name in self.handicaps:
            if name not in HANDICAP_SWEEPS:
                raise ConfigurationError(
                    f"sweeps.handicaps entries must be among {tuple(HANDICAP_SWEEPS)}, got {name!r}"
                )
        if len(set(self.handicaps)) != len(self.handicaps):
            raise ConfigurationError(f"sweeps.handicaps must be distinct, got {list(self.handicaps)}")
        _int("sweeps.episodes", self.episodes, 1, MAX_EPISODES)


@dataclass(frozen=True)
class StudyPolicy:
    """One policy of the study: a controller (possibly tuned), ``random``, or a learned agent on one distribution.

    Args:
        name: the policy's name in every table: a controller name, ``random``, a tuned controller's
            own name, or ``<agent>`` / ``<agent>@<distribution>`` for a learned agent.
        agent: the learned agent's name (:data:`agents.agent_names.AGENT_NAMES`); ``""`` otherwise.
        distribution: the learned agent's training distribution.
        trainer: the learned agent's trainer (:data:`agents.study.trainers.TRAINERS`).
        seeds: training seeds (a controller: ``(0,)``).
        total_steps: training env steps per seed (``None`` for a controller).
        config: the trainer's further configuration values.
        budget: a line on how the budget was chosen (shown in the document).
        controller: a tuned controller's configuration (:func:`agents.registry.check_controller_config`).
        tuned: the file the tuned values came from (shown in the document).
        tuning_trials: trials of the search that chose the tuned values (0: none).
        tuning_steps: env steps per trial of that search.
        cpus: CPUs each of its trials holds.
    """

    name: str
    agent: str = ""
    distribution: TrainingDistribution | None = None
    trainer: str = ""
    seeds: tuple[int, ...] = (0,)
    total_steps: int | None = None
    config: dict[str, Any] = field(default_factory=dict)
    budget: str = ""
    controller: dict[str, Any] | None = None
    tuned: str = ""
    tuning_trials: int = 0
    tuning_steps: int = 0
    cpus: int = 1

    def __post_init__(self) -> None:
        if self.agent:
            if self.agent not in AGENT_NAMES:
                raise ConfigurationError(f"[agents.X] must name an agent of {AGENT_NAMES}, got {self.agent!r}")
            if self.distribution is None:
                raise ConfigurationError(f"agents.{self.agent} needs a training distribution, got none")
            _int(f"agents.{self.agent}.total_steps", self.total_steps, 1, MAX_STEPS)
            if not isinstance(self.config, dict):
                raise ConfigurationError(f"agents.{self.agent}.config must be a table, got {self.config!r}")
        else:
            if self.controller is not None:
                check_name(self.name, "a tuned controller's name")
                if self.name in (*CONTROLLER_NAMES, *UNTRAINED, *AGENT_NAMES):
                    raise ConfigurationError(
                        f"a tuned controller's name must be new (not a controller or agent name), got {self.name!r}"
                    )
            elif self.name not in CONTROLLER_NAMES and self.name not in UNTRAINED:
                raise ConfigurationError(
                    f"controllers.names entries must be among {(*CONTROLLER_NAMES, *UNTRAINED)}, got {self.name!r}"
                )
            if self.total_steps is not None or self.config or self.seeds != (0,) or self.distribution is not None:
                raise ConfigurationError(f"controller {self.name!r} takes no total_steps, config, seeds or training")
        if not isinstance(self.budget, str):
            raise ConfigurationError(f"{self.name}: budget must be a string, got {self.budget!r}")
        _int(f"{self.name}: tuning.trials", self.tuning_trials, 0, 10**6)
        _int(f"{self.name}: tuning.steps_per_trial", self.tuning_steps, 0, MAX_STEPS)
        _int(f"{self.name}: cpus", self.cpus, 1, 64)

    @property
    def learned(self) -> bool:
        """Whether this is a learned agent (trained), not a controller."""
        return bool(self.agent)

    @property
    def path_parts(self) -> tuple[str, ...]:
        """The folders of its results under a study's results folder: ``(agent, distribution)`` or ``(name,)``."""
        if self.learned:
            return (self.agent, self.distribution.name)
        return (self.name,)


@dataclass(frozen=True)
class StudyConfig:
    """A whole study: its policies, suites, training distributions, sweeps and statistics settings.

    Args:
        name: the study's name (:data:`NAME_PATTERN`).
        policies: the policies, controllers first.
        suites: (suite, held-out scenarios) pairs, suite names of ``pa10_gym.suites.SUITES[version]``.
        training: the training distributions by name.
        default_training: the distribution a learned agent trains on unless it says otherwise.
        version: the MDP version the suite names refer to.
        sweeps: the handicap sweeps (``None``: none).
        test_seed: first scenario seed of every suite (the held-out range of :mod:`agents.config`).
        eval_every: env steps between points of the learning curves (0: only at the end).
        eval_episodes: validation episodes per point.
        bootstrap_reps: bootstrap resamples of every interval.
        reference: the controller every policy is compared with (normalised score 1).
        anchor: the controller of normalised score 0.
        score_batch: envs of the vector env that scores a policy.
        budgets: ``"final"``, or ``"provisional"`` (placeholders: the study refuses to run).
        description: free text shown in the document.
        source: the file it was read from.
    """

    name: str
    policies: tuple[StudyPolicy, ...]
    suites: tuple[tuple[str, int], ...]
    training: Mapping[str, TrainingDistribution] = field(default_factory=dict)
    default_training: str = ""
    version: int = 2
    sweeps: SweepPlan | None = None
    test_seed: int = TEST_SEED
    eval_every: int = 10_000
    eval_episodes: int = 4
    bootstrap_reps: int = 2000
    reference: str = "dann"
    anchor: str = "zero"
    score_batch: int = 50
    budgets: str = "final"
    description: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        check_name(self.name, "study.name")
        if self.version not in SUITES:
            raise ConfigurationError(f"study.version must be one of {tuple(SUITES)}, got {self.version!r}")
        if not self.policies:
            raise ConfigurationError("a study needs at least one controller or agent, got none")
        names = [p.name for p in self.policies]
        if len(set(names)) != len(names):
            raise ConfigurationError(f"policy names must be distinct, got {names}")
        controllers = [p.name for p in self.policies if not p.learned and p.controller is None]
        for role in ("reference", "anchor"):
            value = getattr(self, role)
            if value not in controllers or value not in CONTROLLER_NAMES:
                raise ConfigurationError(
                    f"study.{role} must be one of the study's controllers {controllers}, got {value!r}"
                )
        if self.reference == self.anchor:
            raise ConfigurationError(f"study.reference and study.anchor must differ, got {self.reference!r} for both")
        if not self.suites:
            raise ConfigurationError("suites must name at least one suite, got none")
        available = SUITES[self.version]
        for suite, episodes in self.suites:
            if suite not in available:
                raise ConfigurationError(
                    f"suites keys must be among {tuple(available)} (v{self.version}), got {suite!r}"
                )
            _int(f"suites.{suite}", episodes, 1, MAX_EPISODES)
        object.__setattr__(self, "training", MappingProxyType(dict(self.training)))
        for key, dist in self.training.items():
            if key != dist.name:
                raise ConfigurationError(
                    f"training table {key!r} must hold the distribution {key!r}, got {dist.name!r}"
                )
            unknown = [s for s in dist.score_on if s not in dict(self.suites)]
            if unknown:
                raise ConfigurationError(
                    f"training.{key}.score_on entries must be suites of the study {[s for s, _ in self.suites]}, "
                    f"got {unknown}"
                )
        if any(p.learned for p in self.policies) and self.default_training not in self.training:
            raise ConfigurationError(
                f"study.training must name a [training] table {tuple(self.training)}, got {self.default_training!r}"
            )
        if self.sweeps is not None:
            unknown = [c for c in self.sweeps.controllers if c not in names or self.policy(c).learned]
            if unknown:
                raise ConfigurationError(f"sweeps.controllers entries must be controllers of the study, got {unknown}")
            for role in ("reference", "anchor"):
                if getattr(self, role) not in self.sweeps.controllers:
                    raise ConfigurationError(
                        f"sweeps.controllers must hold the study's {role} {getattr(self, role)!r} (the sweeps' "
                        f"normalised score needs it), got {list(self.sweeps.controllers)}"
                    )
        _int("study.test_seed", self.test_seed, TEST_SEED, 2**31 - 1 - MAX_EPISODES)
        _int("study.eval_every", self.eval_every, 0, MAX_STEPS)
        _int("study.eval_episodes", self.eval_episodes, 1, 1000)
        _int("study.bootstrap_reps", self.bootstrap_reps, 100, MAX_REPS)
        _int("study.score_batch", self.score_batch, 1, 1024)
        if self.budgets not in BUDGETS:
            raise ConfigurationError(f"study.budgets must be one of {BUDGETS}, got {self.budgets!r}")
        if not isinstance(self.description, str):
            raise ConfigurationError(f"study.description must be a string, got {self.description!r}")

    # ------------------------------------------------------------------------------------------
    def policy(self, name: str) -> StudyPolicy:
        """The policy called ``name``."""
        for policy in self.policies:
            if policy.name == name:
                return policy
        raise ConfigurationError(f"policy must be one of {[p.name for p in self.policies]}, got {name!r}")

    def suite(self, name: str):
        """The :class:`pa10_gym.suites.Suite` called ``name`` (of the study's version)."""
        return SUITES[self.version][name]

    def scored_on(self, policy: StudyPolicy) -> tuple[str, ...]:
        """The suites ``policy`` is scored on: every suite for a controller, its distribution's for an agent."""
        everything = tuple(s for s, _ in self.suites)
        if not policy.learned:
            return everything
        return policy.distribution.score_on or everything


#: Keys of the ``[study]`` table: the study's settings (``seeds``: the learned agents' default seeds).
_STUDY_KEYS = (
    "seeds",
    "training",
    *(
        f.name
        for f in fields(StudyConfig)
        if f.name not in ("policies", "suites", "training", "default_training", "sweeps", "source")
    ),
)


def _table(data: Mapping[str, Any], name: str, keys: tuple[str, ...]) -> dict[str, Any]:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ConfigurationError(f"[{name}] must be a table, got {table!r}")
    unknown = sorted(set(table) - set(keys)) if keys else []
    if unknown:
        raise ConfigurationError(f"[{name}] keys must be among {sorted(keys)}, got unknown {unknown}")
    return table


def _tuned_file(name: str, file: str, trainer: str) -> tuple[dict[str, Any], bool]:
    """The chosen configuration in ``file`` for ``trainer``, and whether its agent is a residual one."""
    try:
        if trainer == "parallel":
            from agents.parallel.config import PARALLEL_AGENTS, ParallelConfig

            data = ParallelConfig.load(Path(file)).to_dict()
            return data, PARALLEL_AGENTS[data["agent"]][1] == "residual"
        data = TrainConfig.load(Path(file)).to_dict()
    except ConfigurationError as error:
        raise ConfigurationError(
            f"agents.{name}.tuned: {error} (a tuned file of trainer {trainer!r}, as pa10-gym tune --trainer "
            f"{trainer} writes it)"
        ) from error
    return data, data["mode"] == "residual"


def _with_tuned(name: str, file: Any, config: dict[str, Any], trainer: str = "sb3") -> dict[str, Any]:
    """``config`` over the :data:`TUNED_FIELDS` of the search result ``file`` (key by key for the dicts)."""
    if not isinstance(file, str):
        raise ConfigurationError(f"agents.{name}.tuned must be a file path, got {file!r}")
    data, residual = _tuned_file(name, file, trainer)
    if data["agent"] != name:
        raise ConfigurationError(
            f"agents.{name}.tuned file {file} must be a tuned configuration of {name!r}, got {data['agent']!r}"
        )
    searched = [key for key in TUNED_FIELDS if key != "residual_scale" or residual]
    values = {key: data[key] for key in searched if key in data}
    merged = {**values, **config}
    for key in ("hyperparameters", "agent_options"):
        if key in values or key in config:
            merged[key] = {**values.get(key, {}), **config.get(key, {})}
    return merged


def _tuning(name: str, value: Any) -> tuple[int, int]:
    """``(trials, steps_per_trial)`` of a ``tuning`` table."""
    if not isinstance(value, dict) or set(value) - {"trials", "steps_per_trial"}:
        raise ConfigurationError(f"{name} must be a table {{ trials = N, steps_per_trial = S }}, got {value!r}")
    return value.get("trials", 0), value.get("steps_per_trial", 0)


def _distribution(name: str, table: Any, version: int, suites: tuple[str, ...]) -> TrainingDistribution:
    if not isinstance(table, dict):
        raise ConfigurationError(f"[training.{name}] must be a table, got {table!r}")
    extra = sorted(set(table) - set(_TRAINING_KEYS))
    if extra:
        raise ConfigurationError(f"[training.{name}] keys must be among {sorted(_TRAINING_KEYS)}, got unknown {extra}")
    check_name(name, "a training distribution's name")
    if ("suite" in table) == ("env" in table):
        raise ConfigurationError(f"[training.{name}] must give either suite = NAME or env = ID, got {sorted(table)}")
    if "suite" in table:
        if "settings" in table:
            raise ConfigurationError(f"[training.{name}] takes its settings from its suite, got settings too")
        suite_name = table["suite"]
        if suite_name not in SUITES[version]:
            raise ConfigurationError(
                f"training.{name}.suite must be among {tuple(SUITES[version])} (v{version}), got {suite_name!r}"
            )
        suite = SUITES[version][suite_name]
        env_id, settings = suite.env_id, dict(suite.settings)
    else:
        suite_name, env_id, settings = "", table["env"], table.get("settings", {})
    score_on = table.get("score_on", [])
    if not isinstance(score_on, list) or any(not isinstance(s, str) for s in score_on):
        raise ConfigurationError(f"training.{name}.score_on must be a list of suite names, got {score_on!r}")
    return TrainingDistribution(name, env_id, settings, table.get("task", "env"), tuple(score_on), suite_name)


def load_study_config(path: str | Path) -> StudyConfig:
    """Read and validate a study file (see the module docstring).

    Raises:
        ConfigurationError: for a missing or malformed file, or any invalid value, naming it.
    """
    path = Path(path)
    data = read_config_file(path, "study config", "toml")
    allowed = {"study", "suites", "sweeps", "training", "controllers", "agents"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigurationError(f"study config tables must be among {sorted(allowed)}; got {unknown}")
    study = _table(data, "study", _STUDY_KEYS)
    suites = _table(data, "suites", ())
    sweeps = _table(data, "sweeps", ("handicaps", "episodes", "controllers"))
    training = _table(data, "training", ())
    controllers = _table(data, "controllers", ("names", "tuned", "tuning"))
    learned = _table(data, "agents", ())
    version = study.get("version", 2)
    if version not in SUITES:
        raise ConfigurationError(f"study.version must be one of {tuple(SUITES)}, got {version!r}")
    seeds = _seeds("study.seeds", study.get("seeds", [0]))
    distributions = {name: _distribution(name, table, version, tuple(suites)) for name, table in training.items()}
    names = controllers.get("names", [])
    if not isinstance(names, list):
        raise ConfigurationError(f"controllers.names must be a list of controller names, got {names!r}")
    policies = [StudyPolicy(name) for name in names]
    tuned = controllers.get("tuned", {})
    if not isinstance(tuned, dict):
        raise ConfigurationError(f"controllers.tuned must be a table of name = file, got {tuned!r}")
    tuning = controllers.get("tuning", {})
    if not isinstance(tuning, dict) or set(tuning) - set(tuned):
        raise ConfigurationError(
            f"controllers.tuning must be a table over the tuned controllers' names, got {tuning!r}"
        )
    for name, file in tuned.items():
        check_name(name, "a tuned controller's name (controllers.tuned key)")
        if not isinstance(file, str):
            raise ConfigurationError(f"controllers.tuned.{name} must be a file path, got {file!r}")
        trials, steps = _tuning(f"controllers.tuning.{name}", tuning.get(name, {}))
        policies.append(
            StudyPolicy(
                name, controller=load_controller_config(file), tuned=file, tuning_trials=trials, tuning_steps=steps
            )
        )
    default = study.get("training", "")
    for agent, table in learned.items():
        if not isinstance(table, dict):
            raise ConfigurationError(f"[agents.{agent}] must be a table, got {table!r}")
        extra = sorted(set(table) - set(_AGENT_KEYS))
        if extra:
            raise ConfigurationError(f"[agents.{agent}] keys must be among {sorted(_AGENT_KEYS)}, got unknown {extra}")
        if agent not in AGENT_NAMES:
            raise ConfigurationError(f"[agents.{agent}] must name an agent of {AGENT_NAMES}, got {agent!r}")
        agent_seeds = _seeds(f"agents.{agent}.seeds", table["seeds"]) if "seeds" in table else seeds
        config = table.get("config", {})
        if not isinstance(config, dict):
            raise ConfigurationError(f"agents.{agent}.config must be a table, got {config!r}")
        file = table.get("tuned", "")
        trainer = table.get("trainer", "sb3")
        if trainer not in TRAINERS:
            raise ConfigurationError(f"agents.{agent}.trainer must be one of {tuple(TRAINERS)}, got {trainer!r}")
        if file:
            config = _with_tuned(agent, file, config, trainer)
        train_on = table.get("train_on", [default] if default else [])
        if not isinstance(train_on, list) or not train_on or len(set(map(str, train_on))) != len(train_on):
            raise ConfigurationError(
                f"agents.{agent}.train_on must be a non-empty list of distinct [training] names, got {train_on!r}"
            )
        seeds_on = table.get("seeds_on", {})
        if not isinstance(seeds_on, dict) or not set(seeds_on) <= set(map(str, train_on)):
            raise ConfigurationError(
                f"agents.{agent}.seeds_on must be a table whose keys are among its train_on {train_on}, "
                f"got {seeds_on!r}"
            )
        seeds_on = {name: _seeds(f"agents.{agent}.seeds_on.{name}", value) for name, value in seeds_on.items()}
        trials, steps = _tuning(f"agents.{agent}.tuning", table.get("tuning", {}))
        for name in train_on:
            if name not in distributions:
                raise ConfigurationError(
                    f"agents.{agent}.train_on entries must name [training] tables {tuple(distributions)}, got {name!r}"
                )
            policies.append(
                StudyPolicy(
                    agent if name == default else f"{agent}@{name}",
                    agent=agent,
                    distribution=distributions[name],
                    trainer=trainer,
                    seeds=seeds_on.get(name, agent_seeds),
                    total_steps=table.get("total_steps"),
                    config=config,
                    budget=table.get("budget", ""),
                    tuned=file,
                    tuning_trials=trials,
                    tuning_steps=steps,
                    cpus=table.get("cpus", 1),
                )
            )
    sweep = None
    if sweeps:
        controllers_swept = sweeps.get("controllers", [p.name for p in policies if not p.learned])
        handicaps = sweeps.get("handicaps", [])
        for key, value in (("handicaps", handicaps), ("controllers", controllers_swept)):
            if not isinstance(value, list) or not value:
                raise ConfigurationError(f"sweeps.{key} must be a non-empty list, got {value!r}")
        sweep = SweepPlan(tuple(handicaps), sweeps.get("episodes", 100), tuple(controllers_swept))
    options = {k: v for k, v in study.items() if k not in ("seeds", "training")}
    return StudyConfig(
        policies=tuple(policies),
        suites=tuple(suites.items()),
        training=distributions,
        default_training=default,
        sweeps=sweep,
        source=str(path),
        **{"name": options.pop("name", path.stem), **options},
    )
