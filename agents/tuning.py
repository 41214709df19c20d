"""Hyper-parameter search on the validation seeds, as rl-zoo3 does it (Optuna, ``pa10-gym tune``).

Each trial samples hyper-parameters with Optuna's TPE sampler, trains the agent for
``steps_per_trial`` env steps and reports every periodic evaluation (mean return on the run's
validation seeds of its training distribution: ``env_id`` with ``training_task``) to the pruner.
The objective is the last evaluation's mean return. Two trainers:

- ``trainer="sb3"``: :func:`agents.training.loop.train` (``pa10-gym train``), for every named agent but
  those only the parallel trainer trains; BC and DAgger (:func:`sample_imitation`) report their one
  evaluation, at the size of their data;
- ``trainer="parallel"``: :func:`agents.parallel.train_parallel` for its agents
  (:data:`agents.parallel.config.PARALLEL_AGENTS`, :func:`sample_parallel`), on the CPU, so that a
  search's result does not depend on whether the machine has a GPU.

Two pruners: ``"median"`` (Optuna's ``MedianPruner``: a trial below the median of the earlier ones
at the same step stops) and ``"asha"`` (Optuna's ``SuccessiveHalvingPruner``, the asynchronous
successive halving of ASHA: rungs at ``eval_every * 3**k`` env steps, a trial goes on past a rung
only while it is in the best third of the trials that reached it). Neither prunes during the
first ``startup_trials`` trials, and both see only the finished trials (complete or pruned), never
a trial that a kill left failed.

``--agent dann`` tunes the DANN's own gains (task-space gain ``K``, the obstacle weight ``gamma``
of eq. 11) with the same routine, the same number of trials and the same validation scenarios
(those of ``training_task``); a trial scores the DANN on them, reporting the running mean after
each episode (``steps_per_trial`` is not used: nothing is trained). ``scripts/tune_at_parity.py``
gives every learned agent and the DANN the same search (trials x steps, scenarios, pruner).

:func:`tune` writes into ``out`` only (holding its lock, :func:`pa10_gym.files.output_lock`):

- ``study.db``: the Optuna study (SQLite); a second call with the same ``out`` and settings resumes
  it, runs only the trials still missing, and marks a trial left running by a killed call as failed;
- ``trials/trial_NNNN/``: each trial's training run (its ``evaluations.csv`` is the trial's curve);
- ``trials.csv``: every trial's number, state, value and parameters;
- ``chosen.json``: the chosen configuration, a :class:`~agents.config.TrainConfig` file that
  ``pa10-gym train --config`` reads (``trainer="parallel"``: a
  :class:`~agents.parallel.config.ParallelConfig` file, ``pa10-gym train --trainer parallel --config``),
  or for ``dann`` a controller configuration (any ``--policy FILE.json``);
- ``best.json``: the chosen values and the study's settings.

A search is exact across kills: the ``k``-th finished trial draws its parameters from a sampler
seeded with ``(seed, k)`` (:func:`trial_sampler`) that sees only the finished trials before it, so
a killed and resumed search draws, prunes and scores every trial as the uninterrupted one does
(the trial a kill interrupted is marked failed and drawn again; failed trials count for nothing,
neither for the sampler nor for the pruner). A study written before ``trainer`` and ``pruner``
existed resumes with their defaults (``"sb3"``, ``"median"``).

Publishing is a separate, explicit step: only with ``publish`` does :func:`tune` copy the chosen
configuration to that path (e.g. ``configs/tuned/ppo-PA10AvoidRandom-v1.json``, the trials table
beside it as ``.trials.csv``), and a published file is replaced only with ``overwrite``. The
destination is checked before any trial runs; a search that has all its trials runs none and
only publishes.
"""

from __future__ import annotations

import csv
import gc
import io
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from agents.agent_names import AGENT_NAMES, AGENTS
from agents.config import TrainConfig
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import OutputError, check_output_folder, output_lock, write_json, write_text

