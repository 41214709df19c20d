"""The deterministic annealing neural network (DANN) of Liu & Wang (2005), eq. (10) and (11).

For a :class:`~baselines.formulations.VelocityQP` with rows ``A x = b`` (tracking), ``G x <= h``
(obstacles) and bounds ``eta- <= x <= eta+`` the network's energy is

    p(u) = sum_i w_i/2 h(G_i u - h_i)^2 + sum_j 1/2 [h(u_j - eta+_j)^2 + h(eta-_j - u_j)^2] + 1/2 ||A u - b||^2

with ``h(x) = max(x, 0)``, row weights ``w_i = 1`` (eq. 10) or ``w_i = gamma ln(d_T / c_i)`` (eq. 11,
``c_i`` the clearance of the row's critical point, inside the danger zone ``c_i < d_T``), and the
network is

    epsilon du/dt = F(u) = -alpha (p(u) + floor) u - grad p(u),     d theta/dt = u

(``floor = 0`` in the paper). ``F`` is piecewise smooth; its generalized Jacobian is
``dF/du = -alpha ((p + floor) I + u grad p^T) - (A^T A + G^T W_act G + D_bounds)``. With ``floor = 0``
every feasible ``u`` is an equilibrium; a floor ``f > 0`` makes ``u`` keep decaying on the feasible set
(at the rate ``alpha f / epsilon``), so the equilibrium is the minimiser of ``alpha f/2 ||u||^2 + p(u)``,
a penalty approximation of the minimum-norm feasible velocity.

Two ways to run it:

- :class:`AnnealingController` (mode ``step``): the joint positions are held over one control
  period ``dt`` and ``u`` is advanced over the scaled time ``tau = t / epsilon`` in ``[0, dt/epsilon]``
  by implicit substeps of geometrically growing size (variable-step BDF2 started by implicit Euler,
  or implicit Euler throughout), each solved by semismooth Newton
  (:func:`baselines.compiled_qp.advance_annealing`, compiled). It keeps ``u`` between calls, batched
  over a leading axis.
- :func:`baselines.reproduction.scenario_runs.run_network_ode` (mode ``ode``): the coupled system ``(theta, u)``
  integrated by a stiff scipy integrator with the analytic Jacobian of :func:`network_jacobian`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from baselines import compiled_qp
from baselines.formulations import (
    Formulation,
    FormulationOptions,
    ProblemDerivatives,
    VelocityQP,
    compiled_policy_supported,
    policy_parameters,
)
from baselines.recurrent import NeuronState, StepMethod, SubstepSettings
from baselines.results import ControlResult, SolveStatus, finish
from pa10_gym.actions import ActionMap, EndEffectorVelocityActions
from pa10_gym.compiled_step import as_bool, as_float
from pa10_gym.errors import ConfigurationError, check_non_negative, check_positive
from pa10_gym.observation import ObservationLayout
from pa10_gym.state import KinematicState
from pa10_gym.threads import MIN_THREADED_BATCH, KernelChoice

__all__ = [
    "AnnealingController",
    "AnnealingNetwork",
    "AnnealingPolicy",
    "NetworkField",
    "PenaltyRows",
    "network_field",
    "network_jacobian",
    "penalty_rows",
    "row_weight_rates",
]

Weighting = Literal["eq10", "eq11"]


@dataclass(frozen=True)
class AnnealingNetwork:
    """Parameters of the network.

    Args:
        epsilon: time constant ``epsilon`` [s], > 0.
        alpha: weight ``alpha`` >= 0 of the objective term ``p(u) u``.
        gamma: obstacle weight ``gamma`` > 0 of eq. (11).
        weighting: ``"eq11"`` (weights ``gamma ln(d_T / c_i)``) or ``"eq10"`` (weights 1).
        min_clearance: clearance [m] > 0 at which eq. (11)'s logarithm is capped (an obstacle
            touching or inside a link would otherwise get an infinite weight).
        floor: ``>= 0`` added to the energy in the objective term: the field becomes
            ``-alpha (p(u) + floor) u - grad p(u)`` (0 is the paper's network).
    """

    epsilon: float = 1e-6
    alpha: float = 1.0
    gamma: float = 10.0
    weighting: Weighting = "eq11"
    min_clearance: float = 1e-6
    floor: float = 0.0

    def __post_init__(self) -> None:
        check_positive("epsilon", self.epsilon)
        check_non_negative("floor", self.floor)
        check_non_negative("alpha", self.alpha)
        check_positive("gamma", self.gamma)
        check_positive("min_clearance", self.min_clearance)
        if self.weighting not in ("eq10", "eq11"):
            raise ConfigurationError(f"weighting must be 'eq10' or 'eq11', got {self.weighting!r}")


@dataclass(frozen=True, eq=False)
class PenaltyRows:
    """The network's rows, equality and inequality stacked, for a flat batch of ``N`` problems.

    Attributes:
        matrix: rows, ``(N, P, n)``.
        weighted_transposed: the rows transposed and scaled by their weights, ``(N, n, P)``.
        target: right-hand sides, ``(N, P)``.
        weight: row weights (zero for inactive rows), ``(N, P)``.
        always: rows penalised on both sides (equalities), ``(P,)`` bool.
        lower: ``eta-`` [rad/s], ``(N, n)``.
        upper: ``eta+`` [rad/s], ``(N, n)``.
        columns: which rows of ``[A; G]`` were kept (those active somewhere in the batch), ``(P,)``.
    """

    matrix: np.ndarray
    weighted_transposed: np.ndarray
    target: np.ndarray
    weight: np.ndarray
    always: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    columns: np.ndarray


def _weight_arguments(problem: VelocityQP, network: AnnealingNetwork) -> tuple:
    """The clearance of each inequality row's pair ``(N, I)`` and the weighting parameters."""
    n_in = problem.inequality_active.shape[-1]
    n_pairs = problem.critical.n_pairs
    clearance = problem.critical.clearance.reshape(problem.batch_shape + (n_pairs,))[..., problem.inequality_pair]
    return (
        as_float(clearance, (-1, n_in)),
        network.weighting == "eq11",
        float(network.gamma),
        float(problem.options.danger_distance),
        float(network.min_clearance),
    )


def _row_arguments(problem: VelocityQP, network: AnnealingNetwork) -> tuple:
    """The flat arguments of :func:`baselines.compiled_qp.stack_penalty_rows` for ``problem``."""
    return (*problem.flat_rows(), *_weight_arguments(problem, network))


def _stacked_rows(problem: VelocityQP, network: AnnealingNetwork) -> tuple[np.ndarray, ...]:
    """All rows ``[A; G]`` of a problem for the network, flat batch ``N``: ``(matrix, target, weight, always)``."""
    n_eq, n_in = problem.equality_matrix.shape[-2], problem.inequality_matrix.shape[-2]
    matrix, target, weight = compiled_qp.stack_penalty_rows(*_row_arguments(problem, network))
    always = np.arange(n_eq + n_in) < n_eq
    return matrix, target, weight, always


def penalty_rows(problem: VelocityQP, network: AnnealingNetwork) -> PenaltyRows:
    """Stack a (batched) problem's rows for the network, flattening the batch to ``N``.

    Rows inactive in every problem of the batch are dropped (the tracking rows are always kept).
    """
    n = problem.n_variables
    n_eq = problem.equality_matrix.shape[-2]
    n_in = problem.inequality_matrix.shape[-2]
    matrix, target, weight, always = _stacked_rows(problem, network)
    n_states = matrix.shape[0]
    eq_active = problem.equality_active.reshape(n_states, n_eq)
    in_active = problem.inequality_active.reshape(n_states, n_in)
    eq_keep = np.flatnonzero(eq_active.any(axis=0) | (np.arange(n_eq) < problem.n_tracking))
    in_keep = np.flatnonzero(in_active.any(axis=0))
    columns = np.concatenate([eq_keep, n_eq + in_keep])
    if len(columns) < n_eq + n_in:
        matrix, target, weight, always = matrix[:, columns], target[:, columns], weight[:, columns], always[columns]
    return PenaltyRows(
        matrix=matrix,
        weighted_transposed=np.ascontiguousarray(np.swapaxes(matrix, -1, -2) * weight[:, None, :]),
        target=target,
        weight=weight,
        always=always,
        lower=problem.lower.reshape(n_states, n),
        upper=problem.upper.reshape(n_states, n),
        columns=columns,
    )


@dataclass(frozen=True, eq=False)
class NetworkField:
    """The network's right-hand side at ``u`` for a flat batch ``N``.

    Attributes:
        energy: ``p(u)``, ``(N,)``.
        gradient: ``grad p(u)``, ``(N, n)``.
        field: ``F(u) = -alpha p u - grad p``, ``(N, n)``.
        violation: ``rows u - target``, ``(N, P)``.
        row_active: rows whose penalty is active, ``(N, P)`` bool.
        bound_offset: ``h(u - eta+) - h(eta- - u)``, the distance of ``u`` from its box [rad/s], ``(N, n)``.
        stiffness: ``-dF/du``, the generalized Jacobian with its sign turned, ``(N, n, n)``.
    """

    energy: np.ndarray
    gradient: np.ndarray
    field: np.ndarray
    violation: np.ndarray
    row_active: np.ndarray
    bound_offset: np.ndarray
    stiffness: np.ndarray

    @property
    def bound_active(self) -> np.ndarray:
        """Joints outside their bounds, ``(N, n)`` bool."""
        return self.bound_offset != 0.0


def network_field(rows: PenaltyRows, u: np.ndarray, alpha: float, floor: float = 0.0) -> NetworkField:
    """``p``, ``grad p``, ``F`` and ``-dF/du`` at ``u`` (``(N, n)``).

    Computed by :func:`baselines.compiled_qp.network_fields`."""
    out = compiled_qp.network_fields(
        as_float(rows.matrix),
        as_float(rows.target),
        as_float(rows.weight),
        as_bool(rows.always),
        as_float(rows.lower),
        as_float(rows.upper),
        as_float(u),
        float(alpha),
        float(floor),
    )
    return NetworkField(*out)


def network_jacobian(
    rows: PenaltyRows,
    ev: NetworkField,
    u: np.ndarray,
    alpha: float,
    derivatives: ProblemDerivatives | None = None,
    row_weight_rate: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Generalized Jacobians of ``F`` by ``u`` and, given the problem's derivatives, by ``q``.

    Args:
        rows: the stacked rows (flat batch ``N``).
        ev: :func:`network_field` at ``u`` (it carries ``dF/du``, floor included).
        u: ``(N, n)``.
        alpha: ``alpha``.
        derivatives: derivatives of the (unflattened) problem data by ``q``; ``None`` skips ``dF/dq``.
        row_weight_rate: ``dw/dq`` of the stacked rows, ``(N, P, n)`` (zero if ``None``).

    Returns:
        ``(dF/du, dF/dq)``, each ``(N, n, n)`` (the second ``None`` without ``derivatives``).
    """
    n_states, n = u.shape
    d_u = -ev.stiffness
    if derivatives is None:
        return d_u, None
    d_rows = np.concatenate(
        [derivatives.equality_matrix.reshape(n_states, derivatives.equality_matrix.shape[-3], n, n),
         derivatives.inequality_matrix.reshape(n_states, derivatives.inequality_matrix.shape[-3], n, n)],
        axis=1,
    )[:, rows.columns]  # fmt: skip
    d_target = np.concatenate(
        [derivatives.equality_target.reshape(n_states, derivatives.equality_target.shape[-2], n),
         derivatives.inequality_bound.reshape(n_states, derivatives.inequality_bound.shape[-2], n)],
        axis=1,
    )[:, rows.columns]  # fmt: skip
    d_weight = np.zeros_like(d_target) if row_weight_rate is None else row_weight_rate
    act = ev.row_active
    viol = ev.violation * act
    wv = rows.weight * viol
    d_viol = np.einsum("npjk,nj->npk", d_rows, u) - d_target  # (N, P, n)
    d_lower = derivatives.lower.reshape(n_states, n)
    d_upper = derivatives.upper.reshape(n_states, n)
    excess = np.maximum(ev.bound_offset, 0.0)
    deficit = np.maximum(-ev.bound_offset, 0.0)
    d_energy = (
        np.einsum("np,npk->nk", 0.5 * viol * viol, d_weight)
        + np.einsum("np,npk->nk", wv, d_viol)
        - excess * d_upper
        + deficit * d_lower
    )
    d_grad = np.einsum("npjk,np->njk", d_rows, wv) + np.einsum(
        "npj,npk->njk", rows.matrix, viol[..., None] * d_weight + (rows.weight * act)[..., None] * d_viol
    )
    diag = -np.where(excess > 0.0, d_upper, 0.0) - np.where(deficit > 0.0, d_lower, 0.0)
    d_grad[:, np.arange(n), np.arange(n)] += diag
    d_q = -alpha * u[:, :, None] * d_energy[:, None, :] - d_grad
    return d_u, d_q


def row_weight_rates(
    problem: VelocityQP, derivatives: ProblemDerivatives, network: AnnealingNetwork, rows: PenaltyRows
) -> np.ndarray:
    """``dw/dq`` of the stacked rows, ``(N, P, n)``: nonzero for eq. (11)'s obstacle rows only."""
    n = problem.n_variables
    n_eq = problem.equality_matrix.shape[-2]
    n_rows = n_eq + problem.inequality_matrix.shape[-2]
    n_states = rows.matrix.shape[0]
    rates = np.zeros((n_states, n_rows, n))
    if network.weighting == "eq11" and problem.inequality_matrix.shape[-2] > 0:
        batch = problem.batch_shape
        pair = problem.inequality_pair
        clearance = problem.critical.clearance.reshape(batch + (-1,))[..., pair].reshape(n_states, len(pair))
        d_clear = derivatives.clearance.reshape((n_states,) + derivatives.clearance.shape[-2:])[:, pair]
        live = problem.inequality_active.reshape(n_states, len(pair)) & (clearance > network.min_clearance)
        scale = np.where(live, -network.gamma / np.maximum(clearance, network.min_clearance), 0.0)
        rates[:, n_eq:] = scale[..., None] * d_clear
    return rates[:, rows.columns]


class AnnealingController:
    """DANN, mode ``step``: the network advanced over one control period per call.

    Within a call the joint positions (hence the problem) are held; ``u`` evolves over the scaled
    time ``[0, period / epsilon]`` by ``substeps`` implicit substeps whose sizes grow by
    ``substep_ratio``. Each substep solves ``u - c F(u) = a u_k - b u_{k-1}`` (see
    :func:`schedule_coefficients`) by semismooth Newton with the generalized Jacobian; ``epsilon``
    only sets the length of the scaled interval, so ``epsilon = 1e-6`` costs no more than any other.
    The output is ``u`` at the end of the period; it is kept for the next call.

    Defaults (4 BDF2 substeps growing by 2, Newton tolerance 1e-7 rad/s, below the float32 resolution
    of the env's actions): against a 2000-substep reference the per-period error on random states is
    at most 3.5e-4 rad/s at a 1 ms period and 5e-3 rad/s at 10 ms (medians ~1e-6 and ~1e-8 rad/s);
    the error comes from slow modes (weakly weighted obstacle rows), not from the number of substeps.

    Args:
        formulation: problem builder; default scheme ``halfspace`` (the paper's eq. 9).
        network: network parameters (eq. 10 or 11); default :class:`AnnealingNetwork` ``()``.
        period: control period ``dt`` [s], > 0.
        substeps: implicit substeps per period, >= 1.
        substep_ratio: growth factor of consecutive substeps, in ``[1, 1 + sqrt 2)``.
        method: ``"bdf2"`` (variable-step second-order BDF, started by implicit Euler) or
            ``"euler"`` (implicit Euler throughout).
        newton_tolerance: Newton stops when the substep's residual is at most this [rad/s].
        max_newton_iterations: Newton iterations per substep, >= 1; beyond them the state is flagged
            ``NOT_CONVERGED``.

    Attributes:
        stepping: the period and substep settings above, validated (:class:`~baselines.recurrent.SubstepSettings`).
        neurons: the neurons ``u`` [rad/s] kept between calls (:class:`~baselines.recurrent.NeuronState`).
    """

    def __init__(
        self,
        formulation: Formulation | None = None,
        network: AnnealingNetwork | None = None,
        period: float = 0.01,
        substeps: int = 4,
        substep_ratio: float = 2.0,
        method: StepMethod = "bdf2",
        newton_tolerance: float = 1e-7,
        max_newton_iterations: int = 20,
    ) -> None:
        formulation = Formulation("halfspace") if formulation is None else formulation
        network = AnnealingNetwork() if network is None else network
        if not isinstance(formulation, Formulation):
            raise ConfigurationError(f"formulation must be a Formulation, got {type(formulation).__name__}")
        if not isinstance(network, AnnealingNetwork):
            raise ConfigurationError(f"network must be an AnnealingNetwork, got {type(network).__name__}")
        self.formulation = formulation
        self.network = network
        self.stepping = SubstepSettings(
            period, substeps, substep_ratio, method, newton_tolerance, max_newton_iterations
        )
        self._schedule = self._make_schedule(self.stepping.period)
        self._coefficients = self.stepping.coefficients(self._schedule)
        self.neurons = NeuronState()

    def _make_schedule(self, period: float) -> np.ndarray:
        return self.stepping.schedule(period / self.network.epsilon)

    @property
    def options(self) -> FormulationOptions:
        """The formulation's options."""
        return self.formulation.options

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Set ``u = 0`` everywhere (``None``) or where ``mask`` is true (the paper's ``u(0) = 0``)."""
        self.neurons.reset(mask)

    def __call__(self, state: KinematicState) -> ControlResult:
        """Advance the network over one period for ``state`` (batch ``B``)."""
        return self.step(state)

    def step(self, state: KinematicState, period: float | None = None) -> ControlResult:
        """Advance the network over ``period`` [s] (default: the controller's) and return ``u``."""
        problem = self.formulation(state)
        batch = problem.batch_shape
        n = problem.n_variables
        previous = self.neurons.for_shape(batch + (n,))
        schedule = self._schedule if period is None else self._make_schedule(check_positive("period", period))
        u, iterations, converged, residual = self.advance(problem, previous.reshape(-1, n), schedule)
        u[~np.all(np.isfinite(u), axis=-1)] = 0.0
        self.neurons.value = u.reshape(batch + (n,))
        status = np.where(converged, SolveStatus.SOLVED, SolveStatus.NOT_CONVERGED).reshape(batch)
        return finish(
            problem,
            self.neurons.snapshot(),
            status,
            iterations=iterations.reshape(batch),
            network_residual=residual.reshape(batch),
        )

    def advance(
        self, problem: VelocityQP, u: np.ndarray, schedule: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Integrate ``du/dtau = F(u)`` over the substeps of ``schedule`` for a fixed problem.

        Args:
            problem: the (batched) problem, held fixed.
            u: initial neurons, ``(N, n)``.
            schedule: substep sizes in scaled time (units of ``epsilon``), ``(S,)``.

        Returns:
            ``(u, iterations, converged, residual)``: final neurons ``(N, n)``, Newton iterations
            ``(N,)``, whether every substep converged ``(N,)`` and ``max |F(u)|`` at the end ``(N,)``.
        """
        network = self.network
        n = problem.n_variables
        return compiled_qp.advance_annealing_qp(
            *_row_arguments(problem, network),
            as_float(problem.lower, (-1, n)),
            as_float(problem.upper, (-1, n)),
            as_float(u, (-1, n)),
            self._coefficients if schedule is self._schedule else self.stepping.coefficients(schedule),
            float(network.alpha),
            float(network.floor),
            float(self.stepping.newton_tolerance),
            self.stepping.max_newton_iterations,
        )


class AnnealingPolicy:
    """An :class:`AnnealingController` from the env's observations to its actions in one compiled call.

    :func:`baselines.compiled_qp.annealing_policy` decodes each observation, builds the network's
    eq. (9) rows, advances the controller's own neurons (:attr:`AnnealingController.neurons`) over one
    period and turns them into the env's action: the same steps as decoding the observation into a
    :class:`~pa10_gym.state.KinematicState`, calling the controller and mapping its joint velocity
    (:class:`baselines.policy.ControllerPolicy`), without the Python objects between them. The
    network's equations are the controller's; only the first substep's Newton iteration starts
    elsewhere: from the previous period's first-substep solution, moved by the change of the
    period's start (``warm_start``; the memory is dropped where an episode starts or the neurons
    are restarted). The solution is the same to the Newton tolerance.

    Args:
        controller: the controller (scheme ``halfspace``, see :meth:`supports`).
        layout: the env's observation layout.
        velocity_limits: the policy's joint velocity limits [rad/s] (excursion, and the action without a map).
        action_map: the env's action map, or ``None`` (the joint velocity over ``velocity_limits``).
        warm_start: whether the first substep's Newton iteration starts from the previous period's solution.

    Attributes:
        stats: per-state results of the last call, ``(N, 5)``: Newton iterations, convergence (1/0),
            ``max |F(u)|``, the excursion past the velocity limits, the number of penalty rows.
    """

    def __init__(
        self,
        controller: AnnealingController,
        layout: ObservationLayout,
        velocity_limits: np.ndarray,
        action_map: ActionMap | None = None,
        warm_start: bool = True,
    ) -> None:
        if not self.supports(controller, layout, action_map):
            raise ConfigurationError(
                "AnnealingPolicy needs an AnnealingController on the halfspace scheme whose model matches the "
                f"layout, and a joint or end-effector action map, got {type(controller).__name__} and "
                f"{type(action_map).__name__}"
            )
        cq = compiled_qp
        self.controller = controller
        self.layout = layout
        self.warm_start = bool(warm_start)
        network, stepping = controller.network, controller.stepping
        lay, parameters = policy_parameters(controller.formulation, layout, velocity_limits, action_map)
        parameters[cq.PC_EQ11] = float(network.weighting == "eq11")
        parameters[cq.PC_GAMMA], parameters[cq.PC_MIN_CLEARANCE] = network.gamma, network.min_clearance
        parameters[cq.PC_ALPHA], parameters[cq.PC_FLOOR] = network.alpha, network.floor
        parameters[cq.PC_TOL] = stepping.newton_tolerance
        parameters[cq.PC_MAX_ITERATIONS] = stepping.max_newton_iterations
        parameters[cq.PC_WARM_START] = float(self.warm_start)
        n, n_links = layout.n_joints, layout.n_links
        self.lay = lay
        self.parameters = parameters
        self.action_size = int(lay[cq.PL_ACTION])
        self.stats = np.zeros((0, 5))
        self._memory = np.zeros((0, 2, n))
        self._warm = np.zeros(0, dtype=bool)
        self._neurons: np.ndarray | None = None
        self._n = n
        self._coefficients = controller._coefficients
        floats, bools = cq.policy_scratch_size(n, n_links, layout.max_obstacles)
        self._scratch = np.zeros(floats)
        self._scratch_bool = np.zeros(bools, dtype=bool)
        self._scratch_rows = np.zeros((0, floats))
        self._scratch_bool_rows = np.zeros((0, bools), dtype=bool)
        #: The one-thread kernel: the end-effector map compiled in only where the env has it.
        self._kernel = (
            cq.annealing_policy_full if isinstance(action_map, EndEffectorVelocityActions) else cq.annealing_policy
        )
        self._choice: KernelChoice | None = None

    @staticmethod
    def supports(controller: object, layout: ObservationLayout, action_map: ActionMap | None) -> bool:
        """Whether the compiled policy runs ``controller`` exactly: an :class:`AnnealingController` itself
        (not a subclass) whose formulation the compiled policies take
        (:func:`~baselines.formulations.compiled_policy_supported`)."""
        return type(controller) is AnnealingController and compiled_policy_supported(
            controller.formulation, layout, action_map
        )

    @property
    def excursion(self) -> np.ndarray:
        """The excursion past the velocity limits of the last call's actions, ``(N,)``."""
        return self.stats[:, compiled_qp.ST_EXCURSION]

    def snapshot(self) -> tuple[np.ndarray, np.ndarray]:
        """What :meth:`control_result` needs of the last call: the neurons and the per-state results (copies)."""
        return self.controller.neurons.snapshot(), self.stats.copy()

    @staticmethod
    def control_result(problem: VelocityQP, snapshot: tuple[np.ndarray, np.ndarray]) -> ControlResult:
        """The controller's :class:`~baselines.results.ControlResult` of a call from its problem and snapshot."""
        u, stats = snapshot
        batch = problem.batch_shape
        converged = stats[:, compiled_qp.ST_CONVERGED].reshape(batch) != 0.0
        return finish(
            problem,
            u,
            np.where(converged, SolveStatus.SOLVED, SolveStatus.NOT_CONVERGED),
            iterations=stats[:, compiled_qp.ST_ITERATIONS].reshape(batch).astype(int),
            network_residual=stats[:, compiled_qp.ST_RESIDUAL].reshape(batch),
        )

    def restart(self, mask: np.ndarray | None = None) -> None:
        """Drop the warm-start memory everywhere (``None``) or where ``mask`` ``(N,)`` is true."""
        if mask is None:
            self._warm[:] = False
        else:
            self._warm[mask] = False

    def __call__(self, observation: np.ndarray, batch: tuple[int, ...]) -> np.ndarray | None:
        """Actions ``(N, m)`` (float32) for observations ``(N, D)`` of batch shape ``batch`` (``()`` or
        ``(N,)``), advancing the controller's neurons (kept with that batch shape).

        Returns ``None`` (and changes nothing) when an observation holds a value that is not finite:
        the controller's own path then reports the failure.
        """
        obs = observation if observation.flags.c_contiguous else np.ascontiguousarray(observation)
        count, n = obs.shape[0], self._n
        neurons = self.controller.neurons
        u = neurons.value
        if u is None or u.shape[:-1] != batch:
            u = neurons.for_shape(batch + (n,))
        if u is not self._neurons or self._memory.shape[0] != count:  # new neurons: no memory
            self._memory = np.zeros((count, 2, n))
            self._warm = np.zeros(count, dtype=bool)
            self.stats = np.zeros((count, 5))
            self._neurons = u
        actions = np.empty((count, self.action_size), dtype=np.float32)
        args = (obs, self.lay, self.parameters, self._coefficients, u if batch else u.reshape(1, n), self._memory,
                self._warm, actions, self.stats)  # fmt: skip
        if count < MIN_THREADED_BATCH:
            done = self._kernel(*args, self._scratch, self._scratch_bool)
        else:
            if self._choice is None or self._choice.batch != count:
                self._choice = KernelChoice(self._kernel, compiled_qp.annealing_policy_threaded, count)
            threads = self._choice.threads()
            if threads and self._scratch_rows.shape[0] != count:
                self._scratch_rows = np.zeros((count, self._scratch.shape[0]))
                self._scratch_bool_rows = np.zeros((count, self._scratch_bool.shape[0]), dtype=bool)
            scratch = (self._scratch_rows, self._scratch_bool_rows) if threads else (self._scratch, self._scratch_bool)
            done = self._choice(threads, *args, *scratch)
        return actions if done else None
