"""Hyper-parameter search on the validation seeds, as rl-zoo3 does it (Optuna, ``pa10-gym tune``).

Each trial samples hyper-parameters with Optuna's TPE sampler, trains the agent for
``steps_per_trial`` env steps (:func:`agents.training.loop.train`) and reports every periodic
evaluation (mean return on the run's validation seeds, ``TrainConfig.validation_seeds``) to a
median pruner, which stops trials that fall below the median of earlier ones at the same step.
The objective is the last evaluation's mean return. ``--agent dann`` tunes the DANN's own gains
(task-space gain ``K``, the obstacle weight ``gamma`` of eq. 11) with the same routine, the same
number of trials and the same validation seeds; a trial scores the DANN on them, reporting the
running mean after each episode (``steps_per_trial`` is not used: nothing is trained).

:func:`tune` writes into ``out``:

- ``study.db``: the Optuna study (SQLite); a second call with the same ``out`` and settings resumes
  it, runs only the trials still missing, and marks a trial left running by a killed call as failed;
- ``trials/trial_NNNN/``: each trial's training run (its ``evaluations.csv`` is the trial's curve);
- ``trials.csv``: every trial's number, state, value and parameters;
- ``best.json``: the chosen values and the study's settings;

and the chosen configuration to ``config_out`` (default ``configs/tuned/<agent>-<env>.json``, the
trials table beside it as ``.trials.csv``): a :class:`~agents.config.TrainConfig` file that
``pa10-gym train --config`` reads, or for ``dann`` the controller's formulation and network options.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from agents.agent_names import AGENT_NAMES, AGENTS
from agents.config import TrainConfig
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import output_lock, write_json, write_text

__all__ = ["TUNABLE", "TUNED_METHODS", "TuneConfig", "TuneResult", "sample_dann", "sample_hyperparameters", "tune"]

#: Training methods whose agents ``tune`` searches (those that train an SB3 algorithm on the env;
#: BC and DAgger fit their policy to the expert with settings of their own).
TUNED_METHODS: tuple[str, ...] = ("rl", "sac-residual", "ppo-bc", "lagrangian")
#: Names ``tune`` accepts: the agents of :data:`TUNED_METHODS`, and the DANN.
TUNABLE: tuple[str, ...] = (*(n for n in AGENT_NAMES if AGENTS[n].method in TUNED_METHODS), "dann")

#: Network sizes the search picks from.
NET_ARCHS: dict[str, tuple[int, ...]] = {"small": (64, 64), "medium": (128, 128), "large": (256, 256)}


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigurationError(f"{name} must be an integer >= {low}, got {value!r}")


@dataclass(frozen=True)
class TuneConfig:
    """A hyper-parameter search.

    Args:
        agent: one of :data:`TUNABLE`.
        env_id: the env id to train and validate on.
        trials: trials in the study (a resumed study runs only the missing ones), >= 1.
        steps_per_trial: env steps each trial trains for, >= 1 (not used for ``dann``).
        out: folder of the study.
        seed: run seed of every trial (the validation seeds follow from it) and of the sampler.
        evaluations: periodic evaluations per trial, the pruner's intermediate values, >= 1.
        eval_episodes: validation episodes per evaluation, >= 1.
        startup_trials: trials sampled at random before TPE, and run before the pruner prunes, >= 0.
        n_envs: parallel training envs of every trial (``None``: the agent's default).
        training_task: ``"env"`` or ``"mixed"``, what every trial trains on
            (:data:`agents.envs.tasks.TRAINING_TASKS`); validation always uses ``env_id``.
        config_out: where the chosen configuration goes (``None``: ``configs/tuned/<agent>-<env>.json``).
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
    config_out: str | None = None

    def __post_init__(self) -> None:
        if self.agent not in TUNABLE:
            raise ConfigurationError(f"agent must be one of {TUNABLE}, got {self.agent!r}")
        for name, low in (("trials", 1), ("steps_per_trial", 1), ("evaluations", 1), ("eval_episodes", 1)):
            _check_int(name, getattr(self, name), low)
        _check_int("startup_trials", self.startup_trials, 0)
        if self.evaluations > self.steps_per_trial:
            raise ConfigurationError(
                f"evaluations must be at most steps_per_trial = {self.steps_per_trial}, got {self.evaluations}"
            )
        self.base_config(self.out)  # validates env_id, seed and eval_episodes
        if self.config_out is None:
            object.__setattr__(self, "config_out", f"configs/tuned/{self.agent}-{self.env_id}.json")

    @property
    def eval_every(self) -> int:
        """Env steps between a trial's evaluations."""
        return max(1, self.steps_per_trial // self.evaluations)

    def base_config(self, out: str, **changes: Any) -> TrainConfig:
        """The agent's :class:`TrainConfig` for a trial in ``out`` (``dann``: the validation settings only)."""
        common = {"env_id": self.env_id, "seed": self.seed, "eval_episodes": self.eval_episodes, "out": out}
        if self.agent == "dann":
            return TrainConfig(**common)
        return TrainConfig.for_agent(
            self.agent, **common, n_envs=self.n_envs, training_task=self.training_task, **changes
        )

    def settings(self) -> dict[str, Any]:
        """The settings a resumed study must keep (all but ``trials``)."""
        return {k: v for k, v in asdict(self).items() if k != "trials"}


@dataclass(frozen=True)
class TuneResult:
    """What a search produced.

    Attributes:
        best_params: the chosen values (Optuna's parameter names).
        best_value: their objective, the mean validation return.
        config_path: the chosen configuration file.
        trials: trials in the study, by state (``COMPLETE``, ``PRUNED``, ``FAIL``).
    """

    best_params: dict[str, Any]
    best_value: float
    config_path: Path
    trials: dict[str, int]


def sample_hyperparameters(trial, algo: str, residual: bool) -> dict[str, Any]:
    """:class:`TrainConfig` values for ``trial`` (rl-zoo3's search spaces, trimmed to this task).

    Returns:
        ``{"hyperparameters": {...}, "net_arch": ..., ...}``: keyword arguments of
        :meth:`TuneConfig.base_config`.
    """
    hyper: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.98, 0.99, 0.995, 0.999]),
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


