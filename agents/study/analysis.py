"""The numbers of a study, from its trials' results: what ``study.json``, the figures and the document show.

:func:`analyse` turns the trial results (:mod:`agents.study.trials`) into a :class:`StudyAnalysis`;
:func:`study_json` writes it out. Every bootstrap is seeded from the suite's and policy's names, so
the same results give the same numbers.

- Per suite and policy (:class:`SuiteRow`): the normalised score ``(R - R_anchor) / (R_reference -
  R_anchor)`` of mean returns, the mean, IQM and CVaR at 10 % of the return, collision and success
  rates, danger time and RMS tracking error, each with its 95 % interval, and against the reference
  the paired differences of mean return, collision rate and success rate and the probability of
  improvement (:mod:`agents.study.statistics`).
- Per learned policy (:class:`Budget`): its training budget per seed in env steps and in wall time
  (every attempt, a killed one included), and the tuning search behind its values (trials x steps).
- Per training distribution and trainer (:class:`Parity`): every learned policy trained there at the
  same number of env steps and at the same training wall time, read off its learning curve on the
  validation scenarios, normalised by the reference's and anchor's returns on those scenarios.
- Per handicap swept (:class:`SweepRow`): every swept controller at every size of the handicap.
"""

from __future__ import annotations

import json
import zlib
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

import numpy as np

from agents.study.config import StudyConfig
from agents.study.results import seeds_of
from agents.study.statistics import (
    Interval,
    clustered_rate,
    cvar_interval,
    iqm_interval,
    mean_interval,
    normalized_score_interval,
    paired_difference_interval,
    performance_profile,
    poi_interval,
    sign_of,
)
from agents.study.trials import sweep_name, validation_name
from pa10_gym.errors import ConfigurationError
from pa10_gym.suites import HANDICAP_SWEEPS

__all__ = [
    "FLAT_CHANGE",
    "PROFILE_POINTS",
    "Budget",
    "Curve",
    "Flatness",
    "Parity",
    "StudyAnalysis",
    "SuiteRow",
    "SweepRow",
    "analyse",
    "curve_flatness",
    "study_json",
]

#: Thresholds of a performance profile.
PROFILE_POINTS = 101
#: What a verdict against the reference is called, by the sign of the paired interval and the metric's direction.
_VERDICTS = {("above zero", True): "better", ("below zero", True): "worse", ("above zero", False): "worse",
             ("below zero", False): "better"}  # fmt: skip


@dataclass(frozen=True)
class SuiteRow:
    """One policy on one suite (intervals: 95 %, see :mod:`agents.study.statistics`).

    Attributes:
        policy: its name.
        runs, scenarios, episodes: training seeds (1 for a controller), held-out scenarios, their product.
        score_norm: normalised score of the mean return (``None`` where the reference does not beat the anchor).
        return_mean, return_iqm, return_cvar10: mean, IQM and CVaR at 10 % of the return.
        collisions, successes: episode counts; collision, success: their rates (cluster-aware Wilson).
        collision_deff: the design effect of the collision rate's interval.
        danger_time: mean danger time [s]; tracking_rms: mean RMS tracking error [m].
        diff_return, diff_collision, diff_success: paired differences against the reference (policy
            minus reference; ``None`` for the reference).
        poi: probability of improvement of the return over the reference.
        verdicts: ``"better"``, ``"worse"`` or ``"cannot tell"`` against the reference for ``return``,
            ``collision`` and ``success``, from the paired intervals (empty for the reference).
    """

    policy: str
    runs: int
    scenarios: int
    episodes: int
    score_norm: Interval | None
    return_mean: Interval
    return_iqm: Interval
    return_cvar10: Interval
    collisions: int
    collision: Interval
    collision_deff: float
    successes: int
    success: Interval
    danger_time: Interval
    tracking_rms: Interval
    diff_return: Interval | None = None
    diff_collision: Interval | None = None
    diff_success: Interval | None = None
    poi: Interval | None = None
    verdicts: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Budget:
    """What a learned policy's training cost.

    Attributes:
        policy, agent, distribution, trainer: who it is and how it trained.
        seeds: training seeds.
        total_steps: the budget per seed [env steps] (the study file's).
        timesteps: env steps trained, per seed.
        wall_s: training wall time per seed, every attempt counted (a killed one too) [s].
        trainer_wall_s: the trainer's own account of it per seed [s].
        interrupted: attempts that did not finish (killed), summed over seeds.
        tuning_trials, tuning_steps: the search behind its values: trials, env steps per trial.
        tuned: the file of the tuned values; note: the study file's line on the budget.
    """

    policy: str
    agent: str
    distribution: str
    trainer: str
    seeds: tuple[int, ...]
    total_steps: int
    timesteps: tuple[int, ...]
    wall_s: tuple[float, ...]
    trainer_wall_s: tuple[float, ...]
    interrupted: int
    tuning_trials: int
    tuning_steps: int
    tuned: str = ""
    note: str = ""


