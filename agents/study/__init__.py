"""``pa10-gym study``: every policy of a study file trained (if learned) and scored on the same held-out scenarios.

- :mod:`~agents.study.config`: the study file (TOML): suites, training distributions, sweeps and policies, validated;
- :mod:`~agents.study.trainers`: the trainers learned agents train with, behind one interface;
- :mod:`~agents.study.trials`: one trial trained, scored and cached as a result file;
- :mod:`~agents.study.results`: result files, with a content digest and range checks on reading;
- :mod:`~agents.study.runner`: the missing trials as Ray Tune trials, then the outputs;
- :mod:`~agents.study.statistics`: intervals and paired comparisons (cluster bootstrap; rliable where it fits);
- :mod:`~agents.study.analysis`: the study's numbers from its trials' results (``study.json``);
- :mod:`~agents.study.figures` and :mod:`~agents.study.document`: the figures and ``comparison.md``,
  drawn and written from the analysis only.
"""
