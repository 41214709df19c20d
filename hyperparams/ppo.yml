# PPO for the pa10-gym ids, in rl-zoo3's format (python -m rl_zoo3.train --conf-file hyperparams/ppo.yml).
# Reasonable starting values, the same as `pa10-gym train --algo ppo` uses (agents/config.py:
# ALGORITHM_DEFAULTS, NET_ARCH_DEFAULTS, N_ENVS_DEFAULTS); they are not tuned yet, and tuned values
# will replace them. Episodes are 1000 steps of dt = 0.01 s; gamma = 0.99 is a 1 s horizon.
PA10AvoidRandom-v1: &pa10-ppo
  n_envs: 8
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  learning_rate: !!float 3e-4
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[128, 128])"

# The paper's scenario: one fixed task, so the same values train (and overfit) it.
PA10Avoid-v1:
  <<: *pa10-ppo

PA10AvoidMoving-v1:
  <<: *pa10-ppo
