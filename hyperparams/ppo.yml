# PPO for the pa10-gym ids, in rl-zoo3's format (python -m rl_zoo3.train --algo ppo --env ID
# --conf-file hyperparams/ppo.yml). The tuned values of
# configs/tuned/ppo-PA10AvoidRandom-v1.json, written by
#   python scripts/write_zoo_hyperparams.py configs/tuned/ppo-PA10AvoidRandom-v1.json hyperparams/ppo.yml
# Episodes are 1000 steps of dt = 0.01 s.
PA10Avoid-v1: &pa10-ppo
  n_envs: 64
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  learning_rate: 7.181998841259423e-05
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0008389444696084426
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.8878442578471133)"

PA10AvoidRandom-v1:
  <<: *pa10-ppo

PA10AvoidMoving-v1:
  <<: *pa10-ppo

PA10Avoid-v2:
  <<: *pa10-ppo

PA10AvoidRandom-v2:
  <<: *pa10-ppo

PA10AvoidMoving-v2:
  <<: *pa10-ppo
