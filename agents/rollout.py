"""One episode of one policy on one env id, with what ``pa10-gym rollout`` writes about it.

:func:`write_rollout` runs the episode (:func:`pa10_gym.scoring.run_episode`) and writes into its
folder the last rendered frame (``rollout.png``, titled by :func:`frame_title`: the frame's own
caption gives that instant's error and clearance, the title says so and adds the episode's), the
time series (``timeseries.png``,
:func:`pa10_gym.plotting.plot_timeseries`) and the metrics (``metrics.json``: the episode's
:class:`~pa10_gym.scoring.EpisodeMetrics` and the smallest clearance of every link-obstacle pair),
each atomically, and optionally the interactive replay (:mod:`pa10_gym.replay`).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import gymnasium as gym
import numpy as np

from agents.progress import activity, counter
from agents.registry import make_named_policy
from pa10_gym import files
from pa10_gym.plotting import new_figure, plot_timeseries
from pa10_gym.scoring import EpisodeMetrics, EpisodeRecord, episode_metrics, run_episode

__all__ = ["ROLLOUT_FILES", "frame_title", "write_rollout"]

#: The files :func:`write_rollout` writes into its folder (the replay goes where it is asked to).
ROLLOUT_FILES = ("rollout.png", "timeseries.png", "metrics.json")


def frame_title(record: EpisodeRecord, metrics: EpisodeMetrics) -> str:
    """The title of ``rollout.png``: which frame it is, what its caption's numbers are, and the episode's.

    Args:
        record: the episode.
        metrics: its metrics (:func:`~pa10_gym.scoring.episode_metrics`).
    """
    return (
        f"last frame, t = {float(record.time[-1]):.2f} s: the caption's error and min clearance are at this frame\n"
        f"whole episode: max error {1e3 * metrics.max_tracking_error:.2f} mm, "
        f"min clearance {metrics.min_clearance:.3f} m"
    )


def _frame_figure(frame: np.ndarray, title: str):
    """The rendered ``frame`` ``(H, W, 3)`` at its pixel size under a ``title`` of up to three lines."""
    height, width = frame.shape[:2]
    fig = new_figure(width / 100, height / 100 + 0.6)
    ax = fig.subplots()
    ax.imshow(frame, interpolation="none")
    ax.set_axis_off()
    ax.set_title(title, fontsize=7.5)
    return fig


def write_rollout(
    env_id: str, policy: str, seed: int, out: Path, max_steps: int | None = None, html: str | None = None
) -> EpisodeMetrics:
    """Run ``policy`` on ``env_id`` for one episode and write :data:`ROLLOUT_FILES` into ``out``.

    Args:
        env_id: a registered env id.
        policy: a policy name (:mod:`agents.registry`).
        seed: the reset seed (and the seed of ``random``).
        out: an existing folder.
        max_steps: stop after this many steps (``None``: the whole episode).
        html: also write the interactive replay to this file.

    Returns:
        The episode's metrics.
    """
    out = Path(out)
    with activity(f"loading {policy} and {env_id} (the first run after an install compiles the kernels)"):
        env = gym.make(env_id, render_mode="rgb_array")
        acting = make_named_policy(policy, env, seed=seed)
    horizon = env.spec.max_episode_steps if env.spec is not None else None
    total = max_steps if horizon is None else min(horizon, max_steps or horizon)
    with counter(total, f"{policy} on {env_id}") as advance:
        record, _ = run_episode(env, _Counted(acting, advance), seed=seed, max_steps=max_steps)
    metrics = episode_metrics(record)
    title = f"{policy} on {env_id} (seed {seed})"
    with activity("writing the figures" + (" and the replay" if html else "")):
        frame = env.render()
        if html:
            from pa10_gym.replay import write_episode_replay

            write_episode_replay(html, record, env, title=title)
        picture = _frame_figure(frame, f"{title}\n{frame_title(record, metrics)}")
        files.atomic_write(out / "rollout.png", lambda tmp: picture.savefig(tmp, format="png"))
        danger = env.unwrapped.danger_distance
        files.atomic_write(out / "timeseries.png", lambda tmp: plot_timeseries(record, tmp, danger, title=title))
    clearance = record.clearance
    pair_min = np.where(np.isfinite(clearance).any(axis=0), np.min(clearance, axis=0), np.inf)
    files.write_json(
        out / "metrics.json",
        {
            "env": env_id,
            "policy": policy,
            "seed": seed,
            "dt": record.dt,
            "terminated": record.terminated,
            "truncated": record.truncated,
            "metrics": asdict(metrics),
            "min_clearance_per_pair": pair_min,
        },
    )
    env.close()
    return metrics


class _Counted:
    """A policy that calls ``advance()`` after each action (the episode's progress)."""

    def __init__(self, policy, advance) -> None:
        self._policy, self._advance = policy, advance

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        result = self._policy.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        self._advance()
        return result
