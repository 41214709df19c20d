"""One writer per output folder (issue 23, case 6): :func:`pa10_gym.files.output_lock` and every command's use of it.

Before, two ``train --overwrite`` (or two ``tune``) on one folder ran at once and the survivor's
``evaluations.csv`` mixed rows of both runs under a ``complete`` manifest. Now a second writer gets
one line naming the holder and exit status 2; a lock left by a killed writer is taken over.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agents.cli import main
from pa10_gym.files import LOCK, OutputError, output_lock, write_manifest

ROOT = Path(__file__).resolve().parents[1]
PYTHON_ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_second_holder_is_refused_naming_the_first_and_the_lock_goes_with_the_block(tmp_path):
    folder = tmp_path / "out"
    with output_lock(folder, "--out", "pa10-gym evaluate --out out") as held:
        assert held == folder and (folder / LOCK).is_file()
        record = json.loads((folder / LOCK).read_text())
        assert record["pid"] == os.getpid() and record["command"] == "pa10-gym evaluate --out out"
        with pytest.raises(OutputError, match=rf"^--out {folder} is in use by pid {os.getpid()} on .* since .*: "
                           r"pa10-gym evaluate --out out; wait until it ends, or choose another --out$"):  # fmt: skip
            with output_lock(folder, "--out"):
                pass
        write_manifest(folder, status="complete", command="x")
        assert [f["path"] for f in json.loads((folder / "manifest.json").read_text())["files"]] == []  # not listed
    assert not (folder / LOCK).exists()
    with output_lock(folder):  # free again
        pass
    with pytest.raises(RuntimeError, match="inside"), output_lock(folder):
        raise RuntimeError("inside")
    assert not (folder / LOCK).exists()  # released on an error too
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="must be a folder, got the existing file"), output_lock(tmp_path / "file"):
        pass


_HOLD = """
import sys, time
from pa10_gym.files import output_lock
with output_lock(sys.argv[1], "--out", "holder"):
    print("held", flush=True)
    time.sleep(600)
"""


def test_a_lock_left_by_a_killed_writer_is_taken_over(tmp_path):
    folder = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(folder)], stdout=subprocess.PIPE, text=True,
                              env=PYTHON_ENV, cwd=ROOT)  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputError, match=rf"in use by pid {holder.pid} .*: holder;"):  # another process
            with output_lock(folder, "--out"):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
    assert json.loads((folder / LOCK).read_text())["pid"] == holder.pid  # the dead writer's file stays
    with output_lock(folder, "--out", "next"):  # stale: its flock died with its process
        assert json.loads((folder / LOCK).read_text())["pid"] == os.getpid()
    (folder / LOCK).write_text("not json")  # a damaged, unheld lock file is stale as well
    with output_lock(folder):
        pass


COMMANDS = {
    "train": ["train", "--total-steps", "16", "--n-envs", "1", "--eval-every", "0", "--no-progress-bar"],
    "train --overwrite": ["train", "--total-steps", "16", "--n-envs", "1", "--overwrite", "--no-progress-bar"],
    "evaluate": ["evaluate", "--policy", "zero", "--episodes", "1"],
    "rollout": ["rollout", "--max-steps", "2"],
    "reproduce": ["reproduce", "--quick"],
    "tune": ["tune", "--agent", "dann", "--trials", "1", "--eval-episodes", "1"],
}


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_refuses_a_folder_another_writer_holds_and_changes_nothing(tmp_path, capsys, command):
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "evaluations.csv").write_text("timesteps\n1\n")  # the holder's files
    before = _snapshot(folder)
    with output_lock(folder, "--out", "the first writer"):
        assert main([*COMMANDS[command], "--out", str(folder)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("pa10-gym: error: ")
        assert f"{folder} is in use by pid {os.getpid()}" in err and "the first writer" in err
        assert {k: v for k, v in _snapshot(folder).items() if k != LOCK} == before


def test_reproduce_locks_its_docs_folder_too(tmp_path, capsys):
    docs = tmp_path / "docs"
    with output_lock(docs, "--docs", "another reproduction"):
        assert main(["reproduce", "--quick", "--out", str(tmp_path / "out"), "--docs", str(docs)]) == 2
    assert "--docs" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_two_trainings_of_one_folder_at_once_the_second_is_refused_and_the_first_is_whole(tmp_path):
    """As the issue ran it: two ``train --overwrite`` processes on one folder."""
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "agents.cli", "train", "--total-steps", "2048", "--n-envs", "2", "--eval-every",
            "512", "--eval-episodes", "1", "--no-progress-bar", "--overwrite", "--out", str(out)]  # fmt: skip
    first = subprocess.Popen(argv, env=PYTHON_ENV, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (out / LOCK).exists() or not (out / LOCK).read_text():
        assert time.time() < deadline and first.poll() is None, first.stderr and first.stderr.read()
        time.sleep(0.05)
    second = subprocess.run(argv, env=PYTHON_ENV, cwd=ROOT, capture_output=True, text=True, timeout=300)
    _, stderr = first.communicate(timeout=600)
    assert first.returncode == 0, stderr
    assert second.returncode == 2 and second.stderr.count("\n") == 1
    assert f"pa10-gym: error: out {out} is in use by pid {first.pid}" in second.stderr
    rows = (out / "evaluations.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == [512, 1024, 1536, 2048]  # one run's rows, each once
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and not (out / LOCK).exists()