__all__ = [
    "CHOSEN",
    "MAX_TRIALS",
    "PRUNERS",
    "TRAINERS",
    "TUNABLE",
    "TUNED_METHODS",
    "TuneConfig",
    "TuneResult",
    "check_publish",
    "published_files",
    "sample_dann",
    "sample_hyperparameters",
    "sample_imitation",
    "sample_parallel",
    "trial_sampler",
    "tune",
]

#: Training methods whose agents ``tune`` searches with the ``sb3`` trainer: every method (BC and
#: DAgger with their fit's settings, :func:`sample_imitation`).
TUNED_METHODS: tuple[str, ...] = ("rl", "sac-residual", "ppo-bc", "lagrangian", "bc", "dagger")
#: Methods whose search is :func:`sample_imitation`'s.
IMITATION_METHODS: tuple[str, ...] = ("bc", "dagger")
#: Names ``tune`` accepts: the agents of :data:`TUNED_METHODS`, and the DANN.
TUNABLE: tuple[str, ...] = (*(n for n in AGENT_NAMES if AGENTS[n].method in TUNED_METHODS), "dann")
#: Trainers a search trains with (see the module docstring).
TRAINERS: tuple[str, ...] = ("sb3", "parallel")
#: Pruners of a search (see the module docstring).
PRUNERS: tuple[str, ...] = ("median", "asha")
#: ASHA's reduction factor: a third of the trials at a rung go on to the next, three times as long.
ASHA_REDUCTION_FACTOR = 3

#: The chosen configuration's file in a search's folder.
CHOSEN = "chosen.json"
#: Most trials of a search (TPE's cost per trial grows with the trials before it; 10,000 trials of the
#: smallest PPO trial are weeks of training on a small machine).
MAX_TRIALS = 10_000

#: Network sizes the search picks from.
NET_ARCHS: dict[str, tuple[int, ...]] = {"small": (64, 64), "medium": (128, 128), "large": (256, 256)}


