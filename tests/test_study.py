"""The study: its statistics as maths, its configuration's errors, the smoke study end to end (killed, restarted)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from agents.config import TrainConfig
from agents.registry import load_controller_config
from agents.study.config import StudyAgent, Trial, load_study_config
from agents.study.statistics import (
    Interval,
    bootstrap_interval,
    iqm,
    performance_profile,
    probability_of_improvement,
    probability_of_improvement_interval,
    separation,
    stratified_resamples,
    wilson_interval,
)
from agents.study.trials import study_trials
from baselines.policy import CONTROLLER_NAMES
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import OutputError

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------------------------- statistics
def test_wilson_interval_matches_known_values():
    low, high = wilson_interval(1, 20)
    assert low == pytest.approx(0.00889, abs=5e-5) and high == pytest.approx(0.23611, abs=5e-5)
    assert wilson_interval(0, 20) == (0.0, pytest.approx(0.16113, abs=5e-5))
    low, high = wilson_interval(20, 20)
    assert high == 1.0 and low == pytest.approx(1 - 0.16113, abs=5e-5)


def test_wilson_interval_is_the_score_test_inversion():
    """The interval's ends are the p at which the score statistic |p_hat - p| / sqrt(p (1 - p) / n) is z."""
    n, k, z = 37, 9, 1.959963984540054
    for p in wilson_interval(k, n):
        assert abs(k / n - p) / np.sqrt(p * (1 - p) / n) == pytest.approx(z, rel=1e-9)


@pytest.mark.parametrize(("successes", "n"), [(-1, 5), (6, 5), (0, 0), (1.5, 5), (True, 5)])
def test_wilson_interval_rejects_bad_counts(successes, n):
    with pytest.raises(ConfigurationError, match=r"successes|n must"):
        wilson_interval(successes, n)


def test_iqm_is_the_mean_of_the_middle_half():
    values = np.random.default_rng(0).normal(size=(4, 25))
    ordered = np.sort(values.ravel())
    assert iqm(values) == pytest.approx(ordered[25:75].mean(), rel=1e-12)


def test_stratified_resamples_keep_runs_within_scenarios():
    rng = np.random.default_rng(1)
    matrix = np.arange(12.0).reshape(3, 4)  # entry = 4 * run + scenario
    runs, tasks = stratified_resamples(rng, 3, 4, 50)
    sample = matrix[runs, tasks]
    assert sample.shape == (50, 3, 4)
    # each column of a resample comes from one scenario: entries share the scenario (value mod 4)
    assert np.all(np.ptp(sample % 4, axis=1) == 0)


def test_bootstrap_interval_of_the_mean_matches_the_standard_error():
    """For i.i.d. data the bootstrap 95 % interval of the mean is about mean +- 1.96 sigma / sqrt(N)."""
    data = np.random.default_rng(2).normal(3.0, 2.0, size=(1, 400))
    interval = bootstrap_interval(data, "mean", 4000, seed=0)
    half = 1.96 * data.std() / np.sqrt(data.size)
    assert interval.value == pytest.approx(data.mean())
    assert interval.high - interval.low == pytest.approx(2 * half, rel=0.1)
    assert interval.low < data.mean() < interval.high


def test_bootstrap_interval_is_seeded_and_a_point_for_constant_scores():
    data = np.random.default_rng(3).normal(size=(3, 30))
    assert bootstrap_interval(data, "iqm", 300, 7) == bootstrap_interval(data, "iqm", 300, 7)
    constant = bootstrap_interval(np.full((2, 5), 4.0), "iqm", 100, 0)
    assert (constant.low, constant.value, constant.high) == (4.0, 4.0, 4.0)
    with pytest.raises(ConfigurationError, match="statistic"):
        bootstrap_interval(data, "median", 100, 0)
    with pytest.raises(ConfigurationError, match="finite"):
        bootstrap_interval(np.array([[1.0, np.nan]]), "mean", 100, 0)