@dataclass(frozen=True)
class Curve:
    """A learned policy's learning curves on its validation scenarios.

    Attributes:
        policy: its name.
        validation: the validation set's name (:func:`agents.study.trials.validation_name`).
        timesteps: ``(P,)`` env steps of the evaluations (the seeds' shortest common prefix).
        wall_s: ``(seeds, P)`` training wall time at each evaluation (the trainer's clock) [s].
        returns: ``(seeds, P)`` mean validation return.
        score: ``(seeds, P)`` normalised validation score, each seed against the reference and anchor on its
            own validation seeds (``None`` where the reference does not beat the anchor there).
        reference_level, anchor_level: the reference's and anchor's mean return on these seeds.
        env: ``{"env_id", "settings", "task"}`` of the validation episodes (what the trainer validates on).
    """

    policy: str
    validation: str
    timesteps: np.ndarray
    wall_s: np.ndarray
    returns: np.ndarray
    score: np.ndarray | None
    reference_level: float | None
    anchor_level: float | None
    env: dict[str, Any] = field(default_factory=dict)


#: A learning curve has flattened at its budget when the mean normalised validation score of its seeds
#: changed by less than this over the last half of the budget (:func:`curve_flatness`).
FLAT_CHANGE = 0.05


@dataclass(frozen=True)
class Flatness:
    """How a learning curve ends: the change of its normalised validation score over the last half of the budget.

    Attributes:
        start_steps: env steps of the last evaluation at or before half the final one (the first
            evaluation if none is).
        end_steps: env steps of the final evaluation.
        change: mean over seeds of ``score(end) - score(start)`` [normalised score].
        verdict: ``"flat"`` (``|change| < FLAT_CHANGE``), ``"rising"`` or ``"falling"`` (a defect to diagnose).
    """

    start_steps: float
    end_steps: float
    change: float
    verdict: str


def curve_flatness(curve: Curve) -> Flatness | None:
    """Whether ``curve`` has flattened at its budget (see :data:`FLAT_CHANGE`); ``None`` without a normalised
    score or with fewer than two evaluations."""
    if curve.score is None or len(curve.timesteps) < 2:
        return None
    before = np.flatnonzero(curve.timesteps <= curve.timesteps[-1] / 2 + 1e-9)
    start = int(before[-1]) if len(before) else 0
    change = float(np.mean(curve.score[:, -1] - curve.score[:, start]))
    verdict = "flat" if abs(change) < FLAT_CHANGE else ("rising" if change > 0 else "falling")
    return Flatness(float(curve.timesteps[start]), float(curve.timesteps[-1]), change, verdict)


@dataclass(frozen=True)
class Parity:
    """The learned policies of one training distribution (and trainer) at the same budget.

    Attributes:
        validation: the validation set's name.
        steps: the common env steps (the smallest final evaluation among them).
        wall_s: the common training wall time [s] (the smallest final evaluation time among them).
        rows: policy -> ``{"at_steps", "at_wall", "final"}``: the normalised validation score (mean over
            seeds) at the last evaluation within each budget (``None``: no evaluation within it), and
            ``"at_steps_at"`` / ``"at_wall_at"``: the steps of the evaluations used (mean over seeds).
    """

    validation: str
    steps: int
    wall_s: float
    rows: dict[str, dict[str, float | None]]