def _check_int(name: str, value: Any, low: int, high: int | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigurationError(f"{name} must be an integer >= {low}, got {value!r}")
    if high is not None and value > high:
        raise ConfigurationError(f"{name} must be at most {high} (cap), got {value!r}")


@dataclass(frozen=True)
class TuneConfig:
    """A hyper-parameter search.

    Args:
        agent: one of :data:`TUNABLE`.
        env_id: the env id to train and validate on.
        trials: finished (complete or pruned) trials the study holds when done (a resumed study
            runs only the missing ones), in [1, :data:`MAX_TRIALS`].
        steps_per_trial: env steps each trial trains for, >= 1 and at most ``TrainConfig``'s
            ``total_steps`` cap (not used for ``dann``).
        out: folder of the study.
        seed: run seed of every trial (the validation seeds follow from it) and of the sampler.
        evaluations: periodic evaluations per trial, the pruner's intermediate values, >= 1.
        eval_episodes: validation episodes per evaluation, >= 1 (``TrainConfig``'s cap).
        startup_trials: trials sampled at random before TPE, and run before the pruner prunes,
            in [0, :data:`MAX_TRIALS`].
        n_envs: parallel training envs of every trial (``None``: the agent's default).
        training_task: ``"env"`` or ``"mixed"``, what every trial trains on and is validated on
            (:data:`agents.envs.tasks.TRAINING_TASKS`), the DANN's trials included.
        trainer: one of :data:`TRAINERS`: ``"parallel"`` only for the parallel trainer's agents (and ``dann``).
        pruner: one of :data:`PRUNERS`.
    """

    agent: str
    env_id: str = "PA10AvoidRandom-v1"
    trials: int = 20
    steps_per_trial: int = 100_000
    out: str = "runs/tune"
    seed: int = 0
    evaluations: int = 4
    eval_episodes: int = 4
    startup_trials: int = 5
    n_envs: int | None = None
    training_task: str = "env"
    trainer: str = "sb3"
    pruner: str = "median"

    def __post_init__(self) -> None:
        from agents.parallel.config import PARALLEL_AGENTS

        if self.trainer not in TRAINERS:
            raise ConfigurationError(f"trainer must be one of {TRAINERS}, got {self.trainer!r}")
        if self.pruner not in PRUNERS:
            raise ConfigurationError(f"pruner must be one of {PRUNERS}, got {self.pruner!r}")
        tunable = (*PARALLEL_AGENTS, "dann") if self.trainer == "parallel" else TUNABLE
        if self.agent not in tunable:
            raise ConfigurationError(f"agent must be one of {tunable} for trainer {self.trainer!r}, got {self.agent!r}")
        _check_int("trials", self.trials, 1, MAX_TRIALS)
        for name in ("steps_per_trial", "evaluations", "eval_episodes"):
            _check_int(name, getattr(self, name), 1)
        _check_int("startup_trials", self.startup_trials, 0, MAX_TRIALS)
        if self.evaluations > self.steps_per_trial:
            raise ConfigurationError(
                f"evaluations must be at most steps_per_trial = {self.steps_per_trial}, got {self.evaluations}"
            )
        trained = {} if self.agent == "dann" else {"total_steps": self.steps_per_trial}
        self.base_config(self.out, **trained)  # validates env_id, seed, eval_episodes (and the trials' steps)

    @property
    def eval_every(self) -> int:
        """Env steps between a trial's evaluations."""
        return max(1, self.steps_per_trial // self.evaluations)

    @property
    def parallel(self) -> bool:
        """Whether the trials train with the parallel trainer (``dann``'s never train)."""
        return self.trainer == "parallel" and self.agent != "dann"

    def base_config(self, out: str, **changes: Any):
        """The agent's configuration for a trial in ``out``.

        A :class:`TrainConfig` (``dann``: the validation settings only), or with the parallel trainer a
        :class:`~agents.parallel.config.ParallelConfig` (on the CPU; its run folder is not part of it).
        """
        common = {"env_id": self.env_id, "seed": self.seed, "eval_episodes": self.eval_episodes}
        task = {"training_task": self.training_task}
        if self.agent == "dann":
            return TrainConfig(**common, **task, out=out)
        if self.parallel:
            from agents.parallel.config import ParallelConfig

            return ParallelConfig(agent=self.agent, **common, **task, n_envs=self.n_envs, device="cpu", **changes)
        return TrainConfig.for_agent(self.agent, **common, **task, out=out, n_envs=self.n_envs, **changes)

    def settings(self) -> dict[str, Any]:
        """The settings a resumed study must keep (all but ``trials``)."""
        return {k: v for k, v in asdict(self).items() if k != "trials"}


#: Settings a study written before they existed holds implicitly (their values then).
_LATER_SETTINGS = {"trainer": "sb3", "pruner": "median"}


@dataclass(frozen=True)
class TuneResult:
    """What a search produced.

    Attributes:
        best_params: the chosen values (Optuna's parameter names).
        best_value: their objective, the mean validation return.
        config_path: the chosen configuration file in the search's folder (:data:`CHOSEN`).
        trials: trials in the study, by state (``COMPLETE``, ``PRUNED``, ``FAIL``).
        published: the published configuration file, or ``None`` when not asked to publish.
    """

    best_params: dict[str, Any]
    best_value: float
    config_path: Path
    trials: dict[str, int]
    published: Path | None = None


def sample_hyperparameters(trial, algo: str, residual: bool) -> dict[str, Any]:
    """:class:`TrainConfig` values for ``trial`` (rl-zoo3's search spaces, trimmed to this task).

    Returns:
        ``{"hyperparameters": {...}, "net_arch": ..., ...}``: keyword arguments of
        :meth:`TuneConfig.base_config`.
    """
    hyper: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        # 0.8 to 0.95: the v2 envs' learnability measurements (docs/learnability.md) favour short horizons
        "gamma": trial.suggest_categorical("gamma", [0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.999]),
        "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256, 512]),
    }
    values: dict[str, Any] = {"net_arch": NET_ARCHS[trial.suggest_categorical("net_arch", list(NET_ARCHS))]}
    if algo == "ppo":
        hyper["n_steps"] = trial.suggest_categorical("n_steps", [64, 128, 256, 512])
        hyper["n_epochs"] = trial.suggest_categorical("n_epochs", [5, 10, 20])
        hyper["gae_lambda"] = trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98])
        hyper["clip_range"] = trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3])
        hyper["ent_coef"] = trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True)
        hyper["max_grad_norm"] = trial.suggest_categorical("max_grad_norm", [0.3, 0.5, 1.0])
        values["log_std_init"] = trial.suggest_float("log_std_init", -3.0, 0.0)
    else:
        hyper["tau"] = trial.suggest_categorical("tau", [0.001, 0.005, 0.01, 0.02])
        hyper["learning_starts"] = trial.suggest_categorical("learning_starts", [0, 1_000, 5_000])
    if residual:
        values["residual_scale"] = trial.suggest_categorical("residual_scale", [0.05, 0.1, 0.2])
    values["hyperparameters"] = hyper
    return values


