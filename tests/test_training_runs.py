"""What both trainers share about a run (:mod:`agents.training.runs`): the schedule and the fresh-folder checks."""

from __future__ import annotations

import pytest

from agents.training.runs import Schedule, prepare_fresh_folder, run_record
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import OutputError

REMEDY = "pass --resume to continue the run in it"


def due(schedule: Schedule, steps: list[int]) -> tuple[list[int], list[int]]:
    """The steps at which an evaluation and a checkpoint are due, asked in this order at each step."""
    evaluations = [s for s in steps if schedule.evaluation_due(s)]
    return evaluations, [s for s in steps if schedule.checkpoint_due(s)]


def test_the_schedule_is_due_once_per_multiple_after_the_start():
    steps = list(range(0, 321, 32))
    assert due(Schedule(64, 128, 0), steps) == ([64, 128, 192, 256, 320], [128, 256])
    # rollouts of 48 steps: due at the first boundary at or past the next multiple of 64 above the last due step
    assert due(Schedule(64, 64, 0), list(range(0, 289, 48))) == ([96, 144, 192, 288], [96, 144, 192, 288])


def test_a_resumed_schedule_starts_after_its_steps_and_never_checkpoints_at_them():
    assert due(Schedule(64, 64, 128), [128, 160, 192, 256]) == ([192, 256], [192, 256])
    # a checkpoint every 100 steps resumed at 100: not again at 100, next at 200
    assert due(Schedule(0, 100, 100), [100, 150, 200]) == ([], [200])


def test_every_zero_is_never_due():
    assert due(Schedule(0, 0, 0), [0, 64, 10**9]) == ([], [])


def test_a_fresh_folder_refuses_a_run_without_overwrite_and_replaces_only_a_runs_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "model.zip").write_text("old")
    (out / "checkpoints").mkdir()
    (out / ".lock").write_text("")
    with pytest.raises(OutputError, match=f"is not empty \\(holds \\['checkpoints', 'model.zip'\\]\\); {REMEDY}$"):
        prepare_fresh_folder(out, False, ("model.zip", "checkpoints"), REMEDY, "--overwrite", ignored=(".lock",))
    prepare_fresh_folder(out, True, ("model.zip", "checkpoints"), REMEDY, "--overwrite", ignored=(".lock",))
    assert sorted(p.name for p in out.iterdir()) == [".lock"]
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"\(\['notes.txt'\]\); overwrite leaves it alone$"):
        prepare_fresh_folder(out, True, ("model.zip",), REMEDY, "overwrite", ignored=(".lock",))
    assert (out / "notes.txt").read_text() == "mine"
    with pytest.raises(OutputError, match=r"is not empty \(holds \['.lock', 'notes.txt'\]\)"):
        prepare_fresh_folder(out, False, ("model.zip",), REMEDY, "overwrite")


def test_a_run_record_with_bad_counters_is_refused_naming_the_entry(tmp_path):
    (tmp_path / "training.json").write_text('{"timesteps": -1, "wall_time_s": 1.0}')
    with pytest.raises(ConfigurationError, match="timesteps must be an integer >= 0, got -1"):
        run_record(tmp_path)
    (tmp_path / "training.json").write_text('{"timesteps": 64, "wall_time_s": 1.5, "invocations": []}')
    assert run_record(tmp_path)["timesteps"] == 64
