"""The DANN's danger-zone steps per episode on a training distribution: PPO-Lagrangian's cost limit.

``info["cost"]`` is 1 on a step that ends with a link inside its obstacle's danger zone; a cost limit
``d`` lets a constrained agent spend ``d`` such steps per episode. Set from the DANN's own mean on the
training scenarios, it allows the learner as much time near the obstacles as the reference takes.

    python scripts/danger_budget.py --env-id PA10AvoidRandom-v2 --task mixed --episodes 200
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import pa10_gym
from agents.config import TrainConfig
from agents.envs.tasks import TRAINING_TASKS
from agents.envs.training_env import training_env_kwargs
from baselines.policy import CONTROLLER_NAMES, make_policy
from pa10_gym.scoring import run_vector_episodes


def danger_steps(env_id: str, task: str, episodes: int, controller: str = "dann") -> np.ndarray:
    """Steps in the danger zone of each of ``episodes`` episodes of ``controller``, ``(episodes,)``.

    The scenarios are run seed 0's training scenarios (``TrainConfig.training_seed(i, 0)``), the ones
    its agents train on, not the held-out ones.
    """
    config = TrainConfig(env_id=env_id, training_task=task, out="unused")
    seeds = [config.training_seed(i, 0) for i in range(episodes)]
    kwargs = training_env_kwargs(config)
    vec = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point", **kwargs)
    records = run_vector_episodes(vec, make_policy(controller, vec), seeds)
    vec.close()
    return np.array([record.cost[1:].sum() for record in records])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="PA10AvoidRandom-v2", choices=pa10_gym.ENV_IDS)
    parser.add_argument("--task", default="mixed", choices=TRAINING_TASKS, help="training task")
    parser.add_argument("--episodes", type=int, default=200, help="training scenarios, in [1, 4096]")
    parser.add_argument("--controller", default="dann", choices=CONTROLLER_NAMES)
    args = parser.parse_args(argv)
    if not 1 <= args.episodes <= 4096:
        print(f"danger_budget: --episodes must be in [1, 4096], got {args.episodes}", file=sys.stderr)
        return 2
    steps = danger_steps(args.env_id, args.task, args.episodes, args.controller)
    print(
        f"{args.controller} on {args.env_id} ({args.task}), {args.episodes} training scenarios: danger-zone steps "
        f"per episode mean {steps.mean():.1f}, median {np.median(steps):.1f}, "
        f"90th percentile {np.percentile(steps, 90):.1f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