def sample_parallel(trial, agent: str, n_envs: int) -> dict[str, Any]:
    """:class:`~agents.parallel.config.ParallelConfig` values for ``trial``, around the parallel trainer's defaults.

    PPO: learning rate, gamma, rollout length, minibatches per epoch (``batch_size = n_envs * n_steps
    / minibatches``), epochs, GAE lambda, clip range, entropy coefficient, initial log std, network.
    SAC and TD3: learning rate, gamma, batch size, tau, gradient steps per vector step (the
    update-to-data ratio), network. Residual agents: also the residual scale.

    Args:
        trial: an Optuna trial.
        agent: one of :data:`agents.parallel.config.PARALLEL_AGENTS`.
        n_envs: the trials' parallel envs (PPO's minibatch size follows from it).
    """
    from agents.parallel.config import PARALLEL_AGENTS

    algo, mode = PARALLEL_AGENTS[agent]
    hyper: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.8, 0.9, 0.95, 0.99]),
    }
    values: dict[str, Any] = {"net_arch": NET_ARCHS[trial.suggest_categorical("net_arch", ["small", "medium"])]}
    if algo == "ppo":
        hyper["n_steps"] = trial.suggest_categorical("n_steps", [8, 16, 32])
        minibatches = trial.suggest_categorical("minibatches", [2, 4, 8])
        hyper["batch_size"] = max(1, n_envs * hyper["n_steps"] // minibatches)
        hyper["n_epochs"] = trial.suggest_categorical("n_epochs", [3, 5, 10])
        hyper["gae_lambda"] = trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98])
        hyper["clip_range"] = trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3])
        hyper["ent_coef"] = trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True)
        values["log_std_init"] = trial.suggest_float("log_std_init", -3.0, 0.0)
    else:
        hyper["batch_size"] = trial.suggest_categorical("batch_size", [512, 1024, 2048])
        hyper["tau"] = trial.suggest_categorical("tau", [0.002, 0.005, 0.01, 0.02])
        hyper["gradient_steps"] = trial.suggest_categorical("gradient_steps", [1, 2])
    if mode == "residual":
        values["residual_scale"] = trial.suggest_categorical("residual_scale", [0.02, 0.05, 0.1, 0.2])
    values["hyperparameters"] = hyper
    return values


def sample_imitation(trial) -> dict[str, Any]:
    """BC's and DAgger's values for ``trial``: their fit (learning rate, epochs, minibatch), the expert's
    noise in the demonstrations [fraction of the velocity limits], and the network.

    Returns:
        ``{"net_arch": ..., "agent_options": {...}}``: keyword arguments of :meth:`TuneConfig.base_config`
        (the options update the agent's own, key by key).
    """
    options = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "epochs": trial.suggest_categorical("epochs", [10, 20, 40]),
        "batch_size": trial.suggest_categorical("batch_size", [128, 256, 512]),
        "expert_noise": trial.suggest_categorical("expert_noise", [0.0, 0.05, 0.1, 0.2]),
    }
    return {"net_arch": NET_ARCHS[trial.suggest_categorical("net_arch", list(NET_ARCHS))], "agent_options": options}


