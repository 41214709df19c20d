"""Training rates of the named agents, for the budgets of ``configs/study.toml``.

Trains each ``NAME:STEPS`` pair given on the command line with its table configuration
(:meth:`agents.config.TrainConfig.for_agent`), one validation episode at the end, and prints the
env steps per second of the whole run. Run two of these side by side to measure the rates of two
study trials sharing the 2-core machine::

    python benchmarks/study_rates.py ppo:16384 ppo-residual:16384 ppo-lagrangian:16384 ppo-bc:16384
    python benchmarks/study_rates.py bc:16000 dagger:16000 sac-residual:7000
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

from agents.config import TrainConfig
from agents.training.loop import train


def main(pairs: list[str]) -> None:
    """Train each ``NAME:STEPS`` of ``pairs`` in a temporary folder and print its rate."""
    root = Path(tempfile.mkdtemp(prefix="study-rates-"))
    try:
        for pair in pairs:
            name, steps = pair.split(":")
            config = TrainConfig.for_agent(
                name, total_steps=int(steps), out=str(root / name), eval_every=0, eval_episodes=1, progress_bar=False
            )
            start = time.time()
            train(config)
            wall = time.time() - start
            print(f"{name}: {int(steps)} env steps in {wall:.1f} s, {int(steps) / wall:.0f} steps/s", flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main(sys.argv[1:])
