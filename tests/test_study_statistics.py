"""The study's statistics on data whose answer is known: values, interval widths and coverage.

Coverage is measured over many simulated data sets drawn from a model with a known answer: a 95 %
interval should contain it about 95 % of the time. Where the training seeds have effects of their
own (one seed's policy worse everywhere), an interval that treats the episodes as independent
(Wilson's, rliable's stratified bootstrap) covers far less often; the cluster bootstrap's does not.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.study.statistics import (
    Interval,
    bootstrap_interval,
    cluster_resamples,
    cluster_weights,
    clustered_rate,
    cvar,
    cvar_interval,
    iqm,
    iqm_interval,
    mean_interval,
    normalized_score_interval,
    paired_difference_interval,
    poi_interval,
    probability_of_improvement,
    sign_of,
    wilson_interval,
)
from pa10_gym.errors import ConfigurationError


def _covers(interval: Interval, truth: float) -> bool:
    return interval.low <= truth <= interval.high


# ---------------------------------------------------------------------------------------------- point values
def test_cvar_is_the_mean_of_the_worst_tenth():
    assert cvar(np.arange(1.0, 101.0)) == pytest.approx(5.5)  # the worst 10 of 1..100
    assert cvar(np.arange(1.0, 102.0)) == pytest.approx(np.mean(np.arange(1.0, 12.0)))  # ceil(10.1) = 11
    assert cvar([[3.0, 1.0, 2.0]]) == 1.0  # at least one episode
    assert cvar(np.arange(10.0), fraction=0.5) == pytest.approx(2.0)
    with pytest.raises(ConfigurationError, match="fraction"):
        cvar([1.0, 2.0], fraction=0.0)
    with pytest.raises(ConfigurationError, match="finite"):
        cvar([1.0, np.nan])


def test_iqm_interval_value_is_rliables_and_its_resamples_use_the_same_statistic():
    from rliable import metrics

    from agents.study.statistics import _iqm_rows

    data = np.random.default_rng(0).normal(size=(5, 40))
    assert iqm_interval(data, 200, 1).value == pytest.approx(float(metrics.aggregate_iqm(data)), rel=1e-12)
    stack = np.random.default_rng(1).normal(size=(7, 33))
    np.testing.assert_allclose(_iqm_rows(stack), [metrics.aggregate_iqm(row) for row in stack], rtol=1e-12)
    assert iqm(data) == pytest.approx(float(metrics.aggregate_iqm(data)))


def test_cluster_resamples_draw_whole_runs_and_scenarios():
    rng = np.random.default_rng(2)
    matrix = np.arange(12.0).reshape(3, 4)  # entry = 4 * run + scenario
    runs, scenarios = cluster_resamples(rng, 3, 4, 50)
    sample = matrix[runs[:, :, None], scenarios[:, None, :]]
    assert sample.shape == (50, 3, 4)
    # a resampled row is one run everywhere (entries // 4 equal along it); a column one scenario
    assert np.all(np.ptp(sample // 4, axis=2) == 0) and np.all(np.ptp(sample % 4, axis=1) == 0)
    w_runs, w_scenarios = cluster_weights(np.random.default_rng(2), 3, 4, 50)
    np.testing.assert_array_equal(w_runs.sum(axis=1), 3) and np.testing.assert_array_equal(w_scenarios.sum(axis=1), 4)
    # the weights are the counts of the same draws: the weighted mean equals the resampled matrix's mean
    means = np.einsum("br,rt,bt->b", w_runs, matrix, w_scenarios) / 12
    np.testing.assert_allclose(means, sample.mean(axis=(1, 2)))


def test_normalised_score_of_a_policy_halfway_between_the_anchors_is_one_half_exactly():
    rng = np.random.default_rng(3)
    zero = rng.normal(100.0, 30.0, size=(1, 80))
    ref = zero + rng.uniform(50.0, 150.0, size=(1, 80))
    x = zero + 0.5 * (ref - zero)  # on every scenario
    score = normalized_score_interval(np.repeat(x, 3, axis=0), zero, ref, 500, 0)
    assert (score.value, score.low, score.high) == pytest.approx((0.5, 0.5, 0.5))
    assert normalized_score_interval(ref, zero, ref, 200, 0).value == pytest.approx(1.0)
    assert normalized_score_interval(zero, zero, ref, 200, 0).value == pytest.approx(0.0)
    assert normalized_score_interval(x, ref, zero, 200, 0) is None  # the reference below the anchor: undefined


def test_probability_of_improvement_interval_matches_rliable_and_separates_clear_cases():
    from rliable import metrics

    rng = np.random.default_rng(4)
    x, y = rng.normal(0.3, 1.0, size=(5, 50)), rng.normal(0.0, 1.0, size=(1, 50))
    interval = poi_interval(x, y, 300, 0)
    assert interval.value == pytest.approx(metrics.probability_of_improvement(x, y), rel=1e-12)
    assert interval.value == pytest.approx(probability_of_improvement(x, y))
    assert poi_interval(x + 5.0, y, 300, 0).low > 0.5 and poi_interval(x - 5.0, y, 300, 0).high < 0.5
    same = poi_interval(y, y, 100, 0)
    assert (same.value, same.low, same.high) == (0.5, 0.5, 0.5)


def test_sign_of_an_interval():
    assert sign_of(Interval(1.0, 0.1, 2.0)) == "above zero"
    assert sign_of(Interval(-1.0, -2.0, -0.1)) == "below zero"
    assert sign_of(Interval(0.5, -0.1, 1.0)) == "cannot tell"
    assert sign_of(None) == "cannot tell"


def test_rates_with_no_or_every_event_keep_their_end():
    count, interval, deff = clustered_rate(np.zeros((4, 50), bool), 200, 0)
    assert (count, interval.value, interval.low, deff) == (0, 0.0, 0.0, 1.0)
    assert interval.high == pytest.approx(wilson_interval(0, 200)[1])
    count, interval, _ = clustered_rate(np.ones((1, 30), bool), 200, 0)
    assert (count, interval.value, interval.high) == (30, 1.0, 1.0)
    with pytest.raises(ConfigurationError, match="0/1"):
        clustered_rate(np.full((1, 3), 0.5), 100, 0)


# ---------------------------------------------------------------------------------------------- widths
def test_a_controllers_mean_interval_is_the_standard_error_of_iid_scenarios():
    data = np.random.default_rng(5).normal(3.0, 2.0, size=(1, 400))
    interval = mean_interval(data, 4000, 0)
    half = 1.96 * data.std() / np.sqrt(data.size)
    assert interval.value == pytest.approx(data.mean())
    assert interval.high - interval.low == pytest.approx(2 * half, rel=0.1)


def test_a_paired_difference_is_as_narrow_as_the_spread_of_the_differences():
    """Hard and easy scenarios (spread 50) shift both policies alike: pairing leaves the differences (spread 1)."""
    rng = np.random.default_rng(6)
    difficulty = rng.normal(0.0, 50.0, size=300)
    y = (difficulty + rng.normal(0.0, 1.0, 300))[None]
    x = (difficulty + 2.0 + rng.normal(0.0, 1.0, 300))[None]
    interval = paired_difference_interval(x, y, 4000, 0)
    d = (x - y).ravel()
    assert interval.value == pytest.approx(d.mean())
    assert interval.high - interval.low == pytest.approx(2 * 1.96 * d.std() / np.sqrt(d.size), rel=0.1)
    assert interval.low > 0  # the known difference of 2 is seen; unpaired intervals of each mean span +-5.7
    separate = mean_interval(x, 1000, 0), mean_interval(y, 1000, 1)
    assert separate[0].low < separate[1].high  # the two means' own intervals overlap


# ---------------------------------------------------------------------------------------------- coverage
def _coverage(draw, interval_of, truth: float, count: int) -> float:
    rng = np.random.default_rng(7)
    return float(np.mean([_covers(interval_of(draw(rng), k), truth) for k in range(count)]))


def test_paired_difference_covers_a_known_difference_of_means():
    """Policy x has runs (10 seeds, seed effects of sd 1) with true mean difference 1.5 over the reference."""

    def draw(rng):
        difficulty = rng.normal(0.0, 10.0, size=60)
        y = (difficulty + rng.normal(0.0, 1.0, 60))[None]
        x = difficulty + 1.5 + rng.normal(0.0, 1.0, size=(10, 1)) + rng.normal(0.0, 1.0, size=(10, 60))
        return x, y

    coverage = _coverage(draw, lambda d, k: paired_difference_interval(d[0], d[1], 400, k), 1.5, 300)
    assert 0.87 <= coverage <= 1.0, coverage  # 10 clusters: a bootstrap covers a little under 95 %


def _seeded_events(rng, runs: int = 10, scenarios: int = 200) -> np.ndarray:
    """Collisions whose rate depends on the training seed: half the seeds collide at 2 %, half at 20 %."""
    rates = rng.choice([0.02, 0.20], size=(runs, 1))
    return rng.random((runs, scenarios)) < rates


def test_cluster_aware_rate_intervals_cover_where_pooled_wilson_intervals_do_not():
    truth = 0.11  # the mean over seeds of the seed's collision rate

    def clustered(events, k):
        return clustered_rate(events, 400, k)[1]

    def pooled(events, k):
        low, high = wilson_interval(int(events.sum()), int(events.size))
        return Interval(events.mean(), low, high)

    good = _coverage(_seeded_events, clustered, truth, 300)
    naive = _coverage(_seeded_events, pooled, truth, 300)
    assert good >= 0.88, good
    assert naive <= 0.6, naive  # the pooled interval is about a quarter as wide as it must be
    events = _seeded_events(np.random.default_rng(8))
    deff = clustered_rate(events, 1000, 0)[2]
    assert deff > 5  # the design effect: far fewer independent episodes than 2000


def test_the_stratified_bootstrap_misses_seed_effects_the_cluster_bootstrap_keeps():
    """Means with seed effects (sd 2) over 10 seeds: rliable's stratified resampling treats them as noise."""

    def draw(rng):
        return rng.normal(0.0, 2.0, size=(10, 1)) + rng.normal(0.0, 1.0, size=(10, 100))

    cluster = _coverage(draw, lambda d, k: mean_interval(d, 400, k), 0.0, 300)
    stratified = _coverage(draw, lambda d, k: bootstrap_interval(d, "mean", 400, k), 0.0, 300)
    assert cluster >= 0.87, cluster  # 10 clusters: a little under 95 %, as any bootstrap of 10 values
    assert stratified <= 0.4, stratified