def sample_dann(trial) -> dict[str, dict[str, float]]:
    """The DANN's gains for ``trial``: ``K`` [1/s] below the stability limit ``K dt < 2``, and ``gamma``."""
    return {
        "formulation": {"feedback_gain": trial.suggest_float("feedback_gain", 1.0, 150.0, log=True)},
        "network": {"gamma": trial.suggest_float("gamma", 0.1, 100.0, log=True)},
    }


def _trial_values(tune_config: TuneConfig, trial) -> dict[str, Any]:
    """The searched values of ``trial`` (or of a :class:`_Fixed` stand-in): keyword arguments of ``base_config``."""
    if tune_config.parallel:
        n_envs = tune_config.base_config("unused").n_envs
        return sample_parallel(trial, tune_config.agent, n_envs)
    spec = AGENTS[tune_config.agent]
    if spec.method in IMITATION_METHODS:
        return sample_imitation(trial)
    return sample_hyperparameters(trial, spec.algo, spec.mode == "residual")


def _trained_objective(tune_config: TuneConfig, out: Path):
    """The objective of a learned agent: train the trial's run, report each evaluation, return the last."""
    import optuna

    def objective(trial) -> float:
        run = out / "trials" / f"trial_{trial.number:04d}"
        schedule = {
            "total_steps": tune_config.steps_per_trial,
            "eval_every": tune_config.eval_every,
            "checkpoint_every": 0,
        }
        if not tune_config.parallel:
            schedule["progress_bar"] = False
        config = tune_config.base_config(str(run), **_trial_values(tune_config, trial), **schedule)
        trial.set_user_attr("config", config.to_dict())
        last: list[float] = []

        def report(row: dict[str, float]) -> None:
            last.append(float(row["return_mean"]))
            step = int(row["timesteps"])
            trial.report(last[-1], step)
            pruned = trial.should_prune()  # asked even at the end: the pruner records the trial's rungs
            if pruned and step < tune_config.steps_per_trial:  # a trained trial is complete, never pruned
                raise optuna.TrialPruned(f"validation return {last[-1]:.3f} at step {step}")

        if tune_config.parallel:
            from agents.parallel.train import train_parallel

            train_parallel(config, run, overwrite=True, on_evaluation=report)
        else:
            from agents.training.loop import train

            train(config, overwrite=True, on_evaluation=report)
        return last[-1]

    return objective


def _dann_objective(tune_config: TuneConfig):
    import gymnasium as gym
    import optuna

    from agents.envs.training_env import training_env_kwargs
    from agents.training.curves import evaluate_agent
    from baselines.policy import make_policy

    validation = tune_config.base_config("unused")
    seeds = validation.validation_seeds()
    env_kwargs = training_env_kwargs(validation)  # the training distribution's scenarios

    def objective(trial) -> float:
        gains = sample_dann(trial)
        env = gym.make(tune_config.env_id)
        policy = make_policy("dann", env, **gains)
        env.close()
        returns: list[float] = []
        for k, seed in enumerate(seeds):
            returns.append(evaluate_agent(policy, tune_config.env_id, [seed], **env_kwargs)["return_mean"])
            mean = math.fsum(returns) / len(returns)
            trial.report(mean, k)
            pruned = trial.should_prune()
            if pruned and k < len(seeds) - 1:  # as a learned agent's: a trial scored on every scenario is complete
                raise optuna.TrialPruned(f"validation return {mean:.3f} after {k + 1} episodes")
        return math.fsum(returns) / len(returns)

    return objective


class _FinishedTrialsView:
    """``study`` whose ``get_trials`` leaves out the failed trials (what the pruner reads)."""

    def __init__(self, study) -> None:
        self._study = study

    def get_trials(self, deepcopy: bool = True, states=None):
        import optuna

        trials = self._study.get_trials(deepcopy=deepcopy, states=states)
        return [t for t in trials if t.state != optuna.trial.TrialState.FAIL]

    def __getattr__(self, name: str) -> Any:
        return getattr(self._study, name)