def test_probability_of_improvement_matches_rliable():
    from rliable import metrics

    rng = np.random.default_rng(4)
    x, y = rng.normal(0.3, 1.0, size=(5, 20)), rng.normal(0.0, 1.0, size=(3, 20))
    y[:, :3] = np.round(y[:, :3])
    x[:2, :3] = y[:2, :3]  # some ties
    assert probability_of_improvement(x, y) == pytest.approx(metrics.probability_of_improvement(x, y), rel=1e-12)


def test_probability_of_improvement_interval_brackets_the_value_and_separates_clear_cases():
    rng = np.random.default_rng(5)
    better = rng.normal(2.0, 1.0, size=(5, 60))
    base = rng.normal(0.0, 1.0, size=(1, 60))
    interval = probability_of_improvement_interval(better, base, 500, seed=1)
    assert interval.low <= interval.value <= interval.high
    assert interval.low > 0.5
    same = probability_of_improvement_interval(base, base, 200, seed=1)
    assert same.value == 0.5


def test_performance_profile_is_the_fraction_above_each_threshold():
    scores = np.array([[0.0, 1.0, 2.0, 3.0]])
    profile, band = performance_profile(scores, [-1.0, 0.5, 2.5, 4.0], 200, seed=0)
    np.testing.assert_allclose(profile, [1.0, 0.75, 0.25, 0.0])
    assert band.shape == (2, 4) and np.all(band[0] <= profile + 1e-12) and np.all(profile <= band[1] + 1e-12)


def test_separation_speaks_only_where_intervals_separate():
    a, b = Interval(2.0, 1.5, 2.5), Interval(1.0, 0.5, 1.4)
    assert separation(a, b) == "better" and separation(b, a) == "worse"
    assert separation(a, b, higher_is_better=False) == "worse"
    assert separation(a, Interval(1.6, 1.0, 1.6)) == "cannot tell"


# ---------------------------------------------------------------------------------------------- configuration
def test_published_and_smoke_configs_parse():
    published = load_study_config(ROOT / "configs" / "study.toml")
    names = [a.name for a in published.agents]
    for name in ("dann", "dann-eq10", "qp", "jn", "pinv", "ppo", "ppo-residual", "sac-residual", "bc", "dagger",
                 "ppo-bc", "ppo-lagrangian"):  # fmt: skip
        assert name in names
    assert all(len(a.seeds) >= 5 for a in published.agents if a.learned)
    assert dict(published.suites)["random"] >= 100 and dict(published.suites)["moving"] >= 100
    smoke = load_study_config(ROOT / "configs" / "study-smoke.toml")
    assert smoke.reference == "dann"


def test_the_quick_config_is_the_retired_quick_comparison():
    """``configs/study-quick.toml`` replaces ``pa10-gym compare``: every controller, four agents, one seed."""
    quick = load_study_config(ROOT / "configs" / "study-quick.toml")
    assert [a.name for a in quick.agents if not a.learned] == list(CONTROLLER_NAMES)
    learned = {a.name: a for a in quick.agents if a.learned}
    assert set(learned) == {"ppo", "ppo-residual", "sac", "sac-residual"}
    assert all(a.seeds == (0,) for a in learned.values())
    assert dict(quick.suites) == {"paper": 1, "random": 20, "moving": 20}
    assert quick.name not in (
        load_study_config(ROOT / "configs" / name).name for name in ("study.toml", "study-smoke.toml")
    )


def test_a_study_never_replaces_another_studys_document(tmp_path):
    from agents.study.document import TITLE, documented_study
    from agents.study.runner import check_docs_folder, run_study

    published = load_study_config(ROOT / "configs" / "study.toml")
    assert documented_study(ROOT / "docs" / "results" / "comparison.md") == published.name  # the folder is guarded
    smoke = load_study_config(ROOT / "configs" / "study-smoke.toml")
    docs = tmp_path / "docs"
    docs.mkdir()
    assert documented_study(docs / "comparison.md") is None
    check_docs_folder(smoke, docs)  # an empty folder takes any study
    (docs / "comparison.md").write_text(TITLE.format(name=published.name) + "\n\nthe published numbers\n")
    with pytest.raises(OutputError, match=r"holds the document of study 'published'; study 'smoke' must not"):
        run_study(smoke, tmp_path / "out", docs)  # refused before any trial runs
    assert sorted(p.name for p in docs.iterdir()) == ["comparison.md"]
    (docs / "comparison.md").write_text("# Controllers and learned agents\n")
    assert documented_study(docs / "comparison.md") == ""
    with pytest.raises(OutputError, match=r"a comparison\.md that no study wrote"):
        check_docs_folder(smoke, docs)
    (docs / "comparison.md").write_text(TITLE.format(name="smoke") + "\n")
    check_docs_folder(smoke, docs)  # its own document: a rerun writes it again


