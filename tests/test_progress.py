"""Progress bars, the activity line and end-of-run summaries of the long commands."""

from __future__ import annotations

import os
import sys
import time

import pytest

from agents.cli import main
from agents.progress import activity, format_table, print_summary, progress, written_since


def test_progress_yields_every_item_in_order_and_reports_on_stderr(capsys):
    assert list(progress(range(7), description="scoring")) == list(range(7))
    err = capsys.readouterr().err
    assert "scoring" in err and "7/7" in err


def test_progress_without_tqdm_prints_plain_lines(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "tqdm", None)  # import tqdm now raises ImportError
    assert list(progress(iter("abcd"), total=4, description="runs", unit="run")) == list("abcd")
    lines = capsys.readouterr().err.splitlines()
    assert lines[-1].startswith("runs: 4/4 runs, ") and len(lines) == 4


def test_activity_shows_heartbeats_and_the_elapsed_time(capsys):
    with activity("reproducing", heartbeat=0.05):
        time.sleep(0.3)
    lines = capsys.readouterr().err.splitlines()
    assert all(line.startswith("reproducing: ") for line in lines) and len(lines) >= 3
    assert any(line.endswith(" s") and "done" not in line for line in lines[:-1])
    assert lines[-1].startswith("reproducing: done in ")


def test_a_step_refused_at_once_leaves_nothing_on_stderr(capsys):
    """The CLI's one-line error is then the only line on stderr."""
    with pytest.raises(RuntimeError, match="boom"), activity("step", heartbeat=10):
        raise RuntimeError("boom")
    assert capsys.readouterr().err == ""


def test_table_columns_are_aligned_and_numbers_short():
    text = format_table(("policy", "return"), [("dann", -1.61234567), ("zero", -1234.5), ("ppo", 3)])
    header, rule, *rows = text.splitlines()
    assert header.index("return") == rows[0].index("-1.612") == rows[1].index("-1234") == rows[2].index("3")
    assert set(rule.replace(" ", "")) == {"-"}


def test_a_row_of_the_wrong_length_is_a_clear_error():
    with pytest.raises(ValueError, match=r"every row must have 2 cells \(one per column\), got 1"):
        format_table(("a", "b"), [("x",)])


def test_summary_lists_the_table_and_the_written_paths(capsys, tmp_path):
    print_summary("run", ("k", "v"), [("x", 1.0)], [tmp_path / "a.csv", tmp_path / "b.json"])
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "run" and out[1].split() == ["k", "v"] and out[3].split() == ["x", "1"]
    assert out[4:] == ["wrote:", f"  {tmp_path / 'a.csv'}", f"  {tmp_path / 'b.json'}"]


def test_written_since_finds_only_files_changed_after_the_start(tmp_path):
    old = tmp_path / "old.txt"
    old.write_text("x")
    os.utime(old, (time.time() - 100, time.time() - 100))
    start = time.time()
    (tmp_path / "sub").mkdir()
    new = tmp_path / "sub" / "new.txt"
    new.write_text("y")
    assert written_since([tmp_path, tmp_path / "missing"], start) == [new]


def test_evaluate_ends_with_its_summary_table_and_paths(tmp_path, capsys):
    args = ["evaluate", "--policy", "zero", "--suite", "paper", "--episodes", "2", "--out", str(tmp_path)]
    assert main(args) == 0
    captured = capsys.readouterr()
    assert "zero on paper" in captured.err and "2/2" in captured.err  # the progress bar
    lines = captured.out.splitlines()
    assert lines[-3:] == ["wrote:", f"  {tmp_path / 'episodes.csv'}", f"  {tmp_path / 'summary.json'}"]
    assert any(line.split()[:1] == ["max_tracking_error"] for line in lines)
