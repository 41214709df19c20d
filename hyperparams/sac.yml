# SAC for the pa10-gym ids, in rl-zoo3's format (python -m rl_zoo3.train --algo sac --conf-file hyperparams/sac.yml).
# Reasonable starting values, the same as `pa10-gym train --algo sac` uses (agents/config.py:
# ALGORITHM_DEFAULTS, NET_ARCH_DEFAULTS, N_ENVS_DEFAULTS); they are not tuned yet, and tuned values
# will replace them. Episodes are 1000 steps of dt = 0.01 s; gamma = 0.99 is a 1 s horizon.
PA10AvoidRandom-v1: &pa10-sac
  n_envs: 4
  n_timesteps: !!float 6e4
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[256, 256])"

PA10Avoid-v1:
  <<: *pa10-sac

PA10AvoidMoving-v1:
  <<: *pa10-sac

PA10Avoid-v2:
  <<: *pa10-sac

PA10AvoidRandom-v2:
  <<: *pa10-sac

PA10AvoidMoving-v2:
  <<: *pa10-sac
