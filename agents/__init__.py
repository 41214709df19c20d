"""Learned agents on the PA10-7C env, the study that compares them with the controllers, and the command line.

- :mod:`agents.cli`: ``pa10-gym rollout | reproduce | train | evaluate | study | tune`` (parses and prints only);
- :mod:`agents.registry`: every policy name (controllers, ``random``, saved agents) resolved in one place;
- :mod:`agents.agent_names`: the named agents (``ppo``, ``ppo-residual``, ``bc``, ...) and their methods;
- :mod:`agents.config`: :class:`~agents.config.TrainConfig`, per-algorithm defaults, seed ranges;
- :mod:`agents.envs`: the training envs (seeds, residual action, SB3 interface, tasks, normalisation);
- :mod:`agents.methods`: imitation, PPO-Lagrangian and residual SAC on top of stable-baselines3;
- :mod:`agents.training`: :func:`~agents.training.loop.train` (build, checkpoints, curves, loop);
- :mod:`agents.models`: a saved agent (safe loading, statistics, the ``predict`` policy);
- :mod:`agents.evaluation`: scoring suites shared by controllers and agents; :mod:`agents.rollout`: one episode;
- :mod:`agents.tuning`: hyper-parameter searches (``pa10-gym tune``);
- :mod:`agents.study`: the study (``pa10-gym study``): trials, statistics, figures and document;
- :mod:`agents.progress`: progress bars and end-of-run summaries of the command line.
"""
