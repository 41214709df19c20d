"""Measurements behind the MDP's documentation: reward shares, suite difficulty, safe starts, reset cost,
and the v2 calibration (anchors, normalised scores, the annealing network under each handicap).

    python scripts/measure_mdp.py [--episodes 100] [--share-episodes 20] [--seed 0]
    python scripts/measure_mdp.py --calibration [--episodes 100] [--sweep-episodes 50] \
        [--out docs/results/calibration.json --doc docs/mdp-v2.md]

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
import json
import os
import platform
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import pa10_gym  # noqa: F401  (registers the env ids)
from baselines.policy import make_policy
from pa10_gym.env import DEFAULT_REWARD
from pa10_gym.files import write_json, write_text
from pa10_gym.reward import REWARD_TERMS
from pa10_gym.scoring import METRICS, RandomPolicy, episode_metrics, normalised_score, run_vector_episodes, summarize
from pa10_gym.suites import HANDICAP_SWEEPS, V2_SUITES, Suite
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


# ----------------------------------------------------------------------------------------------
# v2 calibration
# ----------------------------------------------------------------------------------------------
#: The anchors scored beside the DANN: standing still, uniform random actions, the pseudo-inverse.
ANCHORS = ("zero", "random", "pinv", "dann")
#: Metrics of the calibration tables (means over the episodes; titles, units and scales from ``METRICS``).
CALIBRATION_METRICS = ("episode_return", "rms_tracking_error", "collision", "danger_time", "success")


def anchor_policy(name: str, vec):
    """A policy of the vector env ``vec``: a controller by name, or uniform random actions."""
    if name == "random":
        return RandomPolicy(vec.single_action_space.shape[0], seed=0)
    return make_policy(name, vec)


def score(suite: Suite, name: str, seeds: list[int], **extra) -> dict[str, float]:
    """Mean metrics of policy ``name`` on ``suite`` (plus ``extra`` env settings) over ``seeds``."""
    vec = suite.make_vec(len(seeds), **extra)
    records = run_vector_episodes(vec, anchor_policy(name, vec), seeds)
    vec.close()
    summary = summarize([episode_metrics(r) for r in records])
    return {key: float(summary[key]["mean"]) for key in CALIBRATION_METRICS}


def run_calibration(
    episodes: int, sweep_episodes: int, seed: int, out: str | None, doc: str | None, readme: str | None = None
) -> dict:
    """Score the anchors on every v2 suite and sweep every handicap for the DANN; print (and write) the tables."""
    started = time.time()
    load_start = os.getloadavg()
    seeds = list(range(seed, seed + episodes))
    suites: dict[str, dict[str, dict[str, float]]] = {}
    for name, suite in V2_SUITES.items():
        suite_seeds = [seed] if name == "paper" else seeds
        suites[name] = {policy: score(suite, policy, suite_seeds) for policy in ANCHORS}
        zero, dann = suites[name]["zero"]["episode_return"], suites[name]["dann"]["episode_return"]
        for policy in ANCHORS:
            suites[name][policy]["score_norm"] = float(
                normalised_score(suites[name][policy]["episode_return"], zero, dann)
            )
        print(f"calibrated {name} ({time.time() - started:.0f} s)", file=sys.stderr)
    sweep_seeds = list(range(seed, seed + sweep_episodes))
    sweeps: dict[str, list[dict[str, float]]] = {}
    for name, sweep in HANDICAP_SWEEPS.items():
        base = V2_SUITES[sweep.base]
        zero = score(base, "zero", sweep_seeds)["episode_return"]
        rows = [dict(score(base, "dann", sweep_seeds, **{sweep.argument: size}), size=size) for size in sweep.sizes]
        for row in rows:  # the first size is the handicap's off value
            row["score_norm"] = float(normalised_score(row["episode_return"], zero, rows[0]["episode_return"]))
        sweeps[name] = rows
        print(f"swept {name} ({time.time() - started:.0f} s)", file=sys.stderr)
    result = {
        "command": "python scripts/measure_mdp.py --calibration " + " ".join(sys.argv[2:]),
        "episodes": episodes,
        "sweep_episodes": sweep_episodes,
        "first_seed": seed,
        "machine": f"{platform.machine()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}",
        "load_average_start": list(load_start),
        "load_average_end": list(os.getloadavg()),
        "wall_time_s": time.time() - started,
        "suites": {
            name: {"settings": dict(V2_SUITES[name].settings), "policies": rows} for name, rows in suites.items()
        },
        "sweeps": {
            name: {
                "argument": HANDICAP_SWEEPS[name].argument,
                "base": HANDICAP_SWEEPS[name].base,
                "unit": HANDICAP_SWEEPS[name].unit,
                "rows": rows,
            }
            for name, rows in sweeps.items()
        },
    }
    text = calibration_document(result)
    print(text)
    if out:
        write_json(Path(out), result)
    if doc:
        write_text(Path(doc), text)
    if readme:
        replace_block(Path(readme), "calibration-table", readme_table(result))
    return result


def readme_table(result: dict) -> str:
    """The README's summary of the calibration: the DANN and the anchors on each suite, and what it keeps."""
    lines = [
        "| suite | DANN return | zero return | pinv score | DANN success | DANN collisions "
        "| the DANN keeps of its lead |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, entry in result["suites"].items():
        if name == "paper":
            continue
        rows = entry["policies"]
        settings = ", ".join(f"`{k}={v!r}`" for k, v in entry["settings"].items())
        label = f"{name} ({settings})" if settings else name
        keeps = ""
        if name in result["sweeps"]:
            size = HANDICAP_SWEEPS[name].study_size
            kept = [r["score_norm"] for r in result["sweeps"][name]["rows"] if r["size"] == size]
            keeps = f"{kept[0]:.2f}" if kept else ""
        lines.append(
            f"| {label} | {rows['dann']['episode_return']:.1f} | {rows['zero']['episode_return']:.1f} "
            f"| {rows['pinv']['score_norm']:.2f} | {rows['dann']['success']:.2f} | {rows['dann']['collision']:.2f} "
            f"| {keeps} |"
        )
    return "\n".join(lines)


def replace_block(path: Path, marker: str, text: str) -> None:
    """Replace the text between ``<!-- marker -->`` and ``<!-- /marker -->`` in ``path``."""
    content = path.read_text()
    start, end = f"<!-- {marker} -->\n", f"<!-- /{marker} -->"
    if start not in content or end not in content:
        raise SystemExit(f"{path} has no {start.strip()} ... {end} block")
    head, rest = content.split(start, 1)
    _, tail = rest.split(end, 1)
    write_text(path, head + start + text + "\n" + end + tail)


def _title(key: str) -> str:
    metric = METRICS[key]
    return f"{metric.title} rate" if key in ("collision", "success") else metric.label("mean")


def _cell(key: str, value: float) -> str:
    shown = METRICS[key].shown(value)
    return f"{shown:.3f}" if abs(shown) < 10 and METRICS[key].scale == 1.0 else f"{shown:.1f}"


def _cells(row: dict[str, float]) -> str:
    return " | ".join(_cell(key, row[key]) for key in CALIBRATION_METRICS)


def calibration_document(result: dict) -> str:
    """The calibration as Markdown: anchors per suite, then the DANN against each handicap's size."""
    lines = [
        "# The v2 MDP, calibrated",
        "",
        f"Written by `{result['command']}` in {result['wall_time_s']:.0f} s on {result['machine']}; load average "
        f"{result['load_average_start'][0]:.1f} at the start and {result['load_average_end'][0]:.1f} at the end.",
        "",
        "Every learned result is reported as the normalised score `(R - R_zero) / (R_dann - R_zero)`: 0 is the "
        "zero-velocity policy (the arm stands still), 1 the annealing network (DANN), both on the same "
        "scenarios. A score below 0 is worse than not moving. `random` is uniform random actions, `pinv` the "
        "pseudo-inverse tracker with null-space avoidance.",
        "",
        f"## Anchors on every v2 suite ({result['episodes']} scenarios from seed {result['first_seed']}; "
        "the paper suite is its one scenario)",
        "",
        "| suite | settings | policy | score_norm | " + " | ".join(_title(key) for key in CALIBRATION_METRICS) + " |",
        "| --- | --- | --- | ---: | " + " | ".join("---:" for _ in CALIBRATION_METRICS) + " |",
    ]
    for name, entry in result["suites"].items():
        settings = ", ".join(f"`{k}={v!r}`" for k, v in entry["settings"].items()) or "defaults"
        for i, (policy, row) in enumerate(entry["policies"].items()):
            head = f"| {name} | {settings} " if i == 0 else "| | "
            lines.append(f"{head}| `{policy}` | {row['score_norm']:.3f} | {_cells(row)} |")
    lines += [
        "",
        f"## The DANN under each handicap ({result['sweep_episodes']} scenarios per size)",
        "",
        "`score_norm` here is against the zero policy and the unhandicapped DANN on the same base suite: how much "
        "of its lead over standing still the DANN keeps under the handicap.",
        "",
    ]
    for name, sweep in result["sweeps"].items():
        unit = f" [{sweep['unit']}]" if sweep["unit"] else ""
        lines += [
            f"### {name} (`{sweep['argument']}`{unit}, on {sweep['base']})",
            "",
            "| size | score_norm | " + " | ".join(_title(key) for key in CALIBRATION_METRICS) + " |",
            "| --- | ---: | " + " | ".join("---:" for _ in CALIBRATION_METRICS) + " |",
        ]
        for row in sweep["rows"]:
            lines.append(f"| {row['size']!r} | {row['score_norm']:.3f} | {_cells(row)} |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100, help="scenarios per suite for the difficulty table")
    parser.add_argument("--share-episodes", type=int, default=20, help="scenarios per suite for the reward shares")
    parser.add_argument("--seed", type=int, default=0, help="first scenario seed")
    parser.add_argument("--calibration", action="store_true", help="the v2 calibration instead of the v1 tables")
    parser.add_argument("--sweep-episodes", type=int, default=50, help="scenarios per handicap size (calibration)")
    parser.add_argument("--out", default=None, help="write the calibration's numbers to this JSON file")
    parser.add_argument("--doc", default=None, help="write the calibration's document to this Markdown file")
    parser.add_argument("--readme", default=None, help="replace the calibration table of this README")
    parser.add_argument("--from-json", default=None, help="rewrite --doc/--readme from this calibration JSON")
    args = parser.parse_args()
    if args.from_json:
        result = json.loads(Path(args.from_json).read_text())
        if args.doc:
            write_text(Path(args.doc), calibration_document(result))
        if args.readme:
            replace_block(Path(args.readme), "calibration-table", readme_table(result))
        return
    if args.calibration:
        run_calibration(args.episodes, args.sweep_episodes, args.seed, args.out, args.doc, args.readme)
        return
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
