"""Any controller as a stable-baselines3-style policy of the env, and the registry of named controllers.

:class:`ControllerPolicy` decodes observations with the env's
:class:`~pa10_gym.observation.ObservationLayout`, calls the controller on the resulting
:class:`~pa10_gym.observation.KinematicState` and returns the controller's joint velocity as the
env's normalised action ``q_dot / velocity_limits``, unclipped: where a controller leaves its
velocity bounds (the annealing network can), the action leaves [-1, 1], the env clips it and counts
the clipped entries (``info["action_clipped"]``, the ``actions_clipped`` score), and the policy
keeps the excursion in :attr:`ControllerPolicy.last_excursion`. It works on one observation
``(D,)`` or a batch ``(N, D)``; the controller keeps its own state per env and the policy resets it
where ``episode_start`` is true, so ``stable_baselines3.common.evaluation.evaluate_policy`` runs it
as is. It reads the env's own observations: :func:`make_policy` refuses an env whose wrappers change
them (e.g. ``NormalizeObservation``).

Named controllers (:data:`CONTROLLER_NAMES`), built by :func:`make_controller` / :func:`make_policy`:

==============  ===============================================================================
name            controller
==============  ===============================================================================
``dann``        annealing network, eq. (11), on eq. (9) rows, stepped once per env period
``dann-eq10``   annealing network, eq. (10)
``dann-floor``  annealing network, eq. (11) with a floor on the annealing term and a larger gamma
                (:data:`DANN_FLOOR`): feasible ``u`` decays toward the minimum-norm optimum
``qp``          exact optimum of eq. (9) (quadprog, slack fallback)
``eq4``         eq. (4), escape-velocity equalities solved exactly (least squares if conflicting)
``jn``          exact optimum of eq. (8), the octant rows of ref. [4] (quadprog)
``dual-net``    eq. (8) by the dual neural network of ref. [4]
``pinv``        damped pseudo-inverse tracking with null-space escape
``zero``        zero joint velocity
==============  ===============================================================================

Options of :func:`make_controller` are routed by where they are given, never by their name:
``formulation={...}`` holds fields of :class:`~baselines.formulations.FormulationOptions`,
``network={...}`` fields of :class:`~baselines.annealing.AnnealingNetwork` (``dann`` variants only),
and the other keywords are the controller constructor's own parameters; anything else is an error
naming the keyword. The env settings provide ``danger_distance`` and the period; the feedback gain
defaults to :data:`~baselines.formulations.DISCRETE_FEEDBACK_GAIN` (the paper's ``K = 0`` drifts
under the env's explicit joint integration).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from baselines.annealing import AnnealingController, AnnealingNetwork, AnnealingPolicy
from baselines.classical import PseudoinverseController, ZeroController
from baselines.dual_network import DualNetworkController
from baselines.exact import EqualityController, QPController, QPPolicy
from baselines.formulations import DISCRETE_FEEDBACK_GAIN, Formulation, FormulationOptions, Scheme
from baselines.results import Controller, ControlResult
from pa10_gym.actions import ActionMap
from pa10_gym.errors import ConfigurationError, ShapeError, check_in_range, check_positive
from pa10_gym.observation import ObservationLayout
from pa10_gym.robot import PA10_7C, RobotModel
from pa10_gym.state import DANGER_DISTANCE

__all__ = [
    "CONTROLLER_NAMES",
    "DANN_FLOOR",
    "NETWORK_RANGES",
    "ControllerPolicy",
    "EnvSettings",
    "controller_options",
    "make_controller",
    "make_policy",
    "observation_changer",
]


@dataclass(frozen=True)
class EnvSettings:
    """What a controller needs to know about the env.

    Args:
        layout: the observation layout.
        dt: control period [s], > 0.
        danger_distance: ``d_T`` [m], > 0.
        model: the (nominal) robot model.
        action_map: what the env's action means (default: the joint velocity over the model's limits).
    """

    layout: ObservationLayout = field(default_factory=ObservationLayout)
    dt: float = 0.01
    danger_distance: float = DANGER_DISTANCE
    model: RobotModel = PA10_7C
    action_map: ActionMap | None = None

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
                   model=read("robot"), action_map=read("action_map"))  # fmt: skip


class ControllerPolicy:
    """A controller behind stable-baselines3's ``predict``.

    After each call, :attr:`last_result` is the controller's
    :class:`~baselines.results.ControlResult` (its ``residuals.bounds`` the excursion past the
    bounds of its own problem [rad/s]) and :attr:`last_excursion` the largest excursion of the action
    past [-1, 1], ``max(max_i |q_dot_i| / limit_i - 1, 0)``, batch shape ``B`` (zero inside the limits).

    Args:
        controller: any :class:`~baselines.results.Controller`.
        layout: decodes the env's observations.
        velocity_limits: joint velocity limits [rad/s] that scale actions to [-1, 1], shape ``(n,)``.
        action_map: the env's action map, which turns the controller's joint velocity into the env's
            action (:meth:`pa10_gym.actions.ActionMap.action`); ``None``: the joint velocity over
            ``velocity_limits`` (the v1 action).
    """

    def __init__(
        self,
        controller: Controller,
        layout: ObservationLayout,
        velocity_limits: np.ndarray,
        action_map: ActionMap | None = None,
    ) -> None:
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
        self.action_map = action_map
        self.last_excursion: np.ndarray | None = None
        self._last_result: ControlResult | None = None
        self._compiled_result: tuple | None = None
        self._batch_shape: tuple[int, ...] | None = None
        self._size = layout.size
        #: The compiled path from observation to action, where the controller has one
        #: (:class:`~baselines.annealing.AnnealingPolicy`, :class:`~baselines.exact.QPPolicy`); else ``None``.
        self.compiled: AnnealingPolicy | QPPolicy | None = None
        for compiled in (AnnealingPolicy, QPPolicy):
            if compiled.supports(controller, layout, action_map):
                self.compiled = compiled(controller, layout, limits, action_map)

    @property
    def last_result(self) -> ControlResult | None:
        """The controller's :class:`~baselines.results.ControlResult` of the last call (built on first
        access after a compiled call, from the same state, neurons and counts)."""
        if self._last_result is None and self._compiled_result is not None:
            observation, snapshot = self._compiled_result
            kinematic = self.layout.decode(observation).kinematic_state()
            self._last_result = self.compiled.control_result(self.controller.formulation(kinematic), snapshot)
        return self._last_result

    @classmethod
    def from_env(cls, controller: Controller, env: Any) -> ControllerPolicy:
        """A policy for ``env`` (a Gymnasium env or an SB3 ``VecEnv``)."""
        settings = EnvSettings.from_env(env)
        return cls(controller, settings.layout, settings.model.velocity_limits, settings.action_map)

    def reset(self) -> None:
        """Restart the controller's state for every env."""
        self.controller.reset()
        self._batch_shape = None

    def _restart(self, batch: tuple[int, ...], episode_start: np.ndarray | None) -> None:
        """Reset the controller for a new batch shape, or where ``episode_start`` is true."""
        if batch != self._batch_shape:
            self.controller.reset()
            self._batch_shape = batch
            return
        if episode_start is None:
            return
        mask = episode_start if type(episode_start) is np.ndarray and episode_start.dtype == bool else None
        mask = np.asarray(episode_start, dtype=bool) if mask is None else mask
        count = math.prod(batch)
        if not batch and mask.size == 1:
            if mask.reshape(())[()]:
                self.controller.reset()
            return
        if mask.size != count:
            raise ShapeError(f"episode_start must have {count} entries, got {mask.shape}")
        mask = mask.reshape(batch)
        if batch == ():
            if mask:
                self.controller.reset()
        elif mask.any():
            self.controller.reset(mask)
            if self.compiled is not None:
                self.compiled.restart(mask.reshape(-1))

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
            ``(action, state)``: float32 actions that command the controller's ``q_dot`` through the
            env's action map (v1: ``q_dot / velocity_limits``), shape ``(m,)`` or ``(N, m)``, not
            clipped: entries beyond [-1, 1] are the controller's own excursion past the velocity
            limits (the env clips and counts them).
        """
        obs = observation if type(observation) is np.ndarray else np.asarray(observation)
        size = self._size
        if obs.ndim not in (1, 2):
            raise ShapeError(f"observation must have shape ({size},) or (N, {size}), got {obs.shape}")
        if obs.shape[-1] != size or obs.dtype.kind != "f":
            self.layout.decode(obs)  # the error naming the expected shape
        batch = obs.shape[:-1]
        self._restart(batch, episode_start)
        if self.compiled is not None and obs.dtype == np.float32:  # the env's observations (others: float64 path)
            actions = self.compiled(obs if obs.ndim == 2 else obs.reshape(1, size), batch)
            if actions is not None:
                self._compiled_result = (obs.copy(), self.compiled.snapshot())
                self._last_result = None
                self.last_excursion = self.compiled.excursion.reshape(batch)
                return (actions if batch else actions[0]), state
        kinematic = self.layout.decode(obs).kinematic_state()
        result = self.controller(kinematic)
        scaled = result.joint_velocity / self.velocity_limits
        self._last_result, self._compiled_result = result, None
        self.last_excursion = np.maximum(np.max(np.abs(scaled), axis=-1) - 1.0, 0.0)
        if self.action_map is not None:
            scaled = self.action_map.action(result.joint_velocity, kinematic.q)
        return scaled.astype(np.float32), state


ControllerFactory = Callable[[EnvSettings, FormulationOptions, dict[str, Any], dict[str, Any]], Controller]


@dataclass(frozen=True)
class _Entry:
    """A named controller: its class (whose constructor defines the controller options) and builder."""

    cls: type
    build: ControllerFactory
    takes_network: bool = False


#: Network parameters of ``dann-floor`` (docs/paper-reproduction.md, "A floor on the annealing term").
DANN_FLOOR: dict[str, float] = {"gamma": 1e5, "floor": 1e-5}


def _dann(weighting: str, **defaults: float) -> _Entry:
    def build(settings: EnvSettings, options: FormulationOptions, network: dict[str, Any], kwargs: dict[str, Any]):
        formulation = Formulation("halfspace", options, settings.model)
        annealing = AnnealingNetwork(**{"weighting": weighting, **defaults, **network})
        return AnnealingController(formulation, annealing, **{"period": settings.dt, **kwargs})

    return _Entry(AnnealingController, build, takes_network=True)


def _qp(scheme: Scheme) -> _Entry:
    def build(settings: EnvSettings, options: FormulationOptions, network: dict[str, Any], kwargs: dict[str, Any]):
        return QPController(Formulation(scheme, options, settings.model), **kwargs)

    return _Entry(QPController, build)


def _periodic(cls: type, scheme: Scheme) -> _Entry:
    """A controller stepped once per period (the env's ``dt`` unless ``period`` is given)."""

    def build(settings: EnvSettings, options: FormulationOptions, network: dict[str, Any], kwargs: dict[str, Any]):
        return cls(Formulation(scheme, options, settings.model), **{"period": settings.dt, **kwargs})

    return _Entry(cls, build)


def _plain(cls: type, scheme: Scheme) -> _Entry:
    def build(settings: EnvSettings, options: FormulationOptions, network: dict[str, Any], kwargs: dict[str, Any]):
        return cls(Formulation(scheme, options, settings.model), **kwargs)

    return _Entry(cls, build)


_REGISTRY: dict[str, _Entry] = {
    "dann": _dann("eq11"),
    "dann-eq10": _dann("eq10"),
    "dann-floor": _dann("eq11", **DANN_FLOOR),
    "qp": _qp("halfspace"),
    "eq4": _plain(EqualityController, "escape"),
    "jn": _qp("octant"),
    "dual-net": _periodic(DualNetworkController, "octant"),
    "pinv": _plain(PseudoinverseController, "tracking"),
    "zero": _plain(ZeroController, "tracking"),
}

#: Names accepted by :func:`make_controller` and :func:`make_policy`.
CONTROLLER_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def controller_options(name: str) -> tuple[str, ...]:
    """The keyword options of controller ``name``: its constructor's parameters but the formulation
    and the network (given as ``formulation=`` and ``network=``).

    Raises:
        ConfigurationError: for an unknown name.
    """
    entry = _entry(name)
    parameters = inspect.signature(entry.cls.__init__).parameters
    return tuple(p for p in parameters if p not in ("self", "formulation", "network"))


def _entry(name: str) -> _Entry:
    if name not in _REGISTRY:
        raise ConfigurationError(f"name must be one of {CONTROLLER_NAMES}, got {name!r}")
    return _REGISTRY[name]


def _fields(target: type) -> tuple[str, ...]:
    return tuple(item.name for item in fields(target))


def _group(label: str, given: Mapping[str, Any] | None, target: type) -> dict[str, Any]:
    """``given`` as a dict, after checking that every key names a field of the dataclass ``target``."""
    if given is None:
        return {}
    if not isinstance(given, Mapping):
        raise ConfigurationError(f"{label} must be a mapping of {target.__name__} fields, got {type(given).__name__}")
    unknown = sorted(set(given) - set(_fields(target)))
    if unknown:
        raise ConfigurationError(
            f"{label} options must be fields of {target.__name__} {_fields(target)}, got {unknown}"
        )
    return dict(given)


def make_controller(
    name: str,
    settings: EnvSettings | None = None,
    *,
    formulation: Mapping[str, Any] | None = None,
    network: Mapping[str, Any] | None = None,
    **options: Any,
) -> Controller:
    """The named controller for an env with ``settings`` (default: the env's defaults).

    Args:
        name: one of :data:`CONTROLLER_NAMES`.
        settings: the env's settings.
        formulation: fields of :class:`~baselines.formulations.FormulationOptions`; they override the
            env's ``danger_distance`` and the default feedback gain.
        network: fields of :class:`~baselines.annealing.AnnealingNetwork` (``dann`` variants only).
        **options: the controller's own options, :func:`controller_options` of ``name``.

    Raises:
        ConfigurationError: for an unknown name, an option the controller does not take (the message
            says where a formulation or network field belongs), ``network`` for a controller without
            an annealing network, a network option outside :data:`NETWORK_RANGES`, or a feedback gain
            ``K`` with ``K dt >= 2`` at the env's period ``dt``.
    """
    entry = _entry(name)
    settings = EnvSettings() if settings is None else settings
    allowed = controller_options(name)
    for key in options:
        if key in allowed:
            continue
        if key in _fields(FormulationOptions):
            hint = f"; {key!r} is a formulation option, pass formulation={{{key!r}: ...}}"
        elif key in _fields(AnnealingNetwork) and entry.takes_network:
            hint = f"; {key!r} is a network option, pass network={{{key!r}: ...}}"
        else:
            hint = ""
        raise ConfigurationError(f"options of {name!r} must be among {allowed}, got {key!r}{hint}")
    if network is not None and not entry.takes_network:
        raise ConfigurationError(f"network options apply to the annealing network (dann, dann-eq10), got {name!r}")
    defaults = {"danger_distance": settings.danger_distance, "feedback_gain": DISCRETE_FEEDBACK_GAIN}
    formulation_options = FormulationOptions(**{**defaults, **_group("formulation", formulation, FormulationOptions)})
    _check_stepped_gain(formulation_options.feedback_gain, settings.dt)
    network_options = _group("network", network, AnnealingNetwork)
    for key, value in network_options.items():
        if key in NETWORK_RANGES:
            check_in_range(f"network {key}", value, *NETWORK_RANGES[key])
    return entry.build(settings, formulation_options, network_options, options)


#: Ranges of the annealing network's numeric options given to :func:`make_controller` (a controller
#: configuration file is untrusted input): ``(low, high, unit)``. Beyond them the network's weights and
#: time constants leave what its substep integration resolves in float64 (``dann-floor`` uses gamma 1e5).
NETWORK_RANGES: dict[str, tuple[float, float, str]] = {
    "epsilon": (1e-12, 1.0, "s"),
    "alpha": (0.0, 1e6, ""),
    "gamma": (1e-12, 1e8, ""),
    "min_clearance": (1e-12, 1.0, "m"),
    "floor": (0.0, 1e3, ""),
}


def _check_stepped_gain(gain: float, period: float) -> None:
    """Refuse a task-space gain ``K`` with ``K dt >= 2``: the stepped error map ``e <- (1 - K dt) e`` diverges."""
    if gain * period >= 2.0:
        raise ConfigurationError(
            f"formulation feedback_gain must be below 2 / dt = {2.0 / period:g} 1/s for a controller stepped every "
            f"dt = {period:g} s (the tracking error map e <- (1 - K dt) e diverges beyond), got {gain!r}"
        )


def observation_changer(env: Any) -> str | None:
    """The class name of a wrapper of ``env`` that changes its observations, or ``None``.

    Walks the chain of Gymnasium wrappers (single and vector, ``.env``) and stable-baselines3
    ``VecEnvWrapper`` s (``.venv``), then the sub-envs of a ``DummyVecEnv`` / ``SyncVectorEnv``
    (``.envs``). A wrapper changes observations if it is an observation wrapper, normalises
    observations (``VecNormalize`` with ``norm_obs``), or has another observation space than the
    env it wraps.
    """
    import gymnasium as gym

    layer = env
    while True:
        inner = getattr(layer, "env", None)
        inner = getattr(layer, "venv", None) if inner is None else inner
        if inner is None:
            break
        changes = isinstance(layer, (gym.ObservationWrapper, gym.vector.VectorObservationWrapper))
        if changes or getattr(layer, "norm_obs", False) or layer.observation_space != inner.observation_space:
            return type(layer).__name__
        layer = inner
    for sub in getattr(layer, "envs", None) or ():
        found = observation_changer(sub)
        if found is not None:
            return found
    return None


def make_policy(
    name: str,
    env: Any,
    *,
    formulation: Mapping[str, Any] | None = None,
    network: Mapping[str, Any] | None = None,
    **options: Any,
) -> ControllerPolicy:
    """The named controller as a policy of ``env`` (a Gymnasium env or vector env, or an SB3 ``VecEnv``).

    Options as :func:`make_controller`.

    Raises:
        ConfigurationError: as :func:`make_controller`, and for an env whose wrappers change the
            observations (the policy decodes the env's own layout, so it would read wrong values).
    """
    changer = observation_changer(env)
    if changer is not None:
        raise ConfigurationError(
            f"env must show the env's own observations to policy {name!r}, but its wrapper {changer} changes "
            "them; build the policy on the env inside that wrapper"
        )
    settings = EnvSettings.from_env(env)
    controller = make_controller(name, settings, formulation=formulation, network=network, **options)
    return ControllerPolicy(controller, settings.layout, settings.model.velocity_limits, settings.action_map)
