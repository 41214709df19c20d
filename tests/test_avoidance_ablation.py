"""``scripts/avoidance_ablation.py``: the summary of scored episodes, the variants' training envs, the cache,
and one-line refusals."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from repo_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ablation():
    return load_script("scripts/avoidance_ablation.py")


def test_summary_of_dann_episodes_matches_their_records(ablation):
    import gymnasium as gym

    from baselines.policy import make_policy
    from pa10_gym.scoring import run_vector_episodes

    venv = gym.make_vec(ablation.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    records = run_vector_episodes(venv, make_policy("dann", venv), [ablation.ABLATION_SEED + k for k in range(3)])
    dt = float(venv.unwrapped.dt)
    summary = ablation.episode_summary(records, dt)
    venv.close()
    assert summary["return_mean"] == pytest.approx(np.mean([r.rewards.sum() for r in records]))
    # every step's reward is the sum of its terms, so the terms' mean returns add up to the mean return
    assert sum(summary["terms"].values()) == pytest.approx(summary["return_mean"])
    at_3s = np.median([r.tracking_error[round(3.0 / dt)] for r in records])
    assert summary["median_error_m"]["3.0"] == pytest.approx(at_3s)


def test_variants_train_under_their_options_and_score_on_the_plain_env(ablation):
    config = ablation._config("tracking-only", seed=0, steps=1000)
    assert config.env_options == {"terminate_on_collision": False, "clearance_weight": 0.0, "collision_penalty": 0.0}
    assert config.training_task == "env" and config.agent == "ppo"
    assert ablation._config("v2", seed=0, steps=1000).env_options == {}


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "scripts/avoidance_ablation.py"), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def test_runs_caches_and_refuses_a_foreign_cache(tmp_path):
    args = ("--out", "runs", "--docs", "docs", "--steps", "4096", "--episodes", "2", "--seeds", "0",
            "--variants", "tracking-only", "--tasks", "env", "mixed")  # fmt: skip
    first = _run(*args, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    doc = (tmp_path / "docs" / "avoidance-ablation.md").read_text()
    random, moving = doc.split("## Scored on `moving`")
    # a policy trained on the static task is scored on random only, one trained on the mixed task on both
    assert "`ppo` (tracking-only, `env`)" in random and "`ppo` (tracking-only, `mixed`)" in random
    assert "`ppo` (tracking-only, `mixed`)" in moving and "`env`)" not in moving
    assert all(anchor in part for anchor in ("`zero`", "`dann`") for part in (random, moving))
    cache = tmp_path / "docs" / "avoidance-ablation" / "tracking-only-seed-0.json"
    data = json.loads(cache.read_text())
    assert data["identity"]["config"]["total_steps"] == 4096 and set(data["suites"]) == {"random"}
    mixed = json.loads((cache.parent / "tracking-only-mixed-seed-0.json").read_text())
    assert mixed["identity"]["config"]["training_task"] == "mixed" and set(mixed["suites"]) == {"random", "moving"}
    # a rerun reads the cache: no training run is needed any more
    import shutil

    shutil.rmtree(tmp_path / "runs")
    again = _run(*args, cwd=tmp_path)
    assert again.returncode == 0 and "cached" in again.stdout
    assert (tmp_path / "docs" / "avoidance-ablation.md").read_text() == doc
    # the same cache file asked for another budget: refused in one line, nothing overwritten
    other = _run(*[a if a != "4096" else "8192" for a in args], cwd=tmp_path)
    assert other.returncode == 2 and other.stderr.count("\n") == 1 and "holds another run" in other.stderr
    assert json.loads(cache.read_text())["identity"]["config"]["total_steps"] == 4096
    # a damaged cache file: refused in one line too
    cache.write_text("{not json")
    broken = _run(*args, cwd=tmp_path)
    assert broken.returncode == 2 and broken.stderr.count("\n") == 1 and "is not a result file" in broken.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--variants", "v3"), "--variants must be of"),
        (("--tasks", "moving"), "--tasks must be of"),
        (("--episodes", "0"), "--episodes must"),
    ],
)
def test_bad_options_are_one_line_errors(tmp_path, args, message):
    result = _run(*args, cwd=tmp_path)
    assert result.returncode == 2 and message in result.stderr and result.stderr.count("\n") == 1
