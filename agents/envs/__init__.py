"""What a learned agent trains in.

- :mod:`~agents.envs.training_env`: the run's training VecEnv (:func:`~agents.envs.training_env.make_training_env`:
  the native vector env behind SB3's interface, every episode seeded from the run's training range,
  the residual action on a batched base controller);
- :mod:`~agents.envs.sb3_vec_env`: stable-baselines3's ``VecEnv`` over a Gymnasium vector env;
- :mod:`~agents.envs.tasks`: training distributions that cover the test suites (static and moving obstacles);
- :mod:`~agents.envs.normalization`: observation normalisation with a floor on the scale.
"""
