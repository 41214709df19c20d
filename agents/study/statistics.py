"""The statistics of a study: intervals and paired comparisons, after rliable (Agarwal et al. 2021, "Deep RL
at the edge of the statistical precipice") where it fits, with the clustering by training seed kept.

Per suite and policy, the scores form a matrix ``(runs, scenarios)``: the training seeds (one "run"
for a controller) by the held-out scenarios, the same scenarios for every policy.

**Resampling.** An episode's score depends on its training seed (one seed's policy may be bad
everywhere) and on its scenario (one scenario may be hard for everybody). The intervals come from
a **two-way cluster bootstrap** (:func:`cluster_weights`, the "pigeonhole" bootstrap of Owen 2007):
each resample draws the scenarios with replacement and, independently, whole training seeds with
replacement (the same seeds for every scenario). For a controller it is the bootstrap over
scenarios. Its variance of a mean is ``s_seed^2 / R + s_scenario^2 / T + s_rest^2 / (R T)`` (``s``:
the observed spreads of the seed means, the scenario means and the rest), slightly conservative.
rliable's ``StratifiedBootstrap`` (:func:`stratified_resamples`: the runs resampled independently
within each scenario) treats a seed's effect as if it were drawn anew for every scenario, so with
few seeds its intervals are too narrow; it is kept for the bands of the performance profiles and for
:func:`bootstrap_interval` (the residual ablation's intervals).

**Statistics** (each with a percentile 95 % interval over the resamples):

- mean return (:func:`mean_interval`), IQM (the mean of the middle 50 % of all runs x scenarios,
  rliable's ``aggregate_iqm``, :func:`iqm_interval`) and CVaR at 10 % (the mean of the worst
  ``ceil(0.1 N)`` of the ``N`` episodes, :func:`cvar`, :func:`cvar_interval`);
- the normalised score ``(R - R_anchor) / (R_reference - R_anchor)`` of mean returns
  (:func:`normalized_score_interval`), the anchor and the reference on the same resampled scenarios;
- paired differences against the reference (:func:`paired_difference_interval`): ``mean(X) -
  mean(Y)`` with the scenarios resampled once for both and the seeds of each as clusters;
- the probability of improvement ``P(X > Y)`` (per scenario, over every pair of runs, ties half;
  averaged over scenarios: rliable's ``probability_of_improvement``), with the same paired resampling
  (:func:`poi_interval`);
- collision and success rates (:func:`clustered_rate`): a Wilson interval whose number of episodes
  is divided by the design effect, the ratio of the cluster bootstrap's variance of the rate to the
  binomial one (at least 1); for a controller, the plain Wilson interval.

A statement that one policy is better or worse than another appears only where the paired
interval of the difference excludes zero (:func:`sign_of`), or where two intervals do not overlap
(:func:`separation`); otherwise the data cannot tell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pa10_gym.errors import ConfigurationError

__all__ = [
    "CVAR_FRACTION",
    "Interval",
    "bootstrap_interval",
    "cluster_resamples",
    "cluster_weights",
    "clustered_rate",
    "cvar",
    "cvar_interval",
    "iqm",
    "iqm_interval",
    "mean_interval",
    "normalized_score_interval",
    "paired_difference_interval",
    "performance_profile",
    "poi_interval",
    "probability_of_improvement",
    "probability_of_improvement_interval",
    "separation",
    "sign_of",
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


# ---------------------------------------------------------------------------------------------- cluster bootstrap
#: The share of worst episodes the CVaR averages.
CVAR_FRACTION = 0.1
#: Resamples materialised at once (IQM, CVaR, probability of improvement).
_CHUNK = 100


def _seed_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigurationError(f"{name} must be an integer, got {value!r}")
    return int(value)


def cluster_resamples(rng: np.random.Generator, runs: int, scenarios: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays of ``count`` two-way cluster resamples of a ``(runs, scenarios)`` matrix.

    Each resample draws ``runs`` whole runs and, independently, ``scenarios`` scenarios, both with
    replacement: ``matrix[run_index[:, :, None], scenario_index[:, None, :]]`` is a ``(count, runs,
    scenarios)`` stack of resampled matrices.

    Returns:
        ``(run_index (count, runs), scenario_index (count, scenarios))``.
    """
    return rng.integers(0, runs, size=(count, runs)), rng.integers(0, scenarios, size=(count, scenarios))