@dataclass(frozen=True)
class SweepRow:
    """One controller at one size of a handicap, on the sweep's scenarios of the base suite.

    ``score_norm`` is against the anchor and the reference at the handicap's off size (the first).
    """

    size: Any
    score_norm: Interval | None
    return_mean: Interval
    collision: Interval
    success: Interval
    danger_time: float
    tracking_rms: float


@dataclass(frozen=True)
class StudyAnalysis:
    """Everything computed from the results.

    Attributes:
        config: the study.
        seeds: policy -> its seeds.
        rows: suite -> policy -> :class:`SuiteRow` (the policies scored on it).
        profiles: suite -> ``{"taus": (K,), policy: (profile (K,), band (2, K))}``.
        budgets: learned policy -> :class:`Budget`.
        curves: learned policy -> :class:`Curve` (where its runs wrote one).
        parity: validation set name -> :class:`Parity`.
        sweeps: handicap -> policy -> its :class:`SweepRow` per size.
        score_s: policy -> scoring wall time per trial [s].
        codes: the source hashes of the trials (:func:`agents.study.trials.code_hash`).
        provenance: ``{"hosts", "machines", "commits", "load_1min": (min, max), "versions", "utc": (first, last),
            "busy_wall_s", "busy_spans"}`` over the trials (busy: the union of their work, :func:`union_length`).
    """

    config: StudyConfig
    seeds: dict[str, list[int]]
    rows: dict[str, dict[str, SuiteRow]]
    profiles: dict[str, dict[str, Any]]
    budgets: dict[str, Budget]
    curves: dict[str, Curve]
    parity: dict[str, Parity]
    sweeps: dict[str, dict[str, list[SweepRow]]]
    score_s: dict[str, list[float]]
    codes: tuple[str, ...] = ()
    provenance: dict[str, Any] = field(default_factory=dict)


def _seed(*names: str) -> int:
    return zlib.crc32("/".join(names).encode())


def _matrix(results: list[dict[str, Any]], where: str, name: str, metric: str) -> np.ndarray:
    """``(runs, scenarios)`` of one metric of the score set ``name``: one row per trial."""
    entries = [r[where][name] for r in results]
    seeds = {json_key(e["seeds"]) for e in entries}
    if len(seeds) != 1:
        raise ConfigurationError(f"every trial must be scored on the same scenarios of {name}, got {len(seeds)} sets")
    rows = [[np.inf if v is None else v for v in e["metrics"][metric]] for e in entries]
    return np.asarray(rows, dtype=float)


def json_key(value: Any) -> str:
    """A hashable canonical form of a JSON value."""
    return json.dumps(value, sort_keys=True)


def _row(config: StudyConfig, name: str, suite: str, results: list[dict], ref: list[dict], anchor: list[dict]):
    reps = config.bootstrap_reps

    def seed(what: str) -> int:
        return _seed(what, suite, name)

    def m(trials: list[dict], metric: str) -> np.ndarray:
        return _matrix(trials, "suites", suite, metric)

    returns = m(results, "episode_return")
    ref_returns, zero_returns = m(ref, "episode_return"), m(anchor, "episode_return")
    collisions, collision, deff = clustered_rate(m(results, "collision") > 0.5, reps, seed("collision"))
    successes, success, _ = clustered_rate(m(results, "success") > 0.5, reps, seed("success"))
    is_reference = name == config.reference
    comparisons: dict[str, Any] = {}
    if not is_reference:
        comparisons = {
            "diff_return": paired_difference_interval(returns, ref_returns, reps, seed("diff-return")),
            "diff_collision": paired_difference_interval(
                m(results, "collision"), m(ref, "collision"), reps, seed("diff-collision")
            ),
            "diff_success": paired_difference_interval(
                m(results, "success"), m(ref, "success"), reps, seed("diff-success")
            ),
            "poi": poi_interval(returns, ref_returns, reps, seed("poi")),
        }
        comparisons["verdicts"] = {
            "return": _VERDICTS.get((sign_of(comparisons["diff_return"]), True), "cannot tell"),
            "collision": _VERDICTS.get((sign_of(comparisons["diff_collision"]), False), "cannot tell"),
            "success": _VERDICTS.get((sign_of(comparisons["diff_success"]), True), "cannot tell"),
        }
    return SuiteRow(
        policy=name,
        runs=returns.shape[0],
        scenarios=returns.shape[1],
        episodes=int(returns.size),
        score_norm=normalized_score_interval(returns, zero_returns, ref_returns, reps, seed("score")),
        return_mean=mean_interval(returns, reps, seed("mean")),
        return_iqm=iqm_interval(returns, reps, seed("iqm")),
        return_cvar10=cvar_interval(returns, reps, seed("cvar")),
        collisions=collisions,
        collision=collision,
        collision_deff=deff,
        successes=successes,
        success=success,
        danger_time=mean_interval(m(results, "danger_time"), reps, seed("danger")),
        tracking_rms=mean_interval(m(results, "rms_tracking_error"), reps, seed("rms")),
        **comparisons,
    )


