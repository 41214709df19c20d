"""Whole-scenario runs outside the env: the network's continuous-time ODE, and any controller stepped.

- :func:`run_network_ode` integrates the coupled DANN system ``(theta, u)`` of the paper,
  ``d theta/dt = u``, ``epsilon du/dt = F(theta, u, t)``, with a stiff scipy integrator
  (``Radau``, ``BDF`` or ``LSODA``) and the analytic Jacobian
  ``[[0, I], [dF/dtheta / epsilon, dF/du / epsilon]]``.
- :func:`run_controller` steps any controller at a fixed period with explicit joint integration
  ``theta <- theta + dt q_dot``, as the env does.

Both return a :class:`ScenarioRun` of time series.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.integrate import solve_ivp

from baselines import kernels
from baselines.annealing import (
    AnnealingNetwork,
    network_field,
    network_jacobian,
    penalty_rows,
    row_weight_rates,
)
from baselines.formulations import Formulation, problem_derivatives
from baselines.results import Controller
from pa10_gym.errors import ConfigurationError, check_positive
from pa10_gym.geometry import proximity
from pa10_gym.kernels import as_float
from pa10_gym.motion import nominal_motion
from pa10_gym.observation import KinematicState
from pa10_gym.robot import PA10_7C
from pa10_gym.tasks import RandomTask, Scenario, Task

__all__ = ["ScenarioRun", "run_controller", "run_network_ode", "sample_states", "scenario_state"]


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

    @property
    def tracking_error(self) -> np.ndarray:
        """``||r_E - r_d||`` [m], ``(T,)``."""
        return np.linalg.norm(self.end_effector - self.desired, axis=-1)

    @property
    def min_clearance(self) -> np.ndarray:
        """Smallest clearance over the run of every link-obstacle pair [m], ``(L, K)``."""
        return np.min(self.clearance, axis=0)


def scenario_state(
    scenario: Scenario, q: np.ndarray, t: float | np.ndarray, max_obstacles: int | None = None
) -> KinematicState:
    """The controller's view of ``scenario`` at time(s) ``t`` with joint positions ``q``.

    Args:
        scenario: the scenario.
        q: joint positions [rad], ``shape(t) + (n,)``.
        t: time(s) [s].
        max_obstacles: obstacle slots ``K`` (default: the scenario's obstacle count).
    """
    count = scenario.obstacles.count if max_obstacles is None else max_obstacles
    padded = scenario.obstacles.padded(count)
    position, velocity = scenario.trajectory.evaluate(t)
    centres, obstacle_velocity = padded.state(t)
    shape = np.shape(t)
    return KinematicState(
        q=np.asarray(q, dtype=float),
        target_position=position,
        target_velocity=velocity,
        obstacle_positions=centres,
        obstacle_velocities=obstacle_velocity,
        obstacle_radii=np.broadcast_to(padded.radii, shape + (count,)),
        obstacle_mask=np.broadcast_to(padded.mask, shape + (count,)),
    )


def sample_states(
    rng: np.random.Generator, count: int, task: Task | None = None, max_obstacles: int = 4, steps: int = 50
) -> KinematicState:
    """A batch of states along the nominal (obstacle-free) motions of random scenarios.

    Each state is a scenario of ``task`` (default :class:`~pa10_gym.tasks.RandomTask`, whose
    obstacles lie near the nominal links) at a random sample time of its nominal motion, so that
    links are often inside or near the danger zone.

    Args:
        rng: random generator.
        count: number of states, >= 1.
        task: scenario source.
        max_obstacles: obstacle slots ``K``.
        steps: integration steps of the nominal motion.

    Returns:
        A :class:`~pa10_gym.observation.KinematicState` of batch shape ``(count,)``.
    """
    if not (isinstance(count, (int, np.integer)) and count >= 1):
        raise ConfigurationError(f"count must be an integer >= 1, got {count!r}")
    task = RandomTask() if task is None else task
    states = []
    for _ in range(count):
        scenario = task.sample(rng)
        times, q = nominal_motion(PA10_7C, scenario.initial_configuration, scenario.trajectory, n_steps=steps)
        k = int(rng.integers(len(times)))
        states.append(scenario_state(scenario, q[k], times[k], max_obstacles))
    return KinematicState(
        **{name: np.stack([getattr(s, name) for s in states]) for name in KinematicState.__dataclass_fields__}
    )


def _series(
    scenario: Scenario, formulation: Formulation, t: np.ndarray, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """End-effector positions, desired positions and clearances along a run."""
    model = formulation.model
    kin = model.forward(q)
    centres, _ = scenario.obstacles.state(t)
    starts, ends = model.link_segments(kin)
    prox = proximity(starts, ends, model.link_radii, centres, scenario.obstacles.radii)
    return kin.origins[..., -1, :], scenario.trajectory.position(t), prox.clearance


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
        field = kernels.annealing_field_of_state(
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
    ee, desired, clearance = _series(scenario, formulation, sol.t, q)
    return ScenarioRun(sol.t, q, u, ee, desired, clearance, wall, count["rhs"], bool(sol.success), str(sol.message))


def run_controller(
    controller: Controller,
    scenario: Scenario,
    period: float,
    duration: float | None = None,
    max_obstacles: int | None = None,
) -> ScenarioRun:
    """Step ``controller`` every ``period`` [s] with ``theta <- theta + period * q_dot``, from ``theta(0)``.

    The controller is reset first. At step ``k`` it sees the state at ``t_k = k period``; its
    output is held over ``[t_k, t_k+1]``.

    Args:
        controller: any :class:`~baselines.results.Controller`.
        scenario: the scenario.
        period: control period [s], > 0.
        duration: end time [s] (default the trajectory's duration).
        max_obstacles: obstacle slots shown to the controller (default the scenario's count).

    Returns:
        The :class:`ScenarioRun` sampled at every step, ``T = steps + 1``.
    """
    period = check_positive("period", period)
    end = float(scenario.trajectory.duration) if duration is None else check_positive("duration", duration)
    steps = round(end / period)
    q = np.array(scenario.initial_configuration, dtype=float)
    n = q.shape[0]
    qs = np.empty((steps + 1, n))
    qdots = np.zeros((steps + 1, n))
    qs[0] = q
    controller.reset()
    start = time.perf_counter()
    for k in range(steps):
        qdot = controller(scenario_state(scenario, q, k * period, max_obstacles)).joint_velocity
        qdots[k] = qdot
        q = q + period * qdot
        qs[k + 1] = q
    wall = time.perf_counter() - start
    t = np.arange(steps + 1) * period
    formulation = getattr(controller, "formulation", None) or Formulation()
    ee, desired, clearance = _series(scenario, formulation, t, qs)
    return ScenarioRun(t, qs, qdots, ee, desired, clearance, wall, steps, True, "completed")
