"""The study file: the published v2 design, its errors, the names paths are built from, the trials and their keys."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents.config import TrainConfig
from agents.registry import load_controller_config
from agents.study.config import StudyPolicy, inside, load_study_config
from agents.study.trainers import TRAINERS
from agents.study.trials import Trial, study_trials
from baselines.policy import CONTROLLER_NAMES
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import OutputError
from pa10_gym.suites import HANDICAP_SWEEPS, V2_SUITES

ROOT = Path(__file__).resolve().parents[1]
PUBLISHED = ROOT / "configs" / "study.toml"
DESIGN = ROOT / "configs" / "study-design.toml"
SMOKE = ROOT / "configs" / "study-smoke.toml"


def _has_parallel_trainer() -> bool:
    try:
        import agents.parallel.train  # noqa: F401
    except ImportError:
        return False
    return True


# ---------------------------------------------------------------------------------------------- the published design
def test_the_design_is_the_v2_design_of_issue_26():
    study = load_study_config(DESIGN)
    suites = dict(study.suites)
    assert study.version == 2 and set(suites) == set(V2_SUITES)  # paper, random, moving and one per handicap
    assert suites["random"] >= 1000 and suites["moving"] >= 1000
    assert all(suites[name] >= 500 for name in HANDICAP_SWEEPS)
    controllers = [p.name for p in study.policies if not p.learned]
    assert set(CONTROLLER_NAMES) | {"random"} <= set(controllers)  # every controller and the anchors zero, random, pinv
    assert (study.reference, study.anchor) == ("dann", "zero")
    assert all(study.scored_on(study.policy(name)) == tuple(suites) for name in controllers)
    learned = [p for p in study.policies if p.learned]
    for policy in learned:
        need = 10 if policy.agent in ("ppo", "ppo-residual", "sac-residual", "ppo-lagrangian") else 5
        assert len(policy.seeds) >= need, policy.name
    assert {p.agent for p in learned} == {"ppo", "ppo-residual", "sac-residual", "ppo-lagrangian", "sac", "td3",
                                          "bc", "dagger", "ppo-bc"}  # fmt: skip
    assert study.sweeps is not None and set(study.sweeps.handicaps) == set(HANDICAP_SWEEPS)
    assert study.budgets == "provisional"  # the lead fills the budgets in from measured rates


@pytest.mark.parametrize(
    ("path", "agents"), [(DESIGN, ("ppo-residual", "sac-residual")), (PUBLISHED, ("ppo-residual",))]
)
def test_residual_agents_train_under_each_handicap_and_are_scored_there(path, agents):
    study = load_study_config(path)
    for agent in agents:
        for handicap in HANDICAP_SWEEPS:
            policy = study.policy(f"{agent}@{handicap}")
            suite = V2_SUITES[handicap]
            assert policy.distribution.env_id == suite.env_id
            assert dict(policy.distribution.settings) == dict(suite.settings) != {}
            assert handicap in study.scored_on(policy)
            assert policy.trainer == "parallel"  # the trainer that takes env settings
        assert study.policy(agent).distribution.task == "mixed"  # the default distribution


def test_the_published_study_is_the_design_cut_in_counts_only():
    """configs/study.toml keeps the design's suites, sweeps, anchors, reference and training distributions;
    it has fewer scenarios and seeds, and a subset of its policies."""
    design, published = load_study_config(DESIGN), load_study_config(PUBLISHED)
    assert published.version == design.version == 2 and published.budgets == "final"
    assert set(dict(published.suites)) == set(dict(design.suites))
    assert all(0 < n <= dict(design.suites)[name] for name, n in published.suites)
    assert (published.reference, published.anchor) == (design.reference, design.anchor)
    assert set(published.sweeps.handicaps) == set(design.sweeps.handicaps)
    assert {"dann", "pinv", "zero"} <= set(published.sweeps.controllers) <= set(design.sweeps.controllers)
    names = {p.name: p for p in design.policies}
    assert {"dann", "zero", "random", "pinv"} <= {p.name for p in published.policies}
    for policy in published.policies:
        assert policy.name in names, policy.name
        assert set(policy.seeds) <= set(names[policy.name].seeds) or not policy.learned, policy.name
        assert published.scored_on(policy) == design.scored_on(names[policy.name]), policy.name


def test_a_provisional_study_refuses_to_run(tmp_path):
    from agents.study.runner import run_study

    text = SMOKE.read_text().replace('budgets = "final"', 'budgets = "provisional"')
    path = tmp_path / "study.toml"
    path.write_text(text)
    with pytest.raises(ConfigurationError, match=r"budgets = 'provisional'.*nothing was run"):
        run_study(load_study_config(path), tmp_path / "out", tmp_path / "docs")
    assert not (tmp_path / "docs" / "study").exists()


@pytest.mark.skipif(
    not _has_parallel_trainer(), reason="agents.parallel (the parallel trainer) is not in this checkout"
)
@pytest.mark.parametrize("path", [PUBLISHED, DESIGN])
def test_published_trials_resolve_with_the_parallel_trainer(path):
    study = load_study_config(path)
    trials = study_trials(study)
    for trial in (t for t in trials if t.trainer == "parallel"):
        policy = study.policy(trial.policy)
        assert trial.train_config["env_options"] == dict(policy.distribution.settings)
        assert trial.train_config["training_task"] == policy.distribution.task
    assert len({t.key for t in trials}) == len(trials)


def test_the_published_trials_of_the_sb3_trainer_resolve(tmp_path):
    """The sb3 entries of the design (the others need agents.parallel) resolve to valid TrainConfigs."""
    text = DESIGN.read_text()
    keep = []
    for block in text.split("\n[agents."):
        if block.startswith("[") or 'trainer = "parallel"' not in block:
            keep.append(block)
    path = tmp_path / "study.toml"
    path.write_text("\n[agents.".join(keep))
    study = load_study_config(path)
    trials = study_trials(study)
    learned = [t for t in trials if t.kind == "learned"]
    assert {t.agent for t in learned} == {"ppo-lagrangian", "bc", "dagger", "ppo-bc"}
    for trial in learned:
        config = TrainConfig.from_dict({**trial.train_config, "out": "x"})
        assert config.agent == trial.agent and config.env_id == "PA10AvoidRandom-v2" and config.training_task == "mixed"
    reference = next(t for t in trials if t.policy == "dann" and t.kind == "controller")
    validation = {s.name: s for s in reference.validation}
    seeds = {s for t in learned for s in TrainConfig.from_dict({**t.train_config, "out": "x"}).validation_seeds()}
    assert set(validation["validation:mixed:sb3"].seeds) == seeds  # the reference on the agents' validation seeds
    assert [t.kind for t in trials].index("controller") == len(learned)  # learned first: the longest work starts first
    sweeps = [t for t in trials if t.kind == "sweep"]
    assert len(sweeps) == len(study.sweeps.handicaps) * len(study.sweeps.controllers)


def test_the_quick_config_is_the_retired_quick_comparison():
    quick = load_study_config(ROOT / "configs" / "study-quick.toml")
    assert [p.name for p in quick.policies if not p.learned] == [*CONTROLLER_NAMES, "random"]
    learned = {p.name: p for p in quick.policies if p.learned}
    assert set(learned) == {"ppo", "ppo-residual", "sac", "sac-residual"}
    assert all(p.seeds == (0,) for p in learned.values())
    names = {load_study_config(path).name for path in (PUBLISHED, DESIGN, SMOKE)}
    assert quick.name not in names and len(names) == 3


# ---------------------------------------------------------------------------------------------- errors
def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


_BASE = "[suites]\nrandom = 2\n[controllers]\nnames = ['dann', 'zero']\n"
_TRAINING = "[training.mixed]\nsuite = 'random'\ntask = 'mixed'\n"
_PPO = "[study]\ntraining = 'mixed'\n" + _BASE + _TRAINING + "[agents.ppo]\n"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[suites]\nrandom = 2\n[controllers]\nnames = ['nope', 'dann', 'zero']\n", "controllers.names entries"),
        ("[suites]\nrandom = 0\n[controllers]\nnames = ['dann', 'zero']\n", "suites.random"),
        ("[suites]\nnowhere = 3\n[controllers]\nnames = ['dann', 'zero']\n", "suites keys"),
        ("[study]\nbogus = 1\n" + _BASE, "unknown"),
        ("[suites]\nrandom = 2\n[controllers]\nnames = ['pinv', 'zero']\n", "study.reference"),
        ("[suites]\nrandom = 2\n[controllers]\nnames = ['dann']\n", "study.anchor"),
        ("[study]\nversion = 3\n" + _BASE, "study.version"),
        ("[study]\nbudgets = 'maybe'\n" + _BASE, "study.budgets"),
        (_PPO + "seeds = [0]\n", "total_steps"),
        (_BASE + _TRAINING + "[agents.ppo]\ntotal_steps = 5\n", r"agents.ppo.train_on"),
        (
            _PPO + "total_steps = 5\nseeds = [1, 1]\n",
            "distinct",
        ),
        (
            _PPO + "total_steps = 5\ntrainer = 'x'\n",
            "agents.ppo.trainer",
        ),
        (
            _PPO + "total_steps = 5\ntrain_on = ['no']\n",
            "train_on entries",
        ),
        (
            _PPO + "total_steps = 5\ntuning = 3\n",
            "tuning must be a table",
        ),
        ("[study]\ntest_seed = 5\n" + _BASE, "test_seed"),
        (_BASE + "[training.x]\nsuite = 'random'\nenv = 'PA10AvoidRandom-v2'\n", "either suite = NAME or env = ID"),
        (_BASE + "[training.x]\nsuite = 'nowhere'\n", "training.x.suite"),
        (_BASE + "[training.x]\nsuite = 'random'\ntask = 'odd'\n", "training.x.task"),
        (_BASE + "[training.x]\nsuite = 'random'\nscore_on = ['moving']\n", "score_on entries"),
        (_BASE + "[training.x]\nenv = 'PA10AvoidRandom-v2'\nsettings = { model_error = -1.0 }\n", "can be built"),
        (_BASE + "[training.x]\nenv = 'PA10AvoidRandom-v2'\nsettings = { model_error = [1] }\n", "settings"),
        (_BASE + "[training.'a/b']\nsuite = 'random'\n", "training distribution's name"),
        (_BASE + "[sweeps]\nhandicaps = ['nope']\n", "sweeps.handicaps"),
        (_BASE + "[sweeps]\nhandicaps = ['latency']\ncontrollers = ['dann']\n", "anchor"),
        ("[study]\nname = '../x'\n" + _BASE, "study.name"),
        ("not toml = = 1", "valid TOML"),
    ],
)
def test_bad_study_files_name_the_parameter(tmp_path, text, match):
    with pytest.raises(ConfigurationError, match=match):
        load_study_config(_write(tmp_path, text))


def test_the_sb3_trainer_trains_and_validates_on_a_distribution_with_settings(tmp_path):
    text = ("[study]\ntraining = 'mixed'\n" + _BASE + _TRAINING + "[training.lag]\nsuite = 'latency'\n"
            "[agents.ppo-lagrangian]\ntotal_steps = 64\ntrain_on = ['lag']\n")  # fmt: skip
    study = load_study_config(_write(tmp_path, text))
    (trial,) = [t for t in study_trials(study) if t.agent == "ppo-lagrangian"]
    latency = dict(V2_SUITES["latency"].settings)
    assert latency and trial.train_config["env_options"] == {"clearance_weight": 0.0, **latency}
    env_id, settings, task, _ = TRAINERS["sb3"].validation(trial.train_config)
    assert (env_id, settings, task) == (V2_SUITES["latency"].env_id, {"clearance_weight": 0.0, **latency}, "env")


def test_the_sb3_trainer_refuses_an_agent_setting_that_its_distribution_sets(tmp_path):
    key = next(iter(V2_SUITES["latency"].settings))
    text = ("[study]\ntraining = 'mixed'\n" + _BASE + _TRAINING + "[training.lag]\nsuite = 'latency'\n"
            "[agents.ppo-lagrangian]\ntotal_steps = 64\ntrain_on = ['lag']\n"
            f"config = {{ env_options = {{ {key} = 1 }} }}\n")  # fmt: skip
    study = load_study_config(_write(tmp_path, text))
    with pytest.raises(ConfigurationError, match=rf"env_options must not set \['{key}'\].*training.lag sets them"):
        study_trials(study)


# ---------------------------------------------------------------------------------------------- paths stay inside
@pytest.mark.parametrize("name", ["../../../Y", "a/b", "..", ".hidden", "x y", "", "a" * 65, "dann"])
def test_tuned_controller_names_that_could_leave_the_folder_are_refused(tmp_path, name):
    controller = tmp_path / "tuned.json"
    controller.write_text(json.dumps({"policy": "dann", "formulation": {"feedback_gain": 30.0}, "network": {}}))
    text = _BASE + f"tuned = {{ {json.dumps(name)} = '{controller}' }}\n"
    with pytest.raises(ConfigurationError, match="tuned controller's name"):
        load_study_config(_write(tmp_path, text))


def test_inside_refuses_a_path_that_leaves_its_folder(tmp_path):
    assert inside(tmp_path, "a", "b.json") == tmp_path / "a" / "b.json"
    for parts in (("..", "x"), ("a", "..", "..", "x"), ("/etc", "passwd")):
        with pytest.raises(OutputError, match="must stay inside"):
            inside(tmp_path, *parts)
    (tmp_path / "link").symlink_to(tmp_path.parent)
    with pytest.raises(OutputError, match="must stay inside"):
        inside(tmp_path, "link", "x")


def test_a_trial_with_an_unsafe_folder_is_refused():
    with pytest.raises(ConfigurationError, match="result folder"):
        Trial("dann", "controller", 0, (), 4, "c", ("..",))


# ---------------------------------------------------------------------------------------------- trials and keys
def test_trial_keys_cover_what_changes_a_result():
    study = load_study_config(SMOKE)
    trials = study_trials(study)
    assert len({t.key for t in trials}) == len(trials)
    assert all(Trial.from_dict(t.to_dict()) == t for t in trials)
    dann = next(t for t in trials if t.policy == "dann" and t.kind == "controller")
    changed = {
        "code": Trial(**{**dann.__dict__, "code": "other"}),
        "scores": Trial(**{**dann.__dict__, "scores": dann.scores[:1]}),
    }
    for what, trial in changed.items():
        assert trial.key != dann.key, what
    assert Trial(**{**dann.__dict__, "score_batch": 9}).key == dann.key  # batch size: the same records
    assert Trial(**{**dann.__dict__, "cpus": 2}).key == dann.key
    random = Trial(**{**dann.__dict__, "policy": "random", "parts": ("random",), "validation": ()})
    assert Trial(**{**random.__dict__, "score_batch": 9}).key != random.key  # random's draws depend on the batch
    ppo = next(t for t in trials if t.policy == "ppo")
    more = Trial(**{**ppo.__dict__, "scores": ppo.scores[:1]})
    assert more.key != ppo.key and more.train_key == ppo.train_key  # other suites: nothing to retrain


def test_env_settings_and_version_enter_the_keys():
    study = load_study_config(SMOKE)
    trials = {t.label: t for t in study_trials(study)}
    dann = trials["dann/seed-0"]
    latency = next(s for s in dann.scores if s.name == "latency")
    assert dict(latency.settings) == {"action_latency": 8} and latency.env_id == "PA10AvoidRandom-v2"
    random = next(s for s in dann.scores if s.name == "random")
    assert random.key != latency.key  # same env id and seeds, other settings
    v1 = type(random)(random.name, "PA10AvoidRandom-v1", {}, "env", random.seeds)
    assert v1.key != random.key


def test_tuned_controllers_and_agents_enter_the_trials_by_their_content(tmp_path):
    controller = tmp_path / "dann-tuned.json"
    controller.write_text(json.dumps({"policy": "dann", "formulation": {"feedback_gain": 40.0}, "network": {}}))
    chosen = TrainConfig.for_agent("ppo", out="unused", net_arch=(32, 32), log_std_init=-1.5,
                                   hyperparameters={"learning_rate": 1e-4, "gamma": 0.98})  # fmt: skip
    agent = tmp_path / "ppo-tuned.json"
    agent.write_text(json.dumps(chosen.to_dict()))

    def study(extra: str = ""):
        return load_study_config(
            _write(
                tmp_path,
                f"[study]\ntraining = 'mixed'\n{_BASE}tuned = {{ dann-tuned = '{controller}' }}\n"
                f"tuning = {{ dann-tuned = {{ trials = 40, steps_per_trial = 5000 }} }}\n{_TRAINING}"
                f"[agents.ppo]\ntotal_steps = 64\ntuned = '{agent}'\ntuning = {{ trials = 20, steps_per_trial = 64 }}\n"
                f"{extra}",
            )
        )

    first = study("config = { hyperparameters = { gamma = 0.99 } }\n")
    trials = {t.policy: t for t in study_trials(first)}
    tuned = trials["dann-tuned"]
    assert tuned.controller == load_controller_config(controller) and tuned.train_config is None
    assert first.policy("dann-tuned").tuning_trials == 40 and first.policy("ppo").tuning_steps == 64
    ppo = trials["ppo"].train_config
    assert ppo["net_arch"] == [32, 32] and ppo["log_std_init"] == -1.5
    assert ppo["hyperparameters"]["learning_rate"] == 1e-4 and ppo["hyperparameters"]["gamma"] == 0.99
    controller.write_text(json.dumps({"policy": "dann", "formulation": {"feedback_gain": 41.0}}))
    again = {t.policy: t for t in study_trials(study())}
    assert again["dann-tuned"].key != tuned.key and again["dann"].key == trials["dann"].key
    with pytest.raises(ConfigurationError, match="name must be new"):
        StudyPolicy("pinv", controller={"policy": "dann", "formulation": {}, "network": {}})


def test_study_cli_reports_user_errors_in_one_line(tmp_path):
    command = [sys.executable, "-m", "agents.cli", "study", "--config", str(tmp_path / "none.toml"), "--out",
               str(tmp_path / "out"), "--docs", str(tmp_path / "docs")]  # fmt: skip
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert done.returncode == 2
    assert done.stderr.startswith("pa10-gym: error: ") and done.stderr.strip().count("\n") == 0
    assert "does not exist" in done.stderr


def test_the_plan_lists_trials_and_costs_without_running(tmp_path):
    from agents.study.runner import plan

    lines = plan(load_study_config(SMOKE), tmp_path / "docs")
    assert lines[0].startswith("study smoke: 9 trials (5 learned, 2 controllers, 2 sweeps), 0 cached, 9 to run")
    assert "  train ppo: 2 seeds x 8,192 env steps = 16,384" in lines
    assert not (tmp_path / "docs").exists()


# ---------------------------------------------------------------------------------------------- seeds per distribution
def test_seeds_on_gives_a_training_distribution_its_own_seeds(tmp_path):
    text = ("[study]\ntraining = 'mixed'\nseeds = [0]\n" + _BASE + _TRAINING + "[training.lag]\nsuite = 'latency'\n"
            "[agents.ppo-residual]\ntotal_steps = 64\ntrainer = 'parallel'\ntrain_on = ['mixed', 'lag']\n"
            "seeds = [0, 1, 2]\nseeds_on = { lag = [5] }\n")  # fmt: skip
    study = load_study_config(_write(tmp_path, text))
    seeds = {p.name: p.seeds for p in study.policies if p.learned}
    assert seeds == {"ppo-residual": (0, 1, 2), "ppo-residual@lag": (5,)}


@pytest.mark.parametrize(
    ("seeds_on", "match"),
    [
        ("{ nowhere = [1] }", r"seeds_on must be a table whose keys are among its train_on \['mixed', 'lag'\]"),
        ("[1]", "seeds_on must be a table"),
        ("{ lag = [1, 1] }", r"agents.ppo-residual.seeds_on.lag must be distinct"),
    ],
)
def test_bad_seeds_on_is_refused(tmp_path, seeds_on, match):
    text = ("[study]\ntraining = 'mixed'\n" + _BASE + _TRAINING + "[training.lag]\nsuite = 'latency'\n"
            "[agents.ppo-residual]\ntotal_steps = 64\ntrain_on = ['mixed', 'lag']\n"
            f"seeds_on = {seeds_on}\n")  # fmt: skip
    with pytest.raises(ConfigurationError, match=match):
        load_study_config(_write(tmp_path, text))