def test_cvar_interval_brackets_a_known_tail():
    """Exponential episodes: the worst tenth of -Exp(1) has mean -(1 + ln 10) = -3.3026."""

    def draw(rng):
        return -rng.exponential(1.0, size=(1, 2000))

    coverage = _coverage(draw, lambda d, k: cvar_interval(d, 300, k), -(1.0 + np.log(10.0)), 200)
    assert coverage >= 0.85, coverage


# ---------------------------------------------------------------------------------------------- rliable's forms kept
def test_wilson_interval_matches_known_values():
    low, high = wilson_interval(1, 20)
    assert low == pytest.approx(0.00889, abs=5e-5) and high == pytest.approx(0.23611, abs=5e-5)
    assert wilson_interval(0, 20) == (0.0, pytest.approx(0.16113, abs=5e-5))
    low, high = wilson_interval(20, 20)
    assert high == 1.0 and low == pytest.approx(1 - 0.16113, abs=5e-5)


def test_wilson_interval_is_the_score_test_inversion():
    """The interval's ends are the p at which the score statistic |p_hat - p| / sqrt(p (1 - p) / n) is z."""
    n, k, z = 37, 9, 1.959963984540054
    for p in wilson_interval(k, n):
        assert abs(k / n - p) / np.sqrt(p * (1 - p) / n) == pytest.approx(z, rel=1e-9)