def _budget(policy, trials: list[dict]) -> Budget:
    training = [t["training"] for t in trials]
    return Budget(
        policy=policy.name,
        agent=policy.agent,
        distribution=policy.distribution.name,
        trainer=policy.trainer,
        seeds=tuple(t["trial"]["seed"] for t in trials),
        total_steps=int(policy.total_steps),
        timesteps=tuple(int(t["timesteps"]) for t in training),
        wall_s=tuple(float(t["wall_time_s"]) for t in training),
        trainer_wall_s=tuple(float(t["trainer_wall_time_s"]) for t in training),
        interrupted=sum(1 for t in training for a in t["attempts"] if not a.get("finished", False)),
        tuning_trials=policy.tuning_trials,
        tuning_steps=policy.tuning_steps,
        tuned=policy.tuned,
        note=policy.budget,
    )


def _levels(results: dict[str, list[dict]], config: StudyConfig, name: str, seeds: list[int]):
    """The reference's and anchor's mean returns on the validation seeds ``seeds`` of set ``name``."""
    levels = []
    for controller in (config.reference, config.anchor):
        entry = (results[controller][0].get("validation") or {}).get(name)
        if entry is None:
            return None, None
        by_seed = dict(zip(seeds_of(entry["seeds"]), entry["metrics"]["episode_return"], strict=True))
        if any(s not in by_seed for s in seeds):
            return None, None
        levels.append(float(np.mean([by_seed[s] for s in seeds])))
    return levels[0], levels[1]


def _curve(config: StudyConfig, policy, trials: list[dict], results: dict[str, list[dict]]) -> Curve | None:
    curves = [t["training"]["curve"] for t in trials]
    if not all(c.get("timesteps") for c in curves):
        return None
    length = min(len(c["timesteps"]) for c in curves)
    name = validation_name(policy)
    score_rows, ref_levels, zero_levels = [], [], []
    for t, c in zip(trials, curves, strict=True):
        seeds = list(seeds_of(t["training"]["validation"]["seeds"]))
        ref, zero = _levels(results, config, name, seeds)
        ref_levels.append(ref)
        zero_levels.append(zero)
        returns = np.asarray(c["return_mean"][:length], dtype=float)
        if ref is None or not ref > zero:
            score_rows = None
        elif score_rows is not None:
            score_rows.append((returns - zero) / (ref - zero))
    known = None not in ref_levels
    env = {k: trials[0]["training"]["validation"][k] for k in ("env_id", "settings", "task")}
    return Curve(
        policy=policy.name,
        validation=name,
        timesteps=np.asarray(curves[0]["timesteps"][:length], dtype=float),
        wall_s=np.array([c["wall_time_s"][:length] for c in curves], dtype=float),
        returns=np.array([c["return_mean"][:length] for c in curves], dtype=float),
        score=np.array(score_rows) if score_rows is not None else None,
        reference_level=float(np.mean(ref_levels)) if known else None,
        anchor_level=float(np.mean(zero_levels)) if known else None,
        env=env,
    )


def _at(curve: Curve, budget: float, axis: str) -> tuple[float | None, float | None]:
    """The curve's normalised score (mean over seeds) at its last evaluation within ``budget``, and its steps."""
    if curve.score is None:
        return None, None
    values, steps = [], []
    for k in range(curve.score.shape[0]):
        x = curve.timesteps if axis == "steps" else curve.wall_s[k]
        within = np.flatnonzero(x <= budget + 1e-9)
        if within.size == 0:
            return None, None
        values.append(curve.score[k, within[-1]])
        steps.append(curve.timesteps[within[-1]])
    return float(np.mean(values)), float(np.mean(steps))