def cluster_weights(rng: np.random.Generator, runs: int, scenarios: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The same resamples as :func:`cluster_resamples` as counts: how often each run and scenario is drawn.

    Returns:
        ``(run_weights (count, runs), scenario_weights (count, scenarios))``, each row summing to
        ``runs`` (``scenarios``).
    """
    run_index, scenario_index = cluster_resamples(rng, runs, scenarios, count)
    return _counts(run_index, runs), _counts(scenario_index, scenarios)


def _counts(index: np.ndarray, size: int) -> np.ndarray:
    rows = np.repeat(np.arange(index.shape[0]), index.shape[1])
    counts = np.zeros((index.shape[0], size))
    np.add.at(counts, (rows, index.ravel()), 1.0)
    return counts


def _weighted_means(matrix: np.ndarray, run_weights: np.ndarray, scenario_weights: np.ndarray) -> np.ndarray:
    """``(count,)`` means of the resampled matrices: ``w_run @ matrix @ w_scenario / (runs scenarios)``."""
    runs, scenarios = matrix.shape
    return np.einsum("br,rt,bt->b", run_weights, matrix, scenario_weights, optimize=True) / (runs * scenarios)


def _reps_rng(reps: Any, seed: Any) -> tuple[int, np.random.Generator]:
    return _check_reps(reps), np.random.default_rng(_seed_int("seed", seed))


def mean_interval(scores: Any, reps: int, seed: int) -> Interval:
    """The mean of a ``(runs, scenarios)`` matrix with its two-way cluster bootstrap 95 % interval."""
    matrix = _matrix("scores", scores)
    reps, rng = _reps_rng(reps, seed)
    w_runs, w_scenarios = cluster_weights(rng, *matrix.shape, reps)
    return _percentiles(_weighted_means(matrix, w_runs, w_scenarios), float(matrix.mean()))


def _resampled_statistic(matrix: np.ndarray, statistic, reps: int, rng: np.random.Generator) -> np.ndarray:
    """``statistic`` (of a ``(B, N)`` stack of flattened resamples, -> ``(B,)``) over ``reps`` cluster resamples."""
    runs, scenarios = matrix.shape
    out = []
    for start in range(0, reps, _CHUNK):
        count = min(_CHUNK, reps - start)
        run_index, scenario_index = cluster_resamples(rng, runs, scenarios, count)
        stack = matrix[run_index[:, :, None], scenario_index[:, None, :]].reshape(count, -1)
        out.append(statistic(stack))
    return np.concatenate(out)


def _iqm_rows(stack: np.ndarray) -> np.ndarray:
    """rliable's ``aggregate_iqm`` (scipy's ``trim_mean`` at 25 %) of each row of a ``(B, N)`` stack."""
    from scipy.stats import trim_mean

    return np.asarray(trim_mean(stack, 0.25, axis=1), dtype=float)


def iqm_interval(scores: Any, reps: int, seed: int) -> Interval:
    """The IQM (rliable's ``aggregate_iqm``) of a ``(runs, scenarios)`` matrix with its cluster bootstrap 95 % CI."""
    matrix = _matrix("scores", scores)
    reps, rng = _reps_rng(reps, seed)
    return _percentiles(_resampled_statistic(matrix, _iqm_rows, reps, rng), iqm(matrix))


def _cvar_rows(stack: np.ndarray, fraction: float) -> np.ndarray:
    k = max(1, math.ceil(fraction * stack.shape[1]))
    return np.partition(stack, k - 1, axis=1)[:, :k].mean(axis=1)


def _check_fraction(fraction: Any) -> float:
    if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0.0 < fraction <= 1.0:
        raise ConfigurationError(f"fraction must be a number in (0, 1], got {fraction!r}")
    return float(fraction)


def cvar(scores: Any, fraction: float = CVAR_FRACTION) -> float:
    """The mean of the worst ``ceil(fraction N)`` of the ``N`` entries of ``scores`` (lowest first), at least one."""
    array = np.asarray(scores, dtype=float).ravel()
    if array.size == 0 or not np.all(np.isfinite(array)):
        raise ConfigurationError(f"scores must be non-empty and finite, got {array.size} entries")
    return float(_cvar_rows(array[None], _check_fraction(fraction))[0])


def cvar_interval(scores: Any, reps: int, seed: int, fraction: float = CVAR_FRACTION) -> Interval:
    """:func:`cvar` of a ``(runs, scenarios)`` matrix with its cluster bootstrap 95 % interval."""
    matrix = _matrix("scores", scores)
    fraction = _check_fraction(fraction)
    reps, rng = _reps_rng(reps, seed)
    samples = _resampled_statistic(matrix, lambda stack: _cvar_rows(stack, fraction), reps, rng)
    return _percentiles(samples, cvar(matrix, fraction))


def _paired(name_x: str, x: Any, name_y: str, y: Any) -> tuple[np.ndarray, np.ndarray]:
    x, y = _matrix(name_x, x), _matrix(name_y, y)
    if x.shape[1] != y.shape[1]:
        raise ConfigurationError(f"{name_x} and {name_y} must share the scenarios, got {x.shape[1]} and {y.shape[1]}")
    return x, y


def paired_difference_interval(x: Any, y: Any, reps: int, seed: int) -> Interval:
    """``mean(x) - mean(y)`` of two ``(runs, scenarios)`` matrices on the same scenarios, with a paired 95 % interval.

    Each resample draws the scenarios once for both, and the runs of ``x`` and of ``y`` as clusters.
    """
    x, y = _paired("x", x, "y", y)
    reps, rng = _reps_rng(reps, seed)
    w_x, w_scenarios = cluster_weights(rng, x.shape[0], x.shape[1], reps)
    w_y = _counts(rng.integers(0, y.shape[0], size=(reps, y.shape[0])), y.shape[0])
    samples = _weighted_means(x, w_x, w_scenarios) - _weighted_means(y, w_y, w_scenarios)
    return _percentiles(samples, float(x.mean() - y.mean()))


def normalized_score_interval(x: Any, anchor: Any, reference: Any, reps: int, seed: int) -> Interval | None:
    """``(mean(x) - mean(anchor)) / (mean(reference) - mean(anchor))`` with a paired 95 % interval.

    ``anchor`` and ``reference`` are ``(runs, scenarios)`` matrices on ``x``'s scenarios (a controller:
    one run); every resample draws the scenarios once for all three and the runs of each as clusters.
    Resamples whose denominator is not positive are left out.

    Returns:
        The interval, or ``None`` where ``mean(reference) <= mean(anchor)`` (the score is undefined).
    """
    x, zero = _paired("x", x, "anchor", anchor)
    _, ref = _paired("x", x, "reference", reference)
    scale = float(ref.mean() - zero.mean())
    if not scale > 0:
        return None
    reps, rng = _reps_rng(reps, seed)
    w_x, w_scenarios = cluster_weights(rng, x.shape[0], x.shape[1], reps)
    w_zero = _counts(rng.integers(0, zero.shape[0], size=(reps, zero.shape[0])), zero.shape[0])
    w_ref = _counts(rng.integers(0, ref.shape[0], size=(reps, ref.shape[0])), ref.shape[0])
    base = _weighted_means(zero, w_zero, w_scenarios)
    scales = _weighted_means(ref, w_ref, w_scenarios) - base
    keep = scales > 0
    samples = (_weighted_means(x, w_x, w_scenarios)[keep] - base[keep]) / scales[keep]
    value = float((x.mean() - zero.mean()) / scale)
    return _percentiles(samples, value) if samples.size else Interval(value, value, value)


def poi_interval(x: Any, y: Any, reps: int, seed: int) -> Interval:
    """:func:`probability_of_improvement` of ``x`` over ``y`` with the paired cluster bootstrap's 95 % interval."""
    x, y = _paired("x", x, "y", y)
    reps, rng = _reps_rng(reps, seed)
    wins = (x[:, None, :] > y[None, :, :]) + 0.5 * (x[:, None, :] == y[None, :, :])  # (runs x, runs y, scenarios)
    m, n, t = wins.shape
    w_x, w_scenarios = cluster_weights(rng, m, t, reps)
    w_y = _counts(rng.integers(0, n, size=(reps, n)), n)
    samples = np.einsum("bi,bk,ikt,bt->b", w_x, w_y, wins, w_scenarios, optimize=True) / (m * n * t)
    return _percentiles(samples, float(wins.mean()))


def _wilson_float(p: float, n: float, z: float) -> tuple[float, float]:
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def clustered_rate(events: Any, reps: int, seed: int) -> tuple[int, Interval, float]:
    """The rate of ``events`` (a boolean ``(runs, scenarios)`` matrix) with a cluster-aware 95 % interval.

    The Wilson interval of the rate with ``n / deff`` episodes, ``deff`` the design effect: the two-way
    cluster bootstrap's variance of the rate over the binomial variance ``p (1 - p) / n``, at least 1
    (1 at a rate of 0 or 1, where the bootstrap has nothing to vary). A rate of 0 keeps its lower
    end at 0, a rate of 1 its upper end at 1.

    Returns:
        ``(events counted, Interval of the rate, deff)``.
    """
    matrix = _matrix("events", np.asarray(events, dtype=float))
    if not np.all((matrix == 0) | (matrix == 1)):
        raise ConfigurationError("events must be a matrix of 0/1 (false/true) entries")
    count, n = int(matrix.sum()), int(matrix.size)
    p = count / n
    deff = 1.0
    if 0 < count < n:
        reps, rng = _reps_rng(reps, seed)
        w_runs, w_scenarios = cluster_weights(rng, *matrix.shape, reps)
        deff = max(1.0, float(np.var(_weighted_means(matrix, w_runs, w_scenarios))) / (p * (1 - p) / n))
    from scipy.stats import norm

    low, high = _wilson_float(p, n / deff, float(norm.ppf(0.975)))
    low = 0.0 if count == 0 else min(low, p)
    high = 1.0 if count == n else max(high, p)
    return count, Interval(p, low, high), deff


def sign_of(interval: Interval | None) -> str:
    """``"above zero"``, ``"below zero"`` or ``"cannot tell"``: where an interval of a difference lies."""
    if interval is None:
        return "cannot tell"
    if interval.low > 0:
        return "above zero"
    if interval.high < 0:
        return "below zero"
    return "cannot tell"
