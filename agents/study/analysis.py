"""The numbers of a study, from its trials' results: what ``study.json``, the figures and the document show.

:func:`analyse` turns the trial results (:mod:`agents.study.trials`) into a :class:`StudyAnalysis`;
``study.json`` is its :attr:`StudyAnalysis.agents` exactly. Every bootstrap is seeded from the
suite's and policy's names, so the same results give the same numbers.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.study.config import StudyConfig
from agents.study.statistics import (
    Interval,
    bootstrap_interval,
    performance_profile,
    probability_of_improvement_interval,
    separation,
    wilson_interval,
)
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import METRICS

__all__ = ["PROFILE_POINTS", "StudyAnalysis", "SuiteRow", "analyse", "study_json"]

#: Thresholds of a performance profile.
PROFILE_POINTS = 101


@dataclass(frozen=True)
class SuiteRow:
    """One policy on one suite.

    Attributes:
        episodes: runs x scenarios.
        runs: training seeds (1 for a controller).
        scenarios: held-out scenarios.
        ret: IQM of the return with its 95 % CI.
        cost: mean danger time [s] with its 95 % CI.
        collisions, successes: episode counts.
        collision, success: rates with Wilson 95 % intervals.
        poi: probability of improvement over the reference, with its CI (``None`` for the reference).
        verdicts: against the reference, ``"better"``, ``"worse"`` or ``"cannot tell"`` per
            ``return``, ``cost``, ``collision``, ``success`` and ``poi`` (empty for the reference).
    """

    episodes: int
    runs: int
    scenarios: int
    ret: Interval
    cost: Interval
    collisions: int
    successes: int
    collision: Interval
    success: Interval
    poi: Interval | None
    verdicts: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class StudyAnalysis:
    """Everything computed from the results.

    Attributes:
        config: the study.
        seeds: policy -> its seeds.
        rows: suite -> policy -> :class:`SuiteRow`.
        profiles: suite -> ``{"taus": (K,), policy: (profile (K,), band (2, K))}``.
        curves: learned agent -> ``{"timesteps": (P,), "returns": (seeds, P), "wall_time_s": (seeds, P)}``.
        times: policy -> ``{"train_s": [per seed], "score_s": [per seed], "timesteps": [per seed]}``.
        codes: the source hashes of the trials (:func:`agents.study.trials.code_hash`).
        reference_validation: the reference controller's mean return on the learned agents'
            validation seeds (``None`` without learned agents), the reference line of the learning curves.
    """

    config: StudyConfig
    seeds: dict[str, list[int]]
    rows: dict[str, dict[str, SuiteRow]]
    profiles: dict[str, dict[str, Any]]
    curves: dict[str, dict[str, np.ndarray]]
    times: dict[str, dict[str, list[float]]]
    codes: frozenset[str] = frozenset()
    reference_validation: float | None = None


def _seed(*names: str) -> int:
    return zlib.crc32("/".join(names).encode())


def _matrix(results: list[dict[str, Any]], suite: str, metric: str) -> np.ndarray:
    """``(runs, scenarios)`` of one metric: one row per trial."""
    rows = [np.asarray(r["suites"][suite]["metrics"][metric], dtype=float) for r in results]
    seeds = {tuple(r["suites"][suite]["seeds"]) for r in results}
    if len(seeds) != 1:
        raise ConfigurationError(f"every trial must be scored on the same scenarios of {suite}, got {len(seeds)} sets")
    return np.stack(rows)


def _rate(events: np.ndarray) -> tuple[int, Interval]:
    count, n = int(np.sum(events)), int(events.size)
    low, high = wilson_interval(count, n)
    return count, Interval(count / n, low, high)


def _row(config: StudyConfig, name: str, suite: str, results: list[dict], reference: list[dict] | None) -> SuiteRow:
    reps = config.bootstrap_reps
    returns = _matrix(results, suite, "episode_return")
    cost = _matrix(results, suite, "danger_time")
    collisions, collision = _rate(_matrix(results, suite, "collision") > 0.5)
    successes, success = _rate(_matrix(results, suite, "success") > 0.5)
    poi = None
    if reference is not None:
        poi = probability_of_improvement_interval(
            returns, _matrix(reference, suite, "episode_return"), reps, _seed("poi", suite, name)
        )
    return SuiteRow(
        episodes=int(returns.size),
        runs=returns.shape[0],
        scenarios=returns.shape[1],
        ret=bootstrap_interval(returns, "iqm", reps, _seed("return", suite, name)),
        cost=bootstrap_interval(cost, "mean", reps, _seed("cost", suite, name)),
        collisions=collisions,
        successes=successes,
        collision=collision,
        success=success,
        poi=poi,
    )


def _verdicts(row: SuiteRow, ref: SuiteRow) -> dict[str, str]:
    """Against the reference, each in the better direction of its metric (:data:`pa10_gym.scoring.METRICS`)."""
    half = Interval(0.5, 0.5, 0.5)

    def better(metric: str) -> bool:
        return bool(METRICS[metric].higher_is_better)

    return {
        "return": separation(row.ret, ref.ret, better("episode_return")),
        "cost": separation(row.cost, ref.cost, better("danger_time")),
        "collision": separation(row.collision, ref.collision, better("collision")),
        "success": separation(row.success, ref.success, better("success")),
        "poi": separation(row.poi, half) if row.poi is not None else "cannot tell",
    }


def analyse(config: StudyConfig, results: dict[str, list[dict[str, Any]]]) -> StudyAnalysis:
    """The study's numbers from ``results`` (policy -> its trials' results, in seed order)."""
    missing = [a.name for a in config.agents if not results.get(a.name)]
    if missing:
        raise ConfigurationError(f"results must hold every policy of the study, missing {missing}")
    reference = results[config.reference]
    rows: dict[str, dict[str, SuiteRow]] = {}
    profiles: dict[str, dict[str, Any]] = {}
    for suite, _ in config.suites:
        ref_row = _row(config, config.reference, suite, reference, None)
        suite_rows = {}
        for agent in config.agents:
            if agent.name == config.reference:
                suite_rows[agent.name] = ref_row
                continue
            row = _row(config, agent.name, suite, results[agent.name], reference)
            suite_rows[agent.name] = SuiteRow(**{**row.__dict__, "verdicts": _verdicts(row, ref_row)})
        rows[suite] = suite_rows
        everything = np.concatenate([_matrix(results[a.name], suite, "episode_return").ravel() for a in config.agents])
        taus = np.linspace(float(np.min(everything)), float(np.max(everything)), PROFILE_POINTS)
        profiles[suite] = {"taus": taus}
        for agent in config.agents:
            matrix = _matrix(results[agent.name], suite, "episode_return")
            profiles[suite][agent.name] = performance_profile(
                matrix, taus, max(100, config.bootstrap_reps // 10), _seed("profile", suite, agent.name)
            )
    curves = {}
    times = {}
    for agent in config.agents:
        trials = results[agent.name]
        training = [r["training"] for r in trials]
        times[agent.name] = {
            "train_s": [t["wall_time_s"] if t else 0.0 for t in training],
            "score_s": [float(r["score_wall_time_s"]) for r in trials],
            "timesteps": [t["timesteps"] if t else 0 for t in training],
        }
        if agent.learned and all(t and t["curve"].get("timesteps") for t in training):
            length = min(len(t["curve"]["timesteps"]) for t in training)
            curves[agent.name] = {
                "timesteps": np.asarray(training[0]["curve"]["timesteps"][:length]),
                "returns": np.array([t["curve"]["return_mean"][:length] for t in training]),
                "wall_time_s": np.array([t["curve"]["wall_time_s"][:length] for t in training]),
            }
    seeds = {a.name: [r["trial"]["seed"] for r in results[a.name]] for a in config.agents}
    codes = frozenset(r["trial"].get("code", "") for trials in results.values() for r in trials)
    validation = results[config.reference][0].get("validation") if results.get(config.reference) else None
    reference_validation = float(np.mean(validation["metrics"]["episode_return"])) if validation else None
    return StudyAnalysis(config, seeds, rows, profiles, curves, times, codes, reference_validation)


def study_json(analysis: StudyAnalysis) -> dict[str, Any]:
    """``study.json``: ``{"agents": {NAME: {"seeds", "suites": {SUITE: {...}}}}}`` (the issue's schema)."""
    agents = {}
    for agent in analysis.config.agents:
        suites = {}
        for suite, _ in analysis.config.suites:
            row = analysis.rows[suite][agent.name]
            suites[suite] = {
                "episodes": row.episodes,
                "return_iqm": row.ret.value,
                "return_ci": row.ret.as_list(),
                "collision_rate": row.collision.value,
                "collision_ci": row.collision.as_list(),
                "success_rate": row.success.value,
                "success_ci": row.success.as_list(),
                "cost_mean": row.cost.value,
                "cost_ci": row.cost.as_list(),
            }
        agents[agent.name] = {"seeds": analysis.seeds[agent.name], "suites": suites}
    return {"agents": agents}
