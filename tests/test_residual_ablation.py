"""``scripts/residual_ablation.py``: the ablation trains, scores, caches and writes its document."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from repo_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]


def _script():
    return load_script("scripts/residual_ablation.py", "residual_ablation")


def test_a_tiny_ablation_writes_paired_results_and_reruns_from_its_cache(tmp_path, capsys):
    ablation = _script()
    args = ["--scales", "0.1", "--seeds", "0", "--steps", "128", "--episodes", "2", "--reps", "100"]
    args += ["--out", str(tmp_path / "runs"), "--docs", str(tmp_path / "docs")]
    assert ablation.main(args) == 0
    summary = json.loads((tmp_path / "docs" / "residual-ablation.json").read_text())
    settings = summary["settings"]
    assert [(s["scale"], s["observe_base_action"]) for s in settings] == [(0.1, False), (0.1, True)]
    cached = sorted((tmp_path / "docs" / "scores").glob("scale-*.json"))
    assert len(cached) == 2
    (dann,) = (tmp_path / "docs" / "scores").glob("dann-*.json")
    base = json.loads(dann.read_text())["suites"]
    base_returns = base["random"]["episode_return"] + base["moving"]["episode_return"]
    assert np.isclose(summary["base"]["overall"]["return_mean"], np.mean(base_returns))
    for setting in settings:
        run = json.loads(
            next(
                p for p in cached if f"observe-{'on' if setting['observe_base_action'] else 'off'}" in p.name
            ).read_text()
        )
        returns = run["suites"]["random"]["episode_return"] + run["suites"]["moving"]["episode_return"]
        paired = np.mean(np.asarray(returns) - np.asarray(base_returns))
        assert np.isclose(setting["paired_vs_base"]["return_mean"], paired)
        lo, hi = setting["paired_vs_base"]["return_ci"]
        assert lo <= paired <= hi
    document = (tmp_path / "docs" / "residual-ablation.md").read_text()
    assert "DANN alone (the base)" in document and "Chosen: scale 0.1" in document
    capsys.readouterr()
    assert ablation.main(args) == 0  # a rerun trains nothing
    assert capsys.readouterr().out.count("cached in") == 2


def test_bad_arguments_are_one_line_errors(tmp_path, capsys):
    ablation = _script()
    assert ablation.main(["--scales", "0", "--docs", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--scales must lie in (0, 1], got [0.0]" in err
