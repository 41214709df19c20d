"""Why scratch PPO scores below standing still with obstacles: its reward's avoidance terms switched off in turn.

    python scripts/avoidance_ablation.py --out runs/avoidance-ablation --docs docs [--steps 2000000] \
        [--seeds 0 1] [--episodes 100] [--variants v2 no-shaping ...] [--tasks env mixed]

Trains ``ppo`` from scratch with the parallel trainer (its defaults for the v2 ids) on the random
suite's env under each reward variant of :data:`VARIANTS` and each training task (``env``: the random
suite's static obstacles; ``mixed``: the study's static and moving ones), and scores every final
policy, together with the anchors ``zero`` and ``dann``, on the same held-out *validation* scenarios
of the plain v2 envs of its task's suites (:data:`TASK_SUITES`; seeds from :data:`ABLATION_SEED`,
never the study's test scenarios): whatever a policy trained on, it is scored on the published MDP.
Per run it reports the normalised score ``(R - R_zero) / (R_dann - R_zero)``,
the collision rate, the median tracking error over the episodes at 1 s, 3 s and 6 s, and the mean
return of each reward term (:data:`pa10_gym.reward.REWARD_TERMS`).

Each finished run's scores are cached in ``<docs>/avoidance-ablation/<variant>[-<task>]-seed-<s>.json``
(with the run's configuration, checked on reading); a killed training run resumes from its
checkpoint in ``<out>``. Runs of different seeds can go in separate processes; a last call with
every seed writes ``<docs>/avoidance-ablation.md`` from the cache.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from agents.config import VALIDATION_SEED
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import OutputError, write_json, write_text
from pa10_gym.reward import REWARD_TERMS

#: First scenario seed of the scoring (validation range, after the residual ablation's block).
ABLATION_SEED = VALIDATION_SEED + 800_000
ENV_ID = "PA10AvoidRandom-v2"
#: The plain envs the policies are scored on.
SUITE_ENVS = {"random": "PA10AvoidRandom-v2", "moving": "PA10AvoidMoving-v2"}
#: Training task -> the suites its policies are scored on.
TASK_SUITES = {"env": ("random",), "mixed": ("random", "moving")}
#: Reward variant -> the env options it trains under (the scoring is always on the plain env).
VARIANTS: dict[str, dict[str, float | bool]] = {
    "v2": {},
    "no-shaping": {"clearance_weight": 0.0},
    "no-termination": {"terminate_on_collision": False},
    "small-penalty": {"collision_penalty": 10.0},
    "soft": {"clearance_weight": 0.05, "collision_penalty": 10.0},
    "termination-only": {"clearance_weight": 0.0, "collision_penalty": 0.0},
    "tracking-only": {"terminate_on_collision": False, "clearance_weight": 0.0, "collision_penalty": 0.0},
}
#: Times [s] at which the median tracking error is reported.
ERROR_TIMES = (1.0, 3.0, 6.0)


def _config(variant: str, seed: int, steps: int, task: str = "env"):
    from agents.parallel.config import ParallelConfig

    return ParallelConfig(agent="ppo", env_id=ENV_ID, total_steps=steps, seed=seed, training_task=task,
                          env_options=dict(VARIANTS[variant]), eval_every=max(steps // 10, 1), eval_episodes=8,
                          device="cpu")  # fmt: skip


def episode_summary(records, dt: float) -> dict:
    """Mean return, collision rate, median tracking error at :data:`ERROR_TIMES` [m] and mean return of each term.

    An episode that ended before a time counts at its last tracking error there.
    """
    steps = [round(t / dt) for t in ERROR_TIMES]
    errors = np.array([[r.tracking_error[min(k, len(r.tracking_error) - 1)] for k in steps] for r in records])
    return {
        "return_mean": float(np.mean([r.rewards.sum() for r in records])),
        "collision_rate": float(np.mean([bool(r.collision.any()) for r in records])),
        "median_error_m": dict(zip(map(str, ERROR_TIMES), np.median(errors, axis=0).tolist(), strict=True)),
        "terms": {t: float(np.mean([r.reward_terms[t].sum() for r in records])) for t in REWARD_TERMS},
    }


def score(policy_name_or_model: str, episodes: int, suite: str = "random") -> dict:
    """:func:`episode_summary` of a controller name or a saved model on the ablation's scenarios of ``suite``."""
    import gymnasium as gym

    import pa10_gym  # noqa: F401  (registers the env ids)
    from agents.registry import make_named_policy
    from pa10_gym.scoring import run_vector_episodes

    venv = gym.make_vec(SUITE_ENVS[suite], num_envs=episodes, vectorization_mode="vector_entry_point")
    try:
        policy = make_named_policy(policy_name_or_model, venv, seed=0)
        records = run_vector_episodes(venv, policy, [ABLATION_SEED + k for k in range(episodes)])
        return episode_summary(records, float(venv.unwrapped.dt))
    finally:
        venv.close()