def _parity(curves: dict[str, Curve]) -> dict[str, Parity]:
    groups: dict[str, list[Curve]] = {}
    for curve in curves.values():
        groups.setdefault(curve.validation, []).append(curve)
    out = {}
    for name, members in groups.items():
        steps = int(min(c.timesteps[-1] for c in members))
        wall = float(min(np.min(c.wall_s[:, -1]) for c in members))
        rows = {}
        for c in members:
            at_steps, at_steps_at = _at(c, steps, "steps")
            at_wall, at_wall_at = _at(c, wall, "wall")
            final = float(np.mean(c.score[:, -1])) if c.score is not None else None
            rows[c.policy] = {"at_steps": at_steps, "at_steps_at": at_steps_at, "at_wall": at_wall,
                              "at_wall_at": at_wall_at, "final": final}  # fmt: skip
        out[name] = Parity(name, steps, wall, rows)
    return out


def _sweeps(config: StudyConfig, results: dict[str, list[dict]]) -> dict[str, dict[str, list[SweepRow]]]:
    if config.sweeps is None:
        return {}
    out: dict[str, dict[str, list[SweepRow]]] = {}
    reps = config.bootstrap_reps
    for handicap in config.sweeps.handicaps:
        sweep = HANDICAP_SWEEPS[handicap]

        def trial(name: str, handicap: str = handicap) -> list[dict]:
            return [r for r in results[name] if r["trial"]["kind"] == "sweep" and r["trial"]["sweep"] == handicap]

        def matrix(name: str, size_name: str, metric: str) -> np.ndarray:
            return _matrix(trial(name), "suites", size_name, metric)

        off = sweep_name(sweep.argument, sweep.sizes[0])
        zero = matrix(config.anchor, off, "episode_return")
        ref = matrix(config.reference, off, "episode_return")
        out[handicap] = {}
        for name in config.sweeps.controllers:
            rows = []
            for size in sweep.sizes:
                size_name = sweep_name(sweep.argument, size)
                returns = matrix(name, size_name, "episode_return")
                seed = _seed("sweep", handicap, size_name, name)
                rows.append(
                    SweepRow(
                        size=size,
                        score_norm=normalized_score_interval(returns, zero, ref, reps, seed),
                        return_mean=mean_interval(returns, reps, seed),
                        collision=clustered_rate(matrix(name, size_name, "collision") > 0.5, reps, seed)[1],
                        success=clustered_rate(matrix(name, size_name, "success") > 0.5, reps, seed)[1],
                        danger_time=float(matrix(name, size_name, "danger_time").mean()),
                        tracking_rms=float(matrix(name, size_name, "rms_tracking_error").mean()),
                    )
                )
            out[handicap][name] = rows
    return out


def _utc_seconds(stamp: str) -> float:
    """Seconds since the epoch of a ``YYYY-MM-DDTHH:MM:SSZ`` time stamp."""
    return datetime.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=timezone.utc).timestamp()


def _busy_intervals(result: dict[str, Any]) -> list[tuple[float, float]]:
    """The spans of wall time [s since the epoch] a trial's work ran in: each training attempt (from its start,
    for its wall time) and the scoring (its wall time, up to the result's end stamp)."""
    end = _utc_seconds(result["provenance"]["end"]["utc"])
    spans = [(end - float(result["score_wall_time_s"]), end)]
    for attempt in (result.get("training") or {}).get("attempts", []):
        start = _utc_seconds(attempt["started_utc"])
        spans.append((start, start + float(attempt["wall_time_s"])))
    return spans


def union_length(spans: list[tuple[float, float]]) -> tuple[float, int]:
    """The total length of the union of ``spans`` (``(start, end)`` pairs) and how many disjoint runs it has."""
    total, runs, reach = 0.0, 0, -np.inf
    for start, end in sorted(spans):
        if start > reach:
            runs += 1
            total += end - start
        elif end > reach:
            total += end - reach
        reach = max(reach, end)
    return total, runs


