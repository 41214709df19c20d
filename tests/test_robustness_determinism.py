"""Determinism: the same seed gives bitwise-identical rollouts in separate processes, and
``pa10-gym evaluate`` writes identical tables when run twice (apart from the wall-clock column)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agents.cli import main

ROOT = Path(__file__).resolve().parents[1]

#: Prints one SHA-256 over every observation, reward, termination flag and info entry of seeded
#: rollouts of every id, single (with resets) and batched (with autoreset).
ROLLOUT_SCRIPT = """
import hashlib
import sys

import gymnasium as gym
import numpy as np

import pa10_gym

digest = hashlib.sha256()


def add(*values):
    for value in values:
        digest.update(np.ascontiguousarray(np.asarray(value, dtype=np.float64)).tobytes())


seed = int(sys.argv[1])
for i, env_id in enumerate(pa10_gym.ENV_IDS):
    rng = np.random.default_rng(seed + i)
    env = gym.make(env_id)
    obs, info = env.reset(seed=seed + i)
    add(obs, info["clearance"])
    for _ in range(150):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1.2, 1.2, 7).astype(np.float32))
        add(obs, reward, terminated, truncated, info["clearance"], info["q"])
        if terminated or truncated:
            obs, info = env.reset()
            add(obs)
    vec = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point")
    obs, infos = vec.reset(seed=seed + i)
    add(obs)
    for _ in range(60):
        obs, rewards, terminated, truncated, infos = vec.step(rng.uniform(-1.2, 1.2, (4, 7)).astype(np.float32))
        add(obs, rewards, terminated, truncated, infos["clearance"])
print(digest.hexdigest())
"""


def _rollout_hash(seed: int, hash_seed: str) -> str:
    env = {**os.environ, "PYTHONHASHSEED": hash_seed}
    done = subprocess.run(
        [sys.executable, "-c", ROLLOUT_SCRIPT, str(seed)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_seeded_rollouts_are_bitwise_identical_across_processes():
    first = _rollout_hash(7, "1")
    second = _rollout_hash(7, "2")  # another string-hash seed: no dependence on set or dict order
    assert len(first) == 64
    assert first == second
    assert _rollout_hash(8, "1") != first  # the hash does see the seed


def _table(path: Path, drop: str) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert rows and drop in rows[0]
    return [{k: v for k, v in row.items() if k != drop} for row in rows]


@pytest.mark.parametrize("policy", ["dann", "qp"])
def test_evaluate_writes_identical_tables_when_run_twice(tmp_path, policy, capsys):
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        args = ["evaluate", "--policy", policy, "--suite", "moving", "--episodes", "2", "--out", str(out)]
        assert main(args) == 0
    capsys.readouterr()
    first, second = (_table(out / "episodes.csv", "compute_time_per_step") for out in outs)
    assert len(first) == 2
    assert first == second
    summaries = [json.loads((out / "summary.json").read_text()) for out in outs]
    for summary in summaries:
        summary["summary"].pop("compute_time_per_step")
    assert summaries[0] == summaries[1]