def _cached(path: Path, identity: dict) -> dict | None:
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except ValueError as error:
        raise OutputError(f"{path} is not a result file of this script ({error}); remove it to rerun") from error
    if not isinstance(data, dict) or data.get("identity") != identity:
        found = data.get("identity") if isinstance(data, dict) else data
        raise OutputError(f"{path} holds another run ({found}); remove it to rerun with {identity}")
    return data


def run_name(variant: str, seed: int, task: str) -> str:
    """The name of a run's folder and cache file."""
    return f"{variant}-seed-{seed}" if task == "env" else f"{variant}-{task}-seed-{seed}"


def run_variant(variant: str, seed: int, args, task: str = "env", log=print) -> dict:
    """Train (or resume) and score one variant, seed and task, or read its cached scores."""
    from agents.parallel.train import train_parallel

    config = _config(variant, seed, args.steps, task)
    identity = {"config": config.to_dict(), "episodes": args.episodes, "first_seed": ABLATION_SEED}
    name = run_name(variant, seed, task)
    path = Path(args.docs) / "avoidance-ablation" / f"{name}.json"
    cached = _cached(path, identity)
    if cached is not None:
        log(f"{name}: cached in {path}")
        return cached
    run = Path(args.out) / name
    start = time.perf_counter()
    resume = (run / "checkpoints").is_dir()
    result = train_parallel(config, run, resume=resume, overwrite=not resume)
    suites = {suite: score(str(result.model_path), args.episodes, suite) for suite in TASK_SUITES[task]}
    data = {"identity": identity, "variant": variant, "task": task, "seed": seed,
            "training_wall_s": time.perf_counter() - start, "suites": suites}  # fmt: skip
    write_json(path, data)
    log(f"{name}: return on random {suites['random']['return_mean']:.1f}, wrote {path}")
    return data


def anchors(args, suites, log=print) -> dict[str, dict[str, dict]]:
    """Suite -> the scores of ``zero`` and ``dann`` on the ablation's scenarios (cached beside the runs')."""
    out: dict[str, dict[str, dict]] = {}
    for suite in suites:
        for name in ("zero", "dann"):
            identity = {"policy": name, "env_id": SUITE_ENVS[suite], "episodes": args.episodes,
                        "first_seed": ABLATION_SEED}  # fmt: skip
            path = Path(args.docs) / "avoidance-ablation" / f"anchor-{name}-{suite}.json"
            data = _cached(path, identity)
            if data is None:
                data = {"identity": identity, **score(name, args.episodes, suite)}
                write_json(path, data)
                log(f"{name} on {suite}: return {data['return_mean']:.1f}, wrote {path}")
            out.setdefault(suite, {})[name] = data
    return out


