"""How well behaviour cloning fits the DANN on the states it was fitted on and on new scenarios.

    python scripts/bc_generalization.py --scenarios 64 256 1024 [--net 128 128] [--epochs 20]

For each number of training scenarios: collects whole DANN episodes as the ``bc`` agent does (one
env per scenario, the run-0 training seeds, expert noise 0.05 on the applied actions, clean labels)
on the training distribution (``--env-id`` with ``--task``), fits the ``bc`` agent's policy with the
project's fit (:func:`agents.methods.imitation.fit_bc`), and prints the mean absolute action error
(actions in the env's action units, [-1, 1]) on the training states and on the DANN's own states in
``--held-out`` unseen scenarios (validation seeds), beside the DANN's mean absolute action. With
``--out`` the rows are written as JSON.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

import pa10_gym
from agents.config import MAX_LAYER_WIDTH, VALIDATION_SEED, TrainConfig
from agents.envs.normalization import floored_moments
from agents.envs.tasks import TRAINING_TASKS, training_task
from agents.methods.imitation import collect, fit_bc, make_learner, make_vector_env
from agents.methods.imitation_config import BCConfig
from agents.models.normalizer import ObservationNormalizer
from baselines.policy import make_policy
from pa10_gym.files import write_json

EPISODE_STEPS = pa10_gym.MAX_EPISODE_STEPS


def _dann_states(env_id: str, task: str, seeds: list[int], noise: float, rng: np.random.Generator):
    """Whole DANN episodes of the scenarios ``seeds`` (one env each), labelled by the DANN."""
    chosen = training_task(task)
    venv = make_vector_env(env_id, len(seeds), **({} if chosen is None else {"task": chosen}))
    data = collect(venv, make_policy("dann", venv), None, EPISODE_STEPS, 1.0, rng, seeds, noise=noise)
    venv.close()
    return data


def generalization_row(
    env_id: str, task: str, scenarios: int, held_out: int, net: tuple[int, ...], epochs: int
) -> dict[str, float]:
    """Fit BC on ``scenarios`` training episodes; its action errors on them and on ``held_out`` new ones."""
    config = TrainConfig(env_id=env_id, training_task=task, n_envs=1, out="unused")
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    train = _dann_states(env_id, task, [config.training_seed(i, 0) for i in range(scenarios)], 0.05, rng)
    unseen = _dann_states(env_id, task, [VALIDATION_SEED + 900 + k for k in range(held_out)], 0.0, rng)
    normalizer = ObservationNormalizer(*floored_moments(train.observations, 0.01), float(len(train)))
    venv = make_vector_env(env_id, 1)
    policy = make_learner(venv.single_observation_space, venv.single_action_space, net, -2.0, 1e-3, 0)
    venv.close()
    fit_bc(policy, train, normalizer, BCConfig(epochs=epochs))
    row: dict[str, float] = {"scenarios": scenarios, "samples": len(train), "net": list(net), "epochs": epochs}
    for name, data in (("train", train), ("held_out", unseen)):
        with torch.no_grad():
            action, _ = policy.predict(normalizer(data.observations), deterministic=True)
        row[f"{name}_error"] = float(np.mean(np.abs(action - data.actions)))
        row[f"{name}_dann_action"] = float(np.mean(np.abs(data.actions)))
    row["ratio"] = row["held_out_error"] / row["train_error"]
    row["wall_s"] = time.perf_counter() - start
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="PA10AvoidRandom-v2", choices=pa10_gym.ENV_IDS)
    parser.add_argument("--task", default="mixed", choices=TRAINING_TASKS, help="training task")
    parser.add_argument("--scenarios", type=int, nargs="+", default=[64, 256, 1024], help="training scenarios")
    parser.add_argument("--held-out", type=int, default=64, help="unseen scenarios the held-out error is taken on")
    parser.add_argument("--net", type=int, nargs="+", default=[128, 128], help="hidden layer widths")
    parser.add_argument("--epochs", type=int, default=20, help="passes of the fit")
    parser.add_argument("--out", default=None, help="write the rows to this JSON file")
    args = parser.parse_args(argv)
    checks = [
        ("--scenarios", args.scenarios, all(1 <= s <= 4096 for s in args.scenarios), "in [1, 4096]"),
        ("--held-out", args.held_out, 1 <= args.held_out <= 1024, "in [1, 1024]"),
        ("--net", args.net, all(1 <= w <= MAX_LAYER_WIDTH for w in args.net), f"in [1, {MAX_LAYER_WIDTH}]"),
        ("--epochs", args.epochs, 1 <= args.epochs <= 1000, "in [1, 1000]"),
    ]
    for name, value, ok, expected in checks:
        if not ok:
            print(f"bc_generalization: {name} must be {expected}, got {value}", file=sys.stderr)
            return 2
    torch.set_num_threads(1)
    rows = []
    print("| training scenarios | samples | net | train error | held-out error | ratio | mean abs DANN action |")
    print("|---:|---:|---|---:|---:|---:|---:|")
    for scenarios in args.scenarios:
        row = generalization_row(args.env_id, args.task, scenarios, args.held_out, tuple(args.net), args.epochs)
        rows.append(row)
        print(
            f"| {scenarios} | {row['samples']} | {'x'.join(map(str, args.net))} | {row['train_error']:.4f} | "
            f"{row['held_out_error']:.4f} | {row['ratio']:.2f} | {row['held_out_dann_action']:.4f} |",
            flush=True,
        )
    if args.out:
        write_json(args.out, {"env_id": args.env_id, "task": args.task, "held_out": args.held_out, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
