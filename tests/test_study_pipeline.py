"""The smoke study end to end: killed while a training runs and restarted (nothing lost, the killed attempt's
training time kept), rerun from its cache (the same numbers), and run on a Ray cluster started for the test
(``ray start --head`` in a temporary folder, stopped afterwards) with the same results as the local run."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from agents.study.config import load_study_config
from agents.study.trials import read_ledger, result_path, study_trials
from pa10_gym.files import OutputError

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "study-smoke.toml"
#: Seconds a run of the smoke study may take on a loaded 2-core machine.
RUN_TIMEOUT = 1500
#: study.json's values and the keys of their intervals.
INTERVALS = {
    "return_mean": "return_mean_ci",
    "return_iqm": "return_ci",
    "return_cvar10": "return_cvar10_ci",
    "collision_rate": "collision_ci",
    "success_rate": "success_ci",
    "cost_mean": "cost_ci",
}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    return env


def _command(out: Path, docs: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "agents.cli", "study", "--config", str(SMOKE), "--out", str(out), "--docs",
            str(docs), *extra]  # fmt: skip


def _run(command: list[str]) -> subprocess.CompletedProcess:
    done = subprocess.run(command, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=RUN_TIMEOUT)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:]
    return done


def _ledger(out: Path, trial) -> Path:
    return out / "attempts" / Path(*trial.parts) / f"seed-{trial.seed}-{trial.train_key}.json"


def _running_attempts(out: Path, trials, results: Path) -> list:
    """The learned trials without a result whose training has run >= 3 s in an unfinished attempt."""
    found = []
    for trial in trials:
        ledger = _ledger(out, trial)
        if result_path(trial, results).is_file() or not ledger.is_file():
            continue
        attempts = read_ledger(ledger)  # written atomically: never half a file
        if attempts and not attempts[-1]["finished"] and attempts[-1]["wall_time_s"] >= 3.0:
            found.append(trial)
    return found


def _comparable(result: dict) -> dict:
    """What must be equal between two runs of a trial: every score, and the training's steps and curve returns."""
    training = result["training"]
    return {
        "suites": {k: {**v, "wall_time_s": None} for k, v in result["suites"].items()},
        "validation": {k: {**v, "wall_time_s": None} for k, v in (result["validation"] or {}).items()},
        "training": None
        if training is None
        else {"timesteps": training["timesteps"], "returns": training["curve"].get("return_mean")},
    }


def test_a_study_never_replaces_another_studys_document(tmp_path):
    from agents.study.document import TITLE, documented_study
    from agents.study.runner import check_docs_folder, run_study

    published = load_study_config(ROOT / "configs" / "study.toml")
    assert documented_study(ROOT / "docs" / "results" / "comparison.md") == published.name  # the folder is guarded
    smoke = load_study_config(SMOKE)
    docs = tmp_path / "docs"
    docs.mkdir()
    check_docs_folder(smoke, docs)  # an empty folder takes any study
    (docs / "comparison.md").write_text(TITLE.format(name=published.name) + "\n\nthe published numbers\n")
    with pytest.raises(OutputError, match=r"holds the document of study 'published'; study 'smoke' must not"):
        run_study(smoke, tmp_path / "out", docs)  # refused before any trial runs
    assert sorted(p.name for p in docs.iterdir()) == ["comparison.md"]
    (docs / "comparison.md").write_text("# Controllers and learned agents\n")
    with pytest.raises(OutputError, match=r"a comparison\.md that no study wrote"):
        check_docs_folder(smoke, docs)
    (docs / "comparison.md").write_text(TITLE.format(name="smoke") + "\n")
    check_docs_folder(smoke, docs)  # its own document: a rerun writes it again


def _killed_and_restarted(root: Path):
    """The smoke study run locally: killed while a training runs, then run to the end.

    Returns:
        ``(out, docs, {result path: (bytes, mtime) of the results finished before the kill}, interrupted trials)``.
    """
    root.mkdir(parents=True, exist_ok=True)
    out, docs = root / "out", root / "docs"
    results = docs / "study" / "trials"
    trials = [t for t in study_trials(load_study_config(SMOKE)) if t.kind == "learned"]
    log = (root / "first.log").open("w")
    first = subprocess.Popen(_command(out, docs), cwd=ROOT, env=_env(), stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)  # fmt: skip
    deadline = time.time() + RUN_TIMEOUT
    try:
        while time.time() < deadline and first.poll() is None:
            if list(results.rglob("*.json")) and _running_attempts(out, trials, results):
                break
            time.sleep(0.5)
        assert first.poll() is None, "the first run ended before it could be killed"
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()
    interrupted = _running_attempts(out, trials, results)
    assert interrupted, "no training was running at the kill"
    finished = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in results.rglob("*.json")}
    assert finished
    second = _run(_command(out, docs))
    assert f"{len(finished)} cached" in second.stdout
    return out, docs, finished, interrupted