def sample_dann(trial) -> dict[str, dict[str, float]]:
    """The DANN's gains for ``trial``: ``K`` [1/s] below the stability limit ``K dt < 2``, and ``gamma``."""
    return {
        "formulation": {"feedback_gain": trial.suggest_float("feedback_gain", 1.0, 150.0, log=True)},
        "network": {"gamma": trial.suggest_float("gamma", 0.1, 100.0, log=True)},
    }


def _rl_objective(tune_config: TuneConfig, out: Path):
    import optuna

    from agents.training.loop import train

    spec = AGENTS[tune_config.agent]

    def objective(trial) -> float:
        values = sample_hyperparameters(trial, spec.algo, spec.mode == "residual")
        run = out / "trials" / f"trial_{trial.number:04d}"
        config = tune_config.base_config(
            str(run),
            **values,
            total_steps=tune_config.steps_per_trial,
            eval_every=tune_config.eval_every,
            checkpoint_every=0,
            progress_bar=False,
        )
        trial.set_user_attr("config", config.to_dict())
        last: list[float] = []

        def report(row: dict[str, float]) -> None:
            last.append(float(row["return_mean"]))
            trial.report(last[-1], int(row["timesteps"]))
            if trial.should_prune():
                raise optuna.TrialPruned(f"validation return {last[-1]:.3f} at step {row['timesteps']}")

        train(config, overwrite=True, on_evaluation=report)
        return last[-1]

    return objective


