"""``agents.comparison``: the document is written from the computed results alone."""

from __future__ import annotations

import numpy as np

from agents.comparison.compute import ComparisonResults, TrainingRecord
from agents.comparison.config import AgentSpec, ComparisonConfig
from agents.comparison.document import render_document, table, verdicts
from agents.evaluation import METRIC_NAMES


def _summary(ret: float, collisions: float, clipped: float) -> dict:
    stats = {name: {"mean": 0.001, "std": 0.0, "worst": 0.001} for name in METRIC_NAMES}
    stats["episode_return"] = {"mean": ret, "std": 2.0, "worst": ret - 1.0}
    stats["collision_rate"] = {"mean": collisions, "std": 0.0, "worst": collisions}
    stats["actions_clipped"] = {"mean": clipped, "std": 0.0, "worst": clipped}
    return {"episodes": 2, "first_seed": 7, "summary": stats, "wall_time_s": 30.0}


def test_document_and_verdicts_come_from_the_results_without_reading_run_folders(tmp_path):
    config = ComparisonConfig(
        agents=(AgentSpec("ppo", "scratch", 1000),),
        controllers=("dann",),
        suites=("random",),
        episodes=2,
        test_seed=7,
        runs=str(tmp_path / "absent"),
        command="pa10-gym compare --no-train",
    )
    results = ComparisonResults(
        scores={"dann": {"random": _summary(-10.0, 0.0, 3.5)}, "ppo-scratch": {"random": _summary(-11.0, 0.5, 0.0)}},
        references={},
        paired_returns={("ppo-scratch", "random"): np.array([1.0, -3.0])},
        training=(TrainingRecord("ppo-scratch", 1024, 120.0),),
        curves={"ppo-scratch": []},
        wall_time_s=90.0,
    )
    (line,) = verdicts(config, results)
    assert line.startswith("- ppo-scratch on random: mean return -11.0 vs DANN -10.0, paired difference -1.0 ± 2.0")
    assert "better in 1 of 2 scenarios; collision rate 0.50 vs 0.00 (more)" in line
    rows = table(results.scores, "random").splitlines()
    assert "clipped action entries" in rows[0]
    assert rows[2].startswith("| dann | -10.0 ± 2.0 |") and "| 3.5 |" in rows[2]
    text = render_document(config, results, {"bars": "bars.png"})
    assert "| ppo-scratch | 1024 | 2.0 | 9 |" in text
    assert "Scoring every policy on the suites took 1.0 min; this invocation of" in text
    assert "`compare` took 1.5 min" in text
    assert "pa10-gym compare\n```" in text  # the command from nothing, without --no-train
    assert not (tmp_path / "absent").exists()
