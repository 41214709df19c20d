"""``pa10-gym tune``: published results are never replaced unasked, and a killed search resumes exactly.

Issue 23, case 1: ``tune --trials 1 --out runs/t`` overwrote the published
``configs/tuned/dann-PA10AvoidRandom-v1.json`` and cut its 40-row trials table to one row. Now a
search writes into its ``--out`` only and publishes only with ``--publish PATH`` (a published file
is replaced only with ``--overwrite``, and never by a search that is killed).

Case 5: a killed ``tune`` re-drew trial 0's parameters for the trial after the resume. Now the
``k``-th finished trial is drawn by a sampler seeded with ``(seed, k)``, so a search killed twice
(once among the random startup trials, once among the TPE ones) ends with exactly the trials of an
uninterrupted one.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest

from agents.cli import main
from agents.tuning import CHOSEN, MAX_TRIALS, TuneConfig, tune
from pa10_gym.errors import ConfigurationError

ROOT = Path(__file__).resolve().parents[1]
PUBLISHED = ROOT / "configs" / "tuned" / "dann-PA10AvoidRandom-v1.json"
#: A small DANN search: 2 random startup trials, then TPE; 2 validation episodes, so the pruner can prune.
SEARCH = ["--agent", "dann", "--trials", "4", "--startup-trials", "2", "--eval-episodes", "2"]


def _published_copy(folder: Path) -> tuple[Path, dict[str, bytes]]:
    """The published DANN configuration and its 40-row trials table, copied to ``folder/configs/tuned``."""
    target = folder / "configs" / "tuned"
    target.mkdir(parents=True)
    for source in (PUBLISHED, PUBLISHED.with_suffix(".trials.csv")):
        shutil.copy(source, target / source.name)
    path = target / PUBLISHED.name
    return path, _contents(path)


def _contents(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in (path, path.with_suffix(".trials.csv"))}


def _study(out: Path):
    return optuna.load_study(study_name="dann-PA10AvoidRandom-v1", storage=f"sqlite:///{out / 'study.db'}")


def test_a_search_never_touches_a_published_file_unless_asked(tmp_path, monkeypatch, capsys):
    path, before = _published_copy(tmp_path)
    monkeypatch.chdir(tmp_path)  # where the published file used to be replaced by default
    argv = ["tune", "--agent", "dann", "--trials", "1", "--eval-episodes", "1", "--out", "runs/t"]
    assert main(argv) == 0
    assert _contents(path) == before
    chosen = json.loads((tmp_path / "runs" / "t" / CHOSEN).read_text())
    assert chosen["policy"] == "dann" and set(chosen["formulation"]) == {"feedback_gain"}

    assert main([*argv, "--trials", "2", "--publish", str(path)]) == 2  # refused before any trial runs
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "would replace the published" in err and "--overwrite" in err
    assert len(_study(tmp_path / "runs" / "t").trials) == 1 and _contents(path) == before

    assert main([*argv, "--publish", str(path), "--overwrite"]) == 0  # the search is done: it only publishes
    assert len(_study(tmp_path / "runs" / "t").trials) == 1
    assert path.read_bytes() == (tmp_path / "runs" / "t" / CHOSEN).read_bytes()
    assert path.with_suffix(".trials.csv").read_bytes() == (tmp_path / "runs" / "t" / "trials.csv").read_bytes()
    assert "published" in capsys.readouterr().out

    (tmp_path / "x.trials.csv").mkdir()
    for bad, message in (("tuned.txt", "must name a .json file"), ("x.json", "x.trials.csv is a folder")):
        assert main([*argv, "--publish", str(tmp_path / bad), "--overwrite"]) == 2
        assert message in capsys.readouterr().err


def _states(database: Path) -> list[tuple[int, str]]:
    """``(number, state)`` of every trial in an Optuna SQLite study, read without locking it."""
    if not database.exists():
        return []
    try:
        with sqlite3.connect(f"file:{database}?mode=ro", uri=True, timeout=1) as connection:
            return list(connection.execute("SELECT number, state FROM trials ORDER BY number"))
    except sqlite3.OperationalError:  # not created yet, or busy
        return []


def _run_and_kill_while_running(argv: list[str], out: Path, finished_before: int) -> None:
    """Start ``pa10-gym tune``, SIGKILL it while the trial after ``finished_before`` finished ones runs."""
    process = subprocess.Popen([sys.executable, "-m", "agents.cli", *argv], cwd=ROOT, stderr=subprocess.PIPE,
                               stdout=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    deadline = time.time() + 600
    try:
        while True:
            states = [state for _, state in _states(out / "study.db")]
            finished = sum(state in ("COMPLETE", "PRUNED") for state in states)
            if finished == finished_before and states and states[-1] == "RUNNING":
                break
            assert finished <= finished_before, f"missed the trial to kill: {states}"
            assert process.poll() is None, process.stderr.read().decode()[-2000:]
            assert time.time() < deadline
            time.sleep(0.05)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=60)


def _finished_trials(out: Path) -> list[tuple]:
    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    return [
        (t.state, t.params, t.value, t.intermediate_values)
        for t in _study(out).get_trials(deepcopy=False, states=finished)
    ]


def test_a_search_killed_twice_ends_with_the_trials_of_an_uninterrupted_one(tmp_path):
    path, before = _published_copy(tmp_path)
    reference, killed = tmp_path / "reference", tmp_path / "killed"
    tune(TuneConfig(**{"agent": "dann", "trials": 4, "startup_trials": 2, "eval_episodes": 2, "out": str(reference)}))
    argv = ["tune", *SEARCH, "--out", str(killed), "--publish", str(path), "--overwrite"]

    _run_and_kill_while_running(argv, killed, finished_before=1)  # among the random startup trials
    assert _contents(path) == before  # a killed search publishes nothing
    _run_and_kill_while_running(argv, killed, finished_before=3)  # among the TPE trials
    assert _contents(path) == before
    done = subprocess.run([sys.executable, "-m", "agents.cli", *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert done.returncode == 0, done.stderr

    assert [state for _, state in _states(killed / "study.db")].count("FAIL") == 2  # the two interrupted trials
    assert _finished_trials(killed) == _finished_trials(reference)
    assert (killed / CHOSEN).read_bytes() == (reference / CHOSEN).read_bytes() == path.read_bytes()


def test_search_sizes_are_capped():
    with pytest.raises(ConfigurationError, match=rf"trials must be at most {MAX_TRIALS} \(cap\), got 10000000"):
        TuneConfig(agent="dann", trials=10**7)
    with pytest.raises(ConfigurationError, match=r"startup_trials must be at most"):
        TuneConfig(agent="dann", startup_trials=10**12)
