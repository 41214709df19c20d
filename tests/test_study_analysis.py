"""The study's analysis and document on made-up results whose answer is known: verdicts from paired intervals,
the paragraphs that state them, budget parity, ``study.json``'s schema, and hostile strings escaped."""

from __future__ import annotations

import numpy as np
import pytest

from agents.config import VALIDATION_SEED
from agents.study.analysis import FLAT_CHANGE, Curve, analyse, curve_flatness, study_json, union_length
from agents.study.config import StudyConfig, StudyPolicy, TrainingDistribution
from agents.study.document import code, code_block, document, suite_paragraph, text

N = 60
HOSTILE = 'p<span style="background:url(http://x.invalid/a.png)">S</span> [link](http://x.invalid) | `tick` # h'


def _provenance() -> dict:
    entry = {"host": "h", "machine": "x86_64, Linux, 2 logical CPUs", "load_1min": 1.5, "utc": "2026-01-01T00:00:00Z",
             "commit": "abc", "versions": {"python": "3.11"}}  # fmt: skip
    return {"start": entry, "end": {**entry, "load_1min": 2.5, "utc": "2026-01-01T00:10:00Z"}}


def _metrics(returns: np.ndarray, collisions: np.ndarray) -> dict:
    length = np.where(collisions, 500, 1000)
    return {
        "episode_return": returns.round(4).tolist(),
        "length": length.tolist(),
        "rms_tracking_error": np.where(collisions, 3.0, 0.004).tolist(),
        "min_clearance": np.where(collisions, -0.01, 0.04).tolist(),
        "collision": collisions.tolist(),
        "danger_time": np.where(collisions, 5.0, 0.5).tolist(),
        "success": (~collisions).tolist(),
    }


def _entry(returns, collisions, first: int = 200_000_000) -> dict:
    return {"seeds": {"first": first, "count": len(returns)}, "metrics": _metrics(returns, collisions)}


def _controller(returns, collisions, validation: dict | None = None) -> dict:
    return {"trial": {"seed": 0, "kind": "controller", "sweep": "", "code": "c"}, "training": None,
            "score_wall_time_s": 2.0, "suites": {"random": _entry(returns, collisions)}, "validation": validation,
            "provenance": _provenance()}  # fmt: skip


def _learned(seed: int, returns, collisions, curve_returns, wall: float, steps: int = 1000) -> dict:
    validation_seed = VALIDATION_SEED + 1000 * seed
    training = {
        "timesteps": steps,
        "wall_time_s": wall + 5.0,
        "trainer_wall_time_s": wall,
        "attempts": [
            {"started_utc": "2026-01-01T00:00:00Z", "wall_time_s": 5.0, "finished": False},
            {"started_utc": "2026-01-01T00:01:00Z", "wall_time_s": wall, "finished": True},
        ],
        "curve": {"timesteps": [steps / 2, steps], "wall_time_s": [wall / 2, wall], "return_mean": list(curve_returns)},
        "validation": {
            "name": "validation",
            "env_id": "PA10AvoidRandom-v2",
            "settings": {},
            "task": "env",
            "seeds": [validation_seed],
        },
    }
    return {"trial": {"seed": seed, "kind": "learned", "sweep": "", "code": "c"}, "training": training,
            "score_wall_time_s": 1.0, "suites": {"random": _entry(returns, collisions)}, "validation": None,
            "provenance": _provenance()}  # fmt: skip


def _study(description: str = "", note: str = "", tuned: str = "") -> StudyConfig:
    mixed = TrainingDistribution("mixed", "PA10AvoidRandom-v2", task="mixed")

    def agent(name: str, **extra) -> StudyPolicy:
        return StudyPolicy(name, agent=name, distribution=mixed, trainer="sb3", seeds=(0, 1), total_steps=1000,
                           **extra)  # fmt: skip

    policies = (
        StudyPolicy("dann"),
        StudyPolicy("zero"),
        agent("ppo-residual", budget=note, tuned=tuned, tuning_trials=4, tuning_steps=500),
        agent("ppo"),
    )
    return StudyConfig("t", policies, (("random", N),), {"mixed": mixed}, "mixed", bootstrap_reps=300,
                       description=description)  # fmt: skip


def _results() -> dict:
    rng = np.random.default_rng(0)
    dann = rng.normal(1600.0, 40.0, N)
    zero = dann - 500.0 + rng.normal(0.0, 5.0, N)
    none = np.zeros(N, bool)
    validation = {"validation:mixed:sb3": {"seeds": [VALIDATION_SEED, VALIDATION_SEED + 1000],
                                           "metrics": {"episode_return": [1600.0, 1620.0]}}}  # fmt: skip
    zero_validation = {"validation:mixed:sb3": {"seeds": [VALIDATION_SEED, VALIDATION_SEED + 1000],
                                                "metrics": {"episode_return": [1100.0, 1120.0]}}}  # fmt: skip
    collides = rng.random((2, N)) < 0.25
    return {
        "dann": [_controller(dann, none, validation)],
        "zero": [_controller(zero, none, zero_validation)],
        "ppo-residual": [
            _learned(s, dann + 10.0 + rng.normal(0, 1.0, N), none, [1500.0, 1610.0 + 20 * s], wall=100.0 + 50 * s)
            for s in (0, 1)
        ],
        "ppo": [
            _learned(s, np.where(collides[s], dann - 300.0, dann - 5.0), collides[s], [1000.0, 1050.0], wall=30.0)
            for s in (0, 1)
        ],
    }