@pytest.mark.parametrize(("successes", "n"), [(-1, 5), (6, 5), (0, 0), (1.5, 5), (True, 5)])
def test_wilson_interval_rejects_bad_counts(successes, n):
    with pytest.raises(ConfigurationError, match=r"successes|n must"):
        wilson_interval(successes, n)


def test_a_controllers_rate_interval_is_wilsons():
    events = np.zeros((1, 40), bool)
    events[0, :7] = True
    _, interval, deff = clustered_rate(events, 500, 0)
    assert deff == pytest.approx(1.0, abs=0.25)  # one run: the bootstrap's variance is the binomial one
    low, high = wilson_interval(7, 40)
    assert interval.low == pytest.approx(low, abs=0.02) and interval.high == pytest.approx(high, abs=0.02)


def test_iqm_is_the_mean_of_the_middle_half():
    values = np.random.default_rng(0).normal(size=(4, 25))
    ordered = np.sort(values.ravel())
    assert iqm(values) == pytest.approx(ordered[25:75].mean(), rel=1e-12)


def test_stratified_resamples_keep_runs_within_scenarios():
    from agents.study.statistics import stratified_resamples

    rng = np.random.default_rng(1)
    matrix = np.arange(12.0).reshape(3, 4)  # entry = 4 * run + scenario
    runs, tasks = stratified_resamples(rng, 3, 4, 50)
    sample = matrix[runs, tasks]
    assert sample.shape == (50, 3, 4)
    assert np.all(np.ptp(sample % 4, axis=1) == 0)