def test_published_trials_resolve_for_every_agent():
    config = load_study_config(ROOT / "configs" / "study.toml")
    trials = study_trials(config)
    learned = [t for t in trials if t.train_config is not None]
    assert len(trials) - len(learned) == 6 and len(learned) == 7 * 5
    tuned = next(t for t in trials if t.agent == "dann-tuned")
    assert tuned.controller == load_controller_config(ROOT / "configs" / "tuned" / "dann-PA10AvoidRandom-v1.json")
    searched = json.loads((ROOT / "configs" / "tuned" / "ppo-PA10AvoidRandom-v1.json").read_text())
    for trial in (t for t in learned if t.agent == "ppo"):
        assert trial.train_config["hyperparameters"] == searched["hyperparameters"]
        assert trial.train_config["net_arch"] == searched["net_arch"]
    for trial in learned:
        assert trial.train_config["agent"] == trial.agent and trial.train_config["seed"] == trial.seed
        assert trial.train_config["total_steps"] == config.agent(trial.agent).total_steps
        assert trial.train_config["training_task"] == "mixed"  # trained on static and moving obstacles
    assert len({t.key for t in trials}) == len(trials)


def test_load_result_ignores_a_result_of_another_key(tmp_path):
    from agents.study.trials import load_result, result_path
    from pa10_gym.files import write_json

    trial = Trial("dann", 0, None, (("random", 4),), 200_000_000, 4)
    assert load_result(trial, tmp_path) is None
    write_json(result_path(trial, tmp_path), {"format": 1, "key": "something else"})
    assert load_result(trial, tmp_path) is None
    write_json(result_path(trial, tmp_path), {"format": 1, "key": trial.key})
    assert load_result(trial, tmp_path) == {"format": 1, "key": trial.key}


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[study]\nname = 'x'\n[suites]\nrandom = 2\n[controllers]\nnames = ['nope']\n", "controller"),
        ("[study]\nreference = 'dann'\n[suites]\nrandom = 0\n[controllers]\nnames = ['dann']\n", "suites.random"),
        ("[study]\n[suites]\nnowhere = 3\n[controllers]\nnames = ['dann']\n", "suites keys"),
        ("[study]\nbogus = 1\n[suites]\nrandom = 2\n[controllers]\nnames = ['dann']\n", "unknown"),
        ("[suites]\nrandom = 2\n[controllers]\nnames = ['pinv']\n", "reference"),
        ("[suites]\nrandom = 2\n[controllers]\nnames = ['dann']\n[agents.ppo]\nseeds = [0]\n", "total_steps"),
        (
            "[suites]\nrandom = 2\n[controllers]\nnames = ['dann']\n"
            "[agents.ppo]\ntotal_steps = 5\nconfig = {seed = 3}\n",
            "must not set",
        ),
        (
            "[suites]\nrandom = 2\n[controllers]\nnames = ['dann']\n[agents.ppo]\ntotal_steps = 5\nseeds = [1, 1]\n",
            "distinct",
        ),
        ("[study]\ntest_seed = 5\n[suites]\nrandom = 2\n[controllers]\nnames = ['dann']\n", "test_seed"),
        ("[study]\ntraining_task = 'x'\n[suites]\nrandom = 2\n[controllers]\nnames = ['dann']\n", "training_task"),
        ("not toml = = 1", "valid TOML"),
    ],
)
def test_bad_study_files_name_the_parameter(tmp_path, text, match):
    with pytest.raises(ConfigurationError, match=match):
        load_study_config(_write(tmp_path, text))


