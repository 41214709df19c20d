"""Whole-scenario runs outside the env: the network's continuous-time ODE, and any controller stepped.

- :func:`run_network_ode` integrates the coupled DANN system ``(theta, u)`` of the paper,
  ``d theta/dt = u``, ``epsilon du/dt = F(theta, u, t)``, with a stiff scipy integrator
  (``Radau``, ``BDF`` or ``LSODA``) and the analytic Jacobian
  ``[[0, I], [dF/dtheta / epsilon, dF/du / epsilon]]``.
- :func:`run_controller` steps any controller at a fixed period through the env's own
  :class:`pa10_gym.simulation.Simulation` (zero-order hold, the action box ``|q_dot| <= q_dot_max`` and
  the joint position limits, reward and info as in the env).

Both return a :class:`ScenarioRun` of time series measured by :func:`pa10_gym.simulation.measure`;
:func:`episode_record` turns one into the env's :class:`~pa10_gym.scoring.EpisodeRecord`, so that
:func:`pa10_gym.scoring.episode_metrics` scores reproduction runs and env suites alike.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.integrate import solve_ivp

from baselines import compiled_qp
from baselines.annealing import (
    AnnealingNetwork,
    network_field,
    network_jacobian,
    penalty_rows,
    row_weight_rates,
)
from baselines.formulations import Formulation, problem_derivatives
from baselines.results import Controller
from baselines.scenario_states import scenario_state
from pa10_gym.compiled_step import as_float
from pa10_gym.errors import ConfigurationError, check_positive
from pa10_gym.observation import ObservationLayout
from pa10_gym.reward import Reward
from pa10_gym.robot import PA10_7C, RobotModel
from pa10_gym.scoring import EpisodeRecord
from pa10_gym.simulation import CONTACT_TOLERANCE, Simulation, measure
from pa10_gym.state import DANGER_DISTANCE, KinematicState
from pa10_gym.tasks import Scenario

__all__ = [
    "ScenarioRun",
    "episode_record",
    "run_controller",
    "run_network_ode",
]


@dataclass(frozen=True, eq=False)
class ScenarioRun:
    """Time series of one run over ``T`` samples.

    Attributes:
        t: sample times [s], ``(T,)``.
        q: joint positions [rad], ``(T, n)``.
        joint_velocity: joint velocities [rad/s] (the neurons ``u`` for the ODE; the command
            applied over the following period for a stepped run), ``(T, n)``.
        end_effector: flange positions [m], ``(T, 3)``.
        desired: desired positions [m], ``(T, 3)``.
        clearance: link-obstacle clearances [m], ``(T, L, K)`` (``K`` obstacles of the scenario).
        wall_time: wall-clock time of the run [s].
        evaluations: right-hand-side evaluations (ODE) or controller calls (stepped).
        success: whether the integrator reached the end.
        message: the integrator's message.
        rewards: the env's reward of every step, ``(T - 1,)`` (stepped runs; ``None`` for the ODE).
        joint_limit_hit: whether the env stopped a joint at its position limit, ``(T,)`` bool
            (stepped runs; ``None`` for the ODE, which enforces no position limits).
        action_clipped: action entries outside the env's box per step, ``(T - 1,)`` int (stepped runs).
        compute_time: controller time of every step [s], ``(T - 1,)`` (stepped runs).
        iterations: the controller's iterations (Newton, QP) of every step, ``(T - 1,)`` (stepped runs).
    """

    t: np.ndarray
    q: np.ndarray
    joint_velocity: np.ndarray
    end_effector: np.ndarray
    desired: np.ndarray
    clearance: np.ndarray
    wall_time: float
    evaluations: int
    success: bool
    message: str
    rewards: np.ndarray | None = None
    joint_limit_hit: np.ndarray | None = None
    action_clipped: np.ndarray | None = None
    compute_time: np.ndarray | None = None
    iterations: np.ndarray | None = None

    @property
    def tracking_error(self) -> np.ndarray:
        """``||r_E - r_d||`` [m], ``(T,)``."""
        return np.linalg.norm(self.end_effector - self.desired, axis=-1)

    @property
    def min_clearance(self) -> np.ndarray:
        """Smallest clearance over the run of every link-obstacle pair [m], ``(L, K)``."""
        return np.min(self.clearance, axis=0)


def _series(
    scenario: Scenario, model: RobotModel, t: np.ndarray, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """End-effector positions, desired positions and clearances along a run (:func:`pa10_gym.simulation.measure`)."""
    m = measure(model, q, t, scenario.trajectory, scenario.obstacles.padded(scenario.obstacles.count))
    return m.ee_position, m.target_position, m.clearance


def episode_record(run: ScenarioRun, danger_distance: float, model: RobotModel = PA10_7C) -> EpisodeRecord:
    """The run as the env's :class:`~pa10_gym.scoring.EpisodeRecord` (``T - 1`` steps), for
    :func:`~pa10_gym.scoring.episode_metrics`.

    Samples must be equally spaced. The actions are ``joint_velocity / velocity_limits`` of the
    samples before each step. An ODE run has no reward (zeros), no position limits (no hits) and no
    per-step compute time (its wall time spread evenly over the steps).

    Args:
        run: the run.
        danger_distance: ``d_T`` [m] of the safety cost ``min_clearance < d_T``.
        model: robot model (velocity limits).

    Raises:
        ConfigurationError: if the samples are not equally spaced or fewer than two.
    """
    check_positive("danger_distance", danger_distance)
    spacing = np.diff(run.t)
    if len(spacing) == 0 or not np.allclose(spacing, spacing[0], rtol=1e-9, atol=1e-12):
        raise ConfigurationError(f"run.t must hold >= 2 equally spaced samples, got spacings {spacing[:3]}...")
    steps = len(spacing)
    min_clearance = np.min(run.clearance, axis=(-2, -1))
    return EpisodeRecord(
        time=run.t,
        q=run.q,
        ee_position=run.end_effector,
        target_position=run.desired,
        tracking_error=run.tracking_error,
        clearance=run.clearance,
        actions=run.joint_velocity[:-1] / model.velocity_limits,
        rewards=np.zeros(steps) if run.rewards is None else run.rewards,
        reward_terms={},
        cost=np.asarray(min_clearance < danger_distance, dtype=float),
        collision=np.asarray(min_clearance <= CONTACT_TOLERANCE),
        joint_limit_hit=np.zeros(steps + 1, bool) if run.joint_limit_hit is None else run.joint_limit_hit,
        action_clipped=np.zeros(steps, int) if run.action_clipped is None else run.action_clipped,
        compute_time=np.full(steps, run.wall_time / steps) if run.compute_time is None else run.compute_time,
        terminated=False,
        truncated=True,
        dt=float(spacing[0]),
    )


def run_network_ode(
    scenario: Scenario,
    network: AnnealingNetwork | None = None,
    formulation: Formulation | None = None,
    duration: float | None = None,
    method: Literal["Radau", "BDF", "LSODA"] = "BDF",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    samples: int = 1001,
) -> ScenarioRun:
    """The paper's continuous-time run: the coupled network ODE from ``theta(0)``, ``u(0) = 0``.

    Args:
        scenario: initial configuration, desired path and obstacles (e.g. ``PaperTask().sample(rng)``).
        network: network parameters (default eq. 11 with the paper's values).
        formulation: problem builder, scheme ``tracking``, ``halfspace`` (default) or ``octant``.
        duration: end time [s] (default the trajectory's duration).
        method: stiff integrator of :func:`scipy.integrate.solve_ivp`.
        rtol: relative tolerance.
        atol: absolute tolerance [rad, rad/s].
        samples: number of equally spaced output samples, >= 2.

    Returns:
        The :class:`ScenarioRun`; ``joint_velocity`` is ``u``.
    """
    network = AnnealingNetwork() if network is None else network
    formulation = Formulation("halfspace") if formulation is None else formulation
    if formulation.scheme == "escape":
        raise ConfigurationError("run_network_ode supports the schemes tracking, halfspace, octant, got 'escape'")
    if method not in ("Radau", "BDF", "LSODA"):
        raise ConfigurationError(f"method must be 'Radau', 'BDF' or 'LSODA', got {method!r}")
    if not (isinstance(samples, (int, np.integer)) and samples >= 2):
        raise ConfigurationError(f"samples must be an integer >= 2, got {samples!r}")
    end = float(scenario.trajectory.duration) if duration is None else check_positive("duration", duration)
    n = formulation.model.n_joints
    eps, alpha = network.epsilon, network.alpha
    count = {"rhs": 0}

    def problem_at(t: float, x: np.ndarray):
        state = scenario_state(scenario, x[:n], t)
        problem = formulation(state)
        rows = penalty_rows(problem, network)
        u = x[None, n:]
        return problem, rows, u, network_field(rows, u, alpha, network.floor)

    padded = scenario.obstacles.padded(scenario.obstacles.count)
    radii, mask = padded.radii, padded.mask
    weights = (network.weighting == "eq11", float(network.gamma), float(network.min_clearance))
    out = np.empty(2 * n)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        count["rhs"] += 1
        position, velocity = scenario.trajectory.evaluate(t)
        centres, obstacle_velocity = padded.state(t)
        state = KinematicState(x[:n], position, velocity, centres, obstacle_velocity, radii, mask)
        field = compiled_qp.annealing_field_of_state(
            formulation.kernel_arguments(state), as_float(x[n:]), *weights, alpha, float(network.floor)
        )
        out[:n] = x[n:]
        out[n:] = field / eps
        return out.copy()

    def jacobian(t: float, x: np.ndarray) -> np.ndarray:
        problem, rows, u, ev = problem_at(t, x)
        derivatives = problem_derivatives(problem, formulation)
        rates = row_weight_rates(problem, derivatives, network, rows)
        d_u, d_q = network_jacobian(rows, ev, u, alpha, derivatives, rates)
        jac = np.zeros((2 * n, 2 * n))
        jac[:n, n:] = np.eye(n)
        jac[n:, :n] = d_q[0] / eps
        jac[n:, n:] = d_u[0] / eps
        return jac

    x0 = np.concatenate([np.asarray(scenario.initial_configuration, dtype=float), np.zeros(n)])
    t_eval = np.linspace(0.0, end, samples)
    start = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, end), x0, method=method, t_eval=t_eval, jac=jacobian, rtol=rtol, atol=atol)
    wall = time.perf_counter() - start
    q, u = sol.y[:n].T, sol.y[n:].T
    ee, desired, clearance = _series(scenario, formulation.model, sol.t, q)
    return ScenarioRun(sol.t, q, u, ee, desired, clearance, wall, count["rhs"], bool(sol.success), str(sol.message))


def run_controller(
    controller: Controller,
    scenario: Scenario,
    period: float,
    duration: float | None = None,
    max_obstacles: int | None = None,
    model: RobotModel = PA10_7C,
    danger_distance: float = DANGER_DISTANCE,
) -> ScenarioRun:
    """Step ``controller`` every ``period`` [s] through the env's :class:`~pa10_gym.simulation.Simulation`.

    The controller is reset first. At step ``k`` it sees the exact state at ``t_k = k period``
    (:func:`~baselines.scenario_states.scenario_state`, float64, not the env's float32 observation); its joint velocity,
    normalised by the velocity limits, is the env's action, which the simulation clips to
    ``[-1, 1]`` and holds over ``[t_k, t_k+1]``, stopping joints at their position limits.

    Args:
        controller: any :class:`~baselines.results.Controller`.
        scenario: the scenario.
        period: control period [s], > 0.
        duration: end time [s] (default the trajectory's duration).
        max_obstacles: obstacle slots shown to the controller (default the scenario's count).
        model: robot model of the simulation.
        danger_distance: ``d_T`` [m] of the env's reward and safety cost.

    Returns:
        The :class:`ScenarioRun` sampled at every step, ``T = steps + 1``; ``joint_velocity`` is the
        velocity the simulation applied over the following period, and in the last sample the
        controller's command at the end time (not applied).
    """
    period = check_positive("period", period)
    end = float(scenario.trajectory.duration) if duration is None else check_positive("duration", duration)
    steps = round(end / period)
    count = scenario.obstacles.count if max_obstacles is None else max_obstacles
    obstacles = scenario.obstacles.padded(count)
    layout = ObservationLayout(model.n_joints, model.n_links, count)
    simulation = Simulation(
        robot=model,
        reward=Reward(danger_distance=danger_distance),
        layout=layout,
        dt=period,
        terminate_on_collision=False,
    )
    n = model.n_joints
    qs, applied = np.empty((steps + 1, n)), np.zeros((steps + 1, n))
    hit, clipped = np.zeros(steps + 1, bool), np.zeros(steps, int)
    rewards, compute, iterations = np.zeros(steps), np.zeros(steps), np.zeros(steps, int)
    q = np.array(scenario.initial_configuration, dtype=float)
    begin = simulation.start(q, scenario.trajectory, obstacles)
    qs[0], joint_velocity = begin.q, begin.joint_velocity
    controller.reset()
    start = time.perf_counter()
    for k in range(steps):
        t0 = time.perf_counter()
        result = controller(scenario_state(scenario, q, k * period, max_obstacles))
        compute[k] = time.perf_counter() - t0
        qdot, iterations[k] = result.joint_velocity, int(np.sum(result.iterations))
        step = simulation.step(
            q, joint_velocity, qdot / model.velocity_limits, np.asarray(k + 1), scenario.trajectory, obstacles
        )
        q, joint_velocity = step.q, step.joint_velocity
        qs[k + 1], applied[k], rewards[k] = q, step.joint_velocity, float(step.reward)
        hit[k + 1], clipped[k] = bool(step.info["joint_limit_hit"]), int(step.info["action_clipped"])
    applied[steps] = controller(scenario_state(scenario, q, steps * period, max_obstacles)).joint_velocity
    wall = time.perf_counter() - start
    t = np.arange(steps + 1) * period
    ee, desired, clearance = _series(scenario, model, t, qs)
    return ScenarioRun(
        t,
        qs,
        applied,
        ee,
        desired,
        clearance,
        wall,
        steps,
        True,
        "completed",
        rewards,
        hit,
        clipped,
        compute,
        iterations,
    )
