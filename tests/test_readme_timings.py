"""The README's timings: the block benchmarks/readme_timings.py writes, and that it is the committed measurement."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from repo_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]
timings = load_script("benchmarks/readme_timings.py")

RESULT = {
    "command": "python benchmarks/readme_timings.py --tests",
    "machine": "a CPU, 2 logical CPUs",
    "reproduce_first": {"wall_s": 61.0, "cpu_s": 70.2, "load_before": [0.5], "load_after": [1.5]},
    "reproduce_cached": {"wall_s": 14.4, "cpu_s": 15.0, "load_before": [1.0], "load_after": [1.0]},
    "tests": {"wall_s": 240.0, "cpu_s": 420.0, "load_before": [0.1], "load_after": [2.0], "machine": "a CPU"},
}


def test_the_block_states_each_time_with_its_load_and_machine():
    block = timings.readme_block(RESULT)
    assert block.startswith(timings.START) and block.endswith(timings.END)
    assert "61 s wall, 70 s CPU (load 0.5 -> 1.5)" in block and "14 s wall, 15 s CPU" in block
    assert "4.0 min wall, 7.0 min CPU" in block and "a CPU, 2 logical CPUs" in block


def test_the_block_is_replaced_once_and_missing_markers_are_refused():
    text = f"before\n{timings.START}\nold\n{timings.END}\nafter\n"
    assert timings.replace_block(text, "NEW") == "before\nNEW\nafter\n"
    with pytest.raises(SystemExit, match="must hold"):
        timings.replace_block("no markers here", "NEW")
    with pytest.raises(SystemExit, match="must hold"):
        timings.replace_block(text + text, "NEW")


def test_the_readme_shows_the_committed_measurement():
    """The README's block is what the command wrote from docs/results/readme-timings.json (nobody edited it)."""
    result = json.loads((ROOT / "docs" / "results" / "readme-timings.json").read_text())
    readme = (ROOT / "README.md").read_text()
    assert timings.readme_block(result) in readme
    assert result["reproduce_first"]["wall_s"] > result["reproduce_cached"]["wall_s"] > 0
