"""Massively parallel training: thousands of batched envs, large-batch stable-baselines3 algorithms.

- :mod:`agents.parallel.vec`: the native vector env with same-step autoreset, training seeds, the
  residual base batched, and exact save/restore of every env (:class:`~agents.parallel.vec.ParallelEnv`),
  as a stable-baselines3 ``VecEnv`` (:class:`~agents.parallel.vec.ParallelVecEnv`);
- :mod:`agents.parallel.config`: :class:`~agents.parallel.config.ParallelConfig` and the per-agent defaults;
- :mod:`agents.parallel.train`: :func:`~agents.parallel.train.train_parallel`, which writes a run folder
  whose ``model.zip`` loads with ``pa10-gym evaluate`` and :func:`agents.models.load_policy`; its
  checkpoints, learning curve and run-folder checks are those of :mod:`agents.training`.
"""

from agents.parallel.config import PARALLEL_AGENTS, PARALLEL_DEFAULTS, ParallelConfig
from agents.parallel.train import ParallelResult, train_parallel

__all__ = ["PARALLEL_AGENTS", "PARALLEL_DEFAULTS", "ParallelConfig", "ParallelResult", "train_parallel"]
