"""How well behaviour cloning fits the DANN on the states it was fitted on and on new scenarios.

    python scripts/bc_generalization.py [--envs 64] [--steps 500] [--epochs 20]

Collects DANN data as the ``bc`` agent does (``--envs`` envs of ``PA10AvoidRandom-v1``, ``--steps``
steps each, expert noise 0.05, clean labels), fits the ``bc`` agent's policy (128 x 128, the
project's fit, :func:`agents.methods.imitation.fit_bc`), and prints the mean absolute action error
(actions as fractions of the joint velocity limits) on the training states and on the DANN's
own states in unseen scenarios, beside the DANN's mean absolute action.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from agents.envs.normalization import floored_moments
from agents.methods.imitation import collect, fit_bc, make_learner, make_vector_env
from agents.methods.imitation_config import BCConfig
from agents.models.normalizer import ObservationNormalizer
from baselines.policy import make_policy


def main(argv: list[str] | None = None) -> None:
    """Fit BC on ``--envs`` x ``--steps`` DANN transitions; print its action error on them and on unseen scenarios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=64, help="envs (scenarios) of the training data")
    parser.add_argument("--steps", type=int, default=500, help="steps per env of the training data")
    parser.add_argument("--epochs", type=int, default=20, help="passes of the fit")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    venv = make_vector_env("PA10AvoidRandom-v1", args.envs)
    expert = make_policy("dann", venv)
    rng = np.random.default_rng(0)
    train = collect(venv, expert, None, args.steps, 1.0, rng, list(range(args.envs)), noise=0.05)
    held_out = collect(venv, expert, None, 300, 1.0, rng, [10_000 + i for i in range(args.envs)])
    normalizer = ObservationNormalizer(*floored_moments(train.observations, 0.01), float(len(train)))
    policy = make_learner(venv.single_observation_space, venv.single_action_space, (128, 128), -2.0, 1e-3, 0)
    fit_bc(policy, train, normalizer, BCConfig(epochs=args.epochs))
    for name, data in (("training states", train), ("unseen scenarios", held_out)):
        with torch.no_grad():
            action, _ = policy.predict(normalizer(data.observations), deterministic=True)
        error = float(np.mean(np.abs(action - data.actions)))
        print(
            f"{name}: {len(data)} states, mean |BC - DANN| {error:.4f}, mean |DANN| {np.mean(np.abs(data.actions)):.4f}"
        )


if __name__ == "__main__":
    main()