@pytest.fixture(scope="module")
def analysis():
    return analyse(_study(), _results())


def test_verdicts_follow_the_paired_intervals(analysis):
    rows = analysis.rows["random"]
    better, worse = rows["ppo-residual"], rows["ppo"]
    assert better.verdicts["return"] == "better" and better.diff_return.low > 0
    assert better.diff_return.value == pytest.approx(10.0, abs=0.5)
    assert worse.verdicts["return"] == "worse" and worse.verdicts["collision"] == "worse"
    assert worse.collisions == sum(sum(r["suites"]["random"]["metrics"]["collision"]) for r in _results()["ppo"])
    assert rows["dann"].verdicts == {} and rows["dann"].diff_return is None
    # the normalised score: 1 + 10 / (R_dann - R_zero), the anchors on the same scenarios
    dann = np.array(_results()["dann"][0]["suites"]["random"]["metrics"]["episode_return"])
    zero = np.array(_results()["zero"][0]["suites"]["random"]["metrics"]["episode_return"])
    assert better.score_norm.value == pytest.approx(1 + better.diff_return.value / (dann.mean() - zero.mean()))
    assert rows["zero"].score_norm.value == pytest.approx(0.0) and rows["dann"].score_norm.value == pytest.approx(1.0)
    assert worse.return_cvar10.value == pytest.approx(np.sort(np.concatenate([
        r["suites"]["random"]["metrics"]["episode_return"] for r in _results()["ppo"]]))[:12].mean())  # fmt: skip


def test_the_paragraph_states_who_beats_the_reference_by_how_much_and_at_what_cost(analysis):
    paragraph = suite_paragraph(analysis, "random")
    assert "Learned policies that beat `dann`" in paragraph
    difference = analysis.rows["random"]["ppo-residual"].diff_return
    assert f"`ppo-residual` by {difference.value:+.1f} [{difference.low:+.1f}, {difference.high:+.1f}]" in paragraph
    assert abs(difference.value - 10.0) < 0.5 and "normalised score 1.02 [1.02, 1.02]" in paragraph
    # (105 + 155) / 2 s of training per seed, every attempt counted
    assert "1,000 env steps and 2.2 min of training per seed on `mixed`, tuned by 4 trials x 500 steps" in paragraph
    assert "Below `dann` (interval below zero): `ppo` -" in paragraph
    assert "more: `ppo`" in paragraph  # collisions
    assert "Of the residual policies (a correction of the DANN) scored here, `ppo-residual` beats `dann`." in paragraph


def test_where_no_learned_policy_beats_the_reference_the_paragraph_says_so():
    results = _results()
    for r in results["ppo-residual"]:
        m = r["suites"]["random"]["metrics"]
        m["episode_return"] = [v - 20.0 for v in m["episode_return"]]
    paragraph = suite_paragraph(analyse(_study(), results), "random")
    assert "No learned policy beats `dann` here" in paragraph and "the closest, `ppo-residual`, is -" in paragraph


def test_budget_parity_at_equal_steps_and_equal_wall_time(analysis):
    budget = analysis.budgets["ppo-residual"]
    assert budget.wall_s == (105.0, 155.0) and budget.trainer_wall_s == (100.0, 150.0) and budget.interrupted == 2
    parity = analysis.parity["validation:mixed:sb3"]
    assert parity.steps == 1000 and parity.wall_s == 30.0
    # ppo-residual at 30 s: its first evaluations were at 50 s and 75 s of training, after the common budget
    assert parity.rows["ppo-residual"]["at_wall"] is None
    # at 1000 steps: seed 0 returns 1610 on validation seeds where dann 1600 and zero 1100 -> 1.02; seed 1 1630 -> 1.02
    assert parity.rows["ppo-residual"]["at_steps"] == pytest.approx(np.mean([(1610 - 1100) / 500, (1630 - 1120) / 500]))
    assert parity.rows["ppo"]["at_wall"] == pytest.approx(np.mean([(1050 - 1100) / 500, (1050 - 1120) / 500]))


def test_study_json_has_the_issues_schema(analysis):
    data = study_json(analysis)
    row = data["agents"]["ppo-residual"]["suites"]["random"]
    for key in ("episodes", "return_iqm", "return_ci", "collision_rate", "collision_ci", "success_rate", "success_ci",
                "cost_mean", "cost_ci", "score_norm", "score_norm_ci", "return_mean", "return_cvar10", "paired_diff",
                "paired_diff_ci"):  # fmt: skip
        assert key in row
    assert row["episodes"] == 2 * N and row["paired_diff_ci"][0] > 0
    agent = data["agents"]["ppo-residual"]
    assert agent["budget_steps"] == 1000 and agent["budget_wall_s"] == pytest.approx(130.0)
    assert agent["tuning_trials"] == 4 and data["agents"]["dann"]["suites"]["random"]["paired_diff"] is None
    assert data["study"]["provenance"]["load_1min"] == [1.5, 2.5]