def test_missing_file_and_controller_with_steps():
    with pytest.raises(ConfigurationError, match="does not exist"):
        load_study_config("/nonexistent/study.toml")
    with pytest.raises(ConfigurationError, match="controller"):
        StudyAgent("dann", total_steps=10)


def test_trial_key_changes_with_what_determines_the_result():
    base = Trial("dann", 0, None, (("random", 4),), 200_000_000, 4)
    assert base.key == Trial("dann", 0, None, (("random", 4),), 200_000_000, 8).key  # batch size: same scores
    assert base.key != Trial("dann", 0, None, (("random", 5),), 200_000_000, 4).key
    assert base.key != Trial("pinv", 0, None, (("random", 4),), 200_000_000, 4).key
    assert base.key != Trial("dann", 0, None, (("random", 4),), 200_000_000, 4, code="other").key  # other code
    assert Trial.from_dict(base.to_dict()) == base


def test_study_cli_reports_user_errors_in_one_line(tmp_path):
    command = [sys.executable, "-m", "agents.cli", "study", "--config", str(tmp_path / "none.toml"), "--out",
               str(tmp_path / "out"), "--docs", str(tmp_path / "docs")]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, env=_env(), timeout=120)
    assert done.returncode == 2
    assert done.stderr.startswith("pa10-gym: error: ") and done.stderr.strip().count("\n") == 0
    assert "does not exist" in done.stderr


# ---------------------------------------------------------------------------------------------- the smoke study
def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    return env


def _study_command(out: Path, docs: Path) -> list[str]:
    config = ROOT / "configs" / "study-smoke.toml"
    return [
        sys.executable,
        "-m",
        "agents.cli",
        "study",
        "--config",
        str(config),
        "--out",
        str(out),
        "--docs",
        str(docs),
    ]


def test_smoke_study_killed_and_restarted_keeps_finished_trials(tmp_path):
    pytest.importorskip("ray", reason="the study runs on Ray Tune: install the 'study' extra")
    out, docs = tmp_path / "out", tmp_path / "docs"
    trials_dir = docs / "study" / "trials"
    log = (tmp_path / "first.log").open("w")
    first = subprocess.Popen(_study_command(out, docs), cwd=ROOT, env=_env(), stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)  # fmt: skip
    deadline = time.time() + 150
    while time.time() < deadline and first.poll() is None and len(list(trials_dir.glob("*/*.json"))) < 2:
        time.sleep(0.5)
    assert first.poll() is None, "the first run ended before it could be killed"
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    finished = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in trials_dir.glob("*/*.json")}
    assert len(finished) >= 2

    second = subprocess.run(_study_command(out, docs), cwd=ROOT, env=_env(), capture_output=True, text=True,
                            timeout=240)  # fmt: skip
    assert second.returncode == 0, second.stdout[-3000:] + second.stderr[-3000:]
    assert f"{len(finished)} cached" in second.stdout
    for path, (content, mtime) in finished.items():  # nothing finished was run again
        assert path.read_bytes() == content and path.stat().st_mtime_ns == mtime

    config = load_study_config(ROOT / "configs" / "study-smoke.toml")
    assert len(list(trials_dir.glob("*/*.json"))) == len(study_trials(config))
    study = json.loads((docs / "study.json").read_text())
    assert set(study) == {"agents"}
    keys = {"episodes", "return_iqm", "return_ci", "collision_rate", "collision_ci", "success_rate", "success_ci",
            "cost_mean", "cost_ci"}  # fmt: skip
    for agent in config.agents:
        entry = study["agents"][agent.name]
        assert set(entry) == {"seeds", "suites"} and entry["seeds"] == list(agent.seeds)
        for suite, scenarios in config.suites:
            row = entry["suites"][suite]
            assert set(row) == keys and row["episodes"] == scenarios * len(agent.seeds)
            for name in ("return", "collision", "success", "cost"):
                value = row[f"{name}_iqm" if name == "return" else f"{name}_rate" if name in ("collision", "success")
                            else "cost_mean"]  # fmt: skip
                low, high = row[f"{name}_ci"]
                assert low <= value <= high
    document = (docs / "comparison.md").read_text()
    for figure in ("iqm.png", "profiles.png", "learning_curves.png", "return_cost.png"):
        assert (docs / "study" / figure).stat().st_size > 0 and f"study/{figure}" in document
    assert "cannot tell" in document or "separate" in document

    # a third run reads everything from the cache and writes the same numbers
    before = (docs / "study.json").read_bytes()
    third = subprocess.run(_study_command(out, docs), cwd=ROOT, env=_env(), capture_output=True, text=True,
                           timeout=120)  # fmt: skip
    assert third.returncode == 0 and "0 to run" in third.stdout
    assert (docs / "study.json").read_bytes() == before


