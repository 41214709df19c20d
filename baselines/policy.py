"""Any controller as a stable-baselines3-style policy of the env, and a registry of named controllers.

:class:`ControllerPolicy` decodes observations with the env's
:class:`~pa10_gym.observation.ObservationLayout`, calls the controller on the resulting
:class:`~pa10_gym.observation.KinematicState` and returns the env's normalised action
``clip(q_dot / velocity_limits, -1, 1)``. It works on one observation ``(D,)`` or a batch
``(N, D)``; the controller keeps its own state per env and the policy resets it where
``episode_start`` is true, so ``stable_baselines3.common.evaluation.evaluate_policy`` runs it as is.

Named controllers (:data:`POLICY_NAMES`), built by :func:`make_controller` / :func:`make_policy`:

=============  ===============================================================================
name           controller
=============  ===============================================================================
``dann``       annealing network, eq. (11), on eq. (9) rows, stepped once per env period
``dann-eq10``  annealing network, eq. (10)
``qp``         exact optimum of eq. (9) (quadprog, slack fallback)
``eq4``        eq. (4), escape-velocity equalities solved exactly (least squares if conflicting)
``jn``         exact optimum of eq. (8), the octant rows of ref. [4] (quadprog)
``dual-net``   eq. (8) by the dual neural network of ref. [4]
``pinv``       damped pseudo-inverse tracking with null-space escape
``zero``       zero joint velocity
=============  ===============================================================================

Keyword arguments of :func:`make_controller` go to :class:`~baselines.formulations.FormulationOptions`
where they name one of its fields, to :class:`~baselines.annealing.AnnealingNetwork` (``dann``
variants) where they name one of its fields, and to the controller's constructor otherwise. The
env settings provide ``danger_distance`` and the period; the feedback gain defaults to
:data:`~baselines.formulations.DISCRETE_FEEDBACK_GAIN` (the paper's ``K = 0`` drifts under the
env's explicit joint integration).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from baselines.annealing import AnnealingController, AnnealingNetwork
from baselines.classical import PseudoinverseController, ZeroController
from baselines.dual_network import DualNetworkController
from baselines.exact import EqualityController, QPController
from baselines.formulations import DISCRETE_FEEDBACK_GAIN, Formulation, FormulationOptions, Scheme
from baselines.results import Controller, ControlResult
from pa10_gym.errors import ConfigurationError, ShapeError, check_positive
from pa10_gym.observation import ObservationLayout
from pa10_gym.reward import DANGER_DISTANCE
from pa10_gym.robot import PA10_7C, RobotModel

__all__ = ["POLICY_NAMES", "ControllerPolicy", "EnvSettings", "make_controller", "make_policy"]


@dataclass(frozen=True)
class EnvSettings:
    """What a controller needs to know about the env.

    Args:
        layout: the observation layout.
        dt: control period [s], > 0.
        danger_distance: ``d_T`` [m], > 0.
        model: the robot model (its velocity limits scale the action).
    """

    layout: ObservationLayout = field(default_factory=ObservationLayout)
    dt: float = 0.01
    danger_distance: float = DANGER_DISTANCE
    model: RobotModel = PA10_7C

    def __post_init__(self) -> None:
        check_positive("dt", self.dt)
        check_positive("danger_distance", self.danger_distance)
        if self.layout.n_joints != self.model.n_joints:
            raise ConfigurationError(
                f"layout.n_joints must equal the model's {self.model.n_joints} joints, got {self.layout.n_joints}"
            )

    @classmethod
    def from_env(cls, env: Any) -> EnvSettings:
        """Read layout, ``dt``, danger distance and robot from a Gymnasium env or an SB3 ``VecEnv``."""
        base = getattr(env, "unwrapped", env)

        def read(name: str) -> Any:
            if hasattr(base, name):
                return getattr(base, name)
            if not hasattr(env, "get_attr"):
                raise ConfigurationError(f"env must expose {name!r} (a PA10AvoidEnv or a vector env of them)")
            try:  # stable-baselines3 VecEnv
                return env.get_attr(name, indices=[0])[0]
            except TypeError:  # Gymnasium VectorEnv
                return env.get_attr(name)[0]

        return cls(layout=read("layout"), dt=float(read("dt")), danger_distance=float(read("danger_distance")),
                   model=read("robot"))  # fmt: skip


class ControllerPolicy:
    """A controller behind stable-baselines3's ``predict``.

    Args:
        controller: any :class:`~baselines.results.Controller`.
        layout: decodes the env's observations.
        velocity_limits: joint velocity limits [rad/s] that scale actions to [-1, 1], shape ``(n,)``.
    """

    def __init__(self, controller: Controller, layout: ObservationLayout, velocity_limits: np.ndarray) -> None:
        if not isinstance(controller, Controller):
            raise ConfigurationError(f"controller must follow the Controller protocol, got {type(controller).__name__}")
        limits = np.array(velocity_limits, dtype=float)
        if limits.shape != (layout.n_joints,) or not np.all(limits > 0):
            raise ConfigurationError(
                f"velocity_limits must be {layout.n_joints} positive numbers, got {velocity_limits!r}"
            )
        self.controller = controller
        self.layout = layout
        self.velocity_limits = limits
        self.last_result: ControlResult | None = None
        self._batch_shape: tuple[int, ...] | None = None

    @classmethod
    def from_env(cls, controller: Controller, env: Any) -> ControllerPolicy:
        """A policy for ``env`` (a Gymnasium env or an SB3 ``VecEnv``)."""
        settings = EnvSettings.from_env(env)
        return cls(controller, settings.layout, settings.model.velocity_limits)

    def reset(self) -> None:
        """Restart the controller's state for every env."""
        self.controller.reset()
        self._batch_shape = None

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Normalised actions for observations.

        Args:
            observation: one observation ``(D,)`` or a batch ``(N, D)``.
            state: passed through unchanged (the controller keeps its own state).
            episode_start: whether each env starts an episode, ``()``/``(1,)`` or ``(N,)`` bool; the
                controller's state is reset there.
            deterministic: unused (every controller is deterministic).

        Returns:
            ``(action, state)``: float32 actions in [-1, 1] of shape ``(n,)`` or ``(N, n)``.
        """
        obs = np.asarray(observation)
        if obs.ndim not in (1, 2):
            raise ShapeError(
                f"observation must have shape ({self.layout.size},) or (N, {self.layout.size}), got {obs.shape}"
            )
        kinematic = self.layout.decode(obs).kinematic_state()
        batch = kinematic.batch_shape
        if batch != self._batch_shape:
            self.controller.reset()
            self._batch_shape = batch
        elif episode_start is not None:
            mask = np.asarray(episode_start, dtype=bool)
            if mask.size != int(np.prod(batch, dtype=int)):
                raise ShapeError(f"episode_start must have {int(np.prod(batch, dtype=int))} entries, got {mask.shape}")
            mask = mask.reshape(batch)
            if batch == ():
                if mask:
                    self.controller.reset()
            elif mask.any():
                self.controller.reset(mask)
        result = self.controller(kinematic)
        self.last_result = result
        action = np.clip(result.joint_velocity / self.velocity_limits, -1.0, 1.0).astype(np.float32)
        return action, state


def _split(kwargs: dict[str, Any], target: type) -> dict[str, Any]:
    """Remove and return the entries of ``kwargs`` that name fields of the dataclass ``target``."""
    names = {item.name for item in fields(target)}
    return {key: kwargs.pop(key) for key in list(kwargs) if key in names}


def _formulation(scheme: Scheme, settings: EnvSettings, kwargs: dict[str, Any]) -> Formulation:
    options = {"danger_distance": settings.danger_distance, "feedback_gain": DISCRETE_FEEDBACK_GAIN}
    options.update(_split(kwargs, FormulationOptions))
    return Formulation(scheme, FormulationOptions(**options), settings.model)


def _dann(weighting: str) -> Callable[[EnvSettings, dict[str, Any]], Controller]:
    def build(settings: EnvSettings, kwargs: dict[str, Any]) -> Controller:
        formulation = _formulation("halfspace", settings, kwargs)
        network = AnnealingNetwork(**{"weighting": weighting, **_split(kwargs, AnnealingNetwork)})
        return AnnealingController(formulation, network, period=kwargs.pop("period", settings.dt), **kwargs)

    return build


def _build_qp(scheme: Scheme) -> Callable[[EnvSettings, dict[str, Any]], Controller]:
    def build(settings: EnvSettings, kwargs: dict[str, Any]) -> Controller:
        return QPController(_formulation(scheme, settings, kwargs), **kwargs)

    return build


def _build_eq4(settings: EnvSettings, kwargs: dict[str, Any]) -> Controller:
    return EqualityController(_formulation("escape", settings, kwargs), **kwargs)


def _build_dual(settings: EnvSettings, kwargs: dict[str, Any]) -> Controller:
    formulation = _formulation("octant", settings, kwargs)
    return DualNetworkController(formulation, period=kwargs.pop("period", settings.dt), **kwargs)


def _build_pinv(settings: EnvSettings, kwargs: dict[str, Any]) -> Controller:
    return PseudoinverseController(_formulation("tracking", settings, kwargs), **kwargs)


def _build_zero(settings: EnvSettings, kwargs: dict[str, Any]) -> Controller:
    return ZeroController(_formulation("tracking", settings, kwargs), **kwargs)


_REGISTRY: dict[str, Callable[[EnvSettings, dict[str, Any]], Controller]] = {
    "dann": _dann("eq11"),
    "dann-eq10": _dann("eq10"),
    "qp": _build_qp("halfspace"),
    "eq4": _build_eq4,
    "jn": _build_qp("octant"),
    "dual-net": _build_dual,
    "pinv": _build_pinv,
    "zero": _build_zero,
}

#: Names accepted by :func:`make_controller` and :func:`make_policy`.
POLICY_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def make_controller(name: str, settings: EnvSettings | None = None, **kwargs: Any) -> Controller:
    """The named controller for an env with ``settings`` (default: the env's defaults).

    Raises:
        ConfigurationError: for an unknown name.
    """
    if name not in _REGISTRY:
        raise ConfigurationError(f"name must be one of {POLICY_NAMES}, got {name!r}")
    return _REGISTRY[name](EnvSettings() if settings is None else settings, dict(kwargs))


def make_policy(name: str, env: Any, **kwargs: Any) -> ControllerPolicy:
    """The named controller as a policy of ``env`` (a Gymnasium env or an SB3 ``VecEnv``)."""
    settings = EnvSettings.from_env(env)
    return ControllerPolicy(make_controller(name, settings, **kwargs), settings.layout, settings.model.velocity_limits)