def _pruner(tune_config: TuneConfig):
    """The search's pruner (:data:`PRUNERS`), its first rung or warm-up at the first evaluation.

    A learned agent's first evaluation is at ``eval_every`` env steps; the DANN's trials report after
    every validation episode, and their first "evaluation" is after the same fraction of their
    scenarios, ``eval_episodes // evaluations`` episodes (a running mean over the first one or two
    scenarios, which are easy for any gains, would prune on noise).

    Either is wrapped so that it sees only the finished trials and prunes nothing during the
    start-up trials: Optuna's successive halving ranks a trial among every trial that reached its
    rung, a failed one included, so a trial that a kill interrupted (marked failed, then drawn
    again) would change what the resumed search prunes; hidden, it does not.
    """
    import optuna

    first = tune_config.eval_every
    if tune_config.agent == "dann":
        first = max(1, tune_config.eval_episodes // tune_config.evaluations)
    if tune_config.pruner == "asha":
        base = optuna.pruners.SuccessiveHalvingPruner(
            min_resource=first, reduction_factor=ASHA_REDUCTION_FACTOR, min_early_stopping_rate=0
        )
    else:
        base = optuna.pruners.MedianPruner(n_startup_trials=tune_config.startup_trials, n_warmup_steps=first)

    class FinishedTrialsPruner(optuna.pruners.BasePruner):
        def prune(self, study, trial) -> bool:
            pruned = base.prune(_FinishedTrialsView(study), trial)  # records the rungs even when it may not prune
            return pruned and _finished(study) >= tune_config.startup_trials

    return FinishedTrialsPruner()


def trial_sampler(tune_config: TuneConfig, index: int):
    """The sampler that draws the ``index``-th finished trial (0, 1, ...) of a search.

    A TPE sampler (random for the first ``startup_trials``) seeded with ``(seed, index)``: what it
    draws depends only on the finished trials before it, never on how many processes the search
    took, so a resumed search draws what the uninterrupted one draws.
    """
    import numpy as np
    import optuna

    seed = int(np.random.SeedSequence([tune_config.seed, index]).generate_state(1)[0])
    return optuna.samplers.TPESampler(n_startup_trials=tune_config.startup_trials, seed=seed)


_FINISHED = ("COMPLETE", "PRUNED")


def _study(tune_config: TuneConfig, out: Path):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=f"{tune_config.agent}-{tune_config.env_id}",
        storage=f"sqlite:///{out / 'study.db'}",
        load_if_exists=True,
        direction="maximize",
        sampler=trial_sampler(tune_config, 0),
        pruner=_pruner(tune_config),
    )
    saved = study.user_attrs.get("settings")
    if saved is None:
        study.set_user_attr("settings", tune_config.settings())
    else:
        saved = {**_LATER_SETTINGS, **saved}
        differ = sorted(k for k, v in tune_config.settings().items() if saved.get(k) != v)
        if differ:
            raise ConfigurationError(f"a resumed study in {out} must keep its settings; these differ: {differ}")
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(trial.number, state=optuna.trial.TrialState.FAIL)  # left running by a killed call
    return study


def _finished(study) -> int:
    import optuna

    states = tuple(getattr(optuna.trial.TrialState, name) for name in _FINISHED)
    return len(study.get_trials(deepcopy=False, states=states))


def _run_missing_trials(study, objective, tune_config: TuneConfig) -> None:
    """Ask, run and tell trials until the study holds ``tune_config.trials`` finished ones."""
    import optuna

    while (index := _finished(study)) < tune_config.trials:
        study.sampler = trial_sampler(tune_config, index)
        trial = study.ask()
        try:
            value = objective(trial)
        except optuna.TrialPruned:
            study.tell(trial, state=optuna.trial.TrialState.PRUNED)
        except BaseException:
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
            raise
        else:
            study.tell(trial, value)
        gc.collect()


def _trials_table(study) -> str:
    trials = study.get_trials(deepcopy=False)
    names = sorted({name for t in trials for name in t.params})
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(["number", "state", "value", "last_step", *names])
    for t in trials:
        value = "" if t.value is None else repr(float(t.value))
        last = t.last_step if t.last_step is not None else ""
        writer.writerow([t.number, t.state.name, value, last, *(t.params.get(n, "") for n in names)])
    return text.getvalue()


