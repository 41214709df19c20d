"""Inputs that cannot exhaust the machine, and bad files that are one line, not a traceback (issue 23, cases 8 and 9).

Every count, size and depth a user can pass has a cap sized from what a 24 GiB machine holds
(``docs/robustness.md`` lists them); every file is read as untrusted data, and a value out of its
range is a one-line error naming the file and the entry, exit status 2.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the env ids)
from agents.cli import main
from agents.config import MAX_EVAL_EPISODES, MAX_TOTAL_STEPS, TrainConfig
from agents.evaluation import MAX_EPISODES, evaluate_policy
from agents.models.archive import ModelLoadError
from agents.models.normalizer import ObservationNormalizer
from agents.training.build import normalized_training_env
from agents.training.checkpoints import latest_checkpoint, read_training_state
from agents.training.loop import train
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import MAX_CONFIG_BYTES, MAX_CONFIG_DEPTH, read_config_file

#: A 64-step PPO run in one env with a checkpoint every 32 steps.
TINY = {
    "total_steps": 64,
    "n_envs": 1,
    "net_arch": (8,),
    "eval_every": 0,
    "eval_episodes": 1,
    "checkpoint_every": 32,
    "progress_bar": False,
    "hyperparameters": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
}


def _one_line_error(capsys, argv: list[str], *fragments: str) -> str:
    """Run ``pa10-gym argv``; it must exit with 2 and one line on stderr holding every fragment."""
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse's errors (one line, see agents.cli._OneLineErrors)
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pa10-gym: error: ") and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in err, err
    return err


# --- counts ---------------------------------------------------------------------------------------
def test_evaluate_episodes_are_capped_before_anything_is_computed_or_written(tmp_path, capsys):
    """``evaluate --episodes 10**12`` held 6.6 GB after 2 minutes; now it is refused at once."""
    out = tmp_path / "eval"
    _one_line_error(capsys, ["evaluate", "--policy", "zero", "--episodes", str(10**12), "--out", str(out)],
                    f"argument --episodes: must be at most {MAX_EPISODES} (cap), got 1000000000000")  # fmt: skip
    assert not out.exists()
    with pytest.raises(ConfigurationError, match=rf"episodes must be at most {MAX_EPISODES} \(cap\)"):
        evaluate_policy("zero", "random", 10**12)


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--eval-episodes", 10**12, f"eval_episodes must be at most {MAX_EVAL_EPISODES} (cap), got 1000000000000"),
        ("--total-steps", 10**12, f"total_steps must be at most {MAX_TOTAL_STEPS} (cap), got 1000000000000"),
        ("--total-steps", 10**400, "total_steps must be at most 100000000 (cap), got an integer of 401 digits"),
        ("--eval-every", 10**12, f"eval_every must be at most {MAX_TOTAL_STEPS} (cap)"),
        ("--checkpoint-every", 10**12, f"checkpoint_every must be at most {MAX_TOTAL_STEPS} (cap)"),
        ("--residual-scale", "1e400", "residual_scale must be a number in [1e-06, 1.0], got inf"),
    ],
)
def test_train_counts_are_capped_before_the_run_folder_is_touched(tmp_path, capsys, option, value, message):
    out = tmp_path / "run"
    _one_line_error(capsys, ["train", option, str(value), "--out", str(out)], message)
    assert not out.exists()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"hyperparameters": {"n_epochs": 10**9}}, r"hyperparameters\['n_epochs'\] must be at most 10000 \(cap\)"),
        ({"hyperparameters": {"n_steps": 100_000}, "n_envs": 1024}, r"n_steps \* n_envs .* at most 10000000 \(cap\)"),
        ({"algo": "sac", "hyperparameters": {"gradient_steps": 10**9}}, r"\['gradient_steps'\] must be at most 10000"),
        ({"hyperparameters": {"learning_rate": 1e300}}, r"\['learning_rate'\] must be a finite number > 0 and <= 1"),
        ({"hyperparameters": {"max_grad_norm": 1e300}}, r"\['max_grad_norm'\] must be .* <= 1e\+06, got 1e\+300"),
        ({"hyperparameters": {"clip_range": 10**400}}, r"\['clip_range'\] .* got an integer of 401 digits"),
        ({"std_floor": 1e300}, r"std_floor must be at most 1e\+06, got 1e\+300"),
        ({"agent": "ppo-lagrangian", "agent_options": {"cost_limit": 1e300}}, r"\['cost_limit'\] must be a finite"),
        ({"agent": "ppo-lagrangian", "agent_options": {"cost_value_arch": [10**6]}}, r"at most 4096 wide \(cap\)"),
        ({"agent": "ppo-bc", "agent_options": {"steps": 10**9}}, r"agent_options\['steps'\] must be at most"),
        ({"agent": "ppo-bc", "agent_options": {"steps": 10**6}, "n_envs": 64}, r"\['steps'\] \* n_envs .* \(cap\)"),
        ({"agent": "bc", "total_steps": 10**8}, r"total_steps of agent 'bc' .* at most 10000000 \(cap\)"),
        ({"agent": "dagger", "agent_options": {"epochs": 10**9}}, r"agent_options\['epochs'\] must be at most 10000"),
    ],
)
def test_sizes_in_a_configuration_are_capped(changes, message):
    values = {**changes}
    agent = values.pop("agent", None)
    with pytest.raises(ConfigurationError, match=message):
        if agent is None:
            TrainConfig(**values)
        else:
            TrainConfig.for_agent(agent, **values)


# --- configuration files --------------------------------------------------------------------------
def _nested(depth: int, syntax: str) -> str:
    return ("a = " if syntax == "toml" else "") + "[" * depth + "]" * depth + "\n"


@pytest.mark.parametrize("syntax", ["json", "toml"])
def test_configuration_files_are_capped_in_size_depth_and_numbers(tmp_path, syntax):
    path = tmp_path / f"config.{syntax}"
    for depth in (MAX_CONFIG_DEPTH + 1, 100_000):  # beyond the cap; beyond Python's recursion limit
        path.write_text(_nested(depth, syntax))
        with pytest.raises(ConfigurationError, match=rf"^test file {path} nests deeper than {MAX_CONFIG_DEPTH} levels"):
            read_config_file(path, "test file", syntax)
    path.write_text(_nested(MAX_CONFIG_DEPTH - 1, syntax))
    read_config_file(path, "test file", syntax)
    path.write_text(" " * MAX_CONFIG_BYTES + ("{}" if syntax == "json" else "a = 1"))
    with pytest.raises(ConfigurationError, match=f"over the cap of {MAX_CONFIG_BYTES} bytes"):
        read_config_file(path, "test file", syntax)
    for text, where in (
        ('{"x": {"y": 1%s}}' % ("0" * 400), "x.y an integer of 401 digits"),
        ('{"x": [1, NaN]}', "x[1] the non-finite number nan"),
        ('{"x": 1e400}', "x the non-finite number inf"),
    ):
        if syntax == "toml":
            text = text.replace('{"x": {"y": ', "[x]\ny = ").replace('{"x": [1, NaN]}', "x = [1, nan]")
            text = text.replace('{"x": 1e400}', "x = 1e400").rstrip("}")
        path.write_text(text)
        with pytest.raises(ConfigurationError, match="^" + re.escape(f"test file {path} holds at {where}")):
            read_config_file(path, "test file", syntax)


def test_hostile_configuration_files_are_one_line_errors_naming_file_and_field(tmp_path, capsys):
    """``--config /dev/zero`` hung, deep nesting was a RecursionError, a 400-digit integer an OverflowError."""
    _one_line_error(capsys, ["train", "--config", "/dev/zero", "--out", str(tmp_path / "a")],
                    "configuration file /dev/zero is over the cap of 1048576 bytes")  # fmt: skip
    deep = tmp_path / "deep.json"
    deep.write_text(_nested(100_000, "json"))
    _one_line_error(capsys, ["train", "--config", str(deep)], f"{deep} nests deeper than 32 levels")
    big = tmp_path / "big.json"
    big.write_text('{"residual_scale": 1%s}' % ("0" * 400))
    _one_line_error(capsys, ["train", "--config", str(big)], f"{big} holds at residual_scale an integer of 401 digits")
    lr = tmp_path / "lr.json"
    lr.write_text(json.dumps({"hyperparameters": {"learning_rate": 1e300}, "out": str(tmp_path / "lr")}))
    _one_line_error(capsys, ["train", "--config", str(lr)], "hyperparameters['learning_rate'] must be a finite")
    assert not (tmp_path / "lr").exists()
    gain = tmp_path / "gain.json"
    gain.write_text('{"policy": "dann", "formulation": {"feedback_gain": 1%s}}' % ("0" * 400))
    _one_line_error(capsys, ["rollout", "--policy", str(gain), "--out", str(tmp_path / "r")],
                    f"{gain} holds at formulation.feedback_gain an integer of 401 digits")  # fmt: skip
    study = tmp_path / "study.toml"
    study.write_text(_nested(100_000, "toml"))
    _one_line_error(capsys, ["study", "--config", str(study), "--out", str(tmp_path / "s"), "--docs", str(tmp_path)],
                    f"study config {study} nests deeper than 32 levels")  # fmt: skip


def test_library_values_beyond_float_range_are_configuration_errors():
    """The same values given in code, not in a file: no OverflowError."""
    with pytest.raises(ConfigurationError, match=r"residual_scale must be a number in .* integer of 401 digits"):
        TrainConfig(residual_scale=10**400)
    with pytest.raises(ConfigurationError, match=r"std_floor must be a finite number > 0, got an integer of 401"):
        TrainConfig(std_floor=10**400)


# --- a run folder's files -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def run(tmp_path_factory) -> TrainConfig:
    config = TrainConfig(**TINY, out=str(tmp_path_factory.mktemp("runs") / "ppo"))
    train(config)
    return config


def _copy(run: TrainConfig, tmp_path: Path) -> Path:
    """A copy of the finished run, its configuration's ``out`` the copy (so ``--resume`` takes it)."""
    folder = tmp_path / "copy"
    shutil.copytree(run.out, folder)
    run.with_overrides(out=str(folder)).save(folder / "config.json")
    return folder


