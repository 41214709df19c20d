"""rl-zoo3 with hyperparams/: train, enjoy and record_video exactly as the README shows them."""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
from pathlib import Path

import pytest
import stable_baselines3
import yaml
from repo_scripts import load_script

import pa10_gym

ROOT = Path(__file__).resolve().parents[1]
HYPERPARAMS = ROOT / "hyperparams"


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_hyperparameter_files_cover_every_id_with_sb3_arguments(algo):
    config = yaml.safe_load((HYPERPARAMS / f"{algo}.yml").read_text())
    assert set(config) == set(pa10_gym.ENV_IDS)
    model_class = getattr(stable_baselines3, algo.upper())
    accepted = set(inspect.signature(model_class.__init__).parameters)
    zoo_only = {"n_envs", "n_timesteps", "normalize", "policy"}
    for env_id, values in config.items():
        assert set(values) - zoo_only <= accepted, env_id
        assert values["policy"] == "MlpPolicy" and values["n_timesteps"] > 0


def _zoo(tmp_path, *args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, *args], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600, check=False
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    return out


def test_rl_zoo3_train_enjoy_and_record_video(tmp_path):
    pytest.importorskip("rl_zoo3", reason="rl-zoo3 is not installed (pip install -e '.[zoo]')")
    pytest.importorskip("moviepy", reason="rl-zoo3's record_video needs moviepy")
    common = ["--algo", "ppo", "--env", "PA10Avoid-v1", "-f", "logs"]
    _zoo(
        tmp_path,
        *["-m", "rl_zoo3.train", *common, "--gym-packages", "pa10_gym"],
        *["--conf-file", str(HYPERPARAMS / "ppo.yml"), "-n", "256", "--eval-freq", "-1", "--seed", "0"],
        *["--hyperparams", "n_envs:1", "n_steps:128", "batch_size:64", "n_epochs:1"],
    )
    assert (tmp_path / "logs" / "ppo" / "PA10Avoid-v1_1" / "PA10Avoid-v1.zip").exists()
    _zoo(tmp_path, "-m", "rl_zoo3.enjoy", *common, "--gym-packages", "pa10_gym", "-n", "50", "--no-render")
    # record_video has no --gym-packages: import pa10_gym, then run it as a module.
    record = "import runpy, pa10_gym; runpy.run_module('rl_zoo3.record_video', run_name='__main__')"
    _zoo(tmp_path, "-c", record, *common, "-n", "20", "-o", "videos")
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0


def test_the_ppo_file_holds_the_tuned_values():

    from agents.config import TrainConfig

    module = load_script("scripts/write_zoo_hyperparams.py")
    source = "configs/tuned/ppo-PA10AvoidRandom-v1.json"
    tuned = TrainConfig.load(ROOT / source)
    assert (HYPERPARAMS / "ppo.yml").read_text() == module.zoo_yaml(tuned, source)
    values = yaml.safe_load((HYPERPARAMS / "ppo.yml").read_text())["PA10AvoidRandom-v1"]
    for key, value in tuned.hyperparameters.items():
        assert values[key] == value, key
    assert values["n_envs"] == tuned.n_envs
