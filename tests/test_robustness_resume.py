"""A training run killed by SIGKILL and resumed with ``--resume`` ends exactly as an uninterrupted run.

The killed run and an uninterrupted run of the same configuration are compared: step and update
counts, every evaluation row (wall times aside, which are measured), every weight and optimiser
tensor of the final model, and the normalisation statistics are identical. A checkpoint holds,
beyond the model, the training envs' actions (replayed into fresh envs, which are deterministic),
the normalisation state, the replay buffer (SAC, TD3) and every random generator (torch, numpy,
Python, the action space that draws the warm-up actions of SAC/TD3).
"""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from model_tensors import assert_same_model

from agents.config import TrainConfig
from agents.models.normalizer import ObservationNormalizer
from agents.training.checkpoints import latest_checkpoint
from agents.training.loop import train
from pa10_gym.files import read_manifest

ROOT = Path(__file__).resolve().parents[1]
TOTAL = 512
EVERY = 128
OFF_POLICY = {"learning_starts": 64, "buffer_size": 1_000, "batch_size": 32}


def _config(tmp_path: Path, name: str, algo: str = "ppo", **changes) -> Path:
    hyper = {"n_steps": 32, "batch_size": 64, "n_epochs": 1} if algo == "ppo" else OFF_POLICY
    values = {
        "algo": algo,
        "mode": "scratch",
        "env_id": "PA10AvoidRandom-v1",
        "total_steps": TOTAL,
        "n_envs": 2,
        "out": str(tmp_path / name),
        "net_arch": (16,),
        "eval_every": EVERY,
        "eval_episodes": 1,
        "checkpoint_every": EVERY,
        "progress_bar": False,
        "hyperparameters": hyper,
    }
    config = TrainConfig(**{**values, **changes})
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


def _kill_when(config: Path, ready: Callable[[], bool]) -> None:
    """Start training ``config`` (resuming if it has a run), SIGKILL it once ``ready()``."""
    out = Path(TrainConfig.load(config).out)
    extra = ("--resume",) if (out / "config.json").exists() else ()
    process = subprocess.Popen(
        _train_command(config, *extra), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 120
    while not ready() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    if process.poll() is not None:
        pytest.fail(f"training ended (rc {process.returncode}) before it could be killed")
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)


def _evaluated(out: Path, steps: int) -> Callable[[], bool]:
    def ready() -> bool:
        try:
            return any(int(r["timesteps"]) >= steps for r in _rows(out))
        except (FileNotFoundError, KeyError, ValueError):
            return False

    return ready


def _assert_same_run(killed: Path, whole: Path, total: int = TOTAL) -> None:
    record, reference = (json.loads((p / "training.json").read_text()) for p in (killed, whole))
    assert record["timesteps"] == reference["timesteps"] == total
    assert record["updates"] == reference["updates"] > 0
    assert _without_wall_time(_rows(killed)) == _without_wall_time(_rows(whole))  # same rows, no duplicates
    assert_same_model(killed / "model.zip", whole / "model.zip")
    a, b = (ObservationNormalizer.load(p / "model.obs_norm.npz") for p in (killed, whole))
    assert np.array_equal(a.mean, b.mean) and np.array_equal(a.var, b.var) and a.count == b.count
    assert read_manifest(killed)["status"] == "complete"


def test_ppo_killed_at_three_points_ends_exactly_as_an_uninterrupted_run(tmp_path):
    train(TrainConfig.load(_config(tmp_path, "whole")))  # the reference, in this process
    whole = tmp_path / "whole"

    config = _config(tmp_path, "killed")
    out = tmp_path / "killed"
    checkpoints = out / "checkpoints"
    # 1: right after the first checkpoint is in place
    _kill_when(config, lambda: (checkpoints / f"step_{EVERY:09d}.zip").exists())
    assert not (out / "model.zip").exists() and read_manifest(out)["status"] == "running"
    kept = _rows(out)
    # 2: after the evaluation row of step 256, before (or just after) its checkpoint: the row is
    # written again by the resumed run, not duplicated
    _kill_when(config, _evaluated(out, 2 * EVERY))
    assert _rows(out)[: len(kept)] == kept  # nothing written before a kill is lost or rewritten
    # 3: later, after the third checkpoint
    _kill_when(config, lambda: (checkpoints / f"step_{3 * EVERY:09d}.zip").exists())
    resumed = subprocess.run(_train_command(config, "--resume"), cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    _assert_same_run(out, whole)
    assert TrainConfig.load(out / "config.json") == TrainConfig.load(config)
    invocations = json.loads((out / "training.json").read_text())["invocations"]
    assert invocations[-1]["resumed_from"].endswith(".zip")

    # --resume of the finished run changes nothing and appends no row
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    again = subprocess.run(_train_command(config, "--resume"), cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_off_policy_killed_mid_run_ends_exactly_as_an_uninterrupted_run(tmp_path, algo):
    short = {"total_steps": 3 * EVERY, "eval_every": 3 * EVERY // 2}
    train(TrainConfig.load(_config(tmp_path, "whole", algo, **short)))  # the reference, in this process
    config = _config(tmp_path, "killed", algo, **short)
    out = tmp_path / "killed"
    # after the second checkpoint: past the warm-up, with gradient steps, noise and a filled buffer
    _kill_when(config, lambda: (out / "checkpoints" / f"step_{2 * EVERY:09d}.zip").exists())
    resumed = subprocess.run(_train_command(config, "--resume"), cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    _assert_same_run(out, tmp_path / "whole", 3 * EVERY)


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
        f"step_{EVERY:09d}.state.npz",
        f"step_{EVERY:09d}.zip",
    ]
    result = train(config, resume=True)
    assert result.timesteps == 2 * EVERY
    assert latest_checkpoint(out).name == f"step_{2 * EVERY:09d}.zip"
    assert not list(out.rglob(".partial-*"))
