"""Residual-RL ablation of ``ppo-residual``: the residual scale and whether the base action is observed.

    python scripts/residual_ablation.py --out runs/residual-ablation --docs docs/residual-ablation

Trains ``ppo-residual`` (PPO correcting the DANN, the study's mixed static + moving training task)
for every residual scale in ``--scales`` with the DANN's action in the observation and without it,
for every seed in ``--seeds``, and scores each final policy on held-out *validation* scenarios of
the random and moving suites (seeds from :data:`ABLATION_SEED`, inside the validation range and
outside every training run's own validation block, never the study's test scenarios). Writes
``<docs>/residual-ablation.md`` and ``<docs>/residual-ablation.json``; every finished run's scores
are cached in ``<docs>/scores/`` (keyed by the run's configuration), so a killed run
loses nothing finished and a rerun only rebuilds the document. The setting with the highest
mean validation return over both suites is the chosen one; the document says whether its
interval separates from the others'.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from agents.config import VALIDATION_SEED, TrainConfig
from agents.study.statistics import bootstrap_interval, wilson_interval
from agents.study.trials import score_policy
from agents.training.loop import train
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_json, write_text
from pa10_gym.scoring import METRICS
from pa10_gym.suites import V1_SUITES

#: First scenario seed of the ablation's scoring (validation range, after every run's own block).
ABLATION_SEED = VALIDATION_SEED + 900_000
SUITES = ("random", "moving")


def _key(config: dict) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:12]


def run_setting(scale: float, observe: bool, seed: int, args, log=print) -> dict:
    """Train and score one (scale, observe, seed) run, or read its cached result."""
    config = TrainConfig.for_agent(
        "ppo-residual",
        env_id="PA10AvoidRandom-v1",
        training_task="mixed",
        total_steps=args.steps,
        seed=seed,
        residual_scale=scale,
        observe_base_action=observe,
        eval_every=0,
        eval_episodes=4,
        checkpoint_every=0,
        progress_bar=False,
        out="unused",
    ).to_dict()
    config.pop("out")
    identity = {"config": config, "episodes": args.episodes, "first_seed": ABLATION_SEED}
    key = _key(identity)
    name = f"scale-{scale:g}-observe-{'on' if observe else 'off'}-seed-{seed}"
    cache = Path(args.docs) / "scores" / f"{name}-{key}.json"
    if cache.is_file():
        log(f"{name}: cached in {cache}")
        return json.loads(cache.read_text())
    out = Path(args.out) / name
    start = time.time()
    train(TrainConfig.from_dict({**config, "out": str(out)}), overwrite=True)
    training_s = time.time() - start
    scores = {
        suite: score_policy(str(out / "model.zip"), V1_SUITES[suite], args.episodes, ABLATION_SEED, 50)["metrics"]
        for suite in SUITES
    }
    result = {"key": key, "identity": identity, "scale": scale, "observe_base_action": observe, "seed": seed}
    result |= {"training_wall_time_s": training_s, "suites": scores}
    write_json(cache, result)
    log(f"{name}: trained in {training_s:.0f} s, wrote {cache}")
    return result


def base_scores(args, log=print) -> dict:
    """The base controller alone (the DANN) on the same validation scenarios, cached like a run."""
    identity = {"policy": "dann", "episodes": args.episodes, "first_seed": ABLATION_SEED, "format": 3}
    cache = Path(args.docs) / "scores" / f"dann-{_key(identity)}.json"
    if cache.is_file():
        return json.loads(cache.read_text())
    scores = {
        suite: score_policy("dann", V1_SUITES[suite], args.episodes, ABLATION_SEED, 50)["metrics"] for suite in SUITES
    }
    result = {"identity": identity, "suites": scores}
    write_json(cache, result)
    log(f"dann: scored, wrote {cache}")
    return result


def _ci(matrix: np.ndarray, reps: int) -> dict:
    interval = bootstrap_interval(matrix, "mean", reps, seed=0)
    return {"return_mean": interval.value, "return_ci": [interval.low, interval.high]}


def _row(runs: list[dict], reps: int) -> dict:
    """The summary of runs of one policy (each ``{"suites": {suite: metrics}}``, scored on the same scenarios).

    Per suite: return mean with its stratified-bootstrap CI, collision rate with its Wilson CI,
    mean joint-limit hits and RMS tracking error; ``overall``: the return over both suites;
    ``matrix``: the ``(runs, scenarios of both suites)`` returns (not written out).
    """
    row: dict = {}
    for suite in SUITES:
        metrics = [r["suites"][suite] for r in runs]
        collisions = int(sum(sum(m["collision"]) for m in metrics))
        n = sum(len(m["collision"]) for m in metrics)
        row[suite] = {
            **_ci(np.array([m["episode_return"] for m in metrics]), reps),
            "collision_rate": collisions / n,
            "collision_ci": list(wilson_interval(collisions, n)),
            "joint_limit_hits_mean": float(np.mean([m["joint_limit_hits"] for m in metrics])),
            "rms_tracking_error_mm": METRICS["rms_tracking_error"].shown(
                np.mean([m["rms_tracking_error"] for m in metrics])
            ),
        }
    row["matrix"] = np.array([[v for suite in SUITES for v in r["suites"][suite]["episode_return"]] for r in runs])
    row["overall"] = _ci(row["matrix"], reps)
    return row


def summarize(results: list[dict], base: dict, reps: int) -> tuple[dict, list[dict]]:
    """The DANN's row and one row per setting (:func:`_row`), plus, per setting:

    ``paired_vs_base``: the mean of the return minus the DANN's on the same scenario, over seeds x
    scenarios of both suites, with its stratified-bootstrap CI (the sensitive comparison: scenario
    difficulty cancels).
    """
    base_row = _row([base], reps)
    rows = []
    for scale, observe in sorted({(r["scale"], r["observe_base_action"]) for r in results}):
        runs = [r for r in results if (r["scale"], r["observe_base_action"]) == (scale, observe)]
        row = {"scale": scale, "observe_base_action": observe, "seeds": [r["seed"] for r in runs], **_row(runs, reps)}
        row["paired_vs_base"] = _ci(row["matrix"] - base_row["matrix"], reps)
        row["training_wall_time_s"] = float(np.mean([r["training_wall_time_s"] for r in runs]))
        rows.append(row)
    return base_row, rows


def document(rows: list[dict], base: dict, args, command: str) -> str:
    """The Markdown report of :func:`summarize`'s rows."""
    best = max(rows, key=lambda r: r["overall"]["return_mean"])

    def interval(values: dict) -> str:
        lo, hi = values["return_ci"]
        return f"{values['return_mean']:.1f} [{lo:.1f}, {hi:.1f}]"

    ret, collisions = METRICS["episode_return"].title, f"{METRICS['collision'].title}s"
    lines = [
        "# Residual-RL ablation: residual scale and observed base action (`ppo-residual`)",
        "",
        f"Written by `{command}`. Each setting trains `ppo-residual` (PPO correcting the DANN, mixed static +",
        f"moving training task, project defaults otherwise) for {args.steps:,} env steps with seeds",
        f"{list(args.seeds)}, and scores the final policy on {args.episodes} validation scenarios per suite",
        f"(seeds {ABLATION_SEED}..{ABLATION_SEED + args.episodes - 1}; not the study's test scenarios).",
        "Return: mean over seeds x scenarios with its stratified-bootstrap 95 % CI; collision rate with its",
        "Wilson 95 % interval over all episodes; joint-limit hits and RMS tracking error are means per episode.",
        "",
        f"| scale | base action observed | random {ret} | moving {ret} | both suites | random {collisions} |"
        f" moving {collisions} | {METRICS['joint_limit_hits'].label('random / moving')} |"
        f" {METRICS['rms_tracking_error'].label('random / moving')} | training [s] |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in [{"scale": None, "observe_base_action": None, **base, "training_wall_time_s": None}, *rows]:
        rates = [
            f"{row[s]['collision_rate']:.3f} [{row[s]['collision_ci'][0]:.3f}, {row[s]['collision_ci'][1]:.3f}]"
            for s in SUITES
        ]
        lines.append(
            (
                "| DANN alone (the base) | - |"
                if row["scale"] is None
                else f"| {row['scale']:g} | {'yes' if row['observe_base_action'] else 'no'} |"
            )
            + f" {interval(row['random'])} | "
            f"{interval(row['moving'])} | {interval(row['overall'])} | {rates[0]} | {rates[1]} | "
            f"{row['random']['joint_limit_hits_mean']:.1f} / {row['moving']['joint_limit_hits_mean']:.1f} | "
            f"{row['random']['rms_tracking_error_mm']:.2f} / {row['moving']['rms_tracking_error_mm']:.2f} | "
            + ("- |" if row["training_wall_time_s"] is None else f"{row['training_wall_time_s']:.0f} |")
        )
    others = [r for r in rows if r is not best]
    paired = {_label(r): _ci(best["matrix"] - r["matrix"], args.reps) for r in others}
    separated = [name for name, d in paired.items() if d["return_ci"][0] > 0]
    lines += [
        "",
        "Paired differences (same scenarios and training seeds; scenario difficulty cancels), mean return over",
        "seeds x scenarios of both suites with stratified-bootstrap 95 % CIs:",
        "",
        "| setting | minus the DANN alone | chosen setting minus this one |",
        "|---|---:|---:|",
    ]
    for row in rows:
        against = "-" if row is best else interval(paired[_label(row)])
        lines.append(f"| {_label(row)} | {interval(row['paired_vs_base'])} | {against} |")
    lines += [
        "",
        f"Chosen: scale {best['scale']:g}, base action {'observed' if best['observe_base_action'] else 'not observed'}"
        f" (highest mean return over both suites, {interval(best['overall'])}).",
        f"Its paired difference excludes zero against {len(separated)} of the {len(others)} other settings"
        + (f" ({', '.join(separated)})" if separated else "")
        + "; where it does not, the data cannot tell the settings apart.",
        "",
    ]
    return "\n".join(lines)


def _label(row: dict) -> str:
    return f"scale {row['scale']:g} / {'observed' if row['observe_base_action'] else 'not observed'}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scales", type=float, nargs="+", default=[0.05, 0.1, 0.2], help="residual scales")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="training seeds")
    parser.add_argument("--steps", type=int, default=100_000, help="training env steps per run")
    parser.add_argument("--episodes", type=int, default=50, help="validation scenarios per suite")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    parser.add_argument("--out", default="runs/residual-ablation", help="training runs")
    parser.add_argument(
        "--docs", default="docs/residual-ablation", help="document, summary and cached scores (its own folder)"
    )
    args = parser.parse_args(argv)
    try:
        for name in ("steps", "episodes", "reps"):
            if getattr(args, name) < 1:
                raise ConfigurationError(f"--{name} must be >= 1, got {getattr(args, name)}")
        if any(not 0 < s <= 1 for s in args.scales):
            raise ConfigurationError(f"--scales must lie in (0, 1], got {args.scales}")
        results = [
            run_setting(scale, observe, seed, args)
            for scale in args.scales
            for observe in (True, False)
            for seed in args.seeds
        ]
    except ConfigurationError as error:
        print(f"residual_ablation: error: {error}", file=sys.stderr)
        return 2
    base, rows = summarize(results, base_scores(args), args.reps)
    command = "python " + " ".join(["scripts/residual_ablation.py", *(argv if argv is not None else sys.argv[1:])])
    docs = Path(args.docs)
    settings = [{k: v for k, v in row.items() if k != "matrix"} for row in rows]
    summary = {"command": command, "base": {k: v for k, v in base.items() if k != "matrix"}, "settings": settings}
    write_json(docs / "residual-ablation.json", summary)
    write_text(docs / "residual-ablation.md", document(rows, base, args, command))
    print(f"wrote {docs / 'residual-ablation.md'} and {docs / 'residual-ablation.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
