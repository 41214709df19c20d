"""Whether the batched kernels run on one thread or on several, chosen at run time.

Every batched kernel (the env's step, :func:`pa10_gym.compiled_step.step_envs`, and the annealing
network's policy, :func:`baselines.compiled_qp.annealing_policy`) has a threaded twin compiled with
``parallel=True`` (a ``prange`` over the batch, the same arithmetic per env, so the same results).
Which one runs is the thread mode, set by the environment variable ``PA10_GYM_THREADS`` or
:func:`set_thread_mode`:

- ``"serial"`` (the default): one thread. Threads did not pay on the machines this project was
  measured on (two cores shared with other jobs; ``BENCHMARKS.md``), and the threaded kernels cost
  their own compilation on first use.
- ``"auto"``: batches of at least :data:`MIN_THREADED_BATCH` envs time both kernels on their own
  calls (wall time, a few calls each) and keep the faster; the comparison is made again every
  :data:`PROBE_INTERVAL` calls, so a machine that becomes loaded goes back to one thread.
- ``"threads"``: the threaded kernel for every batch of at least :data:`MIN_THREADED_BATCH` envs.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from typing import Any

from pa10_gym.errors import ConfigurationError

__all__ = [
    "MIN_THREADED_BATCH",
    "PROBE_CALLS",
    "PROBE_INTERVAL",
    "THREAD_MODES",
    "KernelChoice",
    "set_thread_mode",
    "thread_mode",
]

#: The thread modes (module docstring).
THREAD_MODES = ("serial", "auto", "threads")
#: Smallest batch that may run on threads: below it a thread's start costs more than its share.
MIN_THREADED_BATCH = 64
#: Timed calls of each kernel per comparison in ``"auto"`` mode.
PROBE_CALLS = 3
#: Calls between two comparisons in ``"auto"`` mode.
PROBE_INTERVAL = 2000

_MODE = ["serial"]


def _checked(mode: object, name: str) -> str:
    if mode not in THREAD_MODES:
        raise ConfigurationError(f"{name} must be one of {THREAD_MODES}, got {mode!r}")
    return str(mode)


def set_thread_mode(mode: str) -> None:
    """Set the thread mode of every batched kernel (one of :data:`THREAD_MODES`)."""
    _MODE[0] = _checked(mode, "thread mode")


def thread_mode() -> str:
    """The thread mode in force."""
    return _MODE[0]


class KernelChoice:
    """Runs a batched kernel or its threaded twin as the thread mode says, timing both in ``"auto"``.

    Args:
        serial: the one-thread kernel.
        threaded: the ``parallel=True`` twin.
        batch: the number of envs each call covers.

    Attributes:
        timings: the wall times [s] of the last comparison, ``{"serial": [...], "threads": [...]}``.
        choice: the kernel ``"auto"`` keeps (``"serial"`` or ``"threads"``), ``None`` before a comparison.
    """

    def __init__(self, serial: Callable[..., Any], threaded: Callable[..., Any], batch: int) -> None:
        self.serial = serial
        self.threaded = threaded
        self.batch = int(batch)
        self.timings: dict[str, list[float]] = {"serial": [], "threads": []}
        self.choice: str | None = None
        self._calls = 0

    def threads(self) -> bool:
        """Whether the next call runs the threaded kernel (the caller passes it per-env scratch)."""
        mode = _MODE[0]
        if mode == "serial" or self.batch < MIN_THREADED_BATCH:
            return False
        if mode == "threads":
            return True
        phase = self._calls % PROBE_INTERVAL
        if phase < 2 * PROBE_CALLS:  # comparing: alternate the two kernels
            return phase % 2 == 1
        return self.choice == "threads"

    def __call__(self, threads: bool, *args: Any) -> Any:
        """Run the kernel :meth:`threads` chose with ``args`` and record its time in ``"auto"`` mode."""
        kernel = self.threaded if threads else self.serial
        if _MODE[0] != "auto" or self.batch < MIN_THREADED_BATCH:
            return kernel(*args)
        phase = self._calls % PROBE_INTERVAL
        self._calls += 1
        if phase >= 2 * PROBE_CALLS:
            return kernel(*args)
        if phase == 0:
            self.timings = {"serial": [], "threads": []}
        start = time.perf_counter()
        out = kernel(*args)
        self.timings["threads" if threads else "serial"].append(time.perf_counter() - start)
        if phase == 2 * PROBE_CALLS - 1:
            serial, threaded = (statistics.median(self.timings[k]) for k in ("serial", "threads"))
            self.choice = "threads" if threaded < serial else "serial"
        return out


set_thread_mode(_checked(os.environ.get("PA10_GYM_THREADS", "serial"), "PA10_GYM_THREADS"))
