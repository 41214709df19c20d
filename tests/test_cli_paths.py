"""Every command from a temporary working folder with a relative ``--out`` (issue 25: ``--out ev`` wrote
``ev/ev/episodes.csv``): the files land under the working folder, the manifest says complete and lists
them, and no lock is left behind."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.cli import main
from pa10_gym import files

TINY_TRAIN = ["--total-steps", "16", "--n-envs", "1", "--eval-every", "0", "--eval-episodes", "1", "--no-progress-bar"]


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Path:
    """A fresh working folder that is not the repository."""
    folder = tmp_path / "work"
    folder.mkdir()
    monkeypatch.chdir(folder)
    return folder


def _complete(folder: Path, expected: set[str]) -> dict:
    """The manifest of ``folder``: complete, listing ``expected`` (relative to the folder), each file there."""
    manifest = json.loads((folder / files.MANIFEST).read_text())
    assert manifest["status"] == "complete"
    listed = {entry["path"] for entry in manifest["files"]}
    assert expected <= listed
    assert all((folder / name).is_file() for name in listed)
    assert not (folder / files.LOCK).exists()
    return manifest


def test_manifest_files_are_relative_to_the_folder_and_outside_ones_refused(workdir):
    (workdir / "ev").mkdir()
    (workdir / "ev" / "a.csv").write_text("x")
    files.write_manifest("ev", status="complete", files=["a.csv", workdir / "ev" / "a.csv"])
    assert [e["path"] for e in json.loads((workdir / "ev" / "manifest.json").read_text())["files"]] == ["a.csv"]
    (workdir / "b.csv").write_text("y")
    for outside in ("../b.csv", workdir / "b.csv"):
        with pytest.raises(files.ConfigurationError, match=r"must lie inside it"):
            files.write_manifest("ev", status="complete", files=[outside])


def test_evaluate_with_a_relative_out(workdir, capsys):
    args = ["evaluate", "--policy", "zero", "--suite", "paper", "--episodes", "1", "--out", "ev"]
    assert main(args) == 0
    _complete(workdir / "ev", {"episodes.csv", "summary.json"})
    assert not (workdir / "ev" / "ev").exists()
    assert "  ev/episodes.csv" in capsys.readouterr().out.splitlines()
    # a nested relative folder and an absolute one too
    assert main([*args[:-1], "a/b/ev"]) == 0
    _complete(workdir / "a" / "b" / "ev", {"episodes.csv", "summary.json"})
    assert main([*args[:-1], str(workdir / "abs")]) == 0
    _complete(workdir / "abs", {"episodes.csv", "summary.json"})


def test_rollout_with_relative_out_and_html(workdir):
    pytest.importorskip("plotly")
    args = ["rollout", "--policy", "zero", "--max-steps", "20", "--out", "ro", "--html", "replays/r.html"]
    assert main(args) == 0
    _complete(workdir / "ro", {"rollout.png", "timeseries.png", "metrics.json"})
    assert (workdir / "replays" / "r.html").stat().st_size > 10_000


def test_train_with_a_relative_out(workdir):
    assert main(["train", *TINY_TRAIN, "--out", "runs/tiny"]) == 0
    _complete(workdir / "runs" / "tiny", {"config.json", "model.zip", "evaluations.csv", "training.json"})
    config = json.loads((workdir / "runs" / "tiny" / "config.json").read_text())
    assert config["out"] == "runs/tiny"
    # the saved agent by a relative path, scored into a relative folder
    assert (
        main(["evaluate", "--policy", "runs/tiny/model.zip", "--suite", "paper", "--episodes", "1", "--out", "e"]) == 0
    )
    _complete(workdir / "e", {"episodes.csv", "summary.json"})


def test_tune_with_a_relative_out(workdir):
    pytest.importorskip("optuna")
    args = ["tune", "--agent", "dann", "--trials", "1", "--startup-trials", "1", "--evaluations", "1"]
    assert main([*args, "--eval-episodes", "1", "--out", "tu"]) == 0
    for name in ("chosen.json", "trials.csv", "best.json", "study.db"):
        assert (workdir / "tu" / name).is_file()
    assert not (workdir / "tu" / files.LOCK).exists()


def test_reproduce_output_logic_with_relative_out_and_docs(workdir, monkeypatch):
    """The reproduction itself takes a minute (tests/test_reproduction.py runs it); here only what the command
    does with its folders: both locked, written and the manifest complete, ``--docs`` equal to ``--out`` too."""
    import baselines.reproduction.experiments as experiments

    seen = []

    def fake(out, docs=None, quick=False, config=None, on_phase=None):
        assert not Path(out).is_absolute() and (Path(out) / files.LOCK).is_file()
        seen.append((Path(out), docs))
        files.write_text(Path(out) / "metrics.json", "{}\n")
        if docs is not None:
            files.write_text(Path(docs) / "paper-reproduction.md", "doc\n")
        for k in range(experiments.phase_count(config)):
            on_phase(f"phase {k}")
        return {"runs": {}, "wall_time_total": 0.0}

    monkeypatch.setattr(experiments, "run_reproduction", fake)
    assert main(["reproduce", "--out", "outputs/reproduction", "--docs", "docs"]) == 0
    _complete(workdir / "outputs" / "reproduction", {"metrics.json"})
    assert (workdir / "docs" / "paper-reproduction.md").is_file() and not (workdir / "docs" / files.LOCK).exists()
    assert main(["reproduce", "--out", "same", "--docs", "./same"]) == 0  # one folder, one lock
    _complete(workdir / "same", {"metrics.json", "paper-reproduction.md"})
    assert [str(out) for out, _ in seen] == ["outputs/reproduction", "same"]


def test_dataset_offline_agent_and_its_evaluation_with_relative_folders(workdir):
    pytest.importorskip("minari")
    pytest.importorskip("torchrl")
    dataset = ["dataset", "--policy", "zero", "--env", "PA10Avoid-v1", "--episodes", "1"]
    assert main([*dataset, "--dataset-id", "pa10/paper-zero-v0", "--out", "datasets"]) == 0
    assert (workdir / "datasets" / "pa10" / "paper-zero-v0" / "data" / "metadata.json").is_file()
    assert not (workdir / "datasets" / files.LOCK).exists()
    offline = ["offline", "--dataset-id", "pa10/paper-zero-v0", "--datasets", "datasets", "--steps", "4"]
    assert main([*offline, "--batch-size", "8", "--out", "runs/td3bc"]) == 0
    _complete(workdir / "runs" / "td3bc", {"policy.npz", "training.json"})
    args = ["evaluate", "--policy", "runs/td3bc/policy.npz", "--suite", "paper-v1", "--episodes", "1", "--out", "ev"]
    assert main(args) == 0
    _complete(workdir / "ev", {"episodes.csv", "summary.json"})


def test_a_relative_out_inside_a_relative_docs_folder_of_a_study_resolves(workdir):
    """The study's own kill-and-restart test runs it from the repository; here from another working folder with
    relative folders: the smallest study (one controller, one episode per suite)."""
    pytest.importorskip("ray")
    pytest.importorskip("rliable")
    (workdir / "tiny.toml").write_text(
        '[study]\nname = "paths"\ndescription = "Relative paths."\nversion = 2\ntraining = "random"\n'
        "seeds = [0]\ntest_seed = 200000000\neval_every = 1024\neval_episodes = 1\nbootstrap_reps = 100\n"
        'reference = "dann"\nanchor = "zero"\nscore_batch = 1\nbudgets = "final"\n\n'
        "[suites]\npaper = 1\nrandom = 1\nmoving = 1\n\n"
        '[training.random]\nsuite = "random"\n\n[controllers]\nnames = ["dann", "zero"]\n'
    )
    assert main(["study", "--config", "tiny.toml", "--out", "runs/study", "--docs", "out/docs"]) == 0
    assert (workdir / "out" / "docs" / "comparison.md").is_file()
    assert (workdir / "out" / "docs" / "study.json").is_file()
    assert (workdir / "runs" / "study").is_dir()
