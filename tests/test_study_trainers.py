"""The study's trainers: a learned agent trains on its distribution's env and settings, and the scenarios the study
scores the reference on for the learning curves are the ones the trainer validates on (the trainer's own
evaluation of the final model gives exactly what the study's scoring of those scenarios gives)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.study.config import load_study_config
from agents.study.results import ScoreSet
from agents.study.trials import run_trial, score_on_seeds, study_trials

STUDY = """[study]
name = "trainers"
training = "mixed"
seeds = [0]
eval_every = 128
eval_episodes = 2
bootstrap_reps = 100
score_batch = 2
[suites]
random = 2
latency = 2
[training.mixed]
suite = "random"
task = "mixed"
[training.latency]
suite = "latency"
score_on = ["latency"]
[controllers]
names = ["dann", "zero"]
[agents.ppo]
total_steps = 256
config = { n_envs = 2, checkpoint_every = 128, hyperparameters = { n_steps = 64, batch_size = 64, n_epochs = 1 } }
[agents.ppo-residual]
trainer = "parallel"
train_on = ["latency"]
total_steps = 256
config = { n_envs = 8, checkpoint_every = 128, hyperparameters = { n_steps = 16 } }
"""


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    pytest.importorskip(
        "agents.parallel.train", reason="the parallel trainer (agents.parallel) is not in this checkout"
    )
    root = tmp_path_factory.mktemp("trainers")
    (root / "study.toml").write_text(STUDY)
    study = load_study_config(root / "study.toml")
    trials = study_trials(study)
    results = {t.policy: run_trial(t, root / "docs", root / "work", log=lambda _: None)
               for t in trials if t.kind == "learned"}  # fmt: skip
    return root, trials, results


def _final_score(result: dict, model: Path) -> float:
    """The saved model on the trial's validation scenarios, scored the way the study scores the reference."""
    validation = ScoreSet.from_dict(result["training"]["validation"])
    metrics = score_on_seeds(str(model), validation.env_id, list(validation.seeds), 2, **validation.env_kwargs())
    return float(np.mean([m.episode_return for m in metrics]))


def _trainers_own_score(trial, run: Path) -> float:
    """The final model's validation return as its trainer computes it."""
    if trial.trainer == "sb3":
        import gymnasium as gym

        from agents.config import TrainConfig
        from agents.envs.training_env import training_env_kwargs
        from agents.models.policy import load_policy
        from agents.training.curves import evaluate_agent

        config = TrainConfig.load(run / "config.json")
        policy = load_policy(run / "model.zip", gym.make(config.env_id), config)
        seeds = config.validation_seeds()
        return evaluate_agent(policy, config.env_id, seeds, **training_env_kwargs(config))["return_mean"]
    # the parallel trainer's last evaluation is of the final model (after the last update)
    return _last_curve_return(run)


def _last_curve_return(run: Path) -> float:
    import csv

    with (run / "evaluations.csv").open(newline="") as handle:
        return float(list(csv.DictReader(handle))[-1]["return_mean"])


@pytest.mark.parametrize(("policy", "trainer"), [("ppo", "sb3"), ("ppo-residual@latency", "parallel")])
def test_the_study_scores_where_the_trainer_validates(trained, policy, trainer):
    root, trials, results = trained
    trial = next(t for t in trials if t.policy == policy)
    assert trial.trainer == trainer
    result = results[policy]
    run = root / "work" / "runs" / Path(*trial.parts) / f"seed-0-{trial.train_key}"
    assert result["training"]["curve"]["timesteps"][-1] == result["training"]["timesteps"] >= 256
    own = _trainers_own_score(trial, run)
    assert _final_score(result, run / "model.zip") == pytest.approx(own, rel=1e-9, abs=1e-6)


def test_a_handicap_distribution_trains_and_validates_under_its_settings(trained):
    root, trials, results = trained
    trial = next(t for t in trials if t.policy == "ppo-residual@latency")
    run = root / "work" / "runs" / Path(*trial.parts) / f"seed-0-{trial.train_key}"
    saved = json.loads((run / "parallel.json").read_text())
    assert saved["env_options"] == {"action_latency": 8} and saved["env_id"] == "PA10AvoidRandom-v2"
    validation = results["ppo-residual@latency"]["training"]["validation"]
    assert validation["settings"] == {"action_latency": 8} and validation["task"] == "env"
    assert set(results["ppo-residual@latency"]["suites"]) == {"latency"}  # its distribution's score_on
    # the sb3 trainer validates on the plain env id, whatever its training task
    assert results["ppo"]["training"]["validation"]["settings"] == {}
    reference = next(t for t in trials if t.policy == "dann" and t.kind == "controller")
    names = {s.name: s for s in reference.validation}
    assert dict(names["validation:latency:parallel"].settings) == {"action_latency": 8}
    assert dict(names["validation:mixed:sb3"].settings) == {}


def test_a_finished_run_is_not_trained_again(trained):
    root, trials, _ = trained
    trial = next(t for t in trials if t.policy == "ppo-residual@latency")
    result = root / "docs" / Path(*trial.result_name())
    result.unlink()
    lines: list[str] = []
    again = run_trial(trial, root / "docs", root / "work", log=lines.append)
    assert any("training found finished" in line for line in lines) and not any("scored" in line for line in lines)
    assert len(again["training"]["attempts"]) == 1  # no new attempt
