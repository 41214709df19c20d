"""The README's Python examples run as written, in the order a reader meets them.

Every ```python block of README.md runs in one namespace (later blocks use what earlier ones
defined), in a temporary working folder, except a block right after a line
``<!-- not run: REASON -->``; the reason must name the test that runs the same code.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_BLOCK = re.compile(r"(?P<marker><!-- not run: (?P<reason>[^>]*) -->\n)?```python\n(?P<code>.*?)```", re.S)


def readme_blocks(text: str) -> list[tuple[str, str | None]]:
    """``(code, reason not run or None)`` of every Python block of ``text``, in order."""
    return [(m["code"], m["reason"]) for m in _BLOCK.finditer(text)]


def test_the_block_parser_finds_blocks_and_their_not_run_reasons():
    text = "a\n```python\nx = 1\n```\n<!-- not run: slow, see test_x -->\n```python\ny = 2\n```\n```bash\nz\n```\n"
    assert readme_blocks(text) == [("x = 1\n", None), ("y = 2\n", "slow, see test_x")]


def test_every_python_block_of_the_readme_runs(tmp_path, monkeypatch):
    blocks = readme_blocks((ROOT / "README.md").read_text())
    assert len(blocks) >= 5
    skipped = [reason for _, reason in blocks if reason is not None]
    for reason in skipped:  # each skipped block names the test that covers it, and that test exists
        names = re.findall(r"tests/(test_\w+\.py)", reason)
        assert names and all((ROOT / "tests" / name).is_file() for name in names), reason
    assert len(skipped) <= 2
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "readme"}
    for index, (code, reason) in enumerate(blocks):
        if reason is None:
            try:
                exec(compile(code, f"README.md block {index}", "exec"), namespace)
            except Exception as error:  # the failing block's code in the report
                pytest.fail(f"README block {index} failed with {type(error).__name__}: {error}\n{code}")
