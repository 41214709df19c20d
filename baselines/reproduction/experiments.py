"""The paper's simulation study (Liu & Wang 2005, Sec. 4), and what the paper did not measure: the computation.

:func:`run_reproduction` writes into one folder:

- ``metrics.json``: per run, the env's episode metrics (:func:`pa10_gym.scoring.episode_metrics`)
  and the reproduction's own (clearance of every link-obstacle pair, penetration, time in the zone
  beyond a stated tolerance, final joint speed, joint travel, joint limits, distance to the exact
  optimum before and after the encounter); at the top level the gamma sweep, the four readings of
  the scenario, the env-rate runs, the slow mode of the network, the floor variant and the
  measurements beyond the paper;
- ``trajectories_<run>.npz``: ``t, q, u, ee, desired, clearance`` of every run;
- the figures (:mod:`baselines.reproduction.figures`) and, given ``docs``, the document
  ``paper-reproduction.md`` (:mod:`baselines.reproduction.document`) with the figures beside it.

The faithful runs integrate the coupled network ``(theta, u)`` with a stiff integrator (ODE mode,
the paper's ``epsilon = 1e-6, alpha = 1, gamma = 10, K = 0``; no position limits, as in the paper).
The other controllers are stepped at the env's 10 ms through the env's own simulation
(:func:`baselines.reproduction.scenario_runs.run_controller`: velocity box, position limits) with the discrete
feedback gain ``K = 20 1/s``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from baselines.annealing import AnnealingNetwork, network_field, penalty_rows
from baselines.exact import solve_velocity_qp
from baselines.formulations import DISCRETE_FEEDBACK_GAIN, Formulation, FormulationOptions
from baselines.policy import DANN_FLOOR, EnvSettings, make_controller
from baselines.reproduction.document import render_document
from baselines.reproduction.escape import WeightedEscapeController
from baselines.reproduction.figures import write_figures
from baselines.reproduction.scenario_runs import ScenarioRun, episode_record, run_controller, run_network_ode
from baselines.results import SolveStatus
from baselines.scenario_states import sample_states, scenario_state
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_bytes, write_npz, write_text
from pa10_gym.robot import PA10_7C
from pa10_gym.scoring import episode_metrics
from pa10_gym.state import DANGER_DISTANCE
from pa10_gym.tasks import PAPER_CIRCLE_TILT, PaperTask, RandomTask

__all__ = [
    "DANGER_DISTANCE",
    "ENV_PERIOD",
    "ZONE_TOLERANCE",
    "ReproductionConfig",
    "RunSummary",
    "Study",
    "run_reproduction",
    "run_study",
    "summarize_run",
    "zone_events",
]

#: The env's control period [s]: every stepped run uses it.
ENV_PERIOD = 0.01
#: A link counts as inside the danger zone when its clearance is below ``d_T - ZONE_TOLERANCE`` [m]
#: (the exact QP rides the zone's edge at 49.98 mm; that is not "inside").
ZONE_TOLERANCE = 1e-4
#: Stiff integrator of the faithful runs and its tolerances: 8e-4 mm from an LSODA run at
#: rtol 1e-11 on the paper scenario, at about half the cost of rtol 1e-8 (BENCHMARKS.md).
ODE_METHOD = "BDF"
ODE_RTOL = 1e-6
ODE_ATOL = 1e-8
#: Output samples of an ODE run: every 10 ms, the env's period.
ODE_SAMPLES = 1001
#: Stepped controllers of the comparison and their labels (all at the env's 10 ms, K = 20 1/s).
STEPPED = {
    "dann-step": "DANN eq. (11), step mode",
    "dann-floor-step": "DANN eq. (11) + floor, step mode",
    "qp": "exact QP eq. (9), quadprog",
    "jn": "eq. (8) octant rows, quadprog",
    "dual-net": "eq. (8) by the dual network",
    "dual-net-exact": "eq. (8) by the dual network, no slacks (ref. [4])",
    "eq4": "eq. (4) escape velocity",
    "eq4-weighted": "eq. (4) weighted, bounded",
    "pinv": "pseudo-inverse + null space",
}
#: The four readings of the scenario: circle tilt about x [rad] and timing law.
READINGS = (
    (PAPER_CIRCLE_TILT, "smooth"),
    (-PAPER_CIRCLE_TILT, "smooth"),
    (PAPER_CIRCLE_TILT, "constant"),
    (-PAPER_CIRCLE_TILT, "constant"),
)


@dataclass(frozen=True)
class ReproductionConfig:
    """What the study computes (the defaults are the documented study).

    Args:
        gammas: gamma values of the sweep (eq. 11, ODE), each > 0.
        floors: floors of the floor sweep (ODE), each > 0.
        floor_gammas: gammas the floors are combined with, each > 0.
        stepped: keys of :data:`STEPPED` to run.
        readings: whether to run the four readings of the scenario.
        feasible_states: random states of the eq. (7)/(8) comparison, >= 1.
        timing_states: random states of the neuron/time measurement, >= 1.
        stride: sample stride of the along-the-run measurements (optimum, slow mode), >= 1.
    """

    gammas: tuple[float, ...] = (1.0, 10.0, 100.0, 1000.0, 1e5)
    floors: tuple[float, ...] = (1e-6, 1e-5, 1e-4)
    floor_gammas: tuple[float, ...] = (10.0, DANN_FLOOR["gamma"])
    stepped: tuple[str, ...] = tuple(STEPPED)
    readings: bool = True
    feasible_states: int = 300
    timing_states: int = 100
    stride: int = 2

    def __post_init__(self) -> None:
        for name in ("gammas", "floors", "floor_gammas"):
            values = getattr(self, name)
            if not all(isinstance(v, (int, float)) and v > 0 for v in values):
                raise ConfigurationError(f"{name} must hold numbers > 0, got {values!r}")
        unknown = [k for k in self.stepped if k not in STEPPED]
        if unknown:
            raise ConfigurationError(f"stepped must name runs of {tuple(STEPPED)}, got {unknown!r}")
        for name in ("feasible_states", "timing_states", "stride"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigurationError(f"{name} must be an integer >= 1, got {value!r}")

    @classmethod
    def quick(cls) -> ReproductionConfig:
        """Fewer random states in the measurements beyond the paper (``--quick``)."""
        return cls(feasible_states=40, timing_states=40)


@dataclass(frozen=True)
class RunSummary:
    """Scores of one run (see :func:`summarize_run`); lengths [m], times [s], speeds [rad/s].

    Attributes:
        label, mode: description and ``"ode"`` or ``"stepped"``.
        period: sample spacing (ODE) or control period (stepped) [s].
        feedback_gain: ``K`` [1/s] of the run.
        max_tracking_error, rms_tracking_error, danger_time, joint_limit_hits, actions_clipped,
            action_smoothness, compute_time_per_step: from :func:`pa10_gym.scoring.episode_metrics` (``danger_time``:
            any clearance below ``d_T``; ``compute_time_per_step``: controller time per step, or
            the ODE's wall time per output interval).
        episode_return: the env's return (stepped runs; ``None`` for the ODE, which has no reward).
        min_clearance: smallest clearance over the run and all pairs.
        min_clearance_pairs: per link and obstacle, ``L x K``.
        max_penetration: ``max(0, d_T - min_clearance)``.
        zone_time: time with a clearance below ``d_T - ZONE_TOLERANCE``.
        final_joint_speed: ``||u(T)||``.
        joint_travel: ``q(T) - q(0)`` per joint [rad].
        joint_limit_exceeded: whether any joint passed its position limit (only the ODE runs,
            which do not enforce them, can).
        max_velocity_ratio: largest ``|u_j| / q_dot_max_j`` over the run.
        max_joint_acceleration: largest ``||u(t_k+1) - u(t_k)|| / (t_k+1 - t_k)`` [rad/s^2].
        seconds_per_call: wall time per right-hand-side evaluation (ODE) or the median controller time
            per call (stepped; the median resists the load of a shared machine).
        iterations_per_call: mean controller iterations (Newton, QP) per call (stepped; ``None`` for the ODE).
        wall_time, calls, success: of the run.
        optimum: ``||u - x*||`` against the exact optimum of eq. (9) before, during and after the
            encounter (see :func:`distance_to_optimum`).
    """

    label: str
    mode: str
    period: float
    feedback_gain: float
    max_tracking_error: float
    rms_tracking_error: float
    danger_time: float
    joint_limit_hits: int
    actions_clipped: int
    action_smoothness: float
    compute_time_per_step: float
    episode_return: float | None
    min_clearance: float
    min_clearance_pairs: list[list[float]]
    max_penetration: float
    zone_time: float
    final_joint_speed: float
    joint_travel: list[float]
    joint_limit_exceeded: bool
    max_velocity_ratio: float
    max_joint_acceleration: float
    seconds_per_call: float
    iterations_per_call: float | None
    wall_time: float
    calls: int
    success: bool
    optimum: dict[str, Any] = field(default_factory=dict)


#: The fields of :class:`RunSummary` that are :func:`~pa10_gym.scoring.episode_metrics`' own, by name.
_ENV_METRICS = (
    "max_tracking_error",
    "rms_tracking_error",
    "danger_time",
    "joint_limit_hits",
    "actions_clipped",
    "action_smoothness",
    "compute_time_per_step",
    "min_clearance",
)


def summarize_run(
    label: str,
    mode: str,
    run: ScenarioRun,
    feedback_gain: float = 0.0,
    danger_distance: float = DANGER_DISTANCE,
    optimum: dict[str, Any] | None = None,
) -> RunSummary:
    """Score a run: the env's :func:`~pa10_gym.scoring.episode_metrics` plus the reproduction's measures."""
    scores = episode_metrics(episode_record(run, danger_distance))
    model = PA10_7C
    min_pairs = run.min_clearance
    inside = np.min(run.clearance[1:], axis=(-2, -1)) < danger_distance - ZONE_TOLERANCE
    spacing = float(run.t[1] - run.t[0])
    exceeded = np.any((run.q > model.position_limits) | (run.q < model.lower_position_limits))
    return RunSummary(
        label=label,
        mode=mode,
        period=spacing,
        feedback_gain=float(feedback_gain),
        **{name: getattr(scores, name) for name in _ENV_METRICS},
        episode_return=None if run.rewards is None else scores.episode_return,
        min_clearance_pairs=min_pairs.tolist(),
        max_penetration=max(0.0, danger_distance - scores.min_clearance),
        zone_time=float(np.sum(inside) * spacing),
        final_joint_speed=float(np.linalg.norm(run.joint_velocity[-1])),
        joint_travel=(run.q[-1] - run.q[0]).tolist(),
        joint_limit_exceeded=bool(exceeded),
        max_velocity_ratio=float(np.max(np.abs(run.joint_velocity) / model.velocity_limits)),
        max_joint_acceleration=float(
            np.max(np.linalg.norm(np.diff(run.joint_velocity[:-1], axis=0), axis=-1)) / spacing
        ),
        seconds_per_call=run.wall_time / max(run.evaluations, 1)
        if run.compute_time is None
        else float(np.median(run.compute_time)),
        iterations_per_call=None if run.iterations is None else float(np.mean(run.iterations)),
        wall_time=run.wall_time,
        calls=run.evaluations,
        success=run.success,
        optimum={} if optimum is None else optimum,
    )


def zone_events(run: ScenarioRun, danger_distance: float = DANGER_DISTANCE) -> list[dict[str, Any]]:
    """How each link-obstacle pair that enters the danger zone behaves there.

    Returns one entry per pair with a clearance below ``d_T - ZONE_TOLERANCE``: ``link``, ``obstacle``
    (1-based), ``t_enter`` (first sample below ``d_T``) [s], ``approach_speed`` (the clearance's
    rate of decrease over the sample before entry) [m/s], ``t_deepest`` [s], ``depth``
    (``d_T - min clearance``) [m], ``approach_after_entry`` (``t_deepest - t_enter``) [s] and
    ``t_leave`` (first sample back at or above ``d_T`` after the deepest point; ``None`` if it stays).
    """
    events = []
    for link, obstacle in zip(*np.nonzero(run.min_clearance < danger_distance - ZONE_TOLERANCE), strict=True):
        c = run.clearance[:, link, obstacle]
        enter = int(np.argmax(c < danger_distance))
        deepest = int(np.argmin(c))
        after = np.flatnonzero(c[deepest:] >= danger_distance)
        rate = (c[enter - 1] - c[enter]) / (run.t[enter] - run.t[enter - 1]) if enter > 0 else 0.0
        events.append(
            {
                "link": int(link) + 1,
                "obstacle": int(obstacle) + 1,
                "t_enter": float(run.t[enter]),
                "approach_speed": float(rate),
                "t_deepest": float(run.t[deepest]),
                "depth": float(danger_distance - c[deepest]),
                "approach_after_entry": float(run.t[deepest] - run.t[enter]),
                "t_leave": float(run.t[deepest + after[0]]) if len(after) else None,
            }
        )
    return events


def _formulation(scheme: str, feedback_gain: float = 0.0) -> Formulation:
    return Formulation(
        scheme, FormulationOptions(danger_distance=DANGER_DISTANCE, feedback_gain=feedback_gain), PA10_7C
    )


def _ode(scenario, network: AnnealingNetwork, scheme: str = "halfspace") -> ScenarioRun:
    return run_network_ode(
        scenario, network, _formulation(scheme), method=ODE_METHOD, rtol=ODE_RTOL, atol=ODE_ATOL, samples=ODE_SAMPLES
    )


def _stepped_controller(key: str, settings: EnvSettings, feedback_gain: float):
    if key == "eq4-weighted":
        return WeightedEscapeController(_formulation("escape", feedback_gain))
    if key == "dual-net-exact":
        return make_controller("dual-net", settings, formulation={"feedback_gain": feedback_gain}, slack_weight=None)
    name = {"dann-step": "dann", "dann-floor-step": "dann-floor", "dann-step-k0": "dann"}.get(key, key)
    return make_controller(name, settings, formulation={"feedback_gain": feedback_gain})


def _stepped(key: str, scenario, feedback_gain: float = DISCRETE_FEEDBACK_GAIN) -> ScenarioRun:
    settings = EnvSettings(dt=ENV_PERIOD, danger_distance=DANGER_DISTANCE)
    controller = _stepped_controller(key, settings, feedback_gain)
    return run_controller(controller, scenario, ENV_PERIOD, danger_distance=DANGER_DISTANCE)


# ----------------------------------------------------------------------------------------------
# Along a run: the exact optimum and the network's slow mode
# ----------------------------------------------------------------------------------------------
def _states(run: ScenarioRun, scenario, stride: int) -> tuple[np.ndarray, Any]:
    idx = np.arange(1, len(run.t), stride)  # t = 0 is u(0) = 0 by construction
    return idx, scenario_state(scenario, run.q[idx], run.t[idx])


def distance_to_optimum(
    run: ScenarioRun, scenario, feedback_gain: float, window: tuple[float, float], stride: int = 2
) -> dict[str, Any]:
    """The run's ``u(t)`` against the exact optimum ``x*(t)`` of eq. (9) at the same states (quadprog).

    Args:
        run: the run.
        scenario: its scenario.
        feedback_gain: ``K`` [1/s] of the run (enters ``r_dot`` of eq. 9).
        window: the encounter ``(t_enter, t_leave)`` [s]: "pre" is before it, "post" after it.
        stride: sample stride.

    Returns:
        ``pre/during/post`` mean and max of ``||u - x*||`` [rad/s]; the objective ratio
        ``||u||^2 / ||x*||^2`` over the states with ``||x*|| >= 0.01 rad/s`` (median, max, and the
        median after the encounter); constraint violations of ``u`` per row kind: tracking [m/s],
        obstacle rows [m^2/s] and the approach speed they imply (row / ``||O C||``) [m/s], bounds
        [rad/s]; ``||x*(T)||``; and the series ``t, distance, u_norm, optimum_norm``.
    """
    formulation = _formulation("halfspace", feedback_gain)
    idx, states = _states(run, scenario, stride)
    problems = formulation(states)
    u = run.joint_velocity[idx]
    x = np.array([solve_velocity_qp(problems[i]).x for i in range(len(idx))])
    distance = np.linalg.norm(u - x, axis=-1)
    best = np.einsum("ij,ij->i", x, x)
    ratio = np.where(best >= 1e-4, np.einsum("ij,ij->i", u, u) / np.maximum(best, 1e-300), np.nan)
    res = problems.residuals(u)
    rows = np.maximum(np.einsum("...ij,...j->...i", problems.inequality_matrix, u) - problems.inequality_bound, 0.0)
    rows = np.where(problems.inequality_active, rows, 0.0)
    pair_distance = problems.critical.distance.reshape(len(idx), -1)[:, problems.inequality_pair]
    speed = rows / np.maximum(pair_distance, 1e-12)
    t = run.t[idx]
    parts = {"pre": t < window[0], "during": (t >= window[0]) & (t <= window[1]), "post": t > window[1]}

    def stats(mask: np.ndarray) -> dict[str, float | None]:
        if not mask.any():
            return {"mean": None, "max": None}
        return {"mean": float(distance[mask].mean()), "max": float(distance[mask].max())}

    post_ratio = ratio[parts["post"]]
    return {
        "samples": len(idx),
        "window": list(window),
        **{name: stats(mask) for name, mask in parts.items()},
        "objective_ratio_states": int(np.sum(np.isfinite(ratio))),
        "objective_ratio_median": float(np.nanmedian(ratio)),
        "objective_ratio_max": float(np.nanmax(ratio)),
        "objective_ratio_median_post": float(np.nanmedian(post_ratio)) if np.isfinite(post_ratio).any() else None,
        "tracking_residual_max": float(np.max(res.equality)),
        "obstacle_row_violation_max": float(np.max(rows)),
        "obstacle_approach_speed_max": float(np.max(speed)),
        "bound_violation_max": float(np.max(res.bounds)),
        "final_optimum_norm": float(np.sqrt(best[-1])),
        "series": {
            "t": t.tolist(),
            "distance": distance.tolist(),
            "u_norm": np.linalg.norm(u, axis=-1).tolist(),
            "optimum_norm": np.sqrt(best).tolist(),
        },
    }


def slow_mode(run: ScenarioRun, scenario, network: AnnealingNetwork, stride: int = 2) -> dict[str, Any]:
    """The network's slowest modes along a run (ODE, ``K = 0``).

    The linearisation of eq. (10)/(11) at ``u`` is ``dF/du = -alpha ((p + f) I + u grad p^T) - H`` with
    ``H = J^T J + sum_i w_i L_i^T L_i`` over the rows whose penalty acts. Two rates set how fast
    ``u`` settles: the smallest nonzero eigenvalue ``lambda`` of ``H`` with every obstacle row in the
    zone counted (how fast a violated obstacle row is corrected), and ``alpha (p(u) + f)``, the rate
    of the null space of ``H`` (zero on the feasible set for the paper's ``f = 0``: self-motion never
    decays). Time constants are ``epsilon / rate`` [s].

    Returns:
        Over the samples with obstacle rows in the zone: the range of ``lambda`` and its time
        constant, of ``||L_i||`` [m^2/rad] and of the part of ``L_i`` outside the row space of
        ``J`` [m^2/rad]; and the series ``t, lambda, tau, null_rate`` (``null_rate`` at every sample).
    """
    formulation = _formulation("halfspace")
    idx, states = _states(run, scenario, stride)
    problems = formulation(states)
    rows = penalty_rows(problems, network)
    ev = network_field(rows, run.joint_velocity[idx], network.alpha, network.floor)
    null_rate = network.alpha * (ev.energy + network.floor)
    n_track = problems.n_tracking
    obstacle = rows.weight[:, n_track:] > 0.0
    zone = obstacle.any(axis=-1)
    out: dict[str, Any] = {"samples": len(idx), "samples_in_zone": int(zone.sum()), "epsilon": network.epsilon}
    lam, l_norm, l_perp = [], [], []
    for i in np.flatnonzero(zone):
        keep = np.concatenate([np.ones(n_track, bool), obstacle[i]])
        a, w = rows.matrix[i][keep], rows.weight[i][keep]
        eig = np.linalg.eigvalsh((a.T * w) @ a)
        lam.append(eig[-len(w)])  # the smallest of the rank(H) nonzero eigenvalues
        jac = a[:n_track]
        projector = np.eye(a.shape[1]) - np.linalg.pinv(jac) @ jac
        l_norm.extend(np.linalg.norm(a[n_track:], axis=-1))
        l_perp.extend(np.linalg.norm(a[n_track:] @ projector, axis=-1))
    lam = np.asarray(lam)
    if len(lam):
        tau = network.epsilon / np.maximum(lam, 1e-300)
        out.update(
            {
                "lambda_min": float(lam.min()),
                "lambda_max": float(lam.max()),
                "tau_min": float(tau.min()),
                "tau_max": float(tau.max()),
                "row_norm_min": float(min(l_norm)),
                "row_norm_max": float(max(l_norm)),
                "row_perp_min": float(min(l_perp)),
                "row_perp_max": float(max(l_perp)),
            }
        )
    out["series"] = {
        "t": run.t[idx][zone].tolist(),
        "lambda": lam.tolist(),
        "tau": (network.epsilon / np.maximum(lam, 1e-300)).tolist(),
        "t_all": run.t[idx].tolist(),
        "null_rate": null_rate.tolist(),
    }
    return out


# ----------------------------------------------------------------------------------------------
# Beyond the paper: random states
# ----------------------------------------------------------------------------------------------
def feasible_sets(count: int, seed: int = 0) -> dict[str, Any]:
    """Eq. (7)/(9) half-space rows against eq. (8) octant rows over random states near the links."""
    states = sample_states(np.random.default_rng(seed), count, RandomTask())
    options = FormulationOptions(danger_distance=DANGER_DISTANCE, feedback_gain=DISCRETE_FEEDBACK_GAIN)
    half, octant = Formulation("halfspace", options, PA10_7C), Formulation("octant", options, PA10_7C)
    both_rows = only_octant_infeasible = both_infeasible = 0
    ratios = []
    for i in range(count):
        p7, p8 = half(states[i]), octant(states[i])
        if not np.any(p7.inequality_active):
            continue
        both_rows += 1
        s7, s8 = solve_velocity_qp(p7), solve_velocity_qp(p8)
        ok7, ok8 = s7.status == SolveStatus.SOLVED, s8.status == SolveStatus.SOLVED
        only_octant_infeasible += int(ok7 and not ok8)
        both_infeasible += int(not ok7 and not ok8)
        if ok7 and ok8 and float(s7.x @ s7.x) > 1e-12:
            ratios.append(float(s8.x @ s8.x) / float(s7.x @ s7.x))
    ratios = np.asarray(ratios)
    return {
        "states": count,
        "states_with_obstacle_rows": both_rows,
        "eq8_infeasible_eq7_feasible": only_octant_infeasible,
        "both_infeasible": both_infeasible,
        "objective_ratio_eq8_over_eq7": {
            "count": len(ratios),
            "median": float(np.median(ratios)) if len(ratios) else None,
            "max": float(np.max(ratios)) if len(ratios) else None,
            "min": float(np.min(ratios)) if len(ratios) else None,
        },
    }


def neurons_and_time(count: int, seed: int = 1) -> dict[str, Any]:
    """Network sizes and cold-start time per solve (network reset before each state) on random states.

    The DANN has ``n`` neurons; the dual network ``m + n + p`` with ``p`` its eq. (8) rows, three
    per critical point in the zone (the octant rows; eq. 7 would have one per point).
    """
    states = sample_states(np.random.default_rng(seed), count, RandomTask())
    settings = EnvSettings(dt=ENV_PERIOD, danger_distance=DANGER_DISTANCE)
    octant = Formulation("octant", FormulationOptions(DANGER_DISTANCE, DISCRETE_FEEDBACK_GAIN), PA10_7C)
    out: dict[str, Any] = {}
    for name in ("dann", "dual-net", "qp"):
        controller = make_controller(name, settings)
        times = []
        for i in range(count):
            controller.reset()
            t0 = time.perf_counter()
            controller(states[i])
            times.append(time.perf_counter() - t0)
        out[name] = {
            "seconds_per_solve_median": float(np.median(times)),
            "seconds_per_solve_mean": float(np.mean(times)),
        }
    m = 3
    rows = np.array([int(np.sum(octant(states[i]).inequality_active)) for i in range(count)])
    points = np.array([int(np.sum(octant(states[i]).critical.in_danger_zone)) for i in range(count)])
    out["dann"]["neurons"] = PA10_7C.n_joints
    out["dual-net"]["neurons_mean"] = float(m + PA10_7C.n_joints + np.mean(rows))
    out["dual-net"]["neurons_max"] = int(m + PA10_7C.n_joints + np.max(rows))
    out["dual-net"]["critical_points_mean"] = float(np.mean(points))
    out["states"] = count
    return out


# ----------------------------------------------------------------------------------------------
# The study
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Study:
    """Everything the study computed.

    Attributes:
        runs: ``{key: (label, mode, run, feedback_gain)}`` of the runs shown in the figures.
        metrics: what ``metrics.json`` holds.
    """

    runs: dict[str, tuple[str, str, ScenarioRun, float]]
    metrics: dict[str, Any]


def _sweep_entry(run: ScenarioRun, **keys: float) -> dict[str, Any]:
    s = summarize_run("", "ode", run)
    return {
        **keys,
        "min_distance": s.min_clearance_pairs,
        "min_clearance": s.min_clearance,
        "max_penetration": s.max_penetration,
        "max_tracking_error": s.max_tracking_error,
        "final_joint_speed": s.final_joint_speed,
        "joint_travel": s.joint_travel,
        "joint_limit_exceeded": s.joint_limit_exceeded,
        "rhs_evaluations": run.evaluations,
    }


def _encounter(run: ScenarioRun) -> tuple[float, float]:
    """The first zone entry and the last exit of a run [s] (the whole run if it never leaves)."""
    events = zone_events(run)
    if not events:
        raise ConfigurationError("the paper run must enter the danger zone to define the encounter")
    enter = min(e["t_enter"] for e in events)
    leave = max(e["t_leave"] if e["t_leave"] is not None else float(run.t[-1]) for e in events)
    return enter, leave


def phase_count(config: ReproductionConfig) -> int:
    """The phases :func:`run_reproduction` announces to its ``on_phase`` (one call each)."""
    runs = 5 + len(config.stepped)  # four ODE runs, the stepped controllers, the stepped DANN with K = 0
    sweeps = len(config.gammas) + len(config.floor_gammas) * len(config.floors)
    return runs + 1 + sweeps + 4 + 3  # + distances to the optimum; sweeps; readings, slow mode, feasible sets,
    # timing; trajectories, figures, document


def run_study(config: ReproductionConfig | None = None, on_phase: Callable[[str], None] | None = None) -> Study:
    """Run every simulation and measurement of the study (no files written).

    Args:
        config: what to compute (default: the full study).
        on_phase: called with a label as each phase ends (``phase_count(config) - 3`` calls; progress).
    """
    config = ReproductionConfig() if config is None else config
    tick = on_phase if on_phase is not None else (lambda label: None)

    def done(label: str, value):
        tick(label)
        return value

    scenario = PaperTask().sample(np.random.default_rng(0))
    eq11 = AnnealingNetwork(weighting="eq11")
    floor_net = AnnealingNetwork(weighting="eq11", **DANN_FLOOR)
    runs: dict[str, tuple[str, str, ScenarioRun, float]] = {
        "dann": ("DANN eq. (11), ODE", "ode", done("run dann", _ode(scenario, eq11)), 0.0),
        "dann-no-avoidance": (
            "DANN eq. (11) without obstacle terms, ODE",
            "ode",
            done("run dann-no-avoidance", _ode(scenario, eq11, "tracking")),
            0.0,
        ),
        "dann-eq10": (
            "DANN eq. (10), ODE",
            "ode",
            done("run dann-eq10", _ode(scenario, AnnealingNetwork(weighting="eq10"))),
            0.0,
        ),
        "dann-floor": ("DANN eq. (11) + floor, ODE", "ode", done("run dann-floor", _ode(scenario, floor_net)), 0.0),
    }
    for key in config.stepped:
        runs[key] = (STEPPED[key], "stepped", done(f"run {key}", _stepped(key, scenario)), DISCRETE_FEEDBACK_GAIN)
    k0 = done("run dann-step-k0", _stepped("dann-step-k0", scenario, 0.0))
    runs["dann-step-k0"] = ("DANN eq. (11), step mode, K = 0", "stepped", k0, 0.0)
    window = _encounter(runs["dann"][2])
    summaries = {
        key: summarize_run(
            label, mode, run, gain, optimum=distance_to_optimum(run, scenario, gain, window, config.stride)
        )
        for key, (label, mode, run, gain) in runs.items()
    }
    tick("distances to the optimum")
    gamma_sweep = [
        done(
            f"gamma sweep {g:g}",
            _sweep_entry(runs["dann"][2] if g == eq11.gamma else _ode(scenario, replace(eq11, gamma=g)), gamma=g),
        )
        for g in config.gammas
    ]
    floor_sweep = [
        done(
            f"floor sweep {f:g}, gamma {g:g}",
            _sweep_entry(
                runs["dann-floor"][2]
                if (f, g) == (floor_net.floor, floor_net.gamma)
                else _ode(scenario, replace(eq11, gamma=g, floor=f)),
                floor=f,
                gamma=g,
            ),
        )
        for g in config.floor_gammas
        for f in config.floors
    ]
    metrics: dict[str, Any] = {
        "scenario": "PaperTask(): theta(0) = [0, -pi/4, 0, pi/2, 0, -pi/4, 0], circle r = 0.2 m tilted pi/6, T = 10 s",
        "network": {
            "epsilon": eq11.epsilon,
            "alpha": eq11.alpha,
            "gamma": eq11.gamma,
            "feedback_gain_ode": 0.0,
            "ode_method": ODE_METHOD,
            "ode_rtol": ODE_RTOL,
            "ode_atol": ODE_ATOL,
            "ode_samples": ODE_SAMPLES,
            "ode_sample_period": float(runs["dann"][2].t[1] - runs["dann"][2].t[0]),
            "floor_variant": dict(DANN_FLOOR),
        },
        "stepped": {"period": ENV_PERIOD, "feedback_gain": DISCRETE_FEEDBACK_GAIN},
        "danger_distance": DANGER_DISTANCE,
        "zone_tolerance": ZONE_TOLERANCE,
        "encounter": list(window),
        "runs": {key: asdict(s) for key, s in summaries.items()},
        "zone_events": {key: zone_events(runs[key][2]) for key in ("dann", "dann-eq10", "dann-floor")},
        "gamma_sweep": gamma_sweep,
        "floor_sweep": floor_sweep,
        "scenario_readings": done("readings", _readings(scenario, runs, eq11) if config.readings else []),
        "env_rate": {
            key: asdict(summaries[k]) for key, k in (("K=0", "dann-step-k0"), ("K=20", "dann-step")) if k in summaries
        },
        "slow_mode": done(
            "slow mode",
            {
                key: slow_mode(runs[key][2], scenario, net, config.stride)
                for key, net in (
                    ("dann", eq11),
                    ("dann-eq10", AnnealingNetwork(weighting="eq10")),
                    ("dann-floor", floor_net),
                )
            },
        ),
        "feasible_sets": done("feasible sets", feasible_sets(config.feasible_states)),
        "neurons_and_time": done("neurons and time per solve", neurons_and_time(config.timing_states)),
    }
    return Study(runs, metrics)


def _readings(scenario, runs: dict[str, tuple[str, str, ScenarioRun, float]], eq11: AnnealingNetwork) -> list[dict]:
    """The four readings of the scenario, with and without the obstacle terms (eq. 11, ODE)."""
    out = []
    for tilt, timing in READINGS:
        if (tilt, timing) == READINGS[0]:
            without, with_ = runs["dann-no-avoidance"][2], runs["dann"][2]
        else:
            reading = PaperTask(tilt=tilt, timing=timing).sample(np.random.default_rng(0))
            without, with_ = _ode(reading, eq11, "tracking"), _ode(reading, eq11)
        out.append(
            {
                "tilt": float(tilt),
                "timing": timing,
                "min_distance_without": without.min_clearance.tolist(),
                "min_clearance_without": float(without.min_clearance.min()),
                "min_distance_with": with_.min_clearance.tolist(),
                "min_clearance_with": float(with_.min_clearance.min()),
                "max_tracking_error_with": float(with_.tracking_error.max()),
            }
        )
    return out


def _write_trajectories(out: Path, runs: dict[str, tuple[str, str, ScenarioRun, float]]) -> None:
    for key, (_label, _mode, r, _gain) in runs.items():
        write_npz(
            out / f"trajectories_{key}.npz",
            t=r.t,
            q=r.q,
            u=r.joint_velocity,
            ee=r.end_effector,
            desired=r.desired,
            clearance=r.clearance,
        )


def run_reproduction(
    out: Path,
    docs: Path | None = None,
    quick: bool = False,
    config: ReproductionConfig | None = None,
    on_phase: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the study and write figures, ``metrics.json`` and trajectories to ``out``.

    Args:
        out: output folder (created).
        docs: if given, also write ``paper-reproduction.md`` there, with the figures in
            ``docs/figures/reproduction/``.
        quick: fewer random states in the measurements beyond the paper (:meth:`ReproductionConfig.quick`).
        config: what to compute (overrides ``quick``).
        on_phase: called with a label as each of the :func:`phase_count` phases ends (progress).

    Returns:
        The metrics written to ``metrics.json``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config = config if config is not None else (ReproductionConfig.quick() if quick else ReproductionConfig())
    start, cpu = time.perf_counter(), time.process_time()
    tick = on_phase if on_phase is not None else (lambda label: None)
    study = run_study(config, on_phase=tick)
    _write_trajectories(out, study.runs)
    tick("trajectories")
    figures = write_figures(out, study.runs, study.metrics)
    tick("figures")
    metrics = study.metrics
    metrics["figures"] = figures
    metrics["wall_time_total"] = time.perf_counter() - start
    metrics["cpu_time_total"] = time.process_time() - cpu
    write_text(out / "metrics.json", json.dumps(metrics, indent=2, default=float) + "\n")
    if docs is not None:
        docs = Path(docs)
        fig_dir = docs / "figures" / "reproduction"
        fig_dir.mkdir(parents=True, exist_ok=True)
        for name in figures:
            write_bytes(fig_dir / name, (out / name).read_bytes())
        write_text(docs / "paper-reproduction.md", render_document(metrics, quick=quick))
    tick("document" if docs is not None else "metrics")
    return metrics
