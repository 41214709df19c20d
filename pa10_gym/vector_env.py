"""``PA10AvoidVectorEnv``: ``num_envs`` copies of :class:`~pa10_gym.env.PA10AvoidEnv` in one batch.

The dynamics, reward, observation and info come from the same :class:`~pa10_gym.core.Simulation`
as the single env, called with batch shape ``(num_envs,)``; only resets (scenario sampling) loop
over envs. Same seeds and actions give the same results as ``num_envs`` single envs under
``TimeLimit`` with next-step autoreset (tested to 1e-12).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pa10_gym.core import Transition
from pa10_gym.env import PA10AvoidEnv, scenario_from_options, validate_action
from pa10_gym.errors import ConfigurationError
from pa10_gym.obstacles import PaddedObstacles
from pa10_gym.rendering import ArmRenderer
from pa10_gym.tasks import Scenario
from pa10_gym.trajectories import Trajectory

__all__ = ["PA10AvoidVectorEnv"]


class PA10AvoidVectorEnv(VectorEnv):
    """A natively batched :class:`~pa10_gym.env.PA10AvoidEnv`.

    The MDP of every sub-env is the single env's (see its docstring). Vector specifics:

    - Autoreset: next-step (Gymnasium's default). The step after an episode ends ignores that
      env's action, resets it, and returns its first observation with reward 0 and both flags false.
    - Truncation: after ``max_episode_steps`` steps (set by ``gym.make_vec`` from the registration,
      1000), done here since vector envs get no ``TimeLimit`` wrapper.
    - Seeding: ``reset(seed=s)`` seeds env ``i`` with ``s + i``; a list gives one seed per env.
    - Infos: a dict of arrays with a leading ``num_envs`` axis, each key ``k`` with its mask ``_k``;
      ``reward_terms`` is a nested dict of the same form.
    - Reset options: those of the single env, applied to every env reset, plus ``reset_mask``
      (``(num_envs,)`` bool) to reset only some envs.
    - Rendering: ``rgb_array`` renders the env ``render_env_index``.

    Args:
        num_envs: number of envs ``N`` >= 1.
        task: as for the single env.
        max_episode_steps: truncation length, or ``None`` for none.
        render_env_index: which env ``render`` draws.
        **env_kwargs: the single env's keyword arguments (``dt``, ``danger_distance``, reward
            weights, ``terminate_on_collision``, ``max_obstacles``, ``robot``, ``render_mode``,
            ``render_width``, ``render_height``); validated by its constructor.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": 100,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        task: Any = "paper",
        *,
        max_episode_steps: int | None = None,
        render_env_index: int = 0,
        **env_kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ConfigurationError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (
            not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1
        ):
            raise ConfigurationError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        if not 0 <= render_env_index < num_envs:
            raise ConfigurationError(f"render_env_index must lie in [0, {num_envs}), got {render_env_index}")
        render_mode = env_kwargs.pop("render_mode", None)
        if render_mode not in (None, "rgb_array"):
            raise ConfigurationError(f"render_mode must be None or 'rgb_array' for the vector env, got {render_mode!r}")
        # The single env validates the configuration and defines the spaces; it is never stepped.
        self._single = PA10AvoidEnv(task, **env_kwargs)
        self.simulation = self._single.simulation
        self.task = self._single.task
        self.robot = self._single.robot
        self.layout = self._single.layout
        self.dt = self._single.dt
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.render_env_index = int(render_env_index)
        self.metadata = {**type(self).metadata, "render_fps": self._single.metadata["render_fps"]}
        self.single_observation_space = self._single.observation_space
        self.single_action_space = self._single.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

        n = self.num_envs
        self._rngs = [seeding.np_random()[0] for _ in range(n)]
        self._scenarios: list[Scenario | None] = [None] * n
        self._trajectory: Trajectory | None = None
        self._obstacles: PaddedObstacles | None = None
        self._q = np.zeros((n, self.robot.n_joints))
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._transition: Transition | None = None
        self._trail: list[np.ndarray] = []
        self._renderer: ArmRenderer | None = None

    # ------------------------------------------------------------------------------------------
    @property
    def danger_distance(self) -> float:
        """``d_T`` [m]."""
        return self._single.danger_distance

    @property
    def scenarios(self) -> list[Scenario]:
        """The current scenario of every env."""
        if self._transition is None:
            raise gym.error.ResetNeeded("scenarios are set by reset(); call reset() first")
        return list(self._scenarios)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs (or those in ``options["reset_mask"]``); see the class docstring for seeding."""
        n = self.num_envs
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(n, dtype=bool)))
        if mask.shape != (n,) or mask.dtype != bool:
            raise ConfigurationError(f"options['reset_mask'] must be a bool array of shape ({n},), got {mask!r}")
        if not mask.any():
            raise ConfigurationError(f"options['reset_mask'] must select at least one env, got {mask!r}")
        if self._transition is None and not mask.all():
            raise gym.error.ResetNeeded("the first reset must reset every env; drop options['reset_mask']")
        seeds = self._seeds(seed)
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or self._scenarios[i] is None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
        tr = self._reset_envs(np.flatnonzero(mask), options)
        return tr.observation.copy(), _vector_info(tr.info)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env; envs whose episode ended on the previous step are reset instead."""
        if self._transition is None:
            raise gym.error.ResetNeeded("step() called before reset(); call reset() first")
        actions = validate_action(actions, self.action_space.shape)
        self._steps += 1
        tr = self.simulation.step(self._q, actions, self._steps.astype(float), self._trajectory, self._obstacles)
        self._accept(tr)
        terminated = tr.terminated.copy()
        truncated = (
            self._steps >= self.max_episode_steps
            if self.max_episode_steps is not None
            else np.zeros(self.num_envs, bool)
        )
        rewards = np.asarray(tr.reward, dtype=np.float64).copy()
        restart = np.flatnonzero(self._autoreset)
        if restart.size:
            tr = self._reset_envs(restart, {})
            rewards[restart] = 0.0
            terminated[restart] = False
            truncated[restart] = False
        self._autoreset = terminated | truncated
        if self.render_mode is not None and self.render_env_index not in restart:
            self._trail.append(self._transition.measurement.ee_position[self.render_env_index].copy())
        return tr.observation.copy(), rewards, terminated, truncated, _vector_info(tr.info)

    def render(self) -> np.ndarray | None:
        """An ``(H, W, 3)`` uint8 frame of env ``render_env_index`` in ``rgb_array`` mode."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to gym.make_vec")
            return None
        if self._transition is None:
            raise gym.error.ResetNeeded("render() called before reset(); call reset() first")
        i = self.render_env_index
        if self._renderer is None:
            self._renderer = ArmRenderer(*self._single.render_size, self.danger_distance)
        m = self._transition.measurement
        trajectory = self._scenarios[i].trajectory
        mask = self._obstacles.mask[i]
        self._renderer.draw(
            origins=m.kinematics.origins[i],
            link_start=self.robot.link_start,
            link_end=self.robot.link_end,
            obstacle_positions=m.obstacle_positions[i][mask],
            obstacle_radii=self._obstacles.radii[i][mask],
            path=trajectory.position(np.linspace(0.0, float(trajectory.duration), 200)),
            trail=np.array(self._trail),
            target=m.target_position[i],
            title=f"env {i}   t = {self._steps[i] * self.dt:.2f} s   error = {1e3 * m.tracking_error[i]:.2f} mm",
        )
        return self._renderer.rgb_array()

    def close_extras(self, **kwargs: Any) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------------------------------
    def _seeds(self, seed: int | list[int | None] | None) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(n)]
        if not isinstance(seed, (list, tuple, np.ndarray)):
            raise ConfigurationError(f"seed must be None, an int or a list of {n} seeds, got {seed!r}")
        seeds = list(seed)
        if len(seeds) != n:
            raise ConfigurationError(f"seed must be None, an int or a list of {n} seeds, got {len(seeds)} seeds")
        return seeds

    def _reset_envs(self, index: np.ndarray, options: dict[str, Any]) -> Transition:
        """Draw new scenarios for envs ``index`` and return the merged transition of all envs."""
        k = self.layout.max_obstacles
        fresh = [
            scenario_from_options(self.task, self.robot, k, self._rngs[i], options if options else None) for i in index
        ]
        for i, sc in zip(index, fresh, strict=True):
            self._scenarios[i] = sc
        rows_traj = Trajectory.stack([sc.trajectory for sc in fresh])
        rows_obs = PaddedObstacles.stack([sc.obstacles.padded(k) for sc in fresh])
        if self._trajectory is None or len(index) == self.num_envs:
            order = np.argsort(index)
            self._trajectory, self._obstacles = rows_traj[order], _take(rows_obs, order)
        else:
            self._trajectory = self._trajectory.with_rows(index, rows_traj)
            self._obstacles = self._obstacles.with_rows(index, rows_obs)
        self._steps[index] = 0
        self._autoreset[index] = False
        q0 = np.array([sc.initial_configuration for sc in fresh], dtype=float)
        start = self.simulation.start(q0, rows_traj, rows_obs)
        if self._transition is None or len(index) == self.num_envs:
            merged = _take_transition(start, np.argsort(index))
        else:
            merged = _merge_transition(self._transition, index, start)
        self._accept(merged)
        if self.render_env_index in index:
            self._trail = [merged.measurement.ee_position[self.render_env_index].copy()]
        return merged

    def _accept(self, tr: Transition) -> None:
        self._q = tr.q
        self._transition = tr


def _take(obstacles: PaddedObstacles, order: np.ndarray) -> PaddedObstacles:
    return PaddedObstacles(**{name: getattr(obstacles, name)[order] for name in PaddedObstacles.__dataclass_fields__})


def _take_transition(tr: Transition, order: np.ndarray) -> Transition:
    """``tr`` with its batch reordered (the identity when ``order`` is sorted)."""
    if np.array_equal(order, np.arange(len(order))):
        return tr
    return _merge_transition(tr, order, tr, take=True)


def _merge_transition(base: Transition, index: np.ndarray, rows: Transition, take: bool = False) -> Transition:
    """``base`` with batch entries ``index`` replaced by ``rows`` (or, with ``take``, reordered)."""

    def put(a, b):
        if isinstance(a, dict):
            return {key: put(a[key], b[key]) for key in a}
        if take:
            return np.asarray(b)[index]
        out = np.array(a, copy=True)
        out[index] = b
        return out

    m0, m1 = base.measurement, rows.measurement
    kin = type(m0.kinematics)(
        **{f: put(getattr(m0.kinematics, f), getattr(m1.kinematics, f)) for f in m0.kinematics.__dataclass_fields__}
    )
    prox = type(m0.proximity)(
        **{f: put(getattr(m0.proximity, f), getattr(m1.proximity, f)) for f in m0.proximity.__dataclass_fields__}
    )
    measurement_fields = {
        f: put(getattr(m0, f), getattr(m1, f)) for f in m0.__dataclass_fields__ if f not in ("kinematics", "proximity")
    }
    measurement = type(m0)(kinematics=kin, proximity=prox, **measurement_fields)
    return Transition(
        q=put(base.q, rows.q),
        joint_velocity=put(base.joint_velocity, rows.joint_velocity),
        measurement=measurement,
        observation=put(base.observation, rows.observation),
        reward=put(base.reward, rows.reward),
        terminated=put(base.terminated, rows.terminated),
        info=put(base.info, rows.info),
    )


def _vector_info(info: dict[str, Any]) -> dict[str, Any]:
    """Gymnasium's vector info form: every key ``k`` with a bool mask ``_k`` (all envs carry every key)."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if isinstance(value, dict):
            out[key] = _vector_info(value)
            n = len(next(iter(value.values())))
        else:
            out[key] = np.array(value, copy=True)
            n = len(out[key])
        out[f"_{key}"] = np.ones(n, dtype=bool)
    return out
