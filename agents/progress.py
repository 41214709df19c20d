"""Progress and end-of-run summaries of the command line's long commands (``reproduce``, ``evaluate``).

Progress goes to stderr, summaries to stdout. tqdm draws the bars and rich the spinner and the
tables when they are installed (both come with the ``rl`` extra); without them, or when stderr is
not a terminal, the same facts are printed as plain lines (a line every ``heartbeat`` seconds
for long phases, so that logs show the run is alive).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

__all__ = ["activity", "format_table", "print_summary", "progress", "written_since"]


def _interactive(stream: TextIO) -> bool:
    return bool(getattr(stream, "isatty", lambda: False)())


def progress(
    iterable: Iterable[Any], total: int | None = None, description: str = "", unit: str = "episode"
) -> Iterator[Any]:
    """Iterate ``iterable`` with a progress bar on stderr (tqdm; a line every 10 % without it)."""
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    try:
        from tqdm import tqdm
    except ImportError:
        yield from _plain_progress(iterable, total, description, unit)
        return
    interactive = _interactive(sys.stderr)
    yield from tqdm(
        iterable,
        total=total,
        desc=description,
        unit=unit,
        file=sys.stderr,
        dynamic_ncols=interactive,
        mininterval=0.2 if interactive else 10.0,
        leave=True,
    )


def _plain_progress(iterable: Iterable[Any], total: int | None, description: str, unit: str) -> Iterator[Any]:
    start, step = time.perf_counter(), max(1, (total or 10) // 10)
    count = 0
    for count, item in enumerate(iterable, start=1):
        yield item
        if count % step == 0 or count == total:
            of = f"/{total}" if total else ""
            print(f"{description}: {count}{of} {unit}s, {time.perf_counter() - start:.0f} s", file=sys.stderr)
    if count == 0:
        print(f"{description}: nothing to do", file=sys.stderr)


@contextmanager
def activity(description: str, heartbeat: float = 10.0) -> Iterator[None]:
    """Show that a long step without countable parts is running: a spinner with the elapsed time.

    On a terminal with rich: a live spinner line on stderr. Otherwise: a line at the start, one
    every ``heartbeat`` seconds [s], and one at the end with the elapsed time.
    """
    start = time.perf_counter()
    try:
        from rich.console import Console
        from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn
    except ImportError:
        Console = None
    if Console is not None and _interactive(sys.stderr):
        columns = (SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn())
        with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
            bar.add_task(description, total=None)
            yield
    else:
        print(f"{description} ...", file=sys.stderr, flush=True)
        done = threading.Event()

        def beat() -> None:
            while not done.wait(heartbeat):
                print(f"{description}: {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)

        thread = threading.Thread(target=beat, daemon=True)
        thread.start()
        try:
            yield
        finally:
            done.set()
            thread.join()
    print(f"{description}: done in {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)


def format_table(columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A plain-text table: columns left-aligned, numbers formatted with 4 significant digits."""
    cells = [[_cell(v) for v in row] for row in rows]
    for row in cells:
        if len(row) != len(columns):
            raise ValueError(f"every row must have {len(columns)} cells (one per column), got {len(row)}: {row}")
    widths = [max(len(str(c)), *(len(row[i]) for row in cells)) for i, c in enumerate(columns)]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(columns, widths, strict=True)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip() for row in cells]
    return "\n".join(lines)


def _cell(value: Any) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}"


def print_summary(
    title: str,
    columns: Sequence[str],
    rows: Sequence[Sequence[Any]],
    paths: Iterable[str | Path] = (),
    file: TextIO | None = None,
) -> None:
    """Print a titled summary table and then the paths written (one per line), to stdout by default.

    Args:
        title: a line above the table.
        columns: column headers (none: only the title and the paths).
        rows: one sequence of cells per row, each as long as ``columns``.
        paths: files or folders written by the command.
        file: where to print (default ``sys.stdout``).
    """
    out = sys.stdout if file is None else file
    table = format_table(columns, rows) if columns else ""  # validates the rows either way
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:
        Console = None
    if not columns:
        print(title, file=out)
    elif Console is not None and _interactive(out):
        rich_table = Table(title=title, title_justify="left")
        for column in columns:
            rich_table.add_column(str(column))
        for row in rows:
            rich_table.add_row(*(_cell(v) for v in row))
        Console(file=out).print(rich_table)
    else:
        print(title, file=out)
        print(table, file=out)
    paths = [str(p) for p in paths]
    if paths:
        print("wrote:", file=out)
        for path in paths:
            print(f"  {path}", file=out)
    out.flush()


def written_since(folders: Iterable[str | Path], start: float) -> list[Path]:
    """Files under ``folders`` modified at or after ``start`` (a ``time.time()`` value [s]), sorted."""
    found: set[Path] = set()
    for folder in folders:
        folder = Path(folder)
        if folder.is_dir():
            found.update(p for p in folder.rglob("*") if p.is_file() and p.stat().st_mtime >= start - 1e-3)
    return sorted(found)
