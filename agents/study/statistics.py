"""The statistics of a study, as rliable recommends (Agarwal et al. 2021, "Deep RL at the edge of the
statistical precipice").

Per suite and policy, the scores form a matrix ``(runs, scenarios)``: the training seeds (one
"run" for a controller) by the held-out scenarios, the same scenarios for every policy.

- **IQM of the return** (the mean of the middle 50 % of all runs x scenarios, rliable's
  ``aggregate_iqm``) with a 95 % stratified-bootstrap interval (:func:`stratified_resamples`:
  the scenarios are resampled, and within each the runs, as rliable's ``StratifiedBootstrap``
  with ``task_bootstrap``), so the interval covers both the choice of scenarios and of training
  seeds; a controller's covers the scenarios. The resampling is this module's (seeded, vectorised,
  tested), not rliable's ``arch``-based one.
- **Mean cost** (danger time [s]) with the same bootstrap.
- **Performance profiles**: the fraction of runs x scenarios with a return above ``tau``, with
  bootstrap bands (rliable's ``score_distributions``).
- **Probability of improvement** ``P(X > Y)`` over the reference (the DANN): per scenario,
  ``P(X > Y) + P(X = Y) / 2`` over every pair of runs, averaged over scenarios (rliable's
  ``probability_of_improvement``, here vectorised), with a paired bootstrap that resamples the
  scenarios (the same for both) and the runs of each within them.
- **Collision and success rates** with Wilson 95 % intervals over the ``runs x scenarios``
  episodes (a pooled binomial interval: it treats the episodes as independent).

A statement that one policy is better or worse appears only where the two 95 % intervals do not
overlap (:func:`separation`); otherwise the data cannot tell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pa10_gym.errors import ConfigurationError

__all__ = [
    "Interval",
    "bootstrap_interval",
    "iqm",
    "performance_profile",
    "probability_of_improvement",
    "probability_of_improvement_interval",
    "separation",
    "stratified_resamples",
    "wilson_interval",
]


@dataclass(frozen=True)
class Interval:
    """A point estimate with a confidence interval ``[low, high]``."""

    value: float
    low: float
    high: float

    def __post_init__(self) -> None:
        if not self.low <= self.high:
            raise ConfigurationError(f"interval low must be <= high, got [{self.low}, {self.high}]")

    def as_list(self) -> list[float]:
        """``[low, high]``."""
        return [self.low, self.high]


def _matrix(name: str, scores: Any) -> np.ndarray:
    array = np.asarray(scores, dtype=float)
    if array.ndim != 2 or 0 in array.shape:
        raise ConfigurationError(f"{name} must be a non-empty (runs, scenarios) matrix, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ConfigurationError(f"{name} must be finite, got {int(np.sum(~np.isfinite(array)))} non-finite entries")
    return array


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion ``successes / n``.

    Args:
        successes: number of events, ``0 <= successes <= n``.
        n: number of trials, >= 1.
        confidence: coverage, in (0, 1).

    Returns:
        ``(low, high)``, inside [0, 1].
    """
    for name, value in (("successes", successes), ("n", n)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ConfigurationError(f"{name} must be an integer, got {value!r}")
    if n < 1 or not 0 <= successes <= n:
        raise ConfigurationError(f"wilson_interval needs 0 <= successes <= n and n >= 1, got {successes} of {n}")
    if not 0.0 < confidence < 1.0:
        raise ConfigurationError(f"confidence must be in (0, 1), got {confidence!r}")
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def iqm(scores: Any) -> float:
    """The interquartile mean of all entries of ``scores`` (rliable's ``aggregate_iqm``)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(np.asarray(scores, dtype=float)))


def _check_reps(reps: Any) -> int:
    if isinstance(reps, bool) or not isinstance(reps, (int, np.integer)) or reps < 1:
        raise ConfigurationError(f"reps must be an integer >= 1, got {reps!r}")
    return int(reps)


def stratified_resamples(
    rng: np.random.Generator, runs: int, scenarios: int, count: int
) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays of ``count`` stratified-bootstrap resamples of a ``(runs, scenarios)`` matrix.

    Each resample draws ``scenarios`` scenarios with replacement, then within each drawn
    scenario ``runs`` runs with replacement (rliable's ``StratifiedBootstrap`` with
    ``task_bootstrap=True``): ``matrix[run_index, scenario_index]`` is a ``(count, runs, scenarios)`` stack.

    Returns:
        ``(run_index (count, runs, scenarios), scenario_index (count, 1, scenarios))``.
    """
    scenario_index = rng.integers(0, scenarios, size=(count, 1, scenarios))
    run_index = rng.integers(0, runs, size=(count, runs, scenarios))
    return run_index, scenario_index


def _percentiles(samples: np.ndarray, value: float) -> Interval:
    low, high = np.percentile(samples, [2.5, 97.5])
    return Interval(value, float(min(low, value)), float(max(high, value)))


def bootstrap_interval(scores: Any, statistic: str, reps: int, seed: int) -> Interval:
    """``statistic`` (``"iqm"`` or ``"mean"``) of a ``(runs, scenarios)`` matrix with its stratified-bootstrap 95 % CI.

    The interval is the 2.5 and 97.5 percentiles of the statistic over ``reps`` resamples of
    :func:`stratified_resamples` (the percentile method).

    Args:
        scores: ``(runs, scenarios)``.
        statistic: ``"iqm"`` or ``"mean"``.
        reps: bootstrap resamples, >= 1.
        seed: seed of the resampling.
    """
    from rliable import metrics

    matrix = _matrix("scores", scores)
    funcs = {"iqm": metrics.aggregate_iqm, "mean": metrics.aggregate_mean}
    if statistic not in funcs:
        raise ConfigurationError(f"statistic must be 'iqm' or 'mean', got {statistic!r}")
    func = funcs[statistic]
    reps = _check_reps(reps)
    runs, scenarios = matrix.shape
    run_index, scenario_index = stratified_resamples(np.random.default_rng(seed), runs, scenarios, reps)
    resampled = matrix[run_index, scenario_index]
    samples = np.array([func(sample) for sample in resampled])
    return _percentiles(samples, float(func(matrix)))


def performance_profile(scores: Any, taus: Any, reps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The fraction of runs x scenarios with a score above each ``tau``, with its bootstrap 95 % band.

    The profile is rliable's ``score_distributions``; the band the 2.5 and 97.5 percentiles over
    ``reps`` resamples of :func:`stratified_resamples`.

    Returns:
        ``(profile (K,), band (2, K))`` for ``K = len(taus)``.
    """
    from rliable import library

    matrix = _matrix("scores", scores)
    taus = np.asarray(taus, dtype=float)
    reps = _check_reps(reps)
    runs, scenarios = matrix.shape
    run_index, scenario_index = stratified_resamples(np.random.default_rng(seed), runs, scenarios, reps)
    resampled = matrix[run_index, scenario_index]
    samples = np.stack([library.score_distributions(sample, taus) for sample in resampled])
    return np.asarray(library.score_distributions(matrix, taus), dtype=float), np.percentile(
        samples, [2.5, 97.5], axis=0
    )


def probability_of_improvement(x: Any, y: Any) -> float:
    """``P(X > Y)`` of two ``(runs, scenarios)`` matrices over the same scenarios (runs may differ).

    Per scenario, the fraction of run pairs with ``x > y`` plus half of the ties, averaged over
    scenarios: rliable's ``probability_of_improvement`` (its Mann-Whitney form), vectorised.
    """
    x, y = _matrix("x", x), _matrix("y", y)
    if x.shape[1] != y.shape[1]:
        raise ConfigurationError(f"x and y must share the scenarios, got {x.shape[1]} and {y.shape[1]}")
    return float(_poi_batch(x[None], y[None])[0])


def _poi_batch(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``P(X > Y)`` of every resample: ``x (B, m, T)``, ``y (B, n, T)`` -> ``(B,)``."""
    greater = (x[:, :, None, :] > y[:, None, :, :]).mean(axis=(1, 2))
    equal = (x[:, :, None, :] == y[:, None, :, :]).mean(axis=(1, 2))
    return np.mean(greater + 0.5 * equal, axis=-1)


def probability_of_improvement_interval(x: Any, y: Any, reps: int, seed: int, chunk: int = 100) -> Interval:
    """:func:`probability_of_improvement` with a paired stratified-bootstrap 95 % percentile interval.

    Each resample draws the scenarios with replacement (the same for ``x`` and ``y``), then
    within each drawn scenario the runs of ``x`` and of ``y`` with replacement.
    """
    x, y = _matrix("x", x), _matrix("y", y)
    value = probability_of_improvement(x, y)
    reps = _check_reps(reps)
    rng = np.random.default_rng(seed)
    (m, t), n = x.shape, y.shape[0]
    samples = []
    for start in range(0, reps, chunk):
        b = min(chunk, reps - start)
        run_x, tasks = stratified_resamples(rng, m, t, b)
        run_y = rng.integers(0, n, size=(b, n, t))
        samples.append(_poi_batch(x[run_x, tasks], y[run_y, tasks]))
    return _percentiles(np.concatenate(samples), value)


def separation(a: Interval, b: Interval, higher_is_better: bool = True) -> str:
    """``"better"`` or ``"worse"`` (``a`` against ``b``) where the intervals do not overlap, else ``"cannot tell"``."""
    if a.low > b.high:
        return "better" if higher_is_better else "worse"
    if a.high < b.low:
        return "worse" if higher_is_better else "better"
    return "cannot tell"
