"""``--resume`` of BC, DAgger and PPO-Lagrangian: a run stopped after a checkpoint ends exactly as an uninterrupted one.

Each run is stopped in this process right after one of its checkpoints (the exception stands for
the process being killed there: everything after the checkpoint is lost), resumed, and compared
with an uninterrupted run of the same configuration: every tensor of the final model zip
(weights and optimiser states) bitwise, the observation statistics, the evaluation rows (wall
times aside) and, for imitation, every epoch's loss.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from model_tensors import assert_same_model

import agents.methods.imitation as imitation
import agents.training.loop as loop
from agents.cli import main
from agents.config import TrainConfig
from agents.training.checkpoints import latest_checkpoint, method_state_path
from agents.training.loop import train
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import read_manifest

ROOT = Path(__file__).resolve().parents[1]
#: One episode (1000 steps) per env and round: whole episodes of the DANN as the expert.
IMITATION = {
    "bc": {"total_steps": 2_000, "agent_options": {"epochs": 2, "batch_size": 256}},
    "dagger": {"total_steps": 4_000, "agent_options": {"epochs": 2, "batch_size": 256, "rounds": 2}},
}


def _config(tmp_path: Path, agent: str, name: str, **changes) -> TrainConfig:
    values = {
        "env_id": "PA10AvoidRandom-v1",
        "n_envs": 2,
        "net_arch": (16,),
        "out": str(tmp_path / name),
        "eval_every": 0,
        "eval_episodes": 1,
        "progress_bar": False,
        **changes,
    }
    return TrainConfig.for_agent(agent, **values)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The uninterrupted run of an imitation agent (trained once per module), as a function of the agent."""
    runs = {}

    def run(agent: str):
        if agent not in runs:
            runs[agent] = train(_config(tmp_path_factory.mktemp(agent), agent, "whole", **IMITATION[agent]))
        return runs[agent]

    return run


class _Killed(Exception):
    """Stands for the process being killed right after a checkpoint."""


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "evaluations.csv").open(newline="") as handle:
        return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(handle)]


def _assert_same_run(resumed: Path, whole: Path) -> None:
    assert_same_model(resumed / "model.zip", whole / "model.zip")
    a, b = (np.load(p / "model.obs_norm.npz") for p in (resumed, whole))
    assert all(np.array_equal(a[k], b[k]) for k in b.files)
    assert _rows(resumed) == _rows(whole)
    assert read_manifest(resumed)["status"] == "complete"


def _stop_after_progress(monkeypatch, calls: int) -> None:
    """Make the imitation run raise right after its ``calls``-th checkpoint is on disk."""
    real = imitation.save_progress
    count = [0]

    def saving(*args, **kwargs):
        real(*args, **kwargs)
        count[0] += 1
        if count[0] == calls:
            raise _Killed

    monkeypatch.setattr(imitation, "save_progress", saving)


@pytest.mark.parametrize(
    ("agent", "stops"),
    [
        ("bc", [1, 1]),  # after the collection; then after the first epoch (optimiser and minibatch order)
        # after round 0's first epoch; then (round 0's envs replayed, round 1 collected) after round 1's first
        ("dagger", [2, 3]),
    ],
)
def test_imitation_stopped_after_checkpoints_ends_as_the_uninterrupted_run(
    tmp_path, monkeypatch, uninterrupted, agent, stops
):
    whole = uninterrupted(agent)
    config = _config(tmp_path, agent, "stopped", **IMITATION[agent])
    out = Path(config.out)
    for index, calls in enumerate(stops):
        _stop_after_progress(monkeypatch, calls)
        with pytest.raises(_Killed):
            train(config, resume=index > 0)
        monkeypatch.undo()
        assert not (out / "model.zip").exists() and read_manifest(out)["status"] == "running"
    result = train(config, resume=True)
    assert result.timesteps == whole.timesteps
    _assert_same_run(out, Path(whole.model_path).parent)
    record, reference = (json.loads((p / "training.json").read_text()) for p in (out, whole.model_path.parent))
    assert record["losses"] == reference["losses"] and record["betas"] == reference["betas"]
    assert len(record["losses"]) == IMITATION[agent]["agent_options"].get("rounds", 1)
    assert record["invocations"][-1]["resumed_from"].endswith("imitation.npz")


