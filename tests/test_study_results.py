"""Cached trial results: a content digest and range checks on reading (forged or damaged files are refused with one
line naming the file), the per-set score cache, and the wall-time ledger of a training killed in its stride."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from agents.study.config import load_study_config
from agents.study.results import CachedResultError, content_digest, read_result
from agents.study.trials import WallLedger, load_result, read_ledger, result_path, run_trial, study_trials

ROOT = Path(__file__).resolve().parents[1]
STUDY = """[study]
name = "tiny"
bootstrap_reps = 100
score_batch = 2
[suites]
random = 2
[controllers]
names = ["dann", "zero"]
"""


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    """The tiny study's ``dann`` trial run once: (config file, docs folder, work folder, trial, its result)."""
    root = tmp_path_factory.mktemp("results")
    config = root / "study.toml"
    config.write_text(STUDY)
    study = load_study_config(config)
    trial = next(t for t in study_trials(study) if t.policy == "dann")
    docs, work = root / "docs", root / "work"
    lines: list[str] = []
    result = run_trial(trial, docs / "study" / "trials", work, log=lines.append)
    return config, docs, work, trial, result, lines


def _forge(path: Path, change, redigest: bool) -> None:
    data = json.loads(path.read_text())
    change(data)
    if redigest:
        data["digest"] = content_digest(data)
    path.write_text(json.dumps(data))


def _plus_500_no_collision(data: dict) -> None:
    metrics = data["suites"]["random"]["metrics"]
    metrics["episode_return"] = [r + 500.0 for r in metrics["episode_return"]]
    metrics["collision"] = [False for _ in metrics["collision"]]


def _short_without_collision(data: dict) -> None:
    metrics = data["suites"]["random"]["metrics"]
    metrics["length"][0] = 999  # an episode that ended early without a collision: the env never ends one so
    metrics["episode_return"][0] = min(metrics["episode_return"][0], 999 * 1.7 - 1.0)


def test_a_result_reads_back_after_its_checks(scored):
    _, docs, _, trial, result, lines = scored
    again = load_result(trial, docs / "study" / "trials")
    assert again == result and again["digest"] == content_digest(again)
    returns = result["suites"]["random"]["metrics"]["episode_return"]
    assert len(returns) == 2 and all(0 < r <= 1700 for r in returns)  # H r_max = 1000 x 1.7
    assert any("scored 2 scenarios of random" in line for line in lines)


@pytest.mark.parametrize(
    ("change", "redigest", "match"),
    [
        (_plus_500_no_collision, False, "does not match its digest"),
        (_plus_500_no_collision, True, r"episode_return in \[-200, 1700\]"),  # the forgery, digest redone
        (lambda d: d["suites"]["random"]["metrics"]["success"].__setitem__(0, True) or
         d["suites"]["random"]["metrics"]["collision"].__setitem__(0, True), True, "after a collision|success only"),
        (_short_without_collision, True, "whole horizon"),
        (lambda d: d["suites"]["random"]["metrics"]["danger_time"].__setitem__(0, 11.0), True, "danger_time"),
        (lambda d: d["suites"]["random"]["metrics"]["episode_return"].pop(), True, "must hold 2 values"),
        (lambda d: d["suites"]["random"].__setitem__("seeds", {"first": 0, "count": 2}), True, "seeds of the trial"),
        (lambda d: d["trial"].__setitem__("seed", 3), True, "its trial is not"),
        (lambda d: d.pop("digest"), False, "no content digest"),
    ],
)  # fmt: skip
def test_forged_or_impossible_results_are_refused_naming_the_file(scored, tmp_path, change, redigest, match):
    _, docs, _, trial, _, _ = scored
    copy = tmp_path / "results"
    path = result_path(trial, copy)
    path.parent.mkdir(parents=True)
    path.write_bytes(result_path(trial, docs / "study" / "trials").read_bytes())
    _forge(path, change, redigest)
    with pytest.raises(CachedResultError, match=match) as error:
        load_result(trial, copy)
    assert str(path) in str(error.value) and "\n" not in str(error.value)


def test_a_damaged_file_is_refused(tmp_path):
    path = tmp_path / "x.json"
    path.write_text('{"format": 2, "key"')
    with pytest.raises(CachedResultError, match=r"x\.json is refused: it is not a readable JSON file"):
        read_result(path)