# ---------------------------------------------------------------------------------------------- analysis and text
def _fake_result(seed: int, returns: np.ndarray, collisions: np.ndarray, learned: bool) -> dict:
    n = len(returns)
    metrics = {
        "episode_return": returns.tolist(),
        "danger_time": np.where(collisions, 5.0, 0.5).tolist(),
        "collision": collisions.tolist(),
        "success": (~collisions).tolist(),
    }
    training = {"timesteps": 1000, "wall_time_s": 60.0, "curve": {"timesteps": [500.0, 1000.0],
                "return_mean": [1.0, 2.0], "wall_time_s": [1.0, 2.0]}} if learned else None  # fmt: skip
    return {
        "trial": {"seed": seed, "code": "c"},
        "training": training,
        "score_wall_time_s": 1.0,
        "suites": {"random": {"seeds": list(range(n)), "metrics": metrics}},
    }


def test_analysis_and_paragraph_speak_only_where_intervals_separate():
    from agents.study.analysis import analyse, study_json
    from agents.study.config import StudyConfig
    from agents.study.document import suite_paragraph

    rng = np.random.default_rng(0)
    n = 60
    config = StudyConfig(
        "t",
        (StudyAgent("dann"), StudyAgent("ppo", (0, 1), 1000), StudyAgent("bc", (0, 1), 1000)),
        (("random", n),),
        bootstrap_reps=300,
    )
    dann = rng.normal(0.0, 1.0, n)
    results = {
        "dann": [_fake_result(0, dann, np.zeros(n, bool), False)],
        "ppo": [_fake_result(s, dann + 10.0 + rng.normal(0, 0.1, n), np.zeros(n, bool), True) for s in (0, 1)],
        "bc": [_fake_result(s, dann + rng.normal(0, 0.1, n), np.arange(n) < 1, True) for s in (0, 1)],
    }
    analysis = analyse(config, results)
    rows = analysis.rows["random"]
    assert rows["ppo"].verdicts["return"] == "better" and rows["ppo"].verdicts["poi"] == "better"
    assert rows["bc"].verdicts["return"] == "cannot tell"
    assert rows["bc"].collisions == 2 and rows["bc"].collision.value == pytest.approx(2 / 120)
    assert rows["bc"].collision.as_list() == pytest.approx(list(wilson_interval(2, 120)))
    text = suite_paragraph(analysis, "random")
    assert "better than `dann`" in text and "`ppo` (+10.0" in text
    assert "For `bc` the data cannot tell" in text
    data = study_json(analysis)
    assert data["agents"]["ppo"]["seeds"] == [0, 1]
    assert data["agents"]["ppo"]["suites"]["random"]["episodes"] == 2 * n
    assert analysis.curves["ppo"]["returns"].shape == (2, 2)


# ---------------------------------------------------------------------------------------------- tuned entries
def _tuned_files(tmp_path: Path, gain: float = 40.0) -> tuple[Path, Path]:
    controller = tmp_path / "dann-tuned.json"
    controller.write_text(json.dumps({"policy": "dann", "formulation": {"feedback_gain": gain}, "network": {}}))
    chosen = TrainConfig.for_agent(
        "ppo",
        out="unused",
        net_arch=(32, 32),
        log_std_init=-1.5,
        hyperparameters={"learning_rate": 1e-4, "gamma": 0.98},
    )
    agent = tmp_path / "ppo-tuned.json"
    agent.write_text(json.dumps(chosen.to_dict()))
    return controller, agent


