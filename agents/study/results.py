"""A study's result files: scores of a policy on a set of scenarios, written with a content digest and
read back only after every value is checked against what the env can produce.

A :class:`ScoreSet` is the unit that is scored: an env id with its settings (handicaps) and task, and
the scenario seeds. Its per-episode metrics are stored as columns (:data:`STORED_METRICS`), rounded
to a fixed precision at scoring time (returns to 1e-4, lengths in m to 1e-7 m, times to 1e-6 s), so
that a result file is small and every number computed from it is the same on every reading.

Every result file carries ``digest``, the SHA-256 of its canonical JSON without it
(:func:`content_digest`). :func:`read_result` refuses, with one line naming the file, a file whose
digest does not match, and any value the env cannot produce (:func:`check_scores`,
:func:`check_training`): with ``H`` the horizon, ``r_max`` the largest reward of a step
(``reward.max_step_reward``), ``r_min`` the smallest of a step without collision and ``P`` the
collision penalty, a return must lie in ``[H min(r_min, 0) - P, H r_max]``, at most ``length r_max``,
and at most ``(length - 1) r_max - P`` after a collision; an episode without collision runs the whole
horizon; a success has no collision and an RMS tracking error within
:data:`~pa10_gym.scoring.SUCCESS_RMS_ERROR`; danger time lies in ``[0, H dt]``, the RMS error in
``[0, D]`` (``D`` the scene's diagonal).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_text
from pa10_gym.scoring import SUCCESS_RMS_ERROR, EpisodeMetrics

__all__ = [
    "RESULT_FORMAT",
    "STORED_METRICS",
    "CachedResultError",
    "EpisodeBounds",
    "ScoreSet",
    "check_scores",
    "check_training",
    "content_digest",
    "episode_bounds",
    "read_result",
    "seeds_of",
    "stored_metrics",
    "write_result",
]

#: Version of the result files' layout (part of every trial's key).
RESULT_FORMAT = 2
#: The per-episode metrics a result file keeps (fields of :class:`~pa10_gym.scoring.EpisodeMetrics`).
STORED_METRICS: tuple[str, ...] = (
    "episode_return",
    "length",
    "rms_tracking_error",
    "min_clearance",
    "collision",
    "danger_time",
    "success",
)
#: Decimals each stored float metric is rounded to.
_DECIMALS = {"episode_return": 4, "rms_tracking_error": 7, "min_clearance": 7, "danger_time": 6}
_FLAGS = ("collision", "success")


class CachedResultError(ConfigurationError):
    """A cached result file that is refused (forged, damaged or impossible)."""


def _settings_items(settings: Any) -> tuple[tuple[str, Any], ...]:
    return tuple(sorted(dict(settings).items()))


@dataclass(frozen=True)
class ScoreSet:
    """Scenarios a policy is scored on: an env with its settings and task, and the scenario seeds.

    Args:
        name: what the set is (a suite's name, ``"<argument>=<size>"`` of a sweep, ``"validation:<...>"``).
        env_id: a registered env id.
        settings: env keyword arguments (JSON scalars), as sorted ``(name, value)`` pairs.
        task: ``"env"`` or ``"mixed"`` (:mod:`agents.envs.tasks`).
        seeds: one scenario seed per episode.
    """

    name: str
    env_id: str
    settings: tuple[tuple[str, Any], ...]
    task: str
    seeds: tuple[int, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "settings", _settings_items(self.settings))
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        if not self.seeds:
            raise ConfigurationError(f"score set {self.name!r} needs at least one seed, got none")

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``gym.make``/``gym.make_vec``: the settings and the task."""
        from agents.envs.tasks import training_task

        task = training_task(self.task)
        return {**dict(self.settings), **({"task": task} if task is not None else {})}

    def seeds_dict(self) -> dict[str, int] | list[int]:
        """The seeds as ``{"first", "count"}`` where they are consecutive, else as a list."""
        first, count = self.seeds[0], len(self.seeds)
        if self.seeds == tuple(range(first, first + count)):
            return {"first": first, "count": count}
        return list(self.seeds)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (:meth:`from_dict` reads it back)."""
        return {
            "name": self.name,
            "env_id": self.env_id,
            "settings": dict(self.settings),
            "task": self.task,
            "seeds": self.seeds_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ScoreSet:
        """The score set of :meth:`to_dict`'s output."""
        return cls(data["name"], data["env_id"], data["settings"], data["task"], seeds_of(data["seeds"]))

    @property
    def key(self) -> str:
        """Hash of the set (its name aside): what a cached score of it must match."""
        data = self.to_dict()
        data.pop("name")
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def seeds_of(value: Any) -> tuple[int, ...]:
    """The seeds of :meth:`ScoreSet.seeds_dict`'s output."""
    if isinstance(value, dict):
        return tuple(range(int(value["first"]), int(value["first"]) + int(value["count"])))
    return tuple(int(s) for s in value)


def stored_metrics(metrics: list[EpisodeMetrics]) -> dict[str, list[Any]]:
    """The :data:`STORED_METRICS` columns of episodes, rounded (``min_clearance`` ``inf``: ``None``)."""
    columns: dict[str, list[Any]] = {}
    for name in STORED_METRICS:
        values = [getattr(m, name) for m in metrics]
        if name in _FLAGS:
            columns[name] = [bool(v) for v in values]
        elif name == "length":
            columns[name] = [int(v) for v in values]
        else:
            columns[name] = [round(float(v), _DECIMALS[name]) if math.isfinite(v) else None for v in values]
    return columns


def content_digest(data: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of ``data`` without its ``digest`` entry."""
    body = {k: v for k, v in data.items() if k != "digest"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def write_result(path: str | Path, data: dict[str, Any]) -> Path:
    """Write ``data`` with its ``digest`` as compact JSON, atomically."""
    data = {**{k: v for k, v in data.items() if k != "digest"}, "digest": content_digest(data)}
    return write_text(path, json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n")


def read_result(path: str | Path) -> dict[str, Any]:
    """The content of the result file ``path``, its digest checked.

    Raises:
        CachedResultError: naming the file, for a file that is not JSON, or whose digest does not match.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CachedResultError(f"cached result {path} is refused: it is not a readable JSON file ({error})") from error
    if not isinstance(data, dict) or not isinstance(data.get("digest"), str):
        raise CachedResultError(f"cached result {path} is refused: it has no content digest")
    if data["digest"] != content_digest(data):
        raise CachedResultError(
            f"cached result {path} is refused: its content does not match its digest (edited or damaged); "
            "delete it to run the trial again"
        )
    return data


@dataclass(frozen=True)
class EpisodeBounds:
    """What one episode of an env can score.

    Attributes:
        horizon: ``H``, control steps of an episode.
        control_period: ``dt`` [s].
        max_step_reward: ``r_max``.
        min_step_reward: ``r_min``, the smallest reward of a step without collision.
        collision_penalty: ``P``.
        worst_error: the scene's diagonal [m], the largest tracking error.
    """

    horizon: int
    control_period: float
    max_step_reward: float
    min_step_reward: float
    collision_penalty: float
    worst_error: float

    @property
    def return_low(self) -> float:
        """The lowest return of an episode: ``H min(r_min, 0) - P``."""
        return self.horizon * min(self.min_step_reward, 0.0) - self.collision_penalty

    @property
    def return_high(self) -> float:
        """The highest return of an episode: ``H r_max``."""
        return self.horizon * self.max_step_reward


@functools.lru_cache(maxsize=256)
def _bounds(env_id: str, settings: str, task: str) -> EpisodeBounds:
    import gymnasium as gym

    import pa10_gym  # noqa: F401

    kwargs = ScoreSet("bounds", env_id, json.loads(settings), task, (0,)).env_kwargs()
    env = gym.make(env_id, **kwargs)
    base = env.unwrapped
    if not base.terminate_on_collision:
        env.close()
        raise ConfigurationError(f"{env_id} with {settings} must end episodes on collision (the bounds assume it)")
    reward = base.reward
    bounds = EpisodeBounds(
        base.core.horizon(base.task.duration),
        float(base.dt),
        float(reward.max_step_reward),
        float(reward.min_step_reward),
        float(reward.collision_penalty),
        float(base.scene.diagonal),
    )
    env.close()
    return bounds


def episode_bounds(scores: ScoreSet) -> EpisodeBounds:
    """The :class:`EpisodeBounds` of ``scores``' env (its settings and task)."""
    return _bounds(scores.env_id, json.dumps(dict(scores.settings), sort_keys=True), scores.task)


def _refuse(path: Path, what: str) -> CachedResultError:
    return CachedResultError(f"cached result {path} is refused: {what}")


def check_scores(path: Path, entry: Any, expected: ScoreSet) -> dict[str, np.ndarray]:
    """The metric columns of ``entry`` (one stored score set) as arrays, after checking every value.

    Args:
        path: the file (for the message).
        entry: ``{"env_id", "settings", "task", "seeds", "metrics": {metric: [episodes]}}``.
        expected: the score set it must be.

    Raises:
        CachedResultError: naming the file, the set and what is wrong.
    """
    where = f"score set {expected.name!r}"
    if not isinstance(entry, dict) or not isinstance(entry.get("metrics"), dict):
        raise _refuse(path, f"{where} has no metrics")
    try:
        same = ScoreSet.from_dict({**entry, "name": expected.name}) == expected
    except (KeyError, TypeError, ValueError, ConfigurationError):
        same = False
    if not same:
        raise _refuse(path, f"{where} is not the env, settings, task and seeds of the trial")
    n = len(expected.seeds)
    columns: dict[str, np.ndarray] = {}
    for name in STORED_METRICS:
        values = entry["metrics"].get(name)
        if not isinstance(values, list) or len(values) != n:
            raise _refuse(path, f"{where} must hold {n} values of {name}, got {type(values).__name__}")
        if name in _FLAGS:
            if any(not isinstance(v, bool) for v in values):
                raise _refuse(path, f"{where}: {name} must be true or false per episode")
            columns[name] = np.array(values, dtype=bool)
            continue
        if name == "length":
            if any(isinstance(v, bool) or not isinstance(v, int) for v in values):
                raise _refuse(path, f"{where}: length must be an integer per episode")
            columns[name] = np.array(values, dtype=float)
            continue
        if any(v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))) for v in values):
            raise _refuse(path, f"{where}: {name} must be a number per episode")
        if name != "min_clearance" and any(v is None for v in values):
            raise _refuse(path, f"{where}: {name} must be finite")
        columns[name] = np.array([np.inf if v is None else v for v in values], dtype=float)
    b = episode_bounds(expected)
    ret, length, collision = columns["episode_return"], columns["length"], columns["collision"]
    tol = 1e-3
    checks = (
        (np.isfinite(ret) & (ret >= b.return_low - tol) & (ret <= b.return_high + tol),
         f"episode_return in [{b.return_low:g}, {b.return_high:g}] (H = {b.horizon}, r_max = {b.max_step_reward:g})"),
        (ret <= length * b.max_step_reward + tol, "episode_return <= length * r_max"),
        (~collision | (ret <= (length - 1) * b.max_step_reward - b.collision_penalty + tol),
         "episode_return <= (length - 1) r_max - penalty after a collision"),
        ((length >= 1) & (length <= b.horizon), f"length in [1, {b.horizon}]"),
        (collision | (length == b.horizon), f"an episode without collision to run the whole horizon ({b.horizon})"),
        (~columns["success"] | (~collision & (columns["rms_tracking_error"] <= SUCCESS_RMS_ERROR + 1e-6)),
         "success only without collision and with an RMS tracking error within the tolerance"),
        ((columns["danger_time"] >= 0) & (columns["danger_time"] <= b.horizon * b.control_period + 1e-6),
         f"danger_time in [0, {b.horizon * b.control_period:g}] s"),
        ((columns["rms_tracking_error"] >= 0) & (columns["rms_tracking_error"] <= b.worst_error + 1e-6),
         f"rms_tracking_error in [0, {b.worst_error:g}] m"),
        (np.isinf(columns["min_clearance"]) | (np.abs(columns["min_clearance"]) <= b.worst_error),
         "min_clearance within the scene"),
    )  # fmt: skip
    for ok, rule in checks:
        if not np.all(ok):
            k = int(np.argmin(ok))
            raise _refuse(path, f"{where} episode {k} (seed {expected.seeds[k]}) breaks {rule}")
    return columns


