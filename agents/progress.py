"""Progress and end-of-run summaries of the command line's long commands.

Progress goes to stderr, summaries to stdout. tqdm draws the bars (with the time left, from the
mean time per item so far) and rich the spinner and the tables when they are installed (both come
with the ``rl`` extra); without them the same facts are printed as plain lines, with the time left
too (and a line every ``heartbeat`` seconds for long steps without countable parts, so that logs
show the run is alive). :func:`progress` counts items (episodes, steps, trials); :func:`phases`
counts the named phases of a run (the reproduction), each announced as it ends.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

__all__ = ["activity", "counter", "eta", "format_table", "phases", "print_summary", "progress", "written_since"]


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


def eta(elapsed: float, done: int, total: int | None) -> str:
    """``"ETA N s"``: the time left [s] if the remaining items take the mean time of the ``done`` ones so far
    (``""`` while nothing is done or the total is unknown)."""
    if not total or done <= 0 or done >= total:
        return ""
    return f", ETA {elapsed / done * (total - done):.0f} s"


def _plain_progress(iterable: Iterable[Any], total: int | None, description: str, unit: str) -> Iterator[Any]:
    start, step = time.perf_counter(), max(1, (total or 10) // 10)
    count = 0
    for count, item in enumerate(iterable, start=1):
        yield item
        if count % step == 0 or count == total:
            of = f"/{total}" if total else ""
            elapsed = time.perf_counter() - start
            print(f"{description}: {count}{of} {unit}s, {elapsed:.0f} s{eta(elapsed, count, total)}", file=sys.stderr)
    if count == 0:
        print(f"{description}: nothing to do", file=sys.stderr)


@contextmanager
def counter(total: int | None, description: str, unit: str = "step") -> Iterator[Callable[[str], None]]:
    """Count the ``total`` items of a loop that is not a Python iterable (an episode's steps, a run's phases):
    the block calls the yielded ``advance(label="")`` as each item ends.

    With tqdm: a bar on stderr, the last label beside it, the time left from the mean item so far.
    Without it: a line every 10 % (every item for ``unit="phase"``), ``"description: k/total units
    (label), T s, ETA E s"``. More calls than ``total`` are counted, not refused.
    """
    start, count = time.perf_counter(), 0
    try:
        from tqdm import tqdm
    except ImportError:
        tqdm = None
    if tqdm is not None:
        interactive = _interactive(sys.stderr)
        every = 0.0 if unit == "phase" else 10.0  # a log line per phase; a line every 10 s for steps
        bar = tqdm(total=total, desc=description, unit=unit, file=sys.stderr, dynamic_ncols=interactive,
                   mininterval=0.2 if interactive else every, leave=True)  # fmt: skip

        def advance(label: str = "") -> None:
            if label:
                bar.set_postfix_str(label, refresh=False)
            bar.update(1)

        try:
            yield advance
        finally:
            bar.close()
        return
    step = 1 if unit == "phase" or not total else max(1, total // 10)

    def plain(label: str = "") -> None:
        nonlocal count
        count += 1
        if count % step and count != total:
            return
        elapsed, of, what = time.perf_counter() - start, f"/{total}" if total else "", f" ({label})" if label else ""
        print(f"{description}: {count}{of} {unit}s{what}, {elapsed:.0f} s{eta(elapsed, count, total)}",
              file=sys.stderr, flush=True)  # fmt: skip

    yield plain


def phases(total: int, description: str):
    """:func:`counter` of the ``total`` named phases of a run (a line per phase in logs)."""
    return counter(total, description, unit="phase")


@contextmanager
def activity(description: str, heartbeat: float = 10.0) -> Iterator[None]:
    """Show that a long step without countable parts is running: a spinner with the elapsed time.

    On a terminal with rich: a live spinner line on stderr. Otherwise: a line every ``heartbeat``
    seconds [s] and one at the end with the elapsed time (none at the start, so that a step refused at
    once leaves only its one-line error on stderr).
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
    widths = [max([len(str(c)), *(len(row[i]) for row in cells)]) for i, c in enumerate(columns)]  # rows may be none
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
