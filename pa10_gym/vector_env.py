"""``PA10AvoidVectorEnv``: ``num_envs`` copies of :class:`~pa10_gym.env.PA10AvoidEnv` in one batch.

The dynamics, reward, observation and info come from the same :class:`~pa10_gym.simulation.Simulation`
as the single env, called with batch shape ``(num_envs,)``. Resets keep one generator per env
and let the task draw all their scenarios in one batch (each still a function of its env's
generator). Same seeds and actions give the same results as Gymnasium's ``SyncVectorEnv`` of
``num_envs`` single envs under ``TimeLimit``, in each of its three autoreset modes (tested to 1e-12).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pa10_gym.arrays import map_arrays
from pa10_gym.env import apply_options, check_options, check_render_size, expose_core, make_core, validate_action
from pa10_gym.errors import ConfigurationError, check_integer
from pa10_gym.obstacles import PaddedObstacles
from pa10_gym.rendering import ArmRenderer
from pa10_gym.simulation import measure, noise_generator
from pa10_gym.tasks import Scenario, sample_scenarios
from pa10_gym.trajectories import Trajectory

__all__ = ["MAX_AHEAD_PER_ENV", "MAX_ENVS", "PA10AvoidVectorEnv"]

#: Largest ``num_envs``: each env holds a few kilobytes of state and its scenario (2^18 envs: about 3 GiB).
MAX_ENVS = 2**18
#: Scenarios per env that :meth:`PA10AvoidVectorEnv.sample_ahead` keeps at most.
MAX_AHEAD_PER_ENV = 4


class PA10AvoidVectorEnv(VectorEnv):
    """A natively batched :class:`~pa10_gym.env.PA10AvoidEnv`.

    The MDP of every sub-env is the single env's (see its docstring). Vector specifics:

    - Autoreset (``autoreset_mode``, Gymnasium's :class:`~gymnasium.vector.AutoresetMode`):

      - ``NEXT_STEP`` (default): the step after an episode ends ignores that env's action, resets
        it, and returns its first observation with reward 0 and both flags false.
      - ``SAME_STEP``: the step that ends an episode resets that env at once; it returns the reward
        and flags of the last step but the next episode's first observation and reset info, with the
        last observation in ``info["final_obs"]`` (object array, ``None`` for other envs) and the
        last info in ``info["final_info"]`` (masks true only for the envs that ended).
      - ``DISABLED``: nothing is reset by ``step``; reset the envs that ended with
        ``reset(options={"reset_mask": terminated | truncated})`` before the next step (stepping
        them earlier raises ``ResetNeeded``).
    - Truncation: after ``max_episode_steps`` steps (set by ``gym.make_vec`` from the registration,
      1000), done here since vector envs get no ``TimeLimit`` wrapper.
    - Seeding: ``reset(seed=s)`` seeds env ``i`` with ``s + i``; a list gives one seed per env.
    - Infos: a flat dict of arrays with a leading ``num_envs`` axis (the keys of
      :data:`pa10_gym.simulation.INFO_KEYS`), each key ``k`` with its mask ``_k``.
    - Reset options: those of the single env, applied to every env reset, plus ``reset_mask``
      (``(num_envs,)`` bool) to reset only some envs.
    - Rendering: ``rgb_array`` renders the env ``render_env_index``; :meth:`render_env` renders any.

    Args:
        num_envs: number of envs ``N`` >= 1.
        task: as for the single env.
        max_episode_steps: truncation length, or ``None`` for none.
        render_env_index: which env ``render`` draws.
        autoreset_mode: an :class:`~gymnasium.vector.AutoresetMode` or its value (``"NextStep"``,
            ``"SameStep"``, ``"Disabled"``); ``gym.make_vec(..., autoreset_mode=...)`` passes it here.
        **env_kwargs: the single env's keyword arguments (``reward`` and its fields, ``dt``,
            ``terminate_on_collision``, ``max_obstacles``, ``robot``, ``scene``, ``render_mode``,
            ``render_width``, ``render_height``); validated by :func:`~pa10_gym.env.make_core`.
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
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **env_kwargs: Any,
    ) -> None:
        check_integer("num_envs", num_envs, 1, MAX_ENVS)
        if max_episode_steps is not None and (
            not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1
        ):
            raise ConfigurationError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        if not 0 <= render_env_index < num_envs:
            raise ConfigurationError(f"render_env_index must lie in [0, {num_envs}), got {render_env_index}")
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        render_mode = env_kwargs.pop("render_mode", None)
        if render_mode not in (None, "rgb_array"):
            raise ConfigurationError(f"render_mode must be None or 'rgb_array' for the vector env, got {render_mode!r}")
        self.render_size = check_render_size(env_kwargs.pop("render_width", 480), env_kwargs.pop("render_height", 480))
        expose_core(self, make_core(task, **env_kwargs))
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.render_env_index = int(render_env_index)
        self.metadata = {
            **type(self).metadata,
            "render_fps": max(1, round(1.0 / self.dt)),
            "autoreset_mode": self.autoreset_mode,
        }
        self.single_observation_space = self.core.observation_space
        self.single_action_space = self.core.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

        n = self.num_envs
        self._rngs = [seeding.np_random()[0] for _ in range(n)]
        self._noise_rngs: list[np.random.Generator | None] = [None] * n
        self._ahead: dict[int, tuple[Scenario, np.random.Generator]] = {}
        self._scenarios: list[Scenario | None] = [None] * n
        self._trajectory: Trajectory | None = None
        self._obstacles: PaddedObstacles | None = None
        self._buffers = self.simulation.batch(n, self.core.action_latency)
        self._started = False
        self._steps = np.zeros(n, dtype=np.int64)
        self._horizon = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._trails: list[list[np.ndarray]] = [[] for _ in range(n)]
        self._paths: dict[int, np.ndarray] = {}
        self._renderers: dict[int, ArmRenderer] = {}

    # ------------------------------------------------------------------------------------------
    @property
    def danger_distance(self) -> float:
        """``d_T`` [m]."""
        return self.simulation.reward.danger_distance

    @property
    def scenarios(self) -> list[Scenario]:
        """The current scenario of every env."""
        if not self._started:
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
        if not self._started and not mask.all():
            raise gym.error.ResetNeeded("the first reset must reset every env; drop options['reset_mask']")
        seeds = self._seeds(seed)
        drawn: dict[int, Scenario] = {}
        for i in np.flatnonzero(mask):
            if seeds[i] is not None and seeds[i] in self._ahead:
                drawn[int(i)], self._rngs[i] = self._ahead.pop(seeds[i])
            elif seeds[i] is not None or self._scenarios[i] is None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            if self.simulation.noise_size and (seeds[i] is not None or self._noise_rngs[i] is None):
                self._noise_rngs[i] = noise_generator(self._rngs[i])
        self._reset_envs(np.flatnonzero(mask), options, drawn)
        return self._buffers.observation.copy(), _vector_info(self._buffers.info())

    def sample_ahead(self, seeds: list[int]) -> None:
        """Draw the scenarios of ``seeds`` now, in one batch, for the seeded resets that will ask for them.

        A reset of env ``i`` with seed ``s`` then takes the scenario (and the generator state after
        it) drawn here instead of drawing it alone: the same scenario, at the cost per env of a
        large batch (:meth:`~pa10_gym.tasks.RandomTask.sample_batch`). At most
        :data:`MAX_AHEAD_PER_ENV` scenarios per env are kept, the oldest dropped first.

        Raises:
            ConfigurationError: for a seed that is not an integer >= 0.
        """
        fresh = []
        for seed in dict.fromkeys(seeds):
            check_integer("seeds", seed, 0)
            if seed not in self._ahead:
                fresh.append(int(seed))
        if not fresh:
            return
        rngs = [seeding.np_random(seed)[0] for seed in fresh]
        self._ahead.update(zip(fresh, zip(sample_scenarios(self.task, rngs), rngs, strict=True), strict=True))
        for stale in list(self._ahead)[: max(0, len(self._ahead) - MAX_AHEAD_PER_ENV * self.num_envs)]:
            del self._ahead[stale]

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env; finished episodes are reset as ``autoreset_mode`` says (see the class docstring)."""
        if not self._started:
            raise gym.error.ResetNeeded("step() called before reset(); call reset() first")
        actions = validate_action(actions, self.action_space.shape)
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise gym.error.ResetNeeded(
                f"envs {np.flatnonzero(self._autoreset).tolist()} ended their episodes and autoreset_mode is "
                "DISABLED; reset them with reset(options={'reset_mask': terminated | truncated}) first"
            )
        self._steps += 1
        buffers = self._buffers
        buffers.step(actions, self._noise(self._all_envs))
        if self.render_mode is not None:
            for i, point in enumerate(buffers.ee_position):
                self._trails[i].append(point.copy())
        terminated = buffers.terminated
        truncated = (
            self._steps >= self.max_episode_steps
            if self.max_episode_steps is not None
            else np.zeros(self.num_envs, bool)
        )
        if self.core.truncate_at_horizon:
            truncated |= self._steps >= self._horizon
        rewards = buffers.reward.copy()
        done = terminated | truncated
        if mode == AutoresetMode.NEXT_STEP:
            restart = np.flatnonzero(self._autoreset)
            if restart.size:
                self._reset_envs(restart, {})
                rewards[restart] = 0.0
                terminated[restart] = False
                truncated[restart] = False
            self._autoreset = terminated | truncated
        elif mode == AutoresetMode.SAME_STEP and done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = buffers.observation[i].copy()
            final_info = _vector_info(buffers.info(), mask=done)
            self._reset_envs(np.flatnonzero(done), {})
            info = _vector_info(buffers.info())
            info.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info, _final_info=done.copy())
            return buffers.observation.copy(), rewards, terminated, truncated, info
        elif mode == AutoresetMode.DISABLED:
            self._autoreset = done
        return buffers.observation.copy(), rewards, terminated, truncated, _vector_info(buffers.info())

    def render(self) -> np.ndarray | None:
        """An ``(H, W, 3)`` uint8 frame of env ``render_env_index`` in ``rgb_array`` mode."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to gym.make_vec")
            return None
        return self.render_env(self.render_env_index)

    def render_env(self, index: int) -> np.ndarray:
        """An ``(H, W, 3)`` uint8 frame of env ``index`` (each rendered env keeps its own figure)."""
        if self.render_mode is None:
            raise ConfigurationError("render_env() needs render_mode='rgb_array'; pass it to gym.make_vec")
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < self.num_envs:
            raise ConfigurationError(f"index must be an integer in [0, {self.num_envs}), got {index!r}")
        if not self._started:
            raise gym.error.ResetNeeded("render() called before reset(); call reset() first")
        i = int(index)
        if i not in self._renderers:
            self._renderers[i] = ArmRenderer(*self.render_size, self.danger_distance)
        if i not in self._paths:
            trajectory = self._scenarios[i].trajectory
            self._paths[i] = trajectory.position(np.linspace(0.0, float(trajectory.duration), 200))
        obstacles = map_arrays(lambda a: a[i], self._obstacles)
        m = measure(
            self.simulation.robot, self._buffers.q[i].copy(), self._buffers.time[i], self._trajectory[i], obstacles
        )
        mask = obstacles.mask
        self._renderers[i].draw(
            origins=m.kinematics.origins,
            link_start=self.robot.link_start,
            link_end=self.robot.link_end,
            obstacle_positions=m.obstacle_positions[mask],
            obstacle_radii=obstacles.radii[mask],
            path=self._paths[i],
            trail=np.array(self._trails[i]),
            target=m.target_position,
            title=f"env {i}   t = {self._steps[i] * self.dt:.2f} s   error = {1e3 * m.tracking_error:.2f} mm   "
            f"min clearance = {float(m.min_clearance):.3f} m",
        )
        return self._renderers[i].rgb_array()

    def close_extras(self, **kwargs: Any) -> None:
        """Release the renderers."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers = {}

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

    def _reset_envs(self, index: np.ndarray, options: dict[str, Any], drawn: dict[int, Scenario] | None = None) -> None:
        """Draw new scenarios for envs ``index`` (those in ``drawn`` have theirs) and reset them in the buffers."""
        k = self.layout.max_obstacles
        check_options(options)
        drawn = dict(drawn or {})
        pending = [int(i) for i in index if int(i) not in drawn]
        drawn.update(zip(pending, sample_scenarios(self.task, [self._rngs[i] for i in pending]), strict=True))
        fresh = [apply_options(self.core, drawn[int(i)], options) for i in index]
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
        self._horizon[index] = [self.core.horizon(sc.trajectory.duration) for sc in fresh]
        self._autoreset[index] = False
        q0 = np.array([sc.initial_configuration for sc in fresh], dtype=float)
        index = np.asarray(index, dtype=np.int64)
        self._buffers.load(index, rows_traj, rows_obs)
        self._buffers.start(index, q0, self._noise(index))
        self._started = True
        if self.render_mode is not None:
            for i in index:
                self._trails[i] = [self._buffers.ee_position[i].copy()]
                self._paths.pop(int(i), None)

    def _noise(self, index: np.ndarray) -> np.ndarray | None:
        """Standard normals of the sensor noise of envs ``index``, each from its env's noise generator."""
        size = self.simulation.noise_size
        if not size:
            return None
        return np.stack([self._noise_rngs[i].standard_normal(size) for i in index])

    @property
    def _q(self) -> np.ndarray:
        """Joint positions of every env [rad], ``(N, n)`` (a view of the buffers)."""
        return self._buffers.q

    @property
    def _joint_velocity(self) -> np.ndarray:
        """Joint velocity of every env applied over its last step [rad/s], ``(N, n)`` (a view of the buffers)."""
        return self._buffers.joint_velocity

    @property
    def _all_envs(self) -> np.ndarray:
        return self._buffers.all_envs


def _take(obstacles: PaddedObstacles, order: np.ndarray) -> PaddedObstacles:
    return map_arrays(lambda a: a[order], obstacles)


def _autoreset_mode(value: Any) -> AutoresetMode:
    """``value`` as an :class:`AutoresetMode` (the enum or its string value)."""
    try:
        return AutoresetMode(value)
    except ValueError:
        raise ConfigurationError(
            f"autoreset_mode must be a gymnasium.vector.AutoresetMode or one of "
            f"{[m.value for m in AutoresetMode]}, got {value!r}"
        ) from None


def _vector_info(info: dict[str, np.ndarray], mask: np.ndarray | None = None) -> dict[str, Any]:
    """Gymnasium's vector info form: every key ``k`` with a bool mask ``_k``.

    Without ``mask`` all envs carry every key; with a ``(num_envs,)`` bool ``mask`` only those envs do
    and the others' entries are zero (as Gymnasium's ``final_info``).
    """
    out: dict[str, Any] = {}
    for key, value in info.items():
        out[key] = np.array(value, copy=True)
        if mask is not None:
            out[key][~mask] = 0
        out[f"_{key}"] = np.ones(len(out[key]), dtype=bool) if mask is None else mask.copy()
    return out
