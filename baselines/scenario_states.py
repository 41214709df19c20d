"""A controller's view of a scenario: the :class:`~pa10_gym.state.KinematicState` at given times and joints.

- :func:`scenario_state`: one scenario at time(s) ``t`` with joint positions ``q`` (the state a
  controller sees in the whole-scenario runs of :mod:`baselines.reproduction.scenario_runs`);
- :func:`sample_states`: a batch of states along the nominal motions of random scenarios, where
  links are often inside or near the danger zone (the states the controllers are tested and
  benchmarked on).
"""

from __future__ import annotations

import numpy as np

from pa10_gym.errors import ConfigurationError
from pa10_gym.motion import nominal_motion
from pa10_gym.robot import PA10_7C
from pa10_gym.state import KinematicState
from pa10_gym.tasks import RandomTask, Scenario, Task

__all__ = ["sample_states", "scenario_state"]


def scenario_state(
    scenario: Scenario, q: np.ndarray, t: float | np.ndarray, max_obstacles: int | None = None
) -> KinematicState:
    """The controller's view of ``scenario`` at time(s) ``t`` with joint positions ``q``.

    Args:
        scenario: the scenario.
        q: joint positions [rad], ``shape(t) + (n,)``.
        t: time(s) [s].
        max_obstacles: obstacle slots ``K`` (default: the scenario's obstacle count).
    """
    count = scenario.obstacles.count if max_obstacles is None else max_obstacles
    padded = scenario.obstacles.padded(count)
    position, velocity = scenario.trajectory.evaluate(t)
    centres, obstacle_velocity = padded.state(t)
    shape = np.shape(t)
    return KinematicState(
        q=np.asarray(q, dtype=float),
        target_position=position,
        target_velocity=velocity,
        obstacle_positions=centres,
        obstacle_velocities=obstacle_velocity,
        obstacle_radii=np.broadcast_to(padded.radii, shape + (count,)),
        obstacle_mask=np.broadcast_to(padded.mask, shape + (count,)),
    )


def sample_states(
    rng: np.random.Generator, count: int, task: Task | None = None, max_obstacles: int = 4, steps: int = 50
) -> KinematicState:
    """A batch of states along the nominal (obstacle-free) motions of random scenarios.

    Each state is a scenario of ``task`` (default :class:`~pa10_gym.tasks.RandomTask`, whose
    obstacles lie near the nominal links) at a random sample time of its nominal motion, so that
    links are often inside or near the danger zone.

    Args:
        rng: random generator.
        count: number of states, >= 1.
        task: scenario source.
        max_obstacles: obstacle slots ``K``.
        steps: integration steps of the nominal motion.

    Returns:
        A :class:`~pa10_gym.state.KinematicState` of batch shape ``(count,)``.
    """
    if not (isinstance(count, (int, np.integer)) and count >= 1):
        raise ConfigurationError(f"count must be an integer >= 1, got {count!r}")
    task = RandomTask() if task is None else task
    states = []
    for _ in range(count):
        scenario = task.sample(rng)
        times, path, path_velocity = scenario.trajectory.samples(steps)
        q = nominal_motion(PA10_7C, scenario.initial_configuration, times, path, path_velocity)
        k = int(rng.integers(len(times)))
        states.append(scenario_state(scenario, q[k], times[k], max_obstacles))
    return KinematicState(
        **{name: np.stack([getattr(s, name) for s in states]) for name in KinematicState.__dataclass_fields__}
    )
