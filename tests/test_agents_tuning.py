"""``pa10-gym tune``: a tiny Optuna search, its resume, the pruner's inputs and the DANN's gains."""

from __future__ import annotations

import csv
import json

import gymnasium as gym
import optuna
import pytest

from agents.cli import main
from agents.config import TrainConfig
from agents.training.curves import evaluate_agent
from agents.tuning import TuneConfig, tune
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_tiny_ppo_search_writes_a_config_train_reads_and_resumes_with_the_missing_trials(tmp_path, capsys):
    out, chosen = tmp_path / "study", tmp_path / "configs" / "ppo.json"
    argv = ["tune", "--agent", "ppo", "--steps-per-trial", "128", "--n-envs", "1", "--evaluations", "2"]
    argv += ["--eval-episodes", "1", "--out", str(out), "--startup-trials", "1"]
    assert main([*argv, "--trials", "2", "--publish", str(chosen)]) == 0
    assert "tuned ppo on PA10AvoidRandom-v1" in capsys.readouterr().out
    trials = _rows(out / "trials.csv")
    assert [t["number"] for t in trials] == ["0", "1"] and {t["state"] for t in trials} <= {"COMPLETE", "PRUNED"}
    study = optuna.load_study(study_name="ppo-PA10AvoidRandom-v1", storage=f"sqlite:///{out / 'study.db'}")
    for trial in study.trials:
        # the pruner saw every periodic evaluation of the trial's run: its validation return at its step
        run = _rows(out / "trials" / f"trial_{trial.number:04d}" / "evaluations.csv")
        assert {int(r["timesteps"]): float(r["return_mean"]) for r in run} == trial.intermediate_values
        assert (
            TrainConfig.from_dict(trial.user_attrs["config"]).validation_seeds()
            == TrainConfig(eval_episodes=1).validation_seeds()
        )
    best = study.best_trial
    assert best.value == max(t.value for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE)
    config = TrainConfig.load(chosen)  # what `pa10-gym train --config` reads
    assert config.algorithm_kwargs()["learning_rate"] == best.params["learning_rate"]
    assert config.log_std_init == best.params["log_std_init"] and config.n_envs == 1
    assert _rows(chosen.with_suffix(".trials.csv")) == trials
    assert json.loads((out / "best.json").read_text())["best_trial"] == best.number
    assert (out / "chosen.json").read_text() == chosen.read_text()  # the search's own copy

    assert main([*argv, "--trials", "3"]) == 0  # resumes: runs the one missing trial
    assert [t["number"] for t in _rows(out / "trials.csv")] == ["0", "1", "2"]
    assert main([*argv, "--trials", "3", "--seed", "1"]) == 2  # a resumed study keeps its settings
    assert capsys.readouterr().err.strip().endswith("these differ: ['seed']")


def test_dann_gains_are_tuned_on_the_validation_seeds_and_a_killed_trial_is_marked_failed(tmp_path):
    out = tmp_path / "dann"
    settings = {"agent": "dann", "eval_episodes": 1, "out": str(out)}
    storage = f"sqlite:///{out / 'study.db'}"
    out.mkdir()
    left = optuna.create_study(study_name="dann-PA10AvoidRandom-v1", storage=storage, direction="maximize")
    left.set_user_attr("settings", TuneConfig(trials=1, **settings).settings())
    left.ask()  # a trial a killed call left running
    result = tune(TuneConfig(trials=2, **settings), publish=tmp_path / "dann.json")
    assert result.trials == {"FAIL": 1, "COMPLETE": 2} and result.published == tmp_path / "dann.json"
    chosen = json.loads((tmp_path / "dann.json").read_text())
    gain, weight = chosen["formulation"]["feedback_gain"], chosen["network"]["gamma"]
    assert 1.0 <= gain <= 150.0 and 0.1 <= weight <= 100.0
    # the objective is the DANN's mean return on the validation seeds with those gains
    env = gym.make("PA10AvoidRandom-v1")
    policy = make_policy("dann", env, formulation=chosen["formulation"], network=chosen["network"])
    seeds = TrainConfig(eval_episodes=1).validation_seeds()
    assert evaluate_agent(policy, "PA10AvoidRandom-v1", seeds)["return_mean"] == pytest.approx(result.best_value)


def test_tune_settings_are_checked():
    with pytest.raises(
        ConfigurationError, match=r"agent must be one of \('ppo', .*'dann'\) for trainer 'parallel', got 'bc'"
    ):
        TuneConfig(agent="bc", trainer="parallel")
    with pytest.raises(
        ConfigurationError, match=r"agent must be one of \('ppo', .*'dann'\) for trainer 'sb3', got 'pinv'"
    ):
        TuneConfig(agent="pinv")
    with pytest.raises(ConfigurationError, match=r"trainer must be one of \('sb3', 'parallel'\), got 'rsl'"):
        TuneConfig(agent="ppo", trainer="rsl")
    with pytest.raises(ConfigurationError, match=r"pruner must be one of \('median', 'asha'\), got 'hyperband'"):
        TuneConfig(agent="ppo", pruner="hyperband")
    with pytest.raises(ConfigurationError, match=r"trials must be an integer >= 1, got 0"):
        TuneConfig(agent="ppo", trials=0)
    with pytest.raises(ConfigurationError, match=r"evaluations must be at most steps_per_trial = 2, got 3"):
        TuneConfig(agent="ppo", steps_per_trial=2, evaluations=3)
    with pytest.raises(ConfigurationError, match=r"env_id must be one of"):
        TuneConfig(agent="dann", env_id="CartPole-v1")
