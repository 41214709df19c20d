"""The paper reproduction (``pa10-gym reproduce``): Liu & Wang (2005), Sec. 4, and what the paper did not measure.

- :mod:`~baselines.reproduction.scenario_runs`: whole-scenario runs outside the env, the
  network's continuous-time ODE and any controller stepped through the env's simulation;
- :mod:`~baselines.reproduction.experiments`: the runs and measurements of the study,
  :func:`~baselines.reproduction.experiments.run_reproduction` writes them;
- :mod:`~baselines.reproduction.escape`: the weighted, bounded variant of eq. (4) it compares;
- :mod:`~baselines.reproduction.figures` and :mod:`~baselines.reproduction.document`: the
  figures and ``paper-reproduction.md``, drawn and written from the computed metrics only.
"""
