"""Soak: many random steps over every id, single and batched; counts errors, NaNs and peak memory.

    python benchmarks/soak.py [--steps 1000000] [--num-envs 64] [--seed 0]

``--steps`` is the total over all ids, split evenly between single envs and vector envs (env-steps).
Actions are drawn from [-1.5, 1.5] so clipping is exercised too. Exits non-zero if any error or
non-finite value was seen.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class SoakReport:
    """Counts of one soak run."""

    steps: int = 0
    episodes: int = 0
    errors: int = 0
    first_errors: list[str] = field(default_factory=list)  # the first five tracebacks of the errors
    non_finite: int = 0
    collisions: int = 0
    joint_limit_hits: int = 0
    peak_memory_mb: float = 0.0
    seconds: float = 0.0


def _count_non_finite(*values) -> int:
    return sum(int(np.size(v) - np.count_nonzero(np.isfinite(v))) for v in values)


def soak_single(env_id: str, steps: int, seed: int, report: SoakReport) -> None:
    """Random steps on one single env."""
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        try:
            obs, reward, terminated, truncated, info = env.step(rng.uniform(-1.5, 1.5, 7).astype(np.float32))
            report.non_finite += _count_non_finite(obs, reward, info["tracking_error"])
            report.collisions += int(info["collision"])
            report.joint_limit_hits += int(info["joint_limit_hit"])
            if terminated or truncated:
                report.episodes += 1
                obs, _ = env.reset()
        except Exception:
            report.errors += 1
            if len(report.first_errors) < 5:
                report.first_errors.append(traceback.format_exc(limit=3))
            obs, _ = env.reset()
        report.steps += 1


def soak_vector(env_id: str, env_steps: int, num_envs: int, seed: int, report: SoakReport) -> None:
    """Random steps on one vector env."""
    vec = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    rng = np.random.default_rng(seed)
    vec.reset(seed=seed)
    for _ in range(max(1, env_steps // num_envs)):
        try:
            obs, rewards, terminated, truncated, infos = vec.step(
                rng.uniform(-1.5, 1.5, (num_envs, 7)).astype(np.float32)
            )
            report.non_finite += _count_non_finite(obs, rewards, infos["tracking_error"])
            report.collisions += int(np.sum(infos["collision"]))
            report.joint_limit_hits += int(np.sum(infos["joint_limit_hit"]))
            report.episodes += int(np.sum(terminated | truncated))
        except Exception:
            report.errors += 1
            if len(report.first_errors) < 5:
                report.first_errors.append(traceback.format_exc(limit=3))
            vec.reset()
        report.steps += num_envs


def run_soak(steps: int, num_envs: int, seed: int) -> SoakReport:
    """Split ``steps`` over every id, half single and half batched."""
    import pa10_gym

    report = SoakReport()
    t0 = time.perf_counter()
    share = max(1, steps // (2 * len(pa10_gym.ENV_IDS)))
    for i, env_id in enumerate(pa10_gym.ENV_IDS):
        soak_single(env_id, share, seed + i, report)
        soak_vector(env_id, share, num_envs, seed + i, report)
    report.seconds = time.perf_counter() - t0
    report.peak_memory_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return report


def main(argv: list[str] | None = None) -> int:
    """Run the soak and print its report as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="total env-steps over all ids")
    parser.add_argument("--num-envs", type=int, default=64, help="batch size of the vector envs")
    parser.add_argument("--seed", type=int, default=0, help="base seed")
    args = parser.parse_args(argv)
    report = run_soak(args.steps, args.num_envs, args.seed)
    print(json.dumps(asdict(report), indent=2))
    return 0 if report.errors == 0 and report.non_finite == 0 else 1


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
