"""The times the README states, measured: the reproduction (first run, compiling, and cached) and the test suite.

    python benchmarks/readme_timings.py [--tests] [--out docs/results/readme-timings.json] [--readme README.md]

Each command runs in a fresh process, as a user runs it:

- ``pa10-gym reproduce --out TMP`` with an empty numba cache (``NUMBA_CACHE_DIR`` a new folder: the
  first run after an install, which compiles the kernels), then again with that cache (every later run);
- with ``--tests``, the README's test command's pytest part (``python -m pytest -n 2``, install excluded).

For each: wall time [s] and the CPU time of the process and its children [s], the load average before and
after, and the machine (CPU, cores, Python). The results go to ``--out`` (JSON) and to the README's block
between ``<!-- readme-timings -->`` and ``<!-- /readme-timings -->``; a README without the markers is an
error (nothing is written). Times vary with the machine's load: the block says what it was.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from pa10_gym.files import write_json, write_text  # noqa: E402

START, END = "<!-- readme-timings -->", "<!-- /readme-timings -->"


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else ``platform.processor()``."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def timed(command: list[str], env: dict[str, str]) -> dict[str, float | list[float]]:
    """Run ``command`` from the repository; its wall and children's CPU time [s], load before and after."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = [round(v, 2) for v in os.getloadavg()]
    start = time.perf_counter()
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        output = (done.stdout + done.stderr)[-3000:]
        raise SystemExit(f"readme_timings: {' '.join(command)} failed ({done.returncode}):\n{output}")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {
        "wall_s": round(wall, 1),
        "cpu_s": round(cpu, 1),
        "load_before": load,
        "load_after": [round(v, 2) for v in os.getloadavg()],
    }


def measure(tests: bool) -> dict:
    """Every timing of the README."""
    python = sys.executable
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)}
    result: dict = {
        "command": "python benchmarks/readme_timings.py" + (" --tests" if tests else ""),
        "machine": f"{cpu_name()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}, "
        f"{platform.system()} {platform.machine()}",
    }
    with tempfile.TemporaryDirectory() as tmp:
        cache_env = {**env, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba-cache")}
        reproduce = [python, "-m", "agents.cli", "reproduce"]
        result["reproduce_first"] = timed([*reproduce, "--out", str(Path(tmp) / "first")], cache_env)
        result["reproduce_cached"] = timed([*reproduce, "--out", str(Path(tmp) / "cached")], cache_env)
    if tests:
        result["tests"] = timed([python, "-m", "pytest", "-n", "2", "-q", "-p", "no:cacheprovider"], env)
        result["tests"]["machine"] = result["machine"]
    return result


def _load(entry: dict) -> str:
    return f"load {entry['load_before'][0]:.1f} -> {entry['load_after'][0]:.1f}"


def readme_block(result: dict) -> str:
    """The README's timing lines for ``result``."""
    first, cached = result["reproduce_first"], result["reproduce_cached"]
    lines = [
        START,
        f"Measured by `{result['command']}` on {result['machine']}:",
        "",
        f"- `pa10-gym reproduce`, the first run after an install (numba compiles and caches the kernels): "
        f"{first['wall_s']:.0f} s wall, {first['cpu_s']:.0f} s CPU ({_load(first)});",
        f"- every later run (the kernels cached): {cached['wall_s']:.0f} s wall, {cached['cpu_s']:.0f} s CPU "
        f"({_load(cached)}).",
    ]
    if "tests" in result:
        tests = result["tests"]
        lines.append(
            f"- the test suite (`python -m pytest -n 2`, the install excluded): {tests['wall_s'] / 60:.1f} min wall, "
            f"{tests['cpu_s'] / 60:.1f} min CPU ({_load(tests)}; measured with `--tests` on {tests['machine']})."
        )
    lines.append(END)
    return "\n".join(lines)


def replace_block(text: str, block: str) -> str:
    """``text`` with its timing block replaced by ``block``; an error if the markers are not there once."""
    if text.count(START) != 1 or text.count(END) != 1 or text.index(START) > text.index(END):
        raise SystemExit(f"readme_timings: the README must hold {START} ... {END} once")
    head, rest = text.split(START, 1)
    return head + block + rest.split(END, 1)[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tests", action="store_true", help="also time the test suite (minutes)")
    parser.add_argument("--out", default=str(ROOT / "docs" / "results" / "readme-timings.json"), help="JSON result")
    parser.add_argument("--readme", default=str(ROOT / "README.md"), help="the README whose block is rewritten")
    args = parser.parse_args(argv)
    readme = Path(args.readme)
    text = readme.read_text()
    replace_block(text, "")  # the markers are there: checked before anything runs
    result = measure(args.tests)
    if not args.tests:  # keep the last measured test time
        previous = Path(args.out)
        if previous.is_file() and "tests" in json.loads(previous.read_text()):
            result["tests"] = json.loads(previous.read_text())["tests"]
    write_json(Path(args.out), result)
    write_text(readme, replace_block(text, readme_block(result)))
    print(readme_block(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