def test_user_given_strings_are_escaped_in_the_document():
    analysis = analyse(_study(description=HOSTILE, note=HOSTILE, tuned=HOSTILE), _results())
    markdown = document(analysis, "pa10-gym study --config ```x```", {}, 1.0)
    for raw in ("<span", "](http://x.invalid)", "`tick`", "\n# h"):
        assert raw not in markdown
    assert '&lt;span style="background:url\\(http://x.invalid/a.png\\)"&gt;' in markdown
    assert "````\npa10-gym study --config ```x```\n````" in markdown  # the command in a longer fence


def test_escaping_helpers():
    assert text("a*b_c<d>&\nnext") == "a\\*b\\_c&lt;d&gt;&amp; next"
    assert code("x`y") == "``x`y``" and code("`x") == "`` `x ``"
    assert code_block("a ``` b").startswith("````\n")


def _curve(timesteps, score) -> Curve:
    score = None if score is None else np.asarray(score, dtype=float)
    returns = np.zeros((1 if score is None else score.shape[0], len(timesteps)))
    return Curve("p", "validation:mixed:sb3", np.asarray(timesteps, float), returns, returns, score, 1.0, 0.0)


def test_a_curve_is_flat_rising_or_falling_by_its_change_over_the_last_half_of_its_budget():
    steps = [250, 500, 750, 1000]
    # two seeds; from the evaluation at 500 (half of 1000) to the last one
    flat = curve_flatness(_curve(steps, [[0.0, 0.50, 0.9, 0.52], [0.0, 0.60, 0.1, 0.64]]))
    assert (flat.start_steps, flat.end_steps) == (500, 1000) and flat.change == pytest.approx(0.03)
    assert flat.verdict == "flat" and abs(flat.change) < FLAT_CHANGE
    assert curve_flatness(_curve(steps, [[0.0, 0.2, 0.3, 0.4]])).verdict == "rising"
    falling = curve_flatness(_curve(steps, [[0.0, 0.5, 0.3, 0.2]]))
    assert falling.verdict == "falling" and falling.change == pytest.approx(-0.3)
    # no evaluation at or before half the budget: the first one is the start
    early = curve_flatness(_curve([600, 1000], [[0.1, 0.3]]))
    assert early.start_steps == 600 and early.change == pytest.approx(0.2)
    assert curve_flatness(_curve([1000], [[0.5]])) is None
    assert curve_flatness(_curve(steps, None)) is None


def test_the_budget_table_and_study_json_say_how_each_learning_curve_ends(analysis):
    # ppo-residual's validation scores go from 0.80 / 0.76 at 500 steps to 1.02 / 1.02 at 1000: +0.24, rising
    agent = study_json(analysis)["agents"]["ppo-residual"]
    assert agent["curve_change_last_half"] == pytest.approx(0.24) and agent["curve_verdict"] == "rising"
    assert agent["curve_compared_steps"] == [500, 1000]
    assert "+0.240 (rising; 500 -> 1,000)" in document(analysis, "pa10-gym study --config s.toml", {}, 3.0)


def test_union_length_merges_overlaps_and_counts_runs():
    assert union_length([]) == (0.0, 0)
    assert union_length([(0.0, 10.0)]) == (10.0, 1)
    # overlapping, nested and touching spans merge; a gap starts a new run
    spans = [(5.0, 12.0), (0.0, 10.0), (2.0, 3.0), (12.0, 14.0), (100.0, 101.5)]
    assert union_length(spans) == (15.5, 2)


def test_busy_wall_time_is_the_union_of_attempts_and_scoring():
    """Two trials side by side and one three days later: the busy time leaves the pause out."""
    rng = np.random.default_rng(0)
    returns, collisions = rng.normal(size=N), np.zeros(N, bool)
    late = _learned(1, returns, collisions, [1.0, 2.0], wall=30.0)
    late["training"]["attempts"] = [{"started_utc": "2026-01-04T00:00:00Z", "wall_time_s": 30.0, "finished": True}]
    late["provenance"] = {"start": late["provenance"]["start"],
                          "end": {**late["provenance"]["end"], "utc": "2026-01-04T00:00:40Z"}}  # fmt: skip
    results = {"ppo": [_learned(0, returns, collisions, [1.0, 2.0], wall=30.0), late]}
    from agents.study.analysis import _provenance

    prov = _provenance(results)
    # trial 0: attempts [0, 5] and [60, 90], scoring [599, 600]; trial 1: attempt [0, 30], scoring [39, 40] (day 4)
    assert prov["busy_wall_s"] == pytest.approx(5 + 30 + 1 + 30 + 1)
    assert prov["busy_spans"] == 5
    assert prov["utc"] == ["2026-01-01T00:00:00Z", "2026-01-04T00:00:40Z"]