def _chosen_config(tune_config: TuneConfig, best) -> dict[str, Any]:
    """The chosen configuration of the best trial (:data:`CHOSEN`, and what is published)."""
    if tune_config.agent == "dann":
        return {"policy": "dann", **sample_dann(_Fixed(best.params))}
    out = f"runs/{tune_config.agent}-tuned"
    return tune_config.base_config(out, **_trial_values(tune_config, _Fixed(best.params))).to_dict()


class _Fixed:
    """A stand-in trial that returns the chosen values (so one function maps parameters to a config)."""

    def __init__(self, params: dict[str, Any]) -> None:
        self.params = params

    def suggest_float(self, name: str, *args: Any, **kwargs: Any) -> float:
        return self.params[name]

    def suggest_categorical(self, name: str, choices: list[Any]) -> Any:
        return self.params[name]


def published_files(publish: str | Path) -> tuple[Path, Path]:
    """The files a search publishes to ``publish``: the configuration and its trials table (``.trials.csv``)."""
    path = Path(publish)
    return path, path.with_suffix(".trials.csv")


def check_publish(publish: str | Path, overwrite: bool = False) -> tuple[Path, Path]:
    """Check, before a search runs, that it may publish to ``publish``.

    Raises:
        OutputError: for a name not ending in ``.json``, a folder that cannot take files, or a
            published file already there without ``overwrite``.
    """
    path, table = published_files(publish)
    if path.suffix != ".json":
        raise OutputError(f"--publish must name a .json file, got {str(publish)!r}")
    check_output_folder(path.parent, "--publish's folder")
    present = [str(p) for p in (path, table) if p.exists()]
    if present and not overwrite:
        raise OutputError(
            f"--publish {path} would replace the published {present}; pass --overwrite to replace it, "
            "or publish elsewhere"
        )
    for p in (path, table):
        if p.is_dir():
            raise OutputError(f"--publish must name files, but {p} is a folder")
    return path, table


def tune(tune_config: TuneConfig, publish: str | Path | None = None, overwrite: bool = False) -> TuneResult:
    """Run (or resume) the search of ``tune_config`` in its folder; publish the chosen configuration if asked.

    Args:
        tune_config: the search.
        publish: where to publish the chosen configuration (its trials table beside it), or ``None``.
        overwrite: replace files already published there.

    Raises:
        ConfigurationError: when a resumed study's settings differ, or when no trial completed.
        OutputError: for a ``publish`` destination refused by :func:`check_publish` (before any trial
            runs), or while another writer holds the search's folder.
    """
    if publish is not None:
        check_publish(publish, overwrite)
    with output_lock(tune_config.out, "out"):
        return _tune(tune_config, publish)


def _tune(tune_config: TuneConfig, publish: str | Path | None) -> TuneResult:
    import optuna

    out = Path(tune_config.out)
    study = _study(tune_config, out)
    objective = _dann_objective(tune_config) if tune_config.agent == "dann" else _trained_objective(tune_config, out)
    _run_missing_trials(study, objective, tune_config)
    table = _trials_table(study)
    write_text(out / "trials.csv", table)
    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not complete:
        raise ConfigurationError(f"no trial of the study in {out} completed (all pruned or failed); run more trials")
    best = study.best_trial
    chosen = _chosen_config(tune_config, best)
    config_path = write_json(out / CHOSEN, chosen)
    counts: dict[str, int] = {}
    for t in study.get_trials(deepcopy=False):
        counts[t.state.name] = counts.get(t.state.name, 0) + 1
    published = None
    if publish is not None:
        published, published_table = published_files(publish)
        write_text(published_table, table)  # the table first: the configuration, written last, vouches for both
        write_json(published, chosen)
    summary = {
        "best_trial": best.number,
        "best_value": best.value,
        "best_params": best.params,
        "trials": counts,
        "settings": tune_config.settings(),
        "config": str(config_path),
        "published": None if published is None else str(published),
    }
    write_json(out / "best.json", summary)
    return TuneResult(dict(best.params), float(best.value), config_path, counts, published)