def _check_nothing_lost(docs: Path, finished: dict, interrupted: list) -> None:
    """Nothing finished was run again; the killed training's attempt is kept; study.json's numbers are whole."""
    for path, (content, mtime) in finished.items():  # nothing finished was run again
        assert path.read_bytes() == content and path.stat().st_mtime_ns == mtime
    config = load_study_config(SMOKE)
    trials = study_trials(config)
    assert all(result_path(t, docs / "study" / "trials").is_file() for t in trials)
    for trial in interrupted:
        training = json.loads(result_path(trial, docs / "study" / "trials").read_text())["training"]
        attempts = training["attempts"]
        assert attempts[0]["finished"] is False and attempts[0]["wall_time_s"] >= 3.0, (
            attempts
        )  # the killed attempt, kept
        assert attempts[-1]["finished"] is True and len(attempts) >= 2, attempts
        assert training["wall_time_s"] == pytest.approx(sum(a["wall_time_s"] for a in attempts))
        # the trainer's own record knows only the attempt that finished; the study's counts the killed one too
        assert training["wall_time_s"] >= training["trainer_wall_time_s"] + attempts[0]["wall_time_s"] - 1e-6
    study = json.loads((docs / "study.json").read_text())
    assert set(study) == {"study", "agents", "parity", "sweeps"}
    for policy in config.policies:
        entry = study["agents"][policy.name]
        assert entry["seeds"] == list(policy.seeds)
        for suite in config.scored_on(policy):
            row = entry["suites"][suite]
            assert row["episodes"] == dict(config.suites)[suite] * len(policy.seeds)
            for name, ci in INTERVALS.items():
                assert row[ci][0] <= row[name] <= row[ci][1], (policy.name, suite, name)
        if policy.learned:
            assert entry["budget_steps"] == policy.total_steps and entry["budget_wall_s"] > 0
    interrupted_names = {t.policy for t in interrupted}
    assert sum(study["agents"][n]["interrupted_attempts"] for n in interrupted_names) >= len(interrupted)
    document = (docs / "comparison.md").read_text()
    for figure in ("score_norm.png", "paired_diff.png", "learning_curves.png", "sweeps.png"):
        assert (docs / "study" / figure).stat().st_size > 0 and f"study/{figure}" in document
    assert "## The answer" in document and "pa10-gym study --config" in document


def _check_rerun(out: Path, docs: Path) -> None:
    """A rerun reads everything from the cache and writes the same numbers."""
    before = (docs / "study.json").read_bytes()
    third = _run(_command(out, docs))
    assert "0 to run" in third.stdout and "Ray" not in third.stdout
    assert (docs / "study.json").read_bytes() == before


# ---------------------------------------------------------------------------------------------- a Ray cluster
def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _stop(head: subprocess.Popen, temp: Path) -> None:
    """Stop the cluster ``ray start --block`` runs: SIGTERM to it, then SIGKILL to what is left of its processes."""
    import psutil

    if head.poll() is None:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=90)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()
    for process in psutil.process_iter(["pid", "cmdline"]):  # the cluster's processes name its temp folder
        try:
            if str(temp) in " ".join(process.info["cmdline"] or []):
                process.kill()
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue


def _check_cluster_run(local_docs: Path, tmp_path: Path) -> None:
    """The smoke study through ``--address`` on a cluster started here: its trials ran there, with the local results."""
    temp = Path(tempfile.mkdtemp(prefix="ray-", dir="/tmp"))  # short: Ray's socket paths must stay short
    port = _free_port()
    ray = Path(sys.executable).with_name("ray")
    head = subprocess.Popen(
        [str(ray), "start", "--head", f"--port={port}", "--num-cpus=2", f"--temp-dir={temp}",
         "--include-dashboard=false", "--disable-usage-stats", "--block"],
        cwd=ROOT, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.time() + 300
        while time.time() < deadline:
            assert head.poll() is None, "ray start --head ended"
            with socket.socket() as probe:
                if probe.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.5)
        out, docs = tmp_path / "out", tmp_path / "docs"
        done = _run(_command(out, docs, "--address", f"127.0.0.1:{port}"))
        assert "Started a local Ray instance" not in done.stdout + done.stderr
    finally:
        _stop(head, temp)
        shutil.rmtree(temp, ignore_errors=True)
    trials = study_trials(load_study_config(SMOKE))
    for trial in trials:
        remote = json.loads(result_path(trial, docs / "study" / "trials").read_text())
        local = json.loads(result_path(trial, local_docs / "study" / "trials").read_text())
        assert Path(remote["provenance"]["ray"]["temp_dir"]).resolve().is_relative_to(temp.resolve()), trial.label
        assert not Path(local["provenance"]["ray"]["temp_dir"]).resolve().is_relative_to(temp.resolve())
        assert _comparable(remote) == _comparable(local), trial.label


def test_the_smoke_study_killed_restarted_rerun_and_on_a_ray_cluster(tmp_path):
    """One test, so that the local run is made once (the cluster run is compared with it)."""
    pytest.importorskip("ray", reason="the study runs on Ray Tune: install the 'study' extra")
    out, docs, finished, interrupted = _killed_and_restarted(tmp_path / "local")
    _check_nothing_lost(docs, finished, interrupted)
    _check_rerun(out, docs)
    _check_cluster_run(docs, tmp_path / "cluster")
