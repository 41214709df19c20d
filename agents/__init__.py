"""Learned agents on the PA10-7C env, and the ``pa10-gym`` command line.

- :mod:`agents.registry`: every policy name (controllers, ``random``, saved agents) resolved in one place;
- :mod:`agents.config`: :class:`~agents.config.TrainConfig`, per-algorithm defaults, seed ranges;
- :mod:`agents.envs`: training envs (training seeds, residual base on a batch, the DANN default);
- :mod:`agents.training`: :func:`~agents.training.loop.train` with evaluation, checkpoints, resume;
- :mod:`agents.models`: :func:`~agents.models.policy.load_policy`, a saved model as a ``predict`` policy;
- :mod:`agents.evaluation`: scoring suites shared by controllers and agents;
- :mod:`agents.comparison`: the comparison (``config``, ``compute``, ``figures``, ``document``);
- :mod:`agents.cli`: ``pa10-gym rollout | reproduce | train | evaluate | compare`` (parses and prints).
"""