def _dann_objective(tune_config: TuneConfig):
    import gymnasium as gym
    import optuna

    from agents.training.curves import evaluate_agent
    from baselines.policy import make_policy

    seeds = tune_config.base_config("unused").validation_seeds()

    def objective(trial) -> float:
        gains = sample_dann(trial)
        env = gym.make(tune_config.env_id)
        policy = make_policy("dann", env, **gains)
        env.close()
        returns: list[float] = []
        for k, seed in enumerate(seeds):
            returns.append(evaluate_agent(policy, tune_config.env_id, [seed])["return_mean"])
            mean = math.fsum(returns) / len(returns)
            trial.report(mean, k)
            if trial.should_prune():
                raise optuna.TrialPruned(f"validation return {mean:.3f} after {k + 1} episodes")
        return math.fsum(returns) / len(returns)

    return objective


def _study(tune_config: TuneConfig, out: Path):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(n_startup_trials=tune_config.startup_trials, seed=tune_config.seed)
    warmup = 1 if tune_config.agent == "dann" else tune_config.eval_every
    pruner = optuna.pruners.MedianPruner(n_startup_trials=tune_config.startup_trials, n_warmup_steps=warmup)
    study = optuna.create_study(
        study_name=f"{tune_config.agent}-{tune_config.env_id}",
        storage=f"sqlite:///{out / 'study.db'}",
        load_if_exists=True,
        direction="maximize",
        sampler=sampler,
        pruner=pruner,
    )
    saved = study.user_attrs.get("settings")
    if saved is None:
        study.set_user_attr("settings", tune_config.settings())
    else:
        differ = sorted(k for k, v in tune_config.settings().items() if saved.get(k) != v)
        if differ:
            raise ConfigurationError(f"a resumed study in {out} must keep its settings; these differ: {differ}")
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(trial.number, state=optuna.trial.TrialState.FAIL)  # left running by a killed call
    return study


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
    """The file written to ``config_out`` for the best trial."""
    if tune_config.agent == "dann":
        return {"policy": "dann", **sample_dann(_Fixed(best.params))}
    spec = AGENTS[tune_config.agent]
    values = sample_hyperparameters(_Fixed(best.params), spec.algo, spec.mode == "residual")
    out = f"runs/{tune_config.agent}-tuned"
    return tune_config.base_config(out, **values).to_dict()


class _Fixed:
    """A stand-in trial that returns the chosen values (so one function maps parameters to a config)."""

    def __init__(self, params: dict[str, Any]) -> None:
        self.params = params

    def suggest_float(self, name: str, *args: Any, **kwargs: Any) -> float:
        return self.params[name]

    def suggest_categorical(self, name: str, choices: list[Any]) -> Any:
        return self.params[name]


def tune(tune_config: TuneConfig) -> TuneResult:
    """Run (or resume) the search of ``tune_config``; write the study, its trials and the chosen configuration.

    Raises:
        ConfigurationError: when a resumed study's settings differ, or when no trial completed.
    """
    with output_lock(tune_config.out, "out"):
        return _tune(tune_config)


def _tune(tune_config: TuneConfig) -> TuneResult:
    import optuna

    out = Path(tune_config.out)
    study = _study(tune_config, out)
    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    done = len(study.get_trials(deepcopy=False, states=finished))
    objective = _dann_objective(tune_config) if tune_config.agent == "dann" else _rl_objective(tune_config, out)
    if done < tune_config.trials:
        study.optimize(objective, n_trials=tune_config.trials - done, gc_after_trial=True)
    table = _trials_table(study)
    write_text(out / "trials.csv", table)
    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not complete:
        raise ConfigurationError(f"no trial of the study in {out} completed (all pruned or failed); run more trials")
    best = study.best_trial
    chosen = _chosen_config(tune_config, best)
    config_path = Path(tune_config.config_out)
    write_json(config_path, chosen)
    write_text(config_path.with_suffix(".trials.csv"), table)
    counts: dict[str, int] = {}
    for t in study.get_trials(deepcopy=False):
        counts[t.state.name] = counts.get(t.state.name, 0) + 1
    summary = {
        "best_trial": best.number,
        "best_value": best.value,
        "best_params": best.params,
        "trials": counts,
        "settings": tune_config.settings(),
        "config": str(config_path),
    }
    write_json(out / "best.json", summary)
    return TuneResult(dict(best.params), float(best.value), config_path, counts)
