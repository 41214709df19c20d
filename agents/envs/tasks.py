"""Training distributions that cover the test suites.

The scoring suites are ``paper``, ``random`` (static obstacles) and ``moving``. An agent trained
on static obstacles only has never seen an obstacle velocity; :class:`MixedTask` draws each
scenario from the static task or from the moving one, so one agent trains on both (the
``training_task="mixed"`` option of a training run). Pass it to the env as its task:
``gym.make("PA10AvoidRandom-v1", task=MixedTask())`` or ``gym.make_vec(..., task=MixedTask())``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pa10_gym.errors import ConfigurationError
from pa10_gym.tasks import RandomTask, Scenario, Task, make_task

__all__ = ["TRAINING_TASKS", "MixedTask", "training_task"]

#: Values of the ``training_task`` option: the env's own task, or :class:`MixedTask`.
TRAINING_TASKS: tuple[str, ...] = ("env", "mixed")


@dataclass(frozen=True)
class MixedTask:
    """Static or moving obstacles, drawn per scenario.

    Each :meth:`sample` first draws ``u ~ U[0, 1)`` from the generator, then samples the moving
    task if ``u < moving_fraction`` and the static one otherwise, so a seeded generator gives
    the same sequence of scenarios every time.

    Args:
        static: the task with static obstacles (default the ``random`` suite's).
        moving: the task with moving obstacles (default the ``moving`` suite's).
        moving_fraction: probability of a moving scenario, in [0, 1].
        name: the task's name.
    """

    static: Task = field(default_factory=lambda: make_task("random"))
    moving: Task = field(default_factory=lambda: make_task("moving"))
    moving_fraction: float = 0.5
    name: str = "mixed"

    def __post_init__(self) -> None:
        f = self.moving_fraction
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not 0.0 <= f <= 1.0:
            raise ConfigurationError(f"moving_fraction must be a number in [0, 1], got {f!r}")
        if self.static.duration != self.moving.duration:
            raise ConfigurationError(
                f"static and moving must share one duration [s], got {self.static.duration} and {self.moving.duration}"
            )
        for part in (self.static, self.moving):
            if not isinstance(part, RandomTask):
                raise ConfigurationError(f"static and moving must be RandomTask instances, got {type(part).__name__}")

    @property
    def duration(self) -> float:
        """Task time [s] (the parts')."""
        return self.static.duration

    @property
    def max_obstacles(self) -> int:
        """Largest number of obstacles a scenario of either part can have."""
        return max(self.static.max_obstacles, self.moving.max_obstacles)

    def sample(self, rng: np.random.Generator) -> Scenario:
        """A scenario of the moving task with probability ``moving_fraction``, else of the static one."""
        part = self.moving if rng.random() < self.moving_fraction else self.static
        return part.sample(rng)


def training_task(name: str) -> MixedTask | None:
    """The task that the ``training_task`` option ``name`` gives to the env, ``None`` for the env's own."""
    if name not in TRAINING_TASKS:
        raise ConfigurationError(f"training_task must be one of {TRAINING_TASKS}, got {name!r}")
    return MixedTask() if name == "mixed" else None
