"""A saved agent: its stable-baselines3 algorithm, its safe loading, its statistics, and the policy it acts as.

- :mod:`~agents.models.algorithms`: the algorithm class and keyword arguments of a training configuration;
- :mod:`~agents.models.archive`: :func:`~agents.models.archive.load_model`, a model zip read without
  executing anything from it (allow-lists, size caps, weights-only tensors);
- :mod:`~agents.models.normalizer`: the frozen observation statistics, saved and read as plain arrays;
- :mod:`~agents.models.policy`: :func:`~agents.models.policy.load_policy`, a run folder's model as a
  ``predict`` policy (:class:`~agents.models.policy.AgentPolicy`).
"""