def test_bootstrap_interval_is_seeded_and_a_point_for_constant_scores():
    data = np.random.default_rng(3).normal(size=(3, 30))
    assert bootstrap_interval(data, "iqm", 300, 7) == bootstrap_interval(data, "iqm", 300, 7)
    constant = bootstrap_interval(np.full((2, 5), 4.0), "iqm", 100, 0)
    assert (constant.low, constant.value, constant.high) == (4.0, 4.0, 4.0)
    with pytest.raises(ConfigurationError, match="statistic"):
        bootstrap_interval(data, "median", 100, 0)
    with pytest.raises(ConfigurationError, match="finite"):
        bootstrap_interval(np.array([[1.0, np.nan]]), "mean", 100, 0)
    assert mean_interval(data, 300, 7) == mean_interval(data, 300, 7)


def test_stratified_poi_interval_matches_rliable():
    from rliable import metrics

    from agents.study.statistics import probability_of_improvement_interval

    rng = np.random.default_rng(4)
    x, y = rng.normal(0.3, 1.0, size=(5, 20)), rng.normal(0.0, 1.0, size=(3, 20))
    y[:, :3] = np.round(y[:, :3])
    x[:2, :3] = y[:2, :3]  # some ties
    assert probability_of_improvement(x, y) == pytest.approx(metrics.probability_of_improvement(x, y), rel=1e-12)
    interval = probability_of_improvement_interval(x, y, 200, 1)
    assert interval.low <= interval.value <= interval.high


def test_performance_profile_is_the_fraction_above_each_threshold():
    from agents.study.statistics import performance_profile

    scores = np.array([[0.0, 1.0, 2.0, 3.0]])
    profile, band = performance_profile(scores, [-1.0, 0.5, 2.5, 4.0], 200, seed=0)
    np.testing.assert_allclose(profile, [1.0, 0.75, 0.25, 0.0])
    assert band.shape == (2, 4) and np.all(band[0] <= profile + 1e-12) and np.all(profile <= band[1] + 1e-12)


def test_separation_speaks_only_where_intervals_separate():
    from agents.study.statistics import separation

    a, b = Interval(2.0, 1.5, 2.5), Interval(1.0, 0.5, 1.4)
    assert separation(a, b) == "better" and separation(b, a) == "worse"
    assert separation(a, b, higher_is_better=False) == "worse"
    assert separation(a, Interval(1.6, 1.0, 1.6)) == "cannot tell"