def document(runs: dict[tuple[str, str], list[dict]], anchor: dict[str, dict[str, dict]], args, command: str) -> str:
    """The Markdown report: per scoring suite, one row per (variant, task) scored there (means over seeds) and the
    anchors."""

    def row(name: str, options: str, entries: list[dict], zero: float, dann: float) -> str:
        norm = [(e["return_mean"] - zero) / (dann - zero) for e in entries]
        err = " / ".join(f"{1000 * np.mean([e['median_error_m'][str(t)] for e in entries]):.1f}" for t in ERROR_TIMES)
        terms = " | ".join(f"{np.mean([e['terms'][t] for e in entries]):.1f}" for t in REWARD_TERMS)
        per_seed = ", ".join(f"{v:+.2f}" for v in norm) if len(norm) > 1 else ""
        return (f"| {name} | {options} | {np.mean(norm):+.2f}" + (f" ({per_seed})" if per_seed else "")
                + f" | {np.mean([e['return_mean'] for e in entries]):.1f} "
                f"| {np.mean([e['collision_rate'] for e in entries]):.2f} | {err} | {terms} |")  # fmt: skip

    times = " / ".join(f"{t:g} s" for t in ERROR_TIMES)
    lines = [
        "# Why scratch PPO scores below standing still: the avoidance terms switched off in turn\n",
        "Command:\n",
        f"```\n{command}\n```\n",
        f"PPO from scratch (the parallel trainer's v2 defaults: 1024 envs, gamma 0.8, 16-step rollouts), "
        f"{args.steps:,} env steps per seed on `{ENV_ID}` under each reward variant, seeds "
        f"{', '.join(map(str, args.seeds))}, on the task `env` (the random suite's static obstacles) or `mixed` "
        f"(the study's static and moving ones); every policy scored on the same {args.episodes} held-out "
        f"validation scenarios (seeds {ABLATION_SEED} onwards) of the plain v2 env of each suite, whatever it "
        "trained on (a policy trained on `env` only on random). Normalised score `(R - R_zero) / (R_dann - "
        "R_zero)` (per seed in brackets); the median tracking error over the episodes at "
        f"{times}; the mean return of each reward term on the plain env.\n",
    ]
    for suite in anchor:
        zero, dann = anchor[suite]["zero"]["return_mean"], anchor[suite]["dann"]["return_mean"]
        lines += [
            f"## Scored on `{suite}` (`{SUITE_ENVS[suite]}`)\n",
            f"| policy | trained with | normalised score | mean return | collision rate | median tracking error at "
            f"{times} [mm] | " + " | ".join(REWARD_TERMS) + " |",
            "|---" * (6 + len(REWARD_TERMS)) + "|",
            row("`zero`", "-", [anchor[suite]["zero"]], zero, dann),
            row("`dann`", "-", [anchor[suite]["dann"]], zero, dann),
        ]
        for (variant, task), entries in runs.items():
            if suite not in TASK_SUITES[task]:
                continue
            options = ", ".join(f"`{k}={v}`" for k, v in VARIANTS[variant].items()) or "the v2 reward"
            scored = [e["suites"][suite] for e in entries]
            lines.append(row(f"`ppo` ({variant}, `{task}`)", options, scored, zero, dann))
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/avoidance-ablation", help="training runs (checkpoints)")
    parser.add_argument("--docs", default="docs", help="folder of the cache and of avoidance-ablation.md")
    parser.add_argument("--steps", type=int, default=2_000_000, help="env steps per run")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="training seeds")
    parser.add_argument("--episodes", type=int, default=100, help="held-out validation scenarios")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), help=f"of {list(VARIANTS)}")
    parser.add_argument("--tasks", nargs="+", default=["env"], help=f"training tasks, of {list(TASK_SUITES)}")
    parser.add_argument("--no-doc", action="store_true", help="run and cache only (another process writes the doc)")
    args = parser.parse_args(argv)
    try:
        bad = [v for v in args.variants if v not in VARIANTS]
        if bad:
            raise ConfigurationError(f"--variants must be of {list(VARIANTS)}, got {bad}")
        bad = [t for t in args.tasks if t not in TASK_SUITES]
        if bad:
            raise ConfigurationError(f"--tasks must be of {list(TASK_SUITES)}, got {bad}")
        for name, value, low in (("--steps", args.steps, 1), ("--episodes", args.episodes, 1)):
            if value < low:
                raise ConfigurationError(f"{name} must be >= {low}, got {value}")
        runs = {(v, t): [run_variant(v, s, args, t) for s in args.seeds] for t in args.tasks for v in args.variants}
        if args.no_doc:
            return 0
        anchor = anchors(args, [s for s in SUITE_ENVS if any(s in TASK_SUITES[t] for t in args.tasks)])
        command = "python scripts/avoidance_ablation.py " + " ".join(sys.argv[1:] if argv is None else argv)
        path = write_text(Path(args.docs) / "avoidance-ablation.md", document(runs, anchor, args, command.strip()))
        print(f"wrote {path}")
    except (ConfigurationError, OutputError) as error:
        print(f"avoidance_ablation: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