def test_bc_resumed_on_the_command_line_and_its_errors(tmp_path, monkeypatch, uninterrupted, capsys):
    """``python -m agents.cli train --agent bc --out OUT --resume`` continues the stopped run; refusals are one line."""
    whole = uninterrupted("bc")
    config = _config(tmp_path, "bc", "stopped", **IMITATION["bc"])
    _stop_after_progress(monkeypatch, 3)  # after the fit's last epoch, before the model is saved
    with pytest.raises(_Killed):
        train(config)
    monkeypatch.undo()
    arguments = ["train", "--agent", "bc", "--out", config.out, "--resume"]
    assert main([*arguments, "--total-steps", "4000"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "must keep total_steps (it sets the data of every round)" in err, err
    command = [sys.executable, "-m", "agents.cli", *arguments]
    resumed = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    _assert_same_run(Path(config.out), whole.model_path.parent)
    again = train(config, resume=True)  # a finished run: nothing changes
    assert again.timesteps == json.loads((Path(config.out) / "training.json").read_text())["timesteps"]
    fresh = _config(tmp_path, "bc", "fresh", **IMITATION["bc"], checkpoint_every=0)
    _stop_after_progress(monkeypatch, 1)
    train(fresh)  # no checkpoints: the run never calls save_progress
    (Path(fresh.out) / "manifest.json").unlink()  # as if it had been killed before the end
    with pytest.raises(ConfigurationError, match="--resume needs a checkpoint"):
        train(fresh, resume=True)


def test_tampered_imitation_progress_is_refused_naming_the_entry(tmp_path, monkeypatch):
    config = _config(tmp_path, "bc", "stopped", **IMITATION["bc"])
    _stop_after_progress(monkeypatch, 2)
    with pytest.raises(_Killed):
        train(config)
    monkeypatch.undo()
    state = Path(config.out) / "checkpoints" / imitation.IMITATION_STATE
    arrays = dict(np.load(state))
    arrays["loss_counts"] = np.array([5])
    np.savez(state, **arrays)
    with pytest.raises(ConfigurationError, match="loss_counts must be 2"):
        train(config, resume=True)


def _lagrangian(tmp_path: Path, name: str) -> TrainConfig:
    """One env: its first episode (1000 steps) ends at step 1000, so the multiplier moves off its initial 1 there."""
    return _config(
        tmp_path,
        "ppo-lagrangian",
        name,
        total_steps=1_536,
        n_envs=1,
        checkpoint_every=256,
        hyperparameters={"n_steps": 128, "batch_size": 128, "n_epochs": 1},
        agent_options={"initial_multiplier": 1.0, "multiplier_lr": 0.01, "cost_value_batch": 64},
    )


def test_ppo_lagrangian_stopped_mid_run_ends_as_the_uninterrupted_run(tmp_path, monkeypatch):
    train(_lagrangian(tmp_path, "whole"))
    config = _lagrangian(tmp_path, "stopped")
    out = Path(config.out)
    real = loop.save_checkpoint

    def saving(model, config, path, *args, **kwargs):
        real(model, config, path, *args, **kwargs)
        if Path(path).name == "step_000001024.zip":  # after the update that follows the first episode's end
            raise _Killed

    monkeypatch.setattr(loop, "save_checkpoint", saving)
    with pytest.raises(_Killed):
        train(config)
    monkeypatch.undo()
    checkpoint = latest_checkpoint(out)
    assert checkpoint.name == "step_000001024.zip" and method_state_path(checkpoint, "lagrangian").is_file()
    state = np.load(method_state_path(checkpoint, "lagrangian"))
    assert float(state["multiplier"]) != 1.0 and len(state["history"]) == 1  # an update: state that matters
    assert len(list((out / "checkpoints").glob("*.lagrangian.npz"))) <= 2  # older ones removed
    result = train(config, resume=True)
    assert result.timesteps == config.total_steps
    _assert_same_run(out, tmp_path / "whole")
    assert len(_rows(out)) == 1 and float(_rows(out)[0]["lagrange_multiplier"]) != 1.0

    method_state_path(latest_checkpoint(out), "lagrangian").unlink()
    longer = config.with_overrides(total_steps=2_048)
    with pytest.raises(ConfigurationError, match=r"lagrangian state .*does not exist"):
        train(longer, resume=True)
