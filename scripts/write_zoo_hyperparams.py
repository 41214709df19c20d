"""Write rl-zoo3's hyper-parameter file for PPO from a tuned configuration of ``pa10-gym tune``.

    python scripts/write_zoo_hyperparams.py configs/tuned/ppo-PA10AvoidRandom-v1.json hyperparams/ppo.yml

The file holds one entry per env id of :data:`pa10_gym.ENV_IDS`, all with the tuned values
(``python -m rl_zoo3.train --algo ppo --env ID --conf-file hyperparams/ppo.yml``). rl-zoo3 trains
its own ``DummyVecEnv`` of single envs and normalises with plain ``VecNormalize`` (no floor on
the observation scale), so its runs are not the project's ``pa10-gym train`` runs; the values are.
``tests/test_interop_zoo.py`` checks that the committed file is this script's output.
"""

from __future__ import annotations

import sys
from pathlib import Path

from agents.config import TrainConfig
from pa10_gym import ENV_IDS
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_text

#: PPO hyper-parameters in the order rl-zoo3's own files list them.
_ORDER = ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "ent_coef",
          "max_grad_norm")  # fmt: skip


def zoo_yaml(config: TrainConfig, source: str) -> str:
    """rl-zoo3's YAML for the PPO configuration ``config`` (read from ``source``), one entry per env id.

    Raises:
        ConfigurationError: if ``config`` is not a PPO configuration.
    """
    if config.algo != "ppo":
        raise ConfigurationError(f"config algo must be 'ppo', got {config.algo!r}")
    hyper = config.hyperparameters
    kwargs = f"dict(net_arch={list(config.net_arch)}, log_std_init={config.log_std_init!r})"
    lines = [
        "# PPO for the pa10-gym ids, in rl-zoo3's format (python -m rl_zoo3.train --algo ppo --env ID",
        "# --conf-file hyperparams/ppo.yml). The tuned values of",
        f"# {source}, written by",
        f"#   python scripts/write_zoo_hyperparams.py {source} hyperparams/ppo.yml",
        "# Episodes are 1000 steps of dt = 0.01 s.",
        f"{ENV_IDS[0]}: &pa10-ppo",
        f"  n_envs: {config.n_envs}",
        f"  n_timesteps: !!float {float(config.total_steps):.0e}".replace("e+0", "e"),
        "  policy: 'MlpPolicy'",
        "  normalize: \"{'norm_obs': True, 'norm_reward': True}\"",
    ]
    lines += [f"  {key}: {hyper[key]!r}" for key in _ORDER if key in hyper]
    lines.append(f'  policy_kwargs: "{kwargs}"')
    for env_id in ENV_IDS[1:]:
        lines += ["", f"{env_id}:", "  <<: *pa10-ppo"]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: write_zoo_hyperparams.py TUNED_CONFIG.json OUT.yml", file=sys.stderr)
        return 2
    try:
        config = TrainConfig.load(argv[0])
        write_text(Path(argv[1]), zoo_yaml(config, argv[0]))
    except ConfigurationError as error:
        print(f"write_zoo_hyperparams: error: {error}", file=sys.stderr)
        return 2
    print(f"wrote {argv[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
