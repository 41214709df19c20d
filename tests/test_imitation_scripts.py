"""``scripts/danger_budget.py`` (PPO-Lagrangian's cost limit) and ``scripts/bc_generalization.py``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from repo_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]


def _module(path: str):
    return load_script(path)


def test_danger_steps_count_the_cost_of_each_episode():
    import gymnasium as gym

    from baselines.policy import make_policy
    from pa10_gym.scoring import run_episode

    steps = _module("scripts/danger_budget.py").danger_steps("PA10AvoidRandom-v2", "env", 3)
    assert steps.shape == (3,)
    env = gym.make("PA10AvoidRandom-v2")
    for seed, counted in enumerate(steps):  # run 0's training seeds are 0, 1, 2
        record, _ = run_episode(env, make_policy("dann", env), seed=seed)
        inside = record.clearance.min(axis=(1, 2))[1:] < env.unwrapped.danger_distance
        assert counted == np.sum(record.cost[1:]) == np.sum(inside) > 0
    env.close()


@pytest.mark.parametrize(
    ("script", "args", "match"),
    [
        ("scripts/danger_budget.py", ["--episodes", "0"], "--episodes must be in [1, 4096], got 0"),
        ("scripts/bc_generalization.py", ["--scenarios", "0"], "--scenarios must be in [1, 4096], got [0]"),
        ("scripts/bc_generalization.py", ["--net", "0"], "--net must be in [1, 4096], got [0]"),
        ("scripts/bc_generalization.py", ["--from-json", "x.json"], "--from-json needs --doc"),
    ],
)
def test_bad_arguments_get_one_line_and_exit_code_2(script, args, match):
    done = subprocess.run([sys.executable, str(ROOT / script), *args], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and match in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_the_bc_document_is_rewritten_from_its_json(tmp_path):
    script = _module("scripts/bc_generalization.py")
    committed = json.loads((ROOT / "docs" / "results" / "bc_generalization.json").read_text())
    assert (ROOT / "docs" / "imitation.md").read_text() == script.document(committed)
    stranger = tmp_path / "stranger.json"
    stranger.write_text(json.dumps({"rows": [{"scenarios": 1}]}))
    assert script.main(["--from-json", str(stranger), "--doc", str(tmp_path / "doc.md")]) == 2
    assert not (tmp_path / "doc.md").exists()
