"""A run's model and training env: built fresh, started from imitation, or seen as a policy while it trains."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

from agents.config import TrainConfig
from agents.envs.training_env import base_policy_of, make_training_env, training_env_kwargs
from agents.models.algorithms import action_noise, algorithm_class, policy_kwargs
from agents.models.normalizer import ObservationNormalizer
from agents.models.policy import AgentPolicy, applied_normalizer
from agents.training.checkpoints import action_log

__all__ = ["build_model", "imitate", "live_policy", "normalized_training_env", "start_from_imitation"]


def _shrink_last_layer(model, config: TrainConfig) -> None:
    """Scale the policy's last layer so that the initial residual is near zero."""
    import torch

    factor = config.residual_init_scale
    with torch.no_grad():
        if config.algo == "ppo":
            layers = [model.policy.action_net]
        elif config.algo == "sac":
            layers = [model.policy.actor.mu]
        else:
            layers = [[m for m in model.policy.actor.mu if isinstance(m, torch.nn.Linear)][-1]]
        for layer in layers:
            layer.weight.mul_(factor)
            layer.bias.zero_()
        if config.algo == "td3":
            model.policy.actor_target.load_state_dict(model.policy.actor.state_dict())


def build_model(config: TrainConfig, venv):
    """A fresh stable-baselines3 model of ``config`` on ``venv`` (residual: last layer shrunk)."""
    cls = algorithm_class(config.algo)
    kwargs = config.algorithm_kwargs()
    if config.algo == "td3":
        kwargs["action_noise"] = action_noise(config, venv.action_space)
    if config.method == "sac-residual":
        from agents.methods.residual_sac import ResidualSAC

        cls = ResidualSAC
        kwargs["burn_in_steps"] = config.agent_options["burn_in_steps"]
        kwargs["warmup_noise"] = config.agent_options["warmup_noise"]
    model = cls(
        "MlpPolicy",
        venv,
        policy_kwargs=policy_kwargs(config),
        tensorboard_log=str(Path(config.out) / "tb"),
        seed=config.seed,
        device="cpu",
        verbose=0,
        **kwargs,
    )
    if config.residual:
        _shrink_last_layer(model, config)
    if config.method == "sac-residual":
        from agents.methods.residual_sac import set_initial_log_std

        set_initial_log_std(model, config.agent_options["log_std_init"])
    return model


def normalized_training_env(config: TrainConfig, first_episode: int = 0, envs=None):
    """The run's training VecEnv (:func:`~agents.envs.training_env.make_training_env`) behind an action log,
    in ``VecNormalize``.

    ``envs``, if given, replaces :func:`~agents.envs.training_env.make_training_env`'s VecEnv (the training
    benchmark puts the per-env ``DummyVecEnv`` path behind the same wrappers).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.envs.normalization import FlooredVecNormalize

    options = {
        "norm_obs": config.normalize_observation,
        "norm_reward": config.normalize_reward,
        "clip_obs": 10.0,
        "gamma": config.algorithm_kwargs()["gamma"],
    }
    venv = action_log(make_training_env(config, first_episode) if envs is None else envs)
    if config.normalization == "running":
        return VecNormalize(venv, **options)
    return FlooredVecNormalize(venv, std_floor=config.std_floor, kind=config.normalization, **options)


def live_policy(model, config: TrainConfig) -> AgentPolicy:
    """The model being trained as an :class:`AgentPolicy`, with a frozen copy of its statistics."""
    venv = model.get_vec_normalize_env()
    normalizer = ObservationNormalizer.from_vec_normalize(venv) if config.normalize_observation else None
    normalizer = applied_normalizer(normalizer, config)
    env = gym.make(config.env_id)
    return AgentPolicy(
        model, config, normalizer, base_policy_of(config, env), env.action_space.low, env.action_space.high
    )


def imitate(config: TrainConfig, data_steps: int | None = None, checkpoints: Path | None = None, resume: bool = False):
    """BC or DAgger of ``config``'s agent with ``config.base_policy`` as the expert, on the native vector env.

    The first round's envs reset with the run's training seeds ``config.training_seed(i, 0)``.

    Args:
        config: the run's configuration (seed, envs, network, floor, task, the method's options).
        data_steps: vector-env steps per round (``None``: the ``steps`` option).
        checkpoints: folder of the progress files (see :func:`~agents.methods.imitation.train_dagger`),
            or ``None`` for none.
        resume: continue from the progress in ``checkpoints``.
    """
    from agents.methods.imitation import train_dagger
    from agents.methods.imitation_config import BCConfig, DAggerConfig
    from baselines.policy import make_policy

    options = dict(config.agent_options)
    rounds = {k: options.pop(k) for k in ("rounds", "rampdown_rounds") if k in options}
    if data_steps is not None:
        options["steps"] = data_steps
    bc = BCConfig(seed=config.seed, n_envs=config.n_envs, std_floor=config.std_floor, **options)
    return train_dagger(
        config.env_id,
        lambda venv: make_policy(config.base_policy, venv),
        bc,
        DAggerConfig(**rounds) if config.method == "dagger" else DAggerConfig(rounds=1),
        net_arch=config.net_arch,
        log_std_init=config.log_std_init,
        seeds=[config.training_seed(i, 0) for i in range(config.n_envs)],
        env_kwargs=training_env_kwargs(config),
        checkpoints=checkpoints,
        resume=resume,
    )


def start_from_imitation(model, venv, config: TrainConfig, result) -> None:
    """Put the imitation ``result`` into the PPO ``model``: weights, normalisation, and the initial log std."""
    import torch

    model.policy.load_state_dict(result.policy.state_dict())
    result.normalizer.copy_into(venv)
    with torch.no_grad():
        model.policy.log_std.fill_(config.log_std_init)