def test_the_command_line_refuses_a_forged_trial_in_one_line(scored, tmp_path):
    config, docs, _, trial, _, _ = scored
    folder = tmp_path / "docs"
    path = result_path(trial, folder / "study" / "trials")
    path.parent.mkdir(parents=True)
    path.write_bytes(result_path(trial, docs / "study" / "trials").read_bytes())
    _forge(path, _plus_500_no_collision, redigest=True)
    command = [sys.executable, "-m", "agents.cli", "study", "--config", str(config), "--docs", str(folder), "--plan"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.startswith("pa10-gym: error: cached result ") and done.stderr.count("\n") == 1
    assert str(path) in done.stderr


def test_scored_sets_are_cached_so_a_rerun_scores_nothing_again(scored):
    _, docs, work, trial, result, _ = scored
    path = result_path(trial, docs / "study" / "trials")
    saved = path.read_bytes()
    path.unlink()  # as if the trial had been killed after scoring, before writing its result
    lines: list[str] = []
    again = run_trial(trial, docs / "study" / "trials", work, log=lines.append)
    assert not any("scored" in line for line in lines)
    assert again["suites"] == result["suites"]
    path.write_bytes(saved)


# ---------------------------------------------------------------------------------------------- wall-time ledger
def test_a_killed_attempt_keeps_its_wall_time(tmp_path):
    ledger = tmp_path / "ledger.json"
    script = textwrap.dedent(
        f"""
        import time
        from agents.study.trials import WallLedger
        with WallLedger({str(ledger)!r}, heartbeat_s=0.2):
            time.sleep(600)
        """
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen([sys.executable, "-c", script], env=env, start_new_session=True)
    deadline = time.time() + 240
    try:
        while time.time() < deadline:
            attempts = read_ledger(ledger) if ledger.is_file() else []
            if attempts and attempts[-1]["wall_time_s"] >= 1.0:
                break
            time.sleep(0.1)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    attempts = read_ledger(ledger)
    assert len(attempts) == 1 and attempts[0]["finished"] is False and attempts[0]["wall_time_s"] >= 1.0
    with WallLedger(ledger, heartbeat_s=0.05):
        time.sleep(0.3)
    attempts = read_ledger(ledger)
    assert len(attempts) == 2 and attempts[1]["finished"] is True and attempts[1]["wall_time_s"] >= 0.3
    assert attempts[0]["wall_time_s"] >= 1.0  # the killed attempt is kept beside the new one


def test_a_ledger_that_is_not_one_is_refused(tmp_path):
    path = tmp_path / "ledger.json"
    path.write_text(json.dumps({"attempts": [{"wall_time_s": -1}]}))
    with pytest.raises(CachedResultError, match=r"ledger\.json is refused"):
        read_ledger(path)


# ---------------------------------------------------------------------------------------------- --commit
def test_a_result_is_committed_alone(tmp_path):
    from agents.study.runner import check_git_folder, commit_result
    from pa10_gym.files import OutputError

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(tmp_path), *args], capture_output=True, text=True, check=True).stdout

    with pytest.raises(OutputError, match="inside a git work tree"):
        check_git_folder(tmp_path)
    git("init", "-q")
    git("config", "user.email", "study@example.invalid")
    git("config", "user.name", "study")
    check_git_folder(tmp_path)
    (tmp_path / "other.txt").write_text("staged, not the study's\n")
    git("add", "other.txt")
    result = tmp_path / "docs" / "study" / "trials" / "dann" / "seed-0-abc.json"
    result.parent.mkdir(parents=True)
    result.write_text("{}\n")
    commit_result(result, "study tiny: trial dann/seed-0")
    assert git("log", "--format=%s").strip() == "study tiny: trial dann/seed-0"
    assert git("show", "--name-only", "--format=").split() == ["docs/study/trials/dann/seed-0-abc.json"]
    assert git("diff", "--cached", "--name-only").split() == ["other.txt"]  # still staged, not committed


def test_every_file_left_out_of_the_code_hash_exists_and_a_scoring_file_is_in_it():
    """A stale entry of ``PRESENTATION`` would hide nothing; a renamed scoring file must stay hashed."""
    from agents.study.trials import PRESENTATION

    missing = [name for name in PRESENTATION if not (ROOT / name).is_file()]
    assert missing == []
    assert "pa10_gym/scoring.py" not in PRESENTATION and "pa10_gym/reward.py" not in PRESENTATION
