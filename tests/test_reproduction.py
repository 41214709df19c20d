"""The paper reproduction: scoring of runs, zone events, the stepped simulator, the study, figures and document."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from baselines.formulations import Formulation, FormulationOptions
from baselines.policy import ControllerPolicy, EnvSettings, make_controller
from baselines.reproduction.document import claim_rows, floor_verdict
from baselines.reproduction.escape import WeightedEscapeController
from baselines.reproduction.experiments import (
    DANGER_DISTANCE,
    ZONE_TOLERANCE,
    ReproductionConfig,
    feasible_sets,
    run_reproduction,
    summarize_run,
    zone_events,
)
from baselines.reproduction.scenario_runs import ScenarioRun, episode_record, run_controller
from baselines.results import SolveStatus, finish
from baselines.scenario_states import scenario_state
from pa10_gym.env import PA10AvoidEnv
from pa10_gym.errors import ConfigurationError
from pa10_gym.robot import PA10_7C
from pa10_gym.scoring import episode_metrics, run_episode
from pa10_gym.tasks import PaperTask

PAPER = PaperTask().sample(np.random.default_rng(0))


def _run(clearance: np.ndarray, error: float = 1e-4, q: np.ndarray | None = None) -> ScenarioRun:
    t = np.linspace(0.0, 1.0, len(clearance))
    desired = np.zeros((len(t), 3))
    ee = desired + [error, 0.0, 0.0]
    q = np.zeros((len(t), 7)) if q is None else q
    u = np.gradient(q, t, axis=0)
    return ScenarioRun(t, q, u, ee, desired, clearance, 2.0, 100, True, "")


def test_summary_uses_the_env_scoring_and_a_zone_tolerance():
    clearance = np.full((11, 4, 2), 0.2)
    clearance[3:6, 1, 1] = DANGER_DISTANCE - 2 * ZONE_TOLERANCE  # 3 samples deep inside: 0.3 s
    clearance[6, 1, 1] = DANGER_DISTANCE - 0.5 * ZONE_TOLERANCE  # inside d_T, within the tolerance
    q = np.zeros((11, 7))
    q[:, 0] = np.linspace(0.0, 3.2, 11)  # joint 1 passes its 177 deg = 3.089 rad limit
    run = _run(clearance, q=q)
    s = summarize_run("x", "ode", run)
    scores = episode_metrics(episode_record(run, DANGER_DISTANCE))
    assert abs(s.zone_time - 0.3) < 1e-12
    assert abs(s.danger_time - 0.4) < 1e-12 and s.danger_time == scores.danger_time
    assert s.min_clearance_pairs[1][1] == clearance[3, 1, 1] and s.min_clearance_pairs[0][0] == 0.2
    assert abs(s.max_penetration - 2 * ZONE_TOLERANCE) < 1e-15
    assert abs(s.max_tracking_error - 1e-4) < 1e-15 and s.max_tracking_error == scores.max_tracking_error
    assert s.joint_limit_exceeded and abs(s.joint_travel[0] - 3.2) < 1e-12
    assert abs(s.final_joint_speed - 3.2) < 1e-9  # joint 1 at 3.2 rad/s, the rest at rest
    assert s.episode_return is None and s.seconds_per_call == 0.02


def test_episode_record_needs_equal_spacing():
    run = _run(np.full((5, 4, 2), 0.2))
    uneven = ScenarioRun(np.array([0.0, 0.1, 0.3, 0.4, 0.5]), *[getattr(run, f) for f in ("q", "joint_velocity",
                         "end_effector", "desired", "clearance")], 1.0, 4, True, "")  # fmt: skip
    with pytest.raises(ConfigurationError, match="equally spaced"):
        episode_record(uneven, DANGER_DISTANCE)


def test_zone_events_find_entry_depth_and_exit():
    c = np.full(21, 0.08)
    c[5:15] = [0.049, 0.045, 0.042, 0.041, 0.043, 0.046, 0.049, 0.0495, 0.0499, 0.0499]
    clearance = np.full((21, 4, 2), 0.2)
    clearance[:, 2, 0] = c
    (event,) = zone_events(_run(clearance))
    assert (event["link"], event["obstacle"]) == (3, 1)
    dt = 0.05
    assert abs(event["t_enter"] - 5 * dt) < 1e-12 and abs(event["t_deepest"] - 8 * dt) < 1e-12
    assert abs(event["approach_speed"] - (0.08 - 0.049) / dt) < 1e-9
    assert abs(event["depth"] - (DANGER_DISTANCE - 0.041)) < 1e-12
    assert abs(event["t_leave"] - 15 * dt) < 1e-12
    clearance[15:, 2, 0] = 0.045  # never leaves
    assert zone_events(_run(clearance))[0]["t_leave"] is None


class _Constant:
    """A controller commanding a fixed joint velocity."""

    def __init__(self, velocity: np.ndarray) -> None:
        self.velocity = velocity
        self.formulation = Formulation("tracking")

    def reset(self, mask=None) -> None:
        pass

    def __call__(self, state):
        problem = self.formulation(state)
        return finish(problem, np.broadcast_to(self.velocity, problem.lower.shape), np.zeros((), int))


def test_stepped_runs_go_through_the_env_dynamics():
    """The velocity box clips and the position limits stop joints, as in the env."""
    command = np.array([3.0, 0.0, 0.0, 0.0, 0.0, 0.0, -9.0])  # beyond joint 1's and joint 7's limits
    run = run_controller(_Constant(command), PAPER, 0.1, duration=4.0)
    limits = PA10_7C.velocity_limits
    np.testing.assert_allclose(run.joint_velocity[0], np.clip(command, -limits, limits))
    assert np.all(run.action_clipped == 2)
    assert np.all(np.abs(run.q) <= PA10_7C.position_limits + 1e-12)
    assert run.q[-1, 0] == PA10_7C.position_limits[0] and run.joint_limit_hit.any() and not run.joint_limit_hit[0]
    np.testing.assert_allclose(np.diff(run.q, axis=0), 0.1 * run.joint_velocity[:-1], atol=1e-12)
    s = summarize_run("const", "stepped", run, danger_distance=DANGER_DISTANCE)
    assert s.joint_limit_hits == int(run.joint_limit_hit.sum()) and s.actions_clipped == 2 * 40
    assert s.iterations_per_call == 0.0  # finish() without iterations
    assert not s.joint_limit_exceeded and s.episode_return == pytest.approx(float(run.rewards.sum()))


def test_stepped_run_matches_the_env_episode():
    """The same controller through ``run_controller`` and through the env (float32 observations)."""
    steps = 120
    run = run_controller(make_controller("qp", EnvSettings()), PAPER, 0.01, duration=steps * 0.01)
    env = PA10AvoidEnv(PaperTask(), max_obstacles=2)
    policy = ControllerPolicy.from_env(make_controller("qp", EnvSettings.from_env(env)), env)
    record, _ = run_episode(env, policy, seed=0, max_steps=steps)
    np.testing.assert_allclose(run.q, record.q, atol=1e-5)
    np.testing.assert_allclose(run.clearance, record.clearance, atol=1e-5)
    np.testing.assert_allclose(run.rewards, record.rewards, atol=1e-4)
    ours, theirs = episode_metrics(episode_record(run, DANGER_DISTANCE)), episode_metrics(record)
    assert abs(ours.max_tracking_error - theirs.max_tracking_error) < 1e-5
    assert abs(ours.min_clearance - theirs.min_clearance) < 1e-5


def test_weighted_escape_solves_its_least_squares_problem():
    options = FormulationOptions(danger_distance=0.2, feedback_gain=0.0)
    controller = WeightedEscapeController(Formulation("escape", options), weight=2.0, regularization=1e-3)
    state = scenario_state(PAPER, PAPER.initial_configuration, 1.0)
    problem = controller.formulation(state)
    assert problem.equality_active[3:].any()  # escape rows in the wide zone
    w = controller.row_weights(problem)
    assert np.all(w[:3] == 1.0) and np.all((w[3:] >= 0) & (w[3:] <= 2.0))
    a, b = problem.equality_matrix, problem.equality_target
    x_free = np.linalg.solve(a.T @ (w[:, None] * a) + 1e-3 * np.eye(7), a.T @ (w * b))
    result = controller(state)
    assert np.all(x_free > problem.lower) and np.all(x_free < problem.upper)  # bounds inactive here
    np.testing.assert_allclose(result.joint_velocity, x_free, atol=1e-8)
    assert result.status == SolveStatus.SOLVED


def test_weighted_escape_keeps_the_bounds_and_is_optimal_there():
    controller = WeightedEscapeController(Formulation("escape", FormulationOptions(danger_distance=0.2)))
    state = scenario_state(PAPER, PAPER.initial_configuration, 1.0)
    fast = type(state)(**{**state.__dict__, "target_velocity": np.array([3.0, -2.0, 2.0])})
    problem = controller.formulation(fast)
    x = controller(fast).joint_velocity
    lo, hi = problem.lower, problem.upper
    assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
    w = controller.row_weights(problem)
    a, b = problem.equality_matrix, problem.equality_target
    gradient = a.T @ (w * (a @ x - b)) + controller.regularization * x
    at_lo, at_hi = np.isclose(x, lo), np.isclose(x, hi)
    assert (at_lo | at_hi).any()
    free = ~(at_lo | at_hi)
    assert (
        np.all(np.abs(gradient[free]) < 1e-8) and np.all(gradient[at_lo] >= -1e-8) and np.all(gradient[at_hi] <= 1e-8)
    )


def test_octant_rows_never_beat_the_half_space_rows():
    result = feasible_sets(12, seed=3)
    assert result["states_with_obstacle_rows"] <= result["states"] == 12
    assert result["eq8_infeasible_eq7_feasible"] + result["both_infeasible"] <= result["states_with_obstacle_rows"]
    ratio = result["objective_ratio_eq8_over_eq7"]
    if ratio["count"]:
        assert ratio["min"] >= 1.0 - 1e-6  # eq. (8)'s feasible set lies inside eq. (7)'s


def test_config_is_validated():
    with pytest.raises(ConfigurationError, match="gammas"):
        ReproductionConfig(gammas=(10.0, -1.0))
    with pytest.raises(ConfigurationError, match="stepped"):
        ReproductionConfig(stepped=("dann-step", "nope"))
    with pytest.raises(ConfigurationError, match="stride"):
        ReproductionConfig(stride=0)


#: A reduced study: the paper runs, two stepped controllers, the paper's gamma, one floor, no readings.
SMALL = ReproductionConfig(
    gammas=(10.0,),
    floors=(1e-5,),
    floor_gammas=(1e5,),
    stepped=("dann-step", "dann-floor-step"),
    readings=False,
    feasible_states=4,
    timing_states=2,
    stride=10,
)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out, docs = tmp_path_factory.mktemp("out"), tmp_path_factory.mktemp("docs")
    metrics = run_reproduction(out, docs=docs, config=SMALL)
    return out, docs, metrics


def test_reproduction_writes_metrics_figures_and_document(study):
    out, docs, _metrics = study
    stored = json.loads((out / "metrics.json").read_text())
    (sweep,) = stored["gamma_sweep"]
    assert sweep["gamma"] == 10.0 and sweep["max_penetration"] == stored["runs"]["dann"]["max_penetration"]
    dann = stored["runs"]["dann"]
    for key in ("final_joint_speed", "joint_travel", "joint_limit_exceeded", "optimum"):
        assert key in dann
    assert {"pre", "during", "post"} <= set(dann["optimum"])
    assert set(stored["env_rate"]) == {"K=0", "K=20"}
    assert stored["env_rate"]["K=0"]["feedback_gain"] == 0.0
    figures = stored["figures"]
    assert len(figures) >= 10 and all((out / f).is_file() and (docs / "figures" / "reproduction" / f).is_file()
                                      for f in figures)  # fmt: skip
    # The paper's run: link 2 enters obstacle 2's zone and keeps self-motion after it.
    (event,) = stored["zone_events"]["dann"]
    assert (event["link"], event["obstacle"]) == (2, 2)
    assert dann["final_joint_speed"] > 10 * dann["optimum"]["final_optimum_norm"]
    assert dann["optimum"]["post"]["mean"] > dann["optimum"]["pre"]["mean"]
    # The floor ends the self-motion.
    floor = stored["runs"]["dann-floor"]
    assert floor["final_joint_speed"] < 0.1 * dann["final_joint_speed"]
    assert floor["optimum"]["post"]["mean"] < 0.1 * dann["optimum"]["post"]["mean"]
    doc = (docs / "paper-reproduction.md").read_text()
    assert f"{1e3 * dann['max_tracking_error']:.3f} mm" in doc
    assert f"\u2016u(T)\u2016 = {dann['final_joint_speed']:.3f} rad/s" in doc
    assert "||" not in doc and "x*" not in doc  # norms must not split table cells
    for claim, _measured, verdict in claim_rows(stored):
        assert f"| {claim} |" in doc and f"**{verdict}**" in doc


def test_claim_verdicts_follow_the_numbers(study):
    metrics = copy.deepcopy(study[2])

    def verdict(key: str) -> str:
        from baselines.reproduction.document import PAPER_CLAIMS

        return {c: v for c, _m, v in claim_rows(metrics)}[PAPER_CLAIMS[key]]

    metrics["runs"]["dann"]["max_tracking_error"] = 1e-3
    assert verdict("tracking") == "not reproduced"
    metrics["runs"]["dann"]["max_tracking_error"] = 1e-4
    assert verdict("tracking") == "reproduced"
    event = metrics["zone_events"]["dann"][0]
    event["approach_after_entry"] = 0.3
    assert verdict("escape") == "partly"
    event["approach_after_entry"] = 0.01
    assert verdict("escape") == "reproduced"
    event["t_leave"] = None
    assert verdict("escape") == "not reproduced"
    metrics["scenario_readings"] = [{"min_clearance_without": 0.0}]
    assert verdict("without") == "reproduced"
    metrics["scenario_readings"] = [{"min_clearance_without": 0.02}]
    assert verdict("without") == "not reproduced"
    top = max(metrics["gamma_sweep"], key=lambda e: e["gamma"])
    top["max_penetration"], top["joint_limit_exceeded"] = 1e-4, False
    assert verdict("infinity") == "reproduced"
    top["joint_limit_exceeded"] = True
    assert verdict("infinity") == "partly"


def test_floor_verdict_checks_all_four(study):
    metrics = copy.deepcopy(study[2])
    runs = metrics["runs"]
    runs["dann-floor-step"].update(
        max_tracking_error=0.5 * runs["dann-step"]["max_tracking_error"],
        min_clearance=runs["dann-step"]["min_clearance"] + 1e-3,
        final_joint_speed=0.5 * runs["dann-step"]["final_joint_speed"],
        iterations_per_call=runs["dann-step"]["iterations_per_call"],
    )
    assert floor_verdict(metrics) == (True, [])
    runs["dann-floor-step"]["iterations_per_call"] = 2 * runs["dann-step"]["iterations_per_call"]
    assert floor_verdict(metrics) == (False, ["cost per step"])
