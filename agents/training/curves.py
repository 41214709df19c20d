"""The learning curve of a training run: ``evaluations.csv``, one row per periodic evaluation on validation seeds."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import gymnasium as gym

from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_text
from pa10_gym.scoring import PredictPolicy, episode_metrics, run_episode, summarize

__all__ = [
    "EVALUATION_FIELDS",
    "MAX_CURVE_BYTES",
    "evaluate_agent",
    "evaluation_scores",
    "previous_wall_time",
    "read_rows",
    "write_rows",
]

#: Columns of ``evaluations.csv``.
EVALUATION_FIELDS = (
    "timesteps",
    "wall_time_s",
    "return_mean",
    "return_std",
    "rms_tracking_error_mean",
    "max_tracking_error_mean",
    "min_clearance_worst",
    "collision_rate",
    "danger_time_mean",
)


def evaluate_agent(policy: PredictPolicy, env_id: str, seeds: list[int], **env_kwargs: Any) -> dict[str, float]:
    """Score ``policy`` on ``env_id`` (made with ``env_kwargs``) for the scenario ``seeds``; the columns of
    ``evaluations.csv``."""
    env = gym.make(env_id, **env_kwargs)
    metrics = [episode_metrics(run_episode(env, policy, seed=s)[0]) for s in seeds]
    env.close()
    return evaluation_scores(summarize(metrics))


def evaluation_scores(summary: dict[str, dict[str, float]]) -> dict[str, float]:
    """The columns of ``evaluations.csv`` but ``timesteps`` and ``wall_time_s``, from the validation episodes' scores.

    Args:
        summary: :func:`pa10_gym.scoring.summarize` of the validation episodes' metrics.
    """
    return {
        "return_mean": summary["episode_return"]["mean"],
        "return_std": summary["episode_return"]["std"],
        "rms_tracking_error_mean": summary["rms_tracking_error"]["mean"],
        "max_tracking_error_mean": summary["max_tracking_error"]["mean"],
        "min_clearance_worst": summary["min_clearance"]["worst"],
        "collision_rate": summary["collision"]["mean"],
        "danger_time_mean": summary["danger_time"]["mean"],
    }


#: Largest ``evaluations.csv`` read back on a resume [bytes] (about 200 bytes a row: 300,000 evaluations).
MAX_CURVE_BYTES = 64 * 1024 * 1024


def read_rows(curve: Path) -> list[dict[str, str]]:
    """The rows of ``evaluations.csv`` (none if it does not exist), each with an integer ``timesteps``
    and a finite ``wall_time_s``.

    Raises:
        ConfigurationError: naming the file and the row, for a file over :data:`MAX_CURVE_BYTES`, not a
            CSV table, or a row without those two values.
    """
    curve = Path(curve)
    if not curve.exists():
        return []
    if curve.stat().st_size > MAX_CURVE_BYTES:
        raise ConfigurationError(f"learning curve {curve} is over the cap of {MAX_CURVE_BYTES} bytes")
    try:
        with curve.open(newline="") as handle:
            rows = list(csv.DictReader(handle))
    except (csv.Error, UnicodeDecodeError) as error:
        raise ConfigurationError(f"learning curve {curve} is not a CSV table ({error})") from error
    for k, row in enumerate(rows, start=2):
        try:
            steps, wall = int(row["timesteps"]), float(row["wall_time_s"])
        except (KeyError, TypeError, ValueError):
            steps, wall = -1, math.nan
        if steps < 0 or not math.isfinite(wall):
            raise ConfigurationError(
                f"learning curve {curve}: line {k} must hold an integer timesteps >= 0 and a finite wall_time_s, got "
                f"{str(row.get('timesteps'))[:40]!r} and {str(row.get('wall_time_s'))[:40]!r}"
            )
    return rows


def write_rows(curve: Path, rows: list[dict[str, Any]]) -> None:
    """Rewrite ``evaluations.csv`` with ``rows`` (atomically)."""
    text = io.StringIO()
    extra = sorted({key for row in rows for key in row} - set(EVALUATION_FIELDS))  # e.g. lagrange_multiplier
    writer = csv.DictWriter(text, fieldnames=[*EVALUATION_FIELDS, *extra], lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text(curve, text.getvalue())


def previous_wall_time(curve: Path) -> float:
    rows = read_rows(curve)
    return float(rows[-1]["wall_time_s"]) if rows else 0.0
