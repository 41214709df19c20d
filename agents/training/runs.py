"""What the two trainers share about a run: its folder, its record, and the schedule of its periodic work.

Both trainers (:func:`agents.training.loop.train` and :func:`agents.parallel.train_parallel`) write
a run folder with a ``manifest.json`` and a ``training.json`` (:func:`run_record`), and evaluate
and checkpoint every so many env steps (:class:`Schedule`); they differ in the files they write
and in how their callers name the options ``resume`` and ``overwrite``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from pa10_gym.errors import ConfigurationError
from pa10_gym.files import OutputError, read_config_file, read_manifest

__all__ = ["Schedule", "finished_steps", "prepare_fresh_folder", "run_record"]


class Schedule:
    """When a run evaluates and when it saves a checkpoint: every so many env steps, counted from the start.

    Args:
        eval_every: env steps between two evaluations (0: none on the way).
        checkpoint_every: env steps between two checkpoints (0: none on the way).
        start_steps: env steps already trained (after a resume): each is first due at the next
            multiple above them (so no checkpoint is due at ``start_steps`` itself, where the run resumed).
    """

    def __init__(self, eval_every: int, checkpoint_every: int, start_steps: int) -> None:
        self._every = {"evaluation": eval_every, "checkpoint": checkpoint_every}
        self._next = {task: _next_multiple(start_steps, every) for task, every in self._every.items()}

    def evaluation_due(self, steps: int) -> bool:
        """Whether an evaluation is due at ``steps`` (once it is, the next is due a multiple of ``eval_every`` on)."""
        return self._due("evaluation", steps)

    def checkpoint_due(self, steps: int) -> bool:
        """Whether a checkpoint is due at ``steps`` (as :meth:`evaluation_due`, with ``checkpoint_every``)."""
        return self._due("checkpoint", steps)

    def _due(self, task: str, steps: int) -> bool:
        every = self._every[task]
        if not every or steps < self._next[task]:
            return False
        self._next[task] = _next_multiple(steps, every)
        return True


def _next_multiple(steps: int, every: int) -> int:
    return (steps // every + 1) * every if every else 0


def prepare_fresh_folder(
    out: Path,
    overwrite: bool,
    run_files: tuple[str, ...],
    remedy: str,
    overwrite_option: str,
    ignored: tuple[str, ...] = (),
) -> None:
    """Refuse a non-empty run folder unless ``overwrite``; with it, remove an earlier run's files.

    Args:
        out: the run folder.
        overwrite: replace an earlier run in ``out``.
        run_files: the names of the files and folders the trainer writes into ``out`` (``overwrite``
            removes only these, and refuses a folder holding anything else).
        remedy: what the message on a non-empty folder tells the user to do, e.g. ``"pass --resume
            to continue the run in it, --overwrite to replace it, or choose another --out"``.
        overwrite_option: the option's name in the message on a folder holding other files, e.g.
            ``"--overwrite"``.
        ignored: names in ``out`` that are neither a run's files nor others (e.g. the folder's lock).

    Raises:
        OutputError: for ``out`` an existing file, a non-empty folder without ``overwrite``, or a
            folder holding files not in ``run_files``.
    """
    if out.exists() and not out.is_dir():
        raise OutputError(f"out must be a folder, got the existing file {out}")
    present = sorted(p.name for p in out.iterdir() if p.name not in ignored) if out.exists() else []
    if not present:
        return
    if not overwrite:
        raise OutputError(f"out {out} is not empty (holds {present[:5]}); {remedy}")
    foreign = [name for name in present if name not in run_files]
    if foreign:
        raise OutputError(
            f"out {out} holds files that are not a run's ({foreign[:5]}); {overwrite_option} leaves it alone"
        )
    for name in present:
        target = out / name
        shutil.rmtree(target) if target.is_dir() else target.unlink()


def finished_steps(out: Path) -> int | None:
    """Steps of the finished run in ``out`` (its manifest says complete and ``model.zip`` is there), else ``None``."""
    manifest = read_manifest(out)
    if manifest is None or manifest.get("status") != "complete" or not (out / "model.zip").is_file():
        return None
    return run_record(out)["timesteps"]


def run_record(out: Path) -> dict:
    """``training.json`` of the run in ``out`` (read with the configuration reader's caps), its counters checked.

    Raises:
        ConfigurationError: naming the file, for a file that is not a JSON object with an integer
            ``timesteps >= 0``, a number ``wall_time_s >= 0`` and (if present) a list ``invocations``.
    """
    path = out / "training.json"
    record = read_config_file(path, "run record")
    steps, wall = (record.get(k) if isinstance(record, dict) else None for k in ("timesteps", "wall_time_s"))
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise ConfigurationError(f"run record {path}: timesteps must be an integer >= 0, got {steps!r}")
    if isinstance(wall, bool) or not isinstance(wall, (int, float)) or wall < 0:
        raise ConfigurationError(f"run record {path}: wall_time_s must be a number >= 0, got {wall!r}")
    if not isinstance(record.get("invocations", []), list):
        raise ConfigurationError(f"run record {path}: invocations must be a list")
    return record