def check_training(path: Path, record: Any, validation: ScoreSet | None) -> None:
    """Check a trial's training record: steps, wall times and the learning curve's returns.

    Raises:
        CachedResultError: naming the file and what is wrong.
    """
    if not isinstance(record, dict):
        raise _refuse(path, "its training record is missing")
    steps = record.get("timesteps")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise _refuse(path, f"training timesteps must be a positive integer, got {steps!r}")
    for key in ("wall_time_s", "trainer_wall_time_s"):
        value = record.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise _refuse(path, f"training {key} must be a finite number >= 0, got {value!r}")
    attempts = record.get("attempts")
    if not isinstance(attempts, list) or any(
        not isinstance(a, dict) or not isinstance(a.get("wall_time_s"), (int, float)) or a["wall_time_s"] < 0
        for a in attempts
    ):
        raise _refuse(path, "training attempts must be a list of {wall_time_s >= 0, ...}")
    curve = record.get("curve")
    if not isinstance(curve, dict):
        raise _refuse(path, "its learning curve is missing")
    lengths = {len(v) if isinstance(v, list) else -1 for v in curve.values()}
    if len(lengths) > 1 or -1 in lengths:
        raise _refuse(path, "its learning curve's columns must be lists of one length")
    if not curve:
        return
    try:
        arrays = {k: np.asarray(v, dtype=float) for k, v in curve.items()}
    except (TypeError, ValueError) as error:
        raise _refuse(path, f"its learning curve must hold numbers ({error})") from error
    for key in ("timesteps", "wall_time_s", "return_mean"):
        if key not in arrays or not np.all(np.isfinite(arrays[key])):
            raise _refuse(path, f"its learning curve must hold finite {key}")
    if np.any(np.diff(arrays["timesteps"]) < 0) or np.any(arrays["timesteps"] < 0):
        raise _refuse(path, "its learning curve's timesteps must be >= 0 and non-decreasing")
    if np.any(arrays["wall_time_s"] < 0):
        raise _refuse(path, "its learning curve's wall times must be >= 0")
    if validation is not None:
        b = episode_bounds(validation)
        ret = arrays["return_mean"]
        if np.any(ret < b.return_low - 1e-3) or np.any(ret > b.return_high + 1e-3):
            raise _refuse(
                path, f"its learning curve's returns must lie in [{b.return_low:g}, {b.return_high:g}] (H r_max)"
            )
