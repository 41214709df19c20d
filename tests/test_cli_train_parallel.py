"""``pa10-gym train --trainer parallel``: the massively parallel trainer behind the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.cli import main

TINY = ["--env", "PA10AvoidRandom-v2", "--n-envs", "8", "--eval-every", "512", "--eval-episodes", "1",
        "--checkpoint-every", "512", "--seed", "3"]  # fmt: skip


def _one_line_error(capsys, argv: list[str]) -> str:
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse's own errors
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pa10-gym: error: ") and "Traceback" not in err, err
    return err


def test_train_parallel_writes_a_run_with_the_options_given_and_resumes_it(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--trainer", "parallel", "--agent", "ppo", *TINY, "--out", str(out)]
    assert main([*argv, "--total-steps", "1024"]) == 0
    saved = json.loads((out / "parallel.json").read_text())
    assert (saved["agent"], saved["env_id"], saved["n_envs"], saved["seed"], saved["total_steps"]) == (
        "ppo", "PA10AvoidRandom-v2", 8, 3, 1024,
    )  # fmt: skip
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    err = capsys.readouterr().err
    assert "training ppo (parallel, 8 envs) on PA10AvoidRandom-v2 for 1024 steps" in err
    assert "train: 512/1024 steps" in err and "ETA" in err

    assert main(["train", "--trainer", "parallel", "--out", str(out), "--total-steps", "2048", "--resume"]) == 0
    record = json.loads((out / "training.json").read_text())
    assert record["timesteps"] == 2048
    rows = (out / "evaluations.csv").read_text().splitlines()
    assert [int(float(row.split(",")[0])) for row in rows[1:]] == [512, 1024, 1536, 2048]

    # the model loads where any trained agent's does
    assert main(["evaluate", "--policy", str(out / "model.zip"), "--suite", "random", "--episodes", "1",
                 "--out", str(tmp_path / "ev")]) == 0  # fmt: skip
    summary = json.loads((tmp_path / "ev" / "summary.json").read_text())
    assert summary["env_id"] == "PA10AvoidRandom-v2" and np.isfinite(summary["summary"]["episode_return"]["mean"])


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--agent", "bc"], "--agent must be one of ('ppo', 'ppo-residual', 'sac', 'td3', 'sac-residual') with "
                            "--trainer parallel, got 'bc'"),
        (["--algo", "sac"], "it does not take --algo"),
        (["--normalization", "bounds"], "it does not take --normalization"),
        (["--n-envs", "0"], "n_envs must be an integer in [1, 65536], got 0"),
    ],
)  # fmt: skip
def test_train_parallel_refuses_what_it_does_not_take_in_one_line(tmp_path, capsys, extra, expected):
    err = _one_line_error(capsys, ["train", "--trainer", "parallel", *extra, "--out", str(tmp_path / "r")])
    assert expected in err
    assert not (tmp_path / "r").exists()


def test_device_is_an_option_of_the_parallel_trainer_only(tmp_path, capsys):
    err = _one_line_error(capsys, ["train", "--device", "cpu", "--out", str(tmp_path / "r")])
    assert "--device is an option of --trainer parallel" in err


def test_a_parallel_json_given_as_config_names_the_default_run_folder_after_its_own_agent(tmp_path, monkeypatch):
    from agents.parallel.config import ParallelConfig

    config = ParallelConfig(agent="sac", env_id="PA10AvoidRandom-v2", total_steps=256, n_envs=8,
                            hyperparameters={"learning_starts": 64}, eval_every=0, eval_episodes=1)  # fmt: skip
    config.save(tmp_path / "c.json")
    monkeypatch.chdir(tmp_path)
    assert main(["train", "--trainer", "parallel", "--config", "c.json"]) == 0
    saved = json.loads((tmp_path / "runs" / "sac-parallel" / "parallel.json").read_text())
    assert saved["agent"] == "sac" and saved["total_steps"] == 256
    assert not (tmp_path / "runs" / "ppo-parallel").exists()
