"""Tuning at parity: the parallel trainer's searches, ASHA, BC's search, the DANN on the training
distribution, old studies resuming, tuned files in a study, and ``scripts/tune_at_parity.py``."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import gymnasium as gym
import optuna
import pytest
from repo_scripts import load_script

from agents.cli import main
from agents.config import TrainConfig
from agents.envs.training_env import training_env_kwargs
from agents.parallel.config import ParallelConfig
from agents.study.config import load_study_config
from agents.training.curves import evaluate_agent
from agents.tuning import NET_ARCHS, TuneConfig, _pruner, tune
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError

ROOT = Path(__file__).resolve().parents[1]


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _study(out: Path, name: str):
    return optuna.load_study(study_name=name, storage=f"sqlite:///{out / 'study.db'}")


def test_a_parallel_search_with_asha_reports_every_evaluation_and_chooses_a_parallel_config(tmp_path, capsys):
    out, chosen = tmp_path / "search", tmp_path / "tuned" / "ppo.json"
    argv = ["tune", "--agent", "ppo", "--trainer", "parallel", "--pruner", "asha", "--env", "PA10AvoidRandom-v2"]
    argv += ["--training-task", "mixed", "--trials", "3", "--steps-per-trial", "1024", "--n-envs", "8"]
    argv += ["--evaluations", "2", "--eval-episodes", "1", "--startup-trials", "1", "--out", str(out)]
    assert main([*argv, "--publish", str(chosen)]) == 0
    assert "tuned ppo on PA10AvoidRandom-v2" in capsys.readouterr().out
    study = _study(out, "ppo-PA10AvoidRandom-v2")
    assert isinstance(study.pruner, optuna.pruners.BasePruner)
    for trial in study.trials:
        run = out / "trials" / f"trial_{trial.number:04d}"
        curve = {int(r["timesteps"]): float(r["return_mean"]) for r in _rows(run / "evaluations.csv")}
        assert curve == trial.intermediate_values  # the pruner saw every evaluation of the parallel run
        config = ParallelConfig.from_dict(trial.user_attrs["config"])
        assert (config.device, config.training_task, config.n_envs) == ("cpu", "mixed", 8)
        assert config.validation_seeds() == TrainConfig(eval_episodes=1).validation_seeds()  # the sb3 trainer's
        hyper = config.hyperparameters
        assert hyper["batch_size"] * trial.params["minibatches"] == 8 * hyper["n_steps"]
        if trial.state == optuna.trial.TrialState.PRUNED:
            assert max(curve) < 1024  # pruned at a rung before the end of its budget
    best = study.best_trial
    tuned = ParallelConfig.load(chosen)  # what `pa10-gym train --trainer parallel --config` reads
    assert tuned.hyperparameters["learning_rate"] == best.params["learning_rate"]
    assert tuned.log_std_init == best.params["log_std_init"] and tuned.device == "cpu"
    assert (out / "chosen.json").read_bytes() == chosen.read_bytes()


def test_asha_ignores_a_failed_trial_and_prunes_nothing_during_the_startup_trials():
    """A killed trial (marked failed) must not change what the resumed search prunes."""
    config = TuneConfig(agent="ppo", steps_per_trial=300, evaluations=3, pruner="asha", startup_trials=0)

    def run(pruner, values):
        study = optuna.create_study(direction="maximize", pruner=pruner)
        verdicts = []
        for value, state in values:
            trial = study.ask()
            trial.report(value, config.eval_every)
            verdicts.append(trial.should_prune())
            study.tell(trial, value if state == "COMPLETE" else None, state=getattr(optuna.trial.TrialState, state))
        return verdicts

    history = [(1.0, "COMPLETE"), (10.0, "FAIL"), (5.0, "COMPLETE")]
    assert run(_pruner(config), history)[-1] is False  # 5.0 is the best of the finished trials at the rung
    plain = optuna.pruners.SuccessiveHalvingPruner(min_resource=config.eval_every, reduction_factor=3)
    assert run(plain, history)[-1] is True  # Optuna's own counts the failed trial's 10.0
    assert run(_pruner(config), [(5.0, "COMPLETE"), (1.0, "COMPLETE")]) == [False, True]
    startup = TuneConfig(agent="ppo", steps_per_trial=300, evaluations=3, pruner="asha", startup_trials=2)
    assert run(_pruner(startup), [(5.0, "COMPLETE"), (1.0, "COMPLETE"), (0.5, "COMPLETE")]) == [False, False, True]


def test_bc_is_searched_and_a_trained_trial_is_never_pruned_at_its_only_evaluation(tmp_path):
    out = tmp_path / "bc"
    config = TuneConfig(agent="bc", trials=2, steps_per_trial=1000, n_envs=1, evaluations=1, eval_episodes=1,
                        startup_trials=0, pruner="asha", out=str(out))  # fmt: skip
    result = tune(config)
    assert result.trials == {"COMPLETE": 2}
    study = _study(out, "bc-PA10AvoidRandom-v1")
    for trial in study.trials:  # the imitation run reports its one evaluation, at its data size
        run = _rows(out / "trials" / f"trial_{trial.number:04d}" / "evaluations.csv")
        assert {int(r["timesteps"]): float(r["return_mean"]) for r in run} == trial.intermediate_values
        assert trial.value == float(run[-1]["return_mean"])
    chosen = TrainConfig.load(result.config_path)
    best = study.best_trial.params
    assert chosen.agent_options["learning_rate"] == best["learning_rate"]
    assert (chosen.agent_options["epochs"], chosen.agent_options["expert_noise"]) == (
        best["epochs"],
        best["expert_noise"],
    )
    assert chosen.net_arch == NET_ARCHS[best["net_arch"]] and chosen.agent_options["batch_size"] == best["batch_size"]


def test_the_dann_is_searched_on_the_training_distribution(tmp_path):
    config = TuneConfig(agent="dann", env_id="PA10AvoidRandom-v2", training_task="mixed", trials=1, eval_episodes=1,
                        out=str(tmp_path / "dann"))  # fmt: skip
    result = tune(config)
    chosen = json.loads(result.config_path.read_text())
    policy = make_policy("dann", gym.make("PA10AvoidRandom-v2"), formulation=chosen["formulation"],
                         network=chosen["network"])  # fmt: skip
    validation = TrainConfig(env_id="PA10AvoidRandom-v2", eval_episodes=1, training_task="mixed")
    seeds = validation.validation_seeds()
    mixed = evaluate_agent(policy, "PA10AvoidRandom-v2", seeds, **training_env_kwargs(validation))
    plain = evaluate_agent(policy, "PA10AvoidRandom-v2", seeds)
    assert result.best_value == pytest.approx(mixed["return_mean"])
    assert mixed["return_mean"] != pytest.approx(plain["return_mean"])  # the task changes the scenario


def test_a_study_written_before_trainer_and_pruner_resumes_and_keeps_them(tmp_path, capsys):
    out = tmp_path / "dann"
    settings = {"agent": "dann", "eval_episodes": 1, "out": str(out)}
    tune(TuneConfig(trials=1, **settings))
    study = _study(out, "dann-PA10AvoidRandom-v1")
    old = {k: v for k, v in study.user_attrs["settings"].items() if k not in ("trainer", "pruner")}
    study.set_user_attr("settings", old)  # as a search before the two settings existed saved it
    assert tune(TuneConfig(trials=2, **settings)).trials == {"COMPLETE": 2}
    with pytest.raises(ConfigurationError, match=r"must keep its settings; these differ: \['pruner'\]"):
        tune(TuneConfig(trials=3, pruner="asha", **settings))
    argv = ["tune", "--agent", "bc", "--trainer", "parallel", "--out", str(tmp_path / "x")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "for trainer 'parallel', got 'bc'" in err


STUDY = """
[study]
version = 2
training = "mixed"
[suites]
random = 2
[training.mixed]
suite = "random"
task = "mixed"
[controllers]
names = ["dann", "zero"]
[agents.ppo]
trainer = "{trainer}"
total_steps = 2048
tuned = "{tuned}"
tuning = {{ trials = 10, steps_per_trial = 300000 }}
config = {{ hyperparameters = {{ n_epochs = 7 }} }}
[agents.bc]
total_steps = 1000
tuned = "{bc}"
"""


def test_a_study_takes_a_parallel_search_s_values_and_bc_s_options(tmp_path):
    tuned = ParallelConfig(agent="ppo", env_id="PA10AvoidRandom-v2", net_arch=(128, 128), log_std_init=-1.5,
                           hyperparameters={"learning_rate": 4e-4, "gamma": 0.9, "n_epochs": 3})  # fmt: skip
    tuned.save(tmp_path / "ppo.json")
    bc = TrainConfig.for_agent("bc", out="unused", net_arch=(256, 256), agent_options={"learning_rate": 5e-4})
    bc.save(tmp_path / "bc.json")
    path = tmp_path / "study.toml"
    path.write_text(STUDY.format(trainer="parallel", tuned=tmp_path / "ppo.json", bc=tmp_path / "bc.json"))
    policies = {p.name: p for p in load_study_config(path).policies}
    ppo = policies["ppo"]
    assert list(ppo.config["net_arch"]) == [128, 128] and ppo.config["log_std_init"] == -1.5
    hyper = ppo.config["hyperparameters"]
    assert (hyper["learning_rate"], hyper["gamma"], hyper["n_epochs"]) == (4e-4, 0.9, 7)  # the study's own wins
    assert (ppo.tuning_trials, ppo.tuning_steps) == (10, 300000)
    options = policies["bc"].config["agent_options"]
    assert options["learning_rate"] == 5e-4 and list(policies["bc"].config["net_arch"]) == [256, 256]
    path.write_text(STUDY.format(trainer="sb3", tuned=tmp_path / "ppo.json", bc=tmp_path / "bc.json"))
    with pytest.raises(ConfigurationError, match=r"agents.ppo.tuned: .*a tuned file of trainer 'sb3'"):
        load_study_config(path)


def _script():
    return load_script("scripts/tune_at_parity.py")


def test_the_parity_script_gives_every_agent_the_same_search_and_never_replaces_a_published_file(tmp_path, capsys):
    script = _script()
    base = ["--trials", "1", "--eval-episodes", "1", "--out", str(tmp_path / "runs"), "--docs", str(tmp_path)]
    args = argparse.Namespace(
        trials=3, steps_per_trial=300_000, out="o", evaluations=3, eval_episodes=32, startup_trials=3
    )
    configs = {agent: script.search_config(agent, args) for agent in script.AGENTS}
    same = {k: v for k, v in configs["ppo"].settings().items() if k not in ("agent", "out", "trainer")}
    for config in configs.values():
        assert {k: v for k, v in config.settings().items() if k not in ("agent", "out", "trainer")} == same
    assert configs["ppo"].trainer == "parallel" and configs["bc"].trainer == "sb3"
    assert same["pruner"] == "asha" and same["training_task"] == "mixed"

    publish = tmp_path / "tuned"
    published = script.published_path("dann", publish)
    publish.mkdir()
    published.write_text("{}")  # a stranger's file
    assert script.main(["--agents", "dann", *base, "--publish-dir", str(publish)]) == 2
    assert "would replace the published" in capsys.readouterr().err
    assert published.read_text() == "{}" and not (tmp_path / "runs").exists()  # refused before any search ran
    assert script.main(["--agents", "dann", *base, "--publish-dir", str(publish), "--overwrite"]) == 0
    first = published.read_bytes()
    assert script.main(["--agents", "dann", *base, "--publish-dir", str(publish)]) == 0  # the same search: kept
    assert published.read_bytes() == first == (tmp_path / "runs" / "dann" / "chosen.json").read_bytes()
    text = (tmp_path / "tuning-at-parity.md").read_text()
    assert "| dann | - | 1 / 0 | 1 episodes |" in text and "R_zero" in text


def test_the_dann_s_first_rung_is_the_same_fraction_of_its_scenarios_as_a_learned_agent_s_of_its_steps(tmp_path):
    config = TuneConfig(agent="dann", trials=3, eval_episodes=4, evaluations=2, startup_trials=0, pruner="asha",
                        out=str(tmp_path / "dann"))  # fmt: skip
    tune(config)
    study = _study(tmp_path / "dann", "dann-PA10AvoidRandom-v1")
    assert len(study.trials) == 3
    for trial in study.trials:  # a step is an episode index: none stops before 2 of its 4 scenarios are scored
        assert trial.last_step >= 2, (trial.number, trial.state, trial.last_step)