def _state(folder: Path) -> tuple[Path, dict[str, np.ndarray]]:
    checkpoint = latest_checkpoint(folder)
    path = checkpoint.with_name(f"{checkpoint.stem}.state.npz")
    with np.load(path) as data:
        return path, {k: data[k] for k in data.files}


def _resume(folder: Path) -> list[str]:
    return ["train", "--resume", "--out", str(folder), "--total-steps", "96", "--no-progress-bar"]


def test_a_forged_action_log_is_refused_before_any_replay(run, tmp_path, capsys):
    """A checkpoint at 64 steps with a 20,000-step action log (17.6 s of replay before): refused from its size."""
    folder = _copy(run, tmp_path)
    path, state = _state(folder)
    assert state["actions"].shape == (64, 1, 7)
    np.savez(path, **{**state, "actions": np.zeros((20_000, 1, 7), np.float32)})
    _one_line_error(capsys, _resume(folder), f"{path}: entry 'actions' decompresses to 560128 bytes, over the cap")
    np.savez(path, **{**state, "actions": np.zeros((32, 1, 7))})  # within the byte cap, but not 64 steps
    config = TrainConfig.load(folder / "config.json")
    with pytest.raises(ModelLoadError, match=r"actions must have shape \(64, 1, 7\) .* \(32 batches of actions for 64"):
        read_training_state(latest_checkpoint(folder), config, normalized_training_env(config))  # restore: then replay
    _one_line_error(capsys, _resume(folder), f"checkpoint state {path}: actions must have shape (64, 1, 7)")
    beyond = latest_checkpoint(folder).with_name("step_999999999.zip")
    for source in sorted(folder.glob("checkpoints/step_000000064.*")):
        shutil.copy(source, source.with_name(source.name.replace("000000064", "999999999")))
    _one_line_error(capsys, _resume(folder), f"checkpoint {beyond} is at 999999999 env steps", "at most 100000000")


