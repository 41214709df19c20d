"""Training an agent (``pa10-gym train``): :func:`agents.training.loop.train`.

- :mod:`~agents.training.build`: the model and the training env of a run (fresh, started from
  imitation, or seen as a policy while it trains);
- :mod:`~agents.training.checkpoints`: checkpoints and the exact resume from one;
- :mod:`~agents.training.curves`: ``evaluations.csv``, the learning curve;
- :mod:`~agents.training.loop`: :func:`~agents.training.loop.train`, the run folder it writes, the
  periodic evaluations and checkpoints, and behaviour cloning and DAgger's one-shot fit;
- :mod:`~agents.training.runs`: what this trainer and the parallel one (:mod:`agents.parallel`)
  share about a run: the checks of a fresh run folder, ``training.json``, the schedule of the
  evaluations and checkpoints.
"""