def _provenance(results: dict[str, list[dict]]) -> dict[str, Any]:
    trials = [r for rows in results.values() for r in rows]
    ends = [p for r in trials for p in (r["provenance"]["start"], r["provenance"]["end"])]
    loads = [p["load_1min"] for p in ends if isinstance(p.get("load_1min"), (int, float))]
    versions = sorted({json_key(p.get("versions", {})) for p in ends})
    busy_s, spans = union_length([span for r in trials for span in _busy_intervals(r)])
    return {
        "hosts": sorted({p["host"] for p in ends}),
        "machines": sorted({p["machine"] for p in ends}),
        "commits": sorted({p["commit"] for p in ends if p.get("commit")}),
        "load_1min": [min(loads), max(loads)] if loads else None,
        "versions": [json.loads(v) for v in versions],
        "utc": [min(p["utc"] for p in ends), max(p["utc"] for p in ends)],
        "busy_wall_s": busy_s,
        "busy_spans": spans,
    }


def analyse(config: StudyConfig, results: dict[str, list[dict[str, Any]]]) -> StudyAnalysis:
    """The study's numbers from ``results`` (policy -> its trials' results, learned ones in seed order)."""
    missing = [p.name for p in config.policies if not results.get(p.name)]
    if missing:
        raise ConfigurationError(f"results must hold every policy of the study, missing {missing}")

    def main(name: str) -> list[dict]:
        return [r for r in results[name] if r["trial"]["kind"] != "sweep"]

    ref, anchor = main(config.reference), main(config.anchor)
    rows: dict[str, dict[str, SuiteRow]] = {}
    profiles: dict[str, dict[str, Any]] = {}
    for suite, _ in config.suites:
        scored = [p for p in config.policies if suite in config.scored_on(p)]
        rows[suite] = {p.name: _row(config, p.name, suite, main(p.name), ref, anchor) for p in scored}
        matrices = {p.name: _matrix(main(p.name), "suites", suite, "episode_return") for p in scored}
        everything = np.concatenate([m.ravel() for m in matrices.values()])
        taus = np.linspace(float(np.min(everything)), float(np.max(everything)), PROFILE_POINTS)
        profiles[suite] = {"taus": taus}
        for name, matrix in matrices.items():
            reps = max(100, config.bootstrap_reps // 10)
            profiles[suite][name] = performance_profile(matrix, taus, reps, _seed("profile", suite, name))
    budgets, curves = {}, {}
    for policy in (p for p in config.policies if p.learned):
        budgets[policy.name] = _budget(policy, main(policy.name))
        curve = _curve(config, policy, main(policy.name), results)
        if curve is not None:
            curves[policy.name] = curve
    return StudyAnalysis(
        config=config,
        seeds={p.name: [r["trial"]["seed"] for r in main(p.name)] for p in config.policies},
        rows=rows,
        profiles=profiles,
        budgets=budgets,
        curves=curves,
        parity=_parity(curves),
        sweeps=_sweeps(config, results),
        score_s={p.name: [float(r["score_wall_time_s"]) for r in results[p.name]] for p in config.policies},
        codes=tuple(sorted({r["trial"]["code"] for trials in results.values() for r in trials})),
        provenance=_provenance(results),
    )


def _interval(interval: Interval | None) -> list[float] | None:
    return None if interval is None else interval.as_list()


def _value(interval: Interval | None) -> float | None:
    return None if interval is None else interval.value


def study_json(analysis: StudyAnalysis) -> dict[str, Any]:
    """``study.json``: ``{"study", "agents": {NAME: {"seeds", "suites": {SUITE: {...}}, ...}}, "parity", "sweeps"}``.

    Per suite as before (``episodes``, ``return_iqm``, ``return_ci``, ``collision_rate``, ``collision_ci``,
    ``success_rate``, ``success_ci``, ``cost_mean``, ``cost_ci``) and ``score_norm``, ``score_norm_ci``,
    ``return_mean``, ``return_cvar10`` (with their intervals), the paired differences against the
    reference ``paired_diff`` / ``paired_diff_ci`` (mean return), ``collision_diff``, ``success_diff``,
    ``poi``; per learned policy ``budget_steps``, ``budget_wall_s`` (mean per seed, every attempt
    counted) and, for every policy, ``tuning_trials`` and ``tuning_steps_per_trial``.
    """
    config = analysis.config
    agents = {}
    for policy in config.policies:
        suites = {}
        for suite, _ in config.suites:
            row = analysis.rows[suite].get(policy.name)
            if row is None:
                continue
            suites[suite] = {
                "episodes": row.episodes,
                "runs": row.runs,
                "scenarios": row.scenarios,
                "score_norm": _value(row.score_norm),
                "score_norm_ci": _interval(row.score_norm),
                "return_mean": row.return_mean.value,
                "return_mean_ci": row.return_mean.as_list(),
                "return_iqm": row.return_iqm.value,
                "return_ci": row.return_iqm.as_list(),
                "return_cvar10": row.return_cvar10.value,
                "return_cvar10_ci": row.return_cvar10.as_list(),
                "collision_rate": row.collision.value,
                "collision_ci": row.collision.as_list(),
                "success_rate": row.success.value,
                "success_ci": row.success.as_list(),
                "cost_mean": row.danger_time.value,
                "cost_ci": row.danger_time.as_list(),
                "tracking_rms_m": row.tracking_rms.value,
                "tracking_rms_ci": row.tracking_rms.as_list(),
                "paired_diff": _value(row.diff_return),
                "paired_diff_ci": _interval(row.diff_return),
                "collision_diff": _value(row.diff_collision),
                "collision_diff_ci": _interval(row.diff_collision),
                "success_diff": _value(row.diff_success),
                "success_diff_ci": _interval(row.diff_success),
                "poi": _value(row.poi),
                "poi_ci": _interval(row.poi),
                "verdicts": dict(row.verdicts),
            }
        entry: dict[str, Any] = {"seeds": analysis.seeds[policy.name], "suites": suites}
        if policy.learned:
            budget = analysis.budgets[policy.name]
            entry |= {
                "agent": policy.agent,
                "training": policy.distribution.name,
                "trainer": policy.trainer,
                "budget_steps": budget.total_steps,
                "budget_wall_s": float(np.mean(budget.wall_s)),
                "trained_steps": list(budget.timesteps),
                "train_wall_s": list(budget.wall_s),
                "trainer_wall_s": list(budget.trainer_wall_s),
                "interrupted_attempts": budget.interrupted,
            }
            curve = analysis.curves.get(policy.name)
            flat = curve_flatness(curve) if curve is not None else None
            if flat is not None:
                entry |= {
                    "curve_change_last_half": flat.change,
                    "curve_compared_steps": [flat.start_steps, flat.end_steps],
                    "curve_verdict": flat.verdict,
                }
        entry |= {"tuning_trials": policy.tuning_trials, "tuning_steps_per_trial": policy.tuning_steps}
        agents[policy.name] = entry
    parity = {name: {"steps": p.steps, "wall_s": p.wall_s, "policies": p.rows} for name, p in analysis.parity.items()}
    sweeps = {
        handicap: {
            "argument": HANDICAP_SWEEPS[handicap].argument,
            "base": HANDICAP_SWEEPS[handicap].base,
            "sizes": list(HANDICAP_SWEEPS[handicap].sizes),
            "episodes": config.sweeps.episodes,
            "policies": {
                name: [
                    {
                        "size": r.size,
                        "score_norm": _value(r.score_norm),
                        "score_norm_ci": _interval(r.score_norm),
                        "return_mean": r.return_mean.value,
                        "collision_rate": r.collision.value,
                        "success_rate": r.success.value,
                        "cost_mean": r.danger_time,
                        "tracking_rms_m": r.tracking_rms,
                    }
                    for r in rows
                ]
                for name, rows in by_policy.items()
            },
        }
        for handicap, by_policy in analysis.sweeps.items()
    }
    study = {
        "name": config.name,
        "version": config.version,
        "reference": config.reference,
        "anchor": config.anchor,
        "bootstrap_reps": config.bootstrap_reps,
        "budgets": config.budgets,
        "source_hash": list(analysis.codes),
        "provenance": analysis.provenance,
    }
    return {"study": study, "agents": agents, "parity": parity, "sweeps": sweeps}