@pytest.mark.parametrize(
    ("entry", "value", "message"),
    [
        ("rng_torch", np.zeros(10, np.uint8), r"rng_torch must have shape \(5056,\)"),
        ("rng_numpy_keys", np.full(624, 2**40, np.int64), "rng_numpy_keys, rng_numpy_scalars is not a generator state"),
        ("rng_python", np.zeros(3, np.uint64), "rng_python, rng_python_gauss is not a generator state"),
        ("rng_action_space", np.array("{not json"), "rng_action_space is not a generator state"),
        ("rng_action_space", np.array('{"state": 3}'), "rng_action_space is not a generator state"),
        ("returns", np.array([np.nan]), "returns must be finite"),
        ("old_obs", np.zeros((1, 3)), r"old_obs must have shape \(1, 107\)"),
        ("ret_var", np.array(-1.0), "ret_var and ret_count must be >= 0"),
        ("last_obs", np.array([{"x": 1}], dtype=object), "entry 'last_obs' is not a plain array"),
    ],
)
def test_a_damaged_checkpoint_state_names_its_file_and_entry(run, tmp_path, capsys, entry, value, message):
    """Object arrays or a wrong generator state in ``state.npz`` were tracebacks (torch, numpy, json)."""
    folder = _copy(run, tmp_path)
    path, state = _state(folder)
    np.savez(path, **{**state, entry: value})
    err = _one_line_error(capsys, _resume(folder), str(path))
    assert re.search(message, err), err


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"var": np.full(107, np.nan)}, r"var must be finite and >= 0, got nan at index 0 \(107 of 107 entries\)"),
        ({"var": -np.ones(107)}, r"var must be finite and >= 0, got -1.0 at index 0 \(107 of 107 entries\)"),
        ({"mean": np.r_[np.zeros(106), np.inf]}, r"mean must be finite, got inf at index 106 \(1 of 107 entries\)"),
        ({"count": np.nan}, r"count must be finite and >= 0, got nan"),
        ({"clip": 0.0}, r"clip must be in \(0, 1e\+06\], got 0.0"),
        ({"epsilon": -1e-8}, r"epsilon must be in \(0, 1\], got -1e-08"),
        ({"mean": np.array("text")}, r"mean must be a 1-D real array, got <U4 \(\)"),
        ({"count": np.ones(3)}, r"count must be a real scalar, got float64 \(3,\)"),
    ],
)
def test_observation_statistics_out_of_range_name_the_file_and_the_entry(run, tmp_path, capsys, changes, message):
    folder = _copy(run, tmp_path)
    stats = folder / "model.obs_norm.npz"
    with np.load(stats) as data:
        saved = {k: data[k] for k in data.files}
    np.savez(stats, **{**saved, **changes})
    with pytest.raises(ModelLoadError, match=rf"^observation statistics {stats}: {message}$"):
        ObservationNormalizer.load(stats)
    argv = ["evaluate", "--policy", str(folder / "model.zip"), "--episodes", "1", "--out", str(tmp_path / "e")]
    _one_line_error(capsys, argv, f"observation statistics {stats}:")


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("evaluations.csv", "timesteps,wall_time_s\n64,1e400\n", "learning curve {}: line 2 must hold an integer"),
        ("evaluations.csv", "timesteps,wall_time_s\nmany,1\n", "learning curve {}: line 2 must hold an integer"),
        ("evaluations.csv", "timesteps\n" + "x" * 200_000 + "\n", "learning curve {} is not a CSV table"),
        ("training.json", '{"timesteps": "64", "wall_time_s": 1.0}', "run record {}: timesteps must be an integer"),
        ("training.json", "[" * 100 + "]" * 100, "run record {} nests deeper than 32 levels"),
        ("manifest.json", '{"status": "complete", "x": NaN}', "manifest {} holds at x the non-finite number nan"),
    ],
)
def test_the_files_a_resume_reads_back_are_checked(run, tmp_path, capsys, name, content, message):
    folder = _copy(run, tmp_path)
    (folder / name).write_text(content)
    _one_line_error(capsys, _resume(folder), message.format(folder / name))