def _tuned_study(tmp_path: Path, controller: Path, agent: Path, config: str = "") -> Path:
    return _write(
        tmp_path,
        f"[suites]\nrandom = 2\n[controllers]\nnames = ['dann']\ntuned = {{ dann-tuned = '{controller}' }}\n"
        f"[agents.ppo]\ntotal_steps = 64\ntuned = '{agent}'\n{config}",
    )


def test_tuned_controllers_and_agents_enter_the_trials_by_their_content(tmp_path):
    controller, agent = _tuned_files(tmp_path)
    study = load_study_config(
        _tuned_study(tmp_path, controller, agent, "config = { hyperparameters = { gamma = 0.99 } }\n")
    )
    trials = {t.agent: t for t in study_trials(study)}
    tuned = trials["dann-tuned"]
    assert tuned.train_config is None and tuned.controller["formulation"] == {"feedback_gain": 40.0}
    assert Trial.from_dict(tuned.to_dict()) == tuned
    ppo = trials["ppo"].train_config
    assert ppo["net_arch"] == [32, 32] and ppo["log_std_init"] == -1.5
    assert ppo["hyperparameters"]["learning_rate"] == 1e-4  # the search's value
    assert ppo["hyperparameters"]["gamma"] == 0.99  # the study's config table over the search's
    controller.write_text(json.dumps({"policy": "dann", "formulation": {"feedback_gain": 41.0}}))
    again = {t.agent: t for t in study_trials(load_study_config(_tuned_study(tmp_path, controller, agent)))}
    assert again["dann-tuned"].key != tuned.key and again["dann"].key == trials["dann"].key


def test_bad_tuned_entries_name_the_parameter(tmp_path):
    controller, agent = _tuned_files(tmp_path)
    with pytest.raises(ConfigurationError, match="tuned configuration of 'ppo', got 'ppo-residual'"):
        data = TrainConfig.for_agent("ppo-residual", out="unused").to_dict()
        wrong = tmp_path / "wrong.json"
        wrong.write_text(json.dumps(data))
        load_study_config(_tuned_study(tmp_path, controller, wrong))
    with pytest.raises(ConfigurationError, match=r"agents\.ppo\.tuned: configuration file .* does not exist"):
        load_study_config(_tuned_study(tmp_path, controller, tmp_path / "none.json"))
    with pytest.raises(ConfigurationError, match=r"controller configuration .* does not exist"):
        load_study_config(_tuned_study(tmp_path, tmp_path / "none.json", agent))
    with pytest.raises(ConfigurationError, match="name must be new"):
        StudyAgent("pinv", controller={"policy": "dann", "formulation": {}, "network": {}})


def test_a_tuned_controller_scores_with_its_options(tmp_path):
    from agents.study.trials import score_policy

    controller, _ = _tuned_files(tmp_path, gain=5.0)
    config = json.loads(controller.read_text())
    tuned = score_policy(config, "random", 2, 200_000_000, 2)["metrics"]
    by_file = score_policy(str(controller), "random", 2, 200_000_000, 2)["metrics"]
    default = score_policy("dann", "random", 2, 200_000_000, 2)["metrics"]
    assert tuned["episode_return"] == by_file["episode_return"]
    assert tuned["rms_tracking_error"] != default["rms_tracking_error"]


def test_the_reference_trial_scores_the_learned_agents_validation_seeds():
    config = load_study_config(ROOT / "configs" / "study.toml")
    trials = study_trials(config)
    expected = sorted(
        {
            s
            for t in trials
            if t.train_config
            for s in TrainConfig.from_dict({**t.train_config, "out": "x"}).validation_seeds()
        }
    )
    reference = [t for t in trials if t.agent == config.reference]
    assert len(reference) == 1 and list(reference[0].validation) == expected
    assert reference[0].validation_env == config.training_env
    assert all(not t.validation for t in trials if t.agent != config.reference)
    assert len(expected) == len({t.seed for t in trials if t.train_config}) * config.eval_episodes
