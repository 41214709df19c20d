"""``pa10-gym study``: every policy of a study file trained (if learned) and scored on the same held-out scenarios.

- :mod:`~agents.study.config`: the study file (TOML), validated, and its :class:`~agents.study.config.Trial`;
- :mod:`~agents.study.trials`: one trial trained, scored and cached as a result file;
- :mod:`~agents.study.runner`: the missing trials as Ray Tune trials, then the outputs;
- :mod:`~agents.study.statistics`: intervals and comparisons (rliable's recommendations);
- :mod:`~agents.study.analysis`: the study's numbers from its trials' results (``study.json``);
- :mod:`~agents.study.figures` and :mod:`~agents.study.document`: the figures and ``comparison.md``,
  drawn and written from the analysis only.
"""
