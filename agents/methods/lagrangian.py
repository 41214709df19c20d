"""PPO-Lagrangian on the env's safety cost ``info["cost"]`` (1 per step with a link in the danger zone).

The constrained problem (Altman 1999; Ray et al. 2019, the Safety Gym and OmniSafe practice) is

    max_pi  J_r(pi)   subject to   J_c(pi) = E[sum_t c_t] <= d,

with ``J_c`` the undiscounted cost return of an episode and ``d`` the cost limit. Its Lagrangian
``J_r - lambda (J_c - d)`` is maximised over ``pi`` by PPO on the combined advantage

    A = (A_r - lambda A_c) / (1 + lambda),

(both advantages standardised over the rollout first, as OmniSafe does), while ``lambda >= 0``
follows gradient ascent on ``lambda (J_c - d)``:

    lambda <- max(0, lambda + lr_lambda (J_c - d)),

with ``J_c`` the mean cost return of the episodes that ended in the last rollout (no update if
none ended). ``multiplier_method="pid"`` uses the PID Lagrangian of Stooke, Achiam & Abbeel
(2020) instead, ``lambda = max(0, K_p (J_c - d) + K_i I + K_d max(0, J_c - J_c_prev))`` with
``I = max(0, I + J_c - d)`` and ``K_i = multiplier_lr``; with ``K_p = K_d = 0`` it is the
gradient ascent above. The default limit, 25 per episode, is Safety Gymnasium's and OmniSafe's default;
here it is 0.25 s inside the danger zone per 10 s episode (the DANN spends 0.62 s there on the
paper task).

:class:`LagrangianCallback` adds this to a plain stable-baselines3 ``PPO``: a cost value network
``V_c`` fitted to the cost returns, the cost advantages by SB3's own GAE (a second
``RolloutBuffer`` holding the costs as rewards), and the rewrite of the rollout buffer's
advantages before PPO's update. The model stays a plain PPO (saved and loaded as one); the
multiplier is logged as ``safe/lagrange_multiplier`` (with ``safe/episode_cost``) and read from
:attr:`LagrangianCallback.multiplier`. What the callback keeps between rollouts (``V_c`` and its
optimiser, the multiplier's state, the episodes' running costs) is :meth:`LagrangianCallback.state_arrays`,
plain arrays that a checkpoint saves and :meth:`LagrangianCallback.load_state_arrays` sets again,
so a resumed run continues exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback

from agents.methods.torch_state import load_module_arrays, load_optimizer_arrays, module_arrays, optimizer_arrays
from pa10_gym.errors import ConfigurationError

__all__ = [
    "MULTIPLIER_METHODS",
    "LagrangeMultiplier",
    "LagrangianCallback",
    "LagrangianConfig",
    "PIDLagrangeMultiplier",
    "combine_advantages",
]

#: Update rules of the multiplier.
MULTIPLIER_METHODS: tuple[str, ...] = ("gradient", "pid")


def _check(name: str, value: Any, low: float, high: float = math.inf, open_low: bool = False) -> None:
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if not ok or value < low or (open_low and value == low) or value > high:
        bound = f"> {low}" if open_low else f">= {low}"
        limit = f" and <= {high}" if math.isfinite(high) else ""
        raise ConfigurationError(f"{name} must be a finite number {bound}{limit}, got {value!r}")


@dataclass(frozen=True)
class LagrangianConfig:
    """Settings of PPO-Lagrangian.

    Args:
        cost_limit: ``d``, the allowed cost return per episode (steps in the danger zone), >= 0.
        multiplier_lr: step size of the multiplier's gradient ascent, > 0.
        initial_multiplier: ``lambda`` at the start, >= 0.
        cost_gamma: discount of the cost returns for ``V_c`` and ``A_c``, in (0, 1].
        cost_gae_lambda: GAE parameter of the cost advantages, in [0, 1].
        cost_value_lr: Adam step size of ``V_c``, > 0.
        cost_value_epochs: passes of ``V_c``'s fit per rollout, >= 1.
        cost_value_batch: minibatch of ``V_c``'s fit, >= 1.
        cost_value_arch: hidden layers of ``V_c``.
        multiplier_method: ``"gradient"`` (projected gradient ascent) or ``"pid"``.
        pid_kp, pid_kd: proportional and derivative gains of the PID rule, >= 0.
    """

    cost_limit: float = 25.0
    multiplier_lr: float = 0.035
    initial_multiplier: float = 0.0
    cost_gamma: float = 0.99
    cost_gae_lambda: float = 0.95
    cost_value_lr: float = 3e-4
    cost_value_epochs: int = 5
    cost_value_batch: int = 256
    cost_value_arch: tuple[int, ...] = (64, 64)
    multiplier_method: str = "gradient"
    pid_kp: float = 0.0
    pid_kd: float = 0.0

    def __post_init__(self) -> None:
        if self.multiplier_method not in MULTIPLIER_METHODS:
            raise ConfigurationError(
                f"multiplier_method must be one of {MULTIPLIER_METHODS}, got {self.multiplier_method!r}"
            )
        _check("pid_kp", self.pid_kp, 0.0)
        _check("pid_kd", self.pid_kd, 0.0)
        _check("cost_limit", self.cost_limit, 0.0)
        _check("multiplier_lr", self.multiplier_lr, 0.0, open_low=True)
        _check("initial_multiplier", self.initial_multiplier, 0.0)
        _check("cost_gamma", self.cost_gamma, 0.0, 1.0, open_low=True)
        _check("cost_gae_lambda", self.cost_gae_lambda, 0.0, 1.0)
        _check("cost_value_lr", self.cost_value_lr, 0.0, open_low=True)
        for name in ("cost_value_epochs", "cost_value_batch"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigurationError(f"{name} must be an integer >= 1, got {value!r}")
        arch = self.cost_value_arch
        if (
            not isinstance(arch, (tuple, list))
            or not arch
            or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in arch)
        ):
            raise ConfigurationError(f"cost_value_arch must be a non-empty sequence of positive integers, got {arch!r}")
        object.__setattr__(self, "cost_value_arch", tuple(arch))


class LagrangeMultiplier:
    """``lambda``, updated by projected gradient ascent: ``max(0, lambda + lr (J_c - d))``.

    Args:
        cost_limit: ``d``.
        lr: step size.
        initial: the starting value.
    """

    def __init__(self, cost_limit: float, lr: float, initial: float = 0.0) -> None:
        self.cost_limit = float(cost_limit)
        self.lr = float(lr)
        self.value = float(initial)

    def update(self, episode_cost: float) -> float:
        """One ascent step on the mean episode cost ``J_c``; returns the new ``lambda``."""
        if not math.isfinite(episode_cost):
            raise ValueError(f"episode_cost must be finite, got {episode_cost!r}")
        self.value = max(0.0, self.value + self.lr * (float(episode_cost) - self.cost_limit))
        return self.value


class PIDLagrangeMultiplier:
    """``lambda = max(0, K_p e + K_i I + K_d max(0, J_c - J_c_prev))``, ``e = J_c - d``, ``I = max(0, I + e)``.

    Args:
        cost_limit: ``d``.
        kp, ki, kd: the gains (``ki`` > 0).
        initial: the starting ``lambda`` (the integral starts at ``initial / ki``).
    """

    def __init__(self, cost_limit: float, kp: float, ki: float, kd: float, initial: float = 0.0) -> None:
        self.cost_limit = float(cost_limit)
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.integral = float(initial) / self.ki
        self.previous: float | None = None
        self.value = float(initial)

    def update(self, episode_cost: float) -> float:
        """One PID step on the mean episode cost ``J_c``; returns the new ``lambda``."""
        if not math.isfinite(episode_cost):
            raise ValueError(f"episode_cost must be finite, got {episode_cost!r}")
        error = float(episode_cost) - self.cost_limit
        self.integral = max(0.0, self.integral + error)
        rise = 0.0 if self.previous is None else max(0.0, float(episode_cost) - self.previous)
        self.previous = float(episode_cost)
        self.value = max(0.0, self.kp * error + self.ki * self.integral + self.kd * rise)
        return self.value


def _standardize(x: np.ndarray) -> np.ndarray:
    return (x - x.mean()) / (x.std() + 1e-8)


def combine_advantages(reward_advantages: np.ndarray, cost_advantages: np.ndarray, multiplier: float) -> np.ndarray:
    """``(std(A_r) - lambda std(A_c)) / (1 + lambda)``, each advantage standardised over all its entries."""
    if reward_advantages.shape != cost_advantages.shape:
        raise ValueError(
            f"cost_advantages must have the shape of reward_advantages {reward_advantages.shape}, "
            f"got {cost_advantages.shape}"
        )
    return (_standardize(reward_advantages) - multiplier * _standardize(cost_advantages)) / (1.0 + multiplier)


class LagrangianCallback(BaseCallback):
    """Turns the ``PPO`` it is passed to into PPO-Lagrangian (see the module docstring).

    Args:
        config: the Lagrangian settings.
        cost_key: the info key of the per-step cost.
    """

    def __init__(self, config: LagrangianConfig | None = None, cost_key: str = "cost") -> None:
        super().__init__()
        self.config = config or LagrangianConfig()
        self.cost_key = cost_key
        c = self.config
        if c.multiplier_method == "pid":
            self.lagrange = PIDLagrangeMultiplier(
                c.cost_limit, c.pid_kp, c.multiplier_lr, c.pid_kd, c.initial_multiplier
            )
        else:
            self.lagrange = LagrangeMultiplier(c.cost_limit, c.multiplier_lr, c.initial_multiplier)
        self.history: list[tuple[int, float, float]] = []  # (timesteps, mean episode cost, multiplier)

    @property
    def multiplier(self) -> float:
        """The current ``lambda``."""
        return self.lagrange.value

    def _on_training_start(self) -> None:
        if not hasattr(self.model, "rollout_buffer"):
            raise ConfigurationError(
                f"LagrangianCallback needs an on-policy model (PPO), got {type(self.model).__name__}"
            )
        if not hasattr(self, "cost_value"):
            self._build(int(np.prod(self.model.observation_space.shape)), self.model.n_envs)
        self.finished_costs: list[float] = []

    def _build(self, obs_dim: int, n_envs: int) -> None:
        """``V_c`` (drawn from torch's generator), its optimiser, and the running costs of ``n_envs`` envs."""
        layers: list[torch.nn.Module] = []
        width = obs_dim
        for hidden in self.config.cost_value_arch:
            layers += [torch.nn.Linear(width, hidden), torch.nn.Tanh()]
            width = hidden
        self.cost_value = torch.nn.Sequential(*layers, torch.nn.Linear(width, 1))
        self.cost_optimizer = torch.optim.Adam(self.cost_value.parameters(), lr=self.config.cost_value_lr)
        self.running_cost = np.zeros(n_envs)

    def state_arrays(self) -> dict[str, np.ndarray]:
        """What the callback keeps between rollouts, as plain arrays (taken at the start of a rollout).

        ``multiplier``, ``running_cost`` ``(N,)``, ``history`` ``(k, 3)`` (steps, episode cost,
        multiplier), for the PID rule ``pid_integral`` and ``pid_previous`` (NaN: none yet),
        ``cost_value.<name>`` (``V_c``'s weights) and ``cost_optimizer.<index>.<key>`` (its Adam state).
        """
        if not hasattr(self, "cost_value"):
            raise ConfigurationError("the Lagrangian state exists once training has started; call learn() first")
        arrays = {
            "multiplier": np.array(self.lagrange.value, dtype=np.float64),
            "running_cost": np.asarray(self.running_cost, dtype=np.float64).copy(),
            "history": np.array(self.history, dtype=np.float64).reshape(-1, 3),
            **{f"cost_value.{k}": v for k, v in module_arrays(self.cost_value).items()},
            **{f"cost_optimizer.{k}": v for k, v in optimizer_arrays(self.cost_optimizer).items()},
        }
        if isinstance(self.lagrange, PIDLagrangeMultiplier):
            arrays["pid_integral"] = np.array(self.lagrange.integral, dtype=np.float64)
            previous = self.lagrange.previous
            arrays["pid_previous"] = np.array(np.nan if previous is None else previous, dtype=np.float64)
        return arrays

    def load_state_arrays(self, arrays: dict[str, np.ndarray], obs_dim: int, n_envs: int, what: str) -> None:
        """Set the state :meth:`state_arrays` gave, read as untrusted data, before ``learn()`` continues a run.

        ``V_c`` is built without drawing from torch's generator (its weights are replaced), so the
        generator stays where the checkpoint put it.

        Raises:
            ConfigurationError: naming ``what`` and the entry, for a missing, extra or malformed entry.
        """
        pid = self.config.multiplier_method == "pid"
        scalars = ("multiplier", "pid_integral", "pid_previous") if pid else ("multiplier",)
        fixed = {*scalars, "running_cost", "history"}
        missing = sorted(fixed - set(arrays))
        unknown = sorted(k for k in arrays if k not in fixed and not k.startswith(("cost_value.", "cost_optimizer.")))
        if missing or unknown:
            raise ConfigurationError(f"{what} misses the entries {missing} or holds unknown ones {unknown}")
        for name in scalars:
            value = arrays[name]
            finite = name == "pid_previous" or np.all(np.isfinite(value))
            if value.shape != () or value.dtype.kind != "f" or not finite or value < 0:
                raise ConfigurationError(f"{what}: {name} must be a finite float >= 0, got {value.dtype} {value}")
        running, history = arrays["running_cost"], arrays["history"]
        if running.shape != (n_envs,) or running.dtype.kind != "f" or not np.all(np.isfinite(running)):
            raise ConfigurationError(f"{what}: running_cost must be finite floats of shape ({n_envs},), got {running}")
        if history.ndim != 2 or history.shape[1] != 3 or history.dtype.kind != "f" or not np.all(np.isfinite(history)):
            raise ConfigurationError(f"{what}: history must be finite floats of shape (k, 3), got {history.shape}")
        with torch.random.fork_rng(devices=[]):
            self._build(obs_dim, n_envs)
        load_module_arrays(
            self.cost_value,
            {k[11:]: v for k, v in arrays.items() if k.startswith("cost_value.")},
            f"{what}: cost_value",
        )
        load_optimizer_arrays(
            self.cost_optimizer,
            {k[15:]: v for k, v in arrays.items() if k.startswith("cost_optimizer.")},
            f"{what}: cost_optimizer",
        )
        self.running_cost = running.astype(np.float64)
        self.history = [(int(t), float(c), float(m)) for t, c, m in history]
        self.lagrange.value = float(arrays["multiplier"])
        if pid:
            self.lagrange.integral = float(arrays["pid_integral"])
            previous = float(arrays["pid_previous"])
            self.lagrange.previous = None if np.isnan(previous) else previous

    def _values(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            flat = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1))
            return self.cost_value(flat).squeeze(-1).numpy()

    def _on_rollout_start(self) -> None:
        self.costs: list[np.ndarray] = []

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], np.asarray(self.locals["dones"], dtype=bool)
        cost = np.array([float(info[self.cost_key]) for info in infos])
        self.running_cost += cost
        bootstrapped = cost.copy()
        for i in np.flatnonzero(dones):
            info = infos[i]
            if info.get("TimeLimit.truncated", False) and info.get("terminal_observation") is not None:
                bootstrapped[i] += self.config.cost_gamma * self._values(info["terminal_observation"][None])[0]
            self.finished_costs.append(float(self.running_cost[i]))
            self.running_cost[i] = 0.0
        self.costs.append(bootstrapped)
        return True

    def _on_rollout_end(self) -> None:
        buffer = self.model.rollout_buffer
        if self.finished_costs:
            episode_cost = float(np.mean(self.finished_costs))
            self.lagrange.update(episode_cost)
            self.history.append((int(self.num_timesteps), episode_cost, self.multiplier))
            self.logger.record("safe/episode_cost", episode_cost)
            self.finished_costs = []
        self.logger.record("safe/lagrange_multiplier", self.multiplier)
        steps, n_envs = buffer.rewards.shape
        costs = RolloutBuffer(
            steps,
            self.model.observation_space,
            self.model.action_space,
            gae_lambda=self.config.cost_gae_lambda,
            gamma=self.config.cost_gamma,
            n_envs=n_envs,
        )
        costs.rewards = np.asarray(self.costs, dtype=np.float32).reshape(steps, n_envs)
        costs.episode_starts = buffer.episode_starts.copy()
        costs.values = self._values(buffer.observations.reshape(steps * n_envs, -1)).reshape(steps, n_envs)
        last = torch.as_tensor(self._values(self.locals["new_obs"]))
        costs.compute_returns_and_advantage(last_values=last, dones=np.asarray(self.locals["dones"]))
        buffer.advantages = combine_advantages(buffer.advantages, costs.advantages, self.multiplier).astype(np.float32)
        self._fit_cost_value(buffer.observations.reshape(steps * n_envs, -1), costs.returns.reshape(-1))

    def _fit_cost_value(self, obs: np.ndarray, returns: np.ndarray) -> None:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        y = torch.as_tensor(np.asarray(returns, dtype=np.float32))
        loss = torch.zeros(())
        for _ in range(self.config.cost_value_epochs):
            order = torch.randperm(len(x))
            for start in range(0, len(x), self.config.cost_value_batch):
                index = order[start : start + self.config.cost_value_batch]
                loss = torch.nn.functional.mse_loss(self.cost_value(x[index]).squeeze(-1), y[index])
                self.cost_optimizer.zero_grad()
                loss.backward()
                self.cost_optimizer.step()
        self.logger.record("safe/cost_value_loss", float(loss.detach()))
