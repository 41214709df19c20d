"""Stable-baselines3 ``VecEnv`` interface over a Gymnasium vector env with next-step autoreset.

SB3 expects same-step autoreset: the step that ends an episode already returns the next
episode's first observation, with the last one in ``info["terminal_observation"]`` and
``info["TimeLimit.truncated"]`` marking truncations. :class:`SB3VecEnv` converts by resetting
finished envs at once through the vector env's ``reset_mask`` option. Like SB3's ``VecMonitor`` it
adds ``info["episode"] = {"r": return, "l": length, "t": seconds since creation}`` at every
episode end, so SB3 logs ``ep_rew_mean`` and ``ep_len_mean`` without another wrapper.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

__all__ = ["SB3VecEnv"]


class SB3VecEnv(VecEnv):
    """A :class:`gymnasium.vector.VectorEnv` (next-step autoreset, ``reset_mask`` option) as an SB3 ``VecEnv``.

    Args:
        vector_env: e.g. ``gym.make_vec("PA10AvoidRandom-v1", num_envs=8, vectorization_mode="vector_entry_point")``.
        info_keys: per-env info entries copied into SB3's list of info dicts (arrays are indexed per env).
    """

    def __init__(self, vector_env: gym.vector.VectorEnv, info_keys: Iterable[str] = ()) -> None:
        self.vector_env = vector_env
        self.info_keys = tuple(info_keys)
        super().__init__(vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space)
        self._actions: np.ndarray | None = None
        self.render_mode = getattr(vector_env, "render_mode", None)
        self._start_time = time.time()
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self) -> np.ndarray:
        """Reset every env with the seeds and options set through :meth:`seed` / :meth:`set_options`."""
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        options = self._options[0] if self._options and self._options[0] else None
        obs, _ = self.vector_env.reset(seed=seeds, options=options)
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions for :meth:`step_wait`."""
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.vector_env.action_space.shape)

    def step_wait(self):
        """Step, then reset the envs that finished (same-step autoreset, as SB3 expects)."""
        obs, rewards, terminated, truncated, infos = self.vector_env.step(self._actions)
        dones = terminated | truncated
        self._returns += rewards
        self._lengths += 1
        info_list: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for key in self.info_keys:
            values = infos[key]
            for i in range(self.num_envs):
                info_list[i][key] = values[i]
        if dones.any():
            for i in np.flatnonzero(dones):
                info_list[i]["terminal_observation"] = obs[i].copy()
                info_list[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                info_list[i]["episode"] = {
                    "r": float(self._returns[i]),
                    "l": int(self._lengths[i]),
                    "t": round(time.time() - self._start_time, 6),
                }
            self._returns[dones] = 0.0
            self._lengths[dones] = 0
            fresh, _ = self.vector_env.reset(options={"reset_mask": dones})
            obs = np.where(dones[:, None], fresh, obs)
        return obs, rewards.astype(np.float32), dones, info_list

    def close(self) -> None:
        """Close the vector env."""
        self.vector_env.close()

    def get_images(self) -> Sequence[np.ndarray]:
        """One ``(H, W, 3)`` frame per env (SB3 tiles them, e.g. in ``VecVideoRecorder``)."""
        if self.render_mode != "rgb_array":
            raise ValueError(
                f"get_images needs a vector env made with render_mode='rgb_array', got render_mode={self.render_mode!r}"
            )
        native = getattr(self.vector_env.unwrapped, "render_env", None)
        if native is not None:
            return [native(i) for i in range(self.num_envs)]
        frames = self.vector_env.render()  # Gymnasium's Sync/AsyncVectorEnv: one frame per env
        if not isinstance(frames, (tuple, list)) or len(frames) != self.num_envs:
            raise ValueError(f"the vector env's render() gave no frame per env ({self.num_envs} envs)")
        return list(frames)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute, once per requested index (the sub-envs share one configuration)."""
        value = getattr(self.vector_env.unwrapped, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the vector env (shared by all sub-envs)."""
        setattr(self.vector_env.unwrapped, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a vector env method once and return its result for every requested index."""
        result = getattr(self.vector_env.unwrapped, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Sub-envs of a native vector env carry no Gymnasium wrappers."""
        return [False for _ in self._get_indices(indices)]
