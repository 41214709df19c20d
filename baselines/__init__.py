"""Baselines for the PA10 obstacle-avoidance task: the paper's formulations and their solvers.

- :mod:`baselines.formulations`: eq. (3), (4), (7/9) and (8) as typed, batched QP data.
- :mod:`baselines.annealing`: the deterministic annealing network, eq. (10) and (11), stepped per
  control period (:class:`AnnealingController`); its continuous-time run is
  :func:`baselines.reproduction.scenario_runs.run_network_ode`.
- :mod:`baselines.exact`: the exact QP optimum (quadprog, slack fallback) and eq. (4) solved exactly.
- :mod:`baselines.dual_network`: eq. (8) by the dual neural network of the paper's reference [4].
- :mod:`baselines.classical`: pseudo-inverse tracking with null-space escape; the zero command.
- :mod:`baselines.policy`: the one registry of named controllers, and any controller as a
  stable-baselines3-style policy of the env (options given as ``formulation=``, ``network=`` and
  the controller's own keywords).
- :mod:`baselines.recurrent`: what the two network controllers share (substeps, neurons).
- :mod:`baselines.scenario_states`: a controller's view of a scenario, one state or a random batch.
- :mod:`baselines.reproduction`: the paper reproduction (``pa10-gym reproduce``): whole-scenario
  runs, the paper's experiments and the measurements beyond them, figures and document.

Every controller maps a :class:`~pa10_gym.state.KinematicState` (one or a batch) to joint
velocities and a :class:`~baselines.results.ControlResult`; none knows the env.
"""

from baselines.annealing import AnnealingController, AnnealingNetwork
from baselines.classical import PseudoinverseController, ZeroController
from baselines.dual_network import DualNetworkController
from baselines.exact import EqualityController, QPController, QPSolution, solve_velocity_qp
from baselines.formulations import (
    DISCRETE_FEEDBACK_GAIN,
    SCHEMES,
    CriticalPoints,
    Formulation,
    FormulationOptions,
    QPResiduals,
    VelocityQP,
)
from baselines.policy import (
    CONTROLLER_NAMES,
    ControllerPolicy,
    EnvSettings,
    controller_options,
    make_controller,
    make_policy,
    observation_changer,
)
from baselines.results import Controller, ControlResult, SolveStatus
from baselines.scenario_states import sample_states, scenario_state

__all__ = [
    "CONTROLLER_NAMES",
    "DISCRETE_FEEDBACK_GAIN",
    "SCHEMES",
    "AnnealingController",
    "AnnealingNetwork",
    "ControlResult",
    "Controller",
    "ControllerPolicy",
    "CriticalPoints",
    "DualNetworkController",
    "EnvSettings",
    "EqualityController",
    "Formulation",
    "FormulationOptions",
    "PseudoinverseController",
    "QPController",
    "QPResiduals",
    "QPSolution",
    "SolveStatus",
    "VelocityQP",
    "ZeroController",
    "controller_options",
    "make_controller",
    "make_policy",
    "observation_changer",
    "sample_states",
    "scenario_state",
    "solve_velocity_qp",
]
