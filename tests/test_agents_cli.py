"""The ``train`` and ``evaluate`` subcommands of ``pa10-gym``, and the retired ``compare``."""

from __future__ import annotations

import json
from pathlib import Path

from agents.cli import main
from agents.config import TrainConfig

ROOT = Path(__file__).resolve().parents[1]
#: A 16-step training run in one env, without evaluations or a progress bar.
TINY = ["--total-steps", "16", "--n-envs", "1", "--eval-every", "0", "--eval-episodes", "1", "--no-progress-bar"]


def test_train_writes_a_config_that_train_reads_back(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "--algo", "ppo", "--mode", "scratch", "--env", "PA10Avoid-v1", "--seed", "2", *TINY]
    assert main([*args, "--out", str(out)]) == 0
    config = TrainConfig.load(out / "config.json")
    assert (config.algo, config.env_id, config.seed, config.n_envs) == ("ppo", "PA10Avoid-v1", 2, 1)
    assert "trained ppo (scratch)" in capsys.readouterr().out
    again = tmp_path / "again"
    assert main(["train", "--config", str(out / "config.json"), "--out", str(again), "--total-steps", "8"]) == 0
    assert TrainConfig.load(again / "config.json") == config.with_overrides(out=str(again), total_steps=8)


def test_evaluate_writes_episodes_and_summary_and_is_deterministic(tmp_path, capsys):
    for name in ("a", "b"):
        args = ["evaluate", "--policy", "zero", "--suite", "random", "--episodes", "2", "--seed", "9"]
        assert main([*args, "--out", str(tmp_path / name)]) == 0
    printed = capsys.readouterr().out
    assert "episode_return" in printed and "min_clearance" in printed

    def without_timing(folder):
        lines = (folder / "episodes.csv").read_text().splitlines()
        header = lines[0].split(",")
        timing = header.index("compute_time_per_step")
        return [[v for i, v in enumerate(line.split(",")) if i != timing] for line in lines]

    assert without_timing(tmp_path / "a") == without_timing(tmp_path / "b")
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert (
        summary["first_seed"] == 9 and summary["summary"]["episode_return"]["mean"] > 0
    )  # v1: standing still still earns tracking reward


def test_evaluate_a_saved_agent_by_path(tmp_path):
    out = tmp_path / "run"
    assert main(["train", *TINY, "--out", str(out)]) == 0
    model = str(out / "model.zip")
    assert (
        main(["evaluate", "--policy", model, "--suite", "paper", "--episodes", "1", "--out", str(tmp_path / "e")]) == 0
    )
    assert (tmp_path / "e" / "episodes.csv").exists()


def test_compare_is_retired_in_one_line_that_points_to_the_study(tmp_path, capsys):
    """``compare`` (with its old options or none) writes nothing and names the study configuration instead."""
    runs, docs = tmp_path / "runs", tmp_path / "docs"
    old = ["compare", "--agents", "sac-scratch:64", "--controllers", "zero", "--runs", str(runs), "--docs", str(docs)]
    for argv in (["compare"], old, ["--debug", "compare", "--no-train"], ["compare", "--help"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("pa10-gym: error: compare is retired") and err.count("\n") == 1
        assert "pa10-gym study --config configs/study-quick.toml" in err
    assert not runs.exists() and not docs.exists()
    assert (ROOT / "configs" / "study-quick.toml").is_file()
