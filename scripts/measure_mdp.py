"""Measurements behind the v1 MDP's documentation: reward shares, suite difficulty, safe starts, reset cost.

    python scripts/measure_mdp.py [--episodes 100] [--share-episodes 20] [--seed 0]

Runs the annealing network (``dann``) on the paper scenario and on the first scenarios of the
random and moving suites (batched over a vector env), and prints Markdown tables:

- the share of each reward term in the DANN's returns (``|sum of term| / sum over terms``);
- the DANN's scores on random and moving scenarios (how much harder moving obstacles are);
- the smallest starting clearance over 1000 seeds of each random task;
- the cost of drawing 1024 random scenarios in one batch, and of resetting 1024 envs, per env
  (best of three; wall time depends on the machine's load, printed with it).
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import pa10_gym  # noqa: F401  (registers the env ids)
from baselines.policy import make_policy
from pa10_gym.env import DEFAULT_REWARD
from pa10_gym.reward import REWARD_TERMS
from pa10_gym.scoring import METRICS, episode_metrics, run_vector_episodes, summarize
from pa10_gym.tasks import make_task
from pa10_gym.vector_env import PA10AvoidVectorEnv

SUITES = {"paper": "PA10Avoid-v1", "random": "PA10AvoidRandom-v1", "moving": "PA10AvoidMoving-v1"}


def dann_records(env_id: str, seeds: list[int]) -> list:
    """The DANN's first episode on each seed, batched."""
    vec = gym.make_vec(env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point")
    records = run_vector_episodes(vec, make_policy("dann", vec), seeds)
    vec.close()
    return records


def share_table(records_by_suite: dict[str, list], reward) -> str:
    """Per term: mean per episode, share of |return| and share of the loss ``H r_max - return``.

    The loss is what a policy can still gain: the tracking term counts by its deficit
    ``r_max - tracking`` on every step taken, the collision term with the ``r_max`` of every
    step it forfeits, the cost terms as they are.
    """
    lines = [
        "| suite | episodes | mean return | term | mean per episode | share of abs. return | share of loss |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for suite, records in records_by_suite.items():
        totals = {k: sum(float(np.sum(r.reward_terms[k])) for r in records) for k in REWARD_TERMS}
        losses = {k: -v for k, v in totals.items()}
        losses["tracking"] = sum(float(np.sum(reward.max_step_reward - r.reward_terms["tracking"])) for r in records)
        losses["collision"] += sum(reward.max_step_reward * (r.horizon - len(r.rewards)) for r in records)
        scale = sum(abs(v) for v in totals.values())
        loss = sum(losses.values())
        mean_return = np.mean([np.sum(r.rewards) for r in records])
        for i, k in enumerate(REWARD_TERMS):
            head = f"| {suite} | {len(records)} | {mean_return:.1f} " if i == 0 else "| | | "
            lines.append(
                f"{head}| {k} | {totals[k] / len(records):+.2f} | {100 * abs(totals[k]) / scale:.1f} % "
                f"| {100 * losses[k] / loss:.1f} % |"
            )
    return "\n".join(lines)


def difficulty_table(records_by_suite: dict[str, list]) -> str:
    rows = [  # (metric, statistic, digits): names, units and scales from the metric table
        ("danger_time", "mean", 2),
        ("min_clearance", "mean", 1),
        ("min_clearance", "worst", 1),
        ("collision", "rate", 2),
        ("rms_tracking_error", "mean", 2),
        ("success", "rate", 2),
        ("episode_return", "mean", 1),
    ]
    summaries = {s: summarize([episode_metrics(r) for r in recs]) for s, recs in records_by_suite.items()}
    suites = list(summaries)
    lines = ["| DANN | " + " | ".join(suites) + " |", "| --- | " + " | ".join("---" for _ in suites) + " |"]
    for key, stat, digits in rows:
        metric = METRICS[key]
        title = f"{metric.title} rate" if stat == "rate" else metric.label(stat)
        value = "mean" if stat == "rate" else stat
        cells = " | ".join(f"{metric.shown(summaries[s][key][value]):.{digits}f}" for s in suites)
        lines.append(f"| {title} | {cells} |")
    return "\n".join(lines)


def start_clearances(count: int) -> str:
    lines = ["| task | seeds | smallest starting clearance [mm] |", "| --- | --- | --- |"]
    for name in ("random", "moving"):
        vec = gym.make_vec(SUITES[name], num_envs=count, vectorization_mode="vector_entry_point")
        _, info = vec.reset(seed=0)
        lines.append(f"| {name} | {count} | {1e3 * float(np.min(info['min_clearance'])):.1f} |")
        vec.close()
    return "\n".join(lines)


def reset_cost(count: int) -> str:
    """Wall and CPU time of one batched draw of ``count`` scenarios, per env (best of 3)."""
    lines = [
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores",
        "",
        "| what | envs | wall [ms/env] | CPU [ms/env] |",
        "| --- | --- | --- | --- |",
    ]
    for name in ("random", "moving"):
        task = make_task(name)
        walls, cpus = [], []
        for _ in range(3):
            rngs = [np.random.default_rng(i) for i in range(count)]
            t0, c0 = time.perf_counter(), time.process_time()
            task.sample_batch(rngs)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        lines.append(
            f"| {name}: task draw | {count} | {1e3 * min(walls) / count:.2f} | {1e3 * min(cpus) / count:.2f} |"
        )
        vec = PA10AvoidVectorEnv(count, name)
        walls, cpus = [], []
        for seed in range(3):
            t0, c0 = time.perf_counter(), time.process_time()
            vec.reset(seed=seed * count)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        lines.append(
            f"| {name}: vector env reset | {count} | {1e3 * min(walls) / count:.2f} | {1e3 * min(cpus) / count:.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100, help="scenarios per suite for the difficulty table")
    parser.add_argument("--share-episodes", type=int, default=20, help="scenarios per suite for the reward shares")
    parser.add_argument("--seed", type=int, default=0, help="first scenario seed")
    args = parser.parse_args()
    seeds = list(range(args.seed, args.seed + args.episodes))
    records = {"paper": dann_records(SUITES["paper"], [args.seed])}
    for suite in ("random", "moving"):
        records[suite] = dann_records(SUITES[suite], seeds)
    shares = {s: r[: args.share_episodes] for s, r in records.items()}
    print(f"## Reward terms on the DANN's episodes (share of |return|, mean per episode), seeds {args.seed}..\n")
    print(share_table(shares, DEFAULT_REWARD) + "\n")
    print(f"## The DANN on random and moving scenarios, seeds {args.seed}..{args.seed + args.episodes - 1}\n")
    print(difficulty_table({s: records[s] for s in ("random", "moving")}) + "\n")
    print("## Starting clearance\n")
    print(start_clearances(1000) + "\n")
    print("## Batched scenario draws\n")
    print(reset_cost(1024))


if __name__ == "__main__":
    main()
