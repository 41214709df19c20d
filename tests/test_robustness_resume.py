"""A training run killed mid-way resumes with ``--resume`` and keeps the logs written before the kill.

The killed run and an uninterrupted run of the same configuration are compared: the evaluation
schedule, the final step count and every evaluation row written before the kill are identical;
the rows after the resume are not required to be (the checkpoint holds the weights, optimiser and
normalisation statistics but not the generators of torch and of the env, and the training envs
restart their episodes at the resume), and wall times never are.
"""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agents.config import TrainConfig
from agents.models import ObservationNormalizer
from agents.training import latest_checkpoint, train

ROOT = Path(__file__).resolve().parents[1]
TOTAL = 512
EVERY = 128


def _config(tmp_path: Path, name: str) -> Path:
    config = TrainConfig(
        algo="ppo",
        mode="scratch",
        env_id="PA10AvoidRandom-v1",
        total_steps=TOTAL,
        n_envs=2,
        out=str(tmp_path / name),
        net_arch=(16,),
        eval_every=EVERY,
        eval_episodes=1,
        checkpoint_every=EVERY,
        progress_bar=False,
        hyperparameters={"n_steps": 32, "batch_size": 64, "n_epochs": 1},
    )
    path = tmp_path / f"{name}.json"
    config.save(path)
    return path


def _train_command(config: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "agents.cli", "train", "--config", str(config), *extra]


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "evaluations.csv").open(newline="") as handle:
        return list(csv.DictReader(handle))


def _without_wall_time(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in rows]


def test_a_killed_run_resumes_and_keeps_its_earlier_logs(tmp_path):
    reference = _config(tmp_path, "whole")
    subprocess.run(_train_command(reference), cwd=ROOT, check=True, capture_output=True, timeout=300)
    whole = _rows(tmp_path / "whole")

    killed_config = _config(tmp_path, "killed")
    out = tmp_path / "killed"
    process = subprocess.Popen(
        _train_command(killed_config), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    first = out / "checkpoints" / f"step_{EVERY:09d}.zip"  # renamed into place last, once complete
    deadline = time.monotonic() + 240
    while not first.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    if process.poll() is not None:
        pytest.fail(f"training ended (rc {process.returncode}) before it could be killed at its first checkpoint")
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    assert not (out / "model.zip").exists() and not (out / "training.json").exists()
    before = _rows(out)
    tb_before = sorted(p.relative_to(out) for p in (out / "tb").rglob("*") if p.is_file())
    assert before and int(before[-1]["timesteps"]) < TOTAL

    resumed = subprocess.run(
        _train_command(killed_config, "--resume"), cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert resumed.returncode == 0, resumed.stderr
    after = _rows(out)
    assert after[: len(before)] == before  # nothing written before the kill is lost or rewritten
    assert [r["timesteps"] for r in after] == [r["timesteps"] for r in whole]  # same schedule, no duplicates
    assert _without_wall_time(before) == _without_wall_time(whole[: len(before)])  # same run up to the kill
    assert set(tb_before) <= {p.relative_to(out) for p in (out / "tb").rglob("*") if p.is_file()}
    record = json.loads((out / "training.json").read_text())
    assert record["timesteps"] == TOTAL == json.loads((tmp_path / "whole" / "training.json").read_text())["timesteps"]
    assert record["invocations"][-1]["resumed_from"].endswith(".zip")
    assert TrainConfig.load(out / "config.json") == TrainConfig.load(killed_config)


class _Killed(Exception):
    """Stands for the process dying in the middle of a checkpoint save."""


def test_a_run_killed_during_a_checkpoint_save_resumes_from_the_last_complete_one(tmp_path, monkeypatch):
    config = TrainConfig.load(_config(tmp_path, "mid-save")).with_overrides(eval_every=0, total_steps=2 * EVERY)
    out = Path(config.out)
    real_save = ObservationNormalizer.save
    calls = []

    def dying_save(self, path):
        calls.append(path)
        if len(calls) == 2:  # dies before writing the statistics of the second checkpoint
            raise _Killed
        real_save(self, path)

    monkeypatch.setattr(ObservationNormalizer, "save", dying_save)
    with pytest.raises(_Killed):
        train(config)
    monkeypatch.setattr(ObservationNormalizer, "save", real_save)
    assert latest_checkpoint(out).name == f"step_{EVERY:09d}.zip"  # the interrupted one is not visible
    assert sorted(p.name for p in (out / "checkpoints").glob("step_*")) == [
        f"step_{EVERY:09d}.obs_norm.npz",
        f"step_{EVERY:09d}.zip",
    ]
    result = train(config, resume=True)
    assert result.timesteps == 2 * EVERY
    assert latest_checkpoint(out).name == f"step_{2 * EVERY:09d}.zip"
    assert not list(out.rglob(".partial-*"))
