"""Learnability of the v2 MDP: PPO from scratch with the parallel trainer's defaults on ``PA10AvoidRandom-v2``.

    python scripts/learnability.py [--steps 5000000] [--seeds 0 1 2] [--tasks obstacle_free static]
        [--test-episodes 32] [--runs runs/learnability] [--out docs/results/learnability.json]
        [--doc docs/learnability.md] [--figure docs/figures/learnability.png] [--train-only]

For each task (``obstacle_free``: ``obstacle_count=(0, 0)``; ``static``: the env's own task, static
obstacles) and each training seed, :func:`agents.parallel.train_parallel` trains ``ppo`` with its
defaults (:data:`agents.parallel.PARALLEL_DEFAULTS`) for ``--steps`` env steps into
``RUNS/TASK/seed_S``. A run folder that already holds a run is resumed
(``train_parallel(..., resume=True)``): a killed run continues from its last checkpoint, a finished
one is not trained again (a larger ``--steps`` continues it).

Each saved model (loaded with :func:`agents.models.load_policy`, as ``pa10-gym evaluate`` does) is
scored on ``--test-episodes`` held-out scenarios of the same task (seeds from
:data:`agents.config.TEST_SEED`, disjoint from the training and validation seeds), beside the
zero-velocity policy and the annealing network (``baselines.policy.make_policy("zero" | "dann",
env)``) on the same scenarios. The normalised score is ``(R - R_zero) / (R_dann - R_zero)`` of
the mean returns, per seed and over all seeds (with a bootstrap interval that resamples seeds and
scenarios). The learning curves are each run's ``evaluations.csv`` (validation scenarios of the
training distribution), normalised with the zero and DANN returns on the same validation
scenarios.

Writes ``--out`` (JSON), ``--doc`` (Markdown) and ``--figure``; every score is cached in the run
folders (``scores.json``, keyed by the model file's SHA-256), so a second call only rescores what
changed. ``--train-only`` trains the selected runs and writes nothing else (to train tasks or seeds
in separate processes; the full command then scores them).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import pa10_gym  # noqa: E402, F401  (registers the env ids)
from agents.config import TEST_SEED  # noqa: E402
from agents.parallel import PARALLEL_DEFAULTS, ParallelConfig, train_parallel  # noqa: E402
from agents.parallel.train import latest_checkpoint  # noqa: E402
from pa10_gym.errors import ConfigurationError  # noqa: E402
from pa10_gym.files import read_manifest, write_figure, write_json, write_text  # noqa: E402

ENV_ID = "PA10AvoidRandom-v2"
#: Task name -> ``obstacle_count`` of the training, validation and test scenarios (``None``: the env's own).
TASKS: dict[str, tuple[int, int] | None] = {"obstacle_free": (0, 0), "static": None}
#: The goal of issue 20 per task: normalised score on held-out scenarios.
GOALS = {"obstacle_free": 0.9, "static": 0.7}
TITLES = {"obstacle_free": "without obstacles", "static": "static obstacles (the env's own task)"}
BASELINES = ("zero", "dann")


def load() -> list[float]:
    """The 1, 5 and 15 min load averages."""
    return [round(v, 2) for v in os.getloadavg()]


def run_config(task: str, seed: int, steps: int, eval_every: int | None) -> ParallelConfig:
    """``ppo`` with the parallel trainer's defaults on ``task``, for ``steps`` env steps."""
    return ParallelConfig(
        agent="ppo",
        env_id=ENV_ID,
        total_steps=steps,
        seed=seed,
        obstacle_count=TASKS[task],
        eval_every=eval_every,
    )


def train(config: ParallelConfig, out: Path) -> dict[str, Any]:
    """Train or continue the run in ``out``; what this call did (``trained``, ``resumed``, wall time)."""
    t0 = time.perf_counter()
    finished = read_manifest(out) if out.is_dir() else None
    resumable = (out / "parallel.json").is_file() and (
        latest_checkpoint(out) is not None or (finished or {}).get("status") == "complete"
    )
    if resumable:
        result = train_parallel(config, out, resume=True)
    else:  # a new run, or one killed before its first checkpoint: start it again
        result = train_parallel(config, out, overwrite=True)
    return {"resumed": resumable, "wall_time_s": time.perf_counter() - t0, "timesteps": result.timesteps}


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _vector(task: str, n: int):
    kwargs = run_config(task, 0, 1, None).env_kwargs()
    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def episode_scores(policy_name_or_model: str | Path, task: str, seeds: list[int]) -> dict[str, list[float]]:
    """Per-episode return, RMS tracking error [m], collision and success of a policy on ``seeds``, batched.

    Args:
        policy_name_or_model: a controller name (``"zero"``, ``"dann"``) or a saved model's path.
        task: a key of :data:`TASKS`.
        seeds: scenario seeds, one episode each.
    """
    from agents.models.policy import load_policy
    from baselines.policy import make_policy
    from pa10_gym.scoring import episode_metrics, run_vector_episodes

    vec = _vector(task, len(seeds))
    if isinstance(policy_name_or_model, Path):
        policy = load_policy(policy_name_or_model, vec)
    else:
        policy = make_policy(policy_name_or_model, vec)
    metrics = [episode_metrics(r) for r in run_vector_episodes(vec, policy, seeds)]
    vec.close()
    return {
        "return": [m.episode_return for m in metrics],
        "rms_tracking_error": [m.rms_tracking_error for m in metrics],
        "collision": [float(m.collision) for m in metrics],
        "success": [float(m.success) for m in metrics],
    }


class ScoreCache:
    """Scores kept in a JSON file, keyed by what they depend on, so that a rerun only scores what changed."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data: dict[str, Any] = json.loads(path.read_text()) if path.is_file() else {}

    def get(self, key: str, compute) -> Any:
        if key not in self.data:
            self.data[key] = compute()
            self.path.parent.mkdir(parents=True, exist_ok=True)
            write_json(self.path, self.data)
        return self.data[key]


def baseline_scores(cache: ScoreCache, task: str, seeds: list[int]) -> dict[str, dict[str, list[float]]]:
    """The zero and DANN policies' :func:`episode_scores` on ``seeds`` (cached)."""
    key = f"{task}:{seeds[0]}:{len(seeds)}"
    return {name: cache.get(f"{name}:{key}", lambda n=name: episode_scores(n, task, seeds)) for name in BASELINES}


def normalised(agent: float, zero: float, dann: float) -> float:
    """``(agent - zero) / (dann - zero)``."""
    if not dann > zero:
        raise ConfigurationError(f"the DANN's return must exceed the zero policy's to normalise, got {dann} <= {zero}")
    return (agent - zero) / (dann - zero)


def bootstrap_interval(agent: np.ndarray, zero: np.ndarray, dann: np.ndarray, samples: int = 2000, seed: int = 0):
    """95 % percentile interval of the normalised score of the mean over seeds x scenarios.

    Resamples the training seeds (rows of ``agent``, ``(S, M)``) and the scenarios (columns, the
    same ones for the agent, the zero policy and the DANN: paired) with replacement.
    """
    rng = np.random.default_rng(seed)
    s, m = agent.shape
    scores = np.empty(samples)
    for b in range(samples):
        rows = rng.integers(0, s, s)
        cols = rng.integers(0, m, m)
        scores[b] = normalised(agent[np.ix_(rows, cols)].mean(), zero[cols].mean(), dann[cols].mean())
    low, high = np.percentile(scores, [2.5, 97.5])
    return [float(low), float(high)]


#: Constant tracking errors [mm] of the precision table (:func:`precision_table`).
PRECISION_ERRORS_MM = (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)


def precision_table(r_zero: float, r_dann: float) -> list[dict[str, float]]:
    """The normalised score of a policy that holds a constant tracking error ``e`` on every step of an episode.

    Every other term of the env's reward is taken at its full weight (no collision, no motion, no
    joint limit, outside every danger zone), so the score is an upper bound for that error: what
    precision a normalised score asks for, given the measured anchors ``r_zero`` and ``r_dann``.
    """
    env = gym.make(ENV_ID)
    reward = env.unwrapped.core.simulation.reward
    horizon = env.unwrapped.core.horizon(env.unwrapped.core.task.duration)
    joints = env.unwrapped.core.action_space.shape[0]
    env.close()
    e = np.array(PRECISION_ERRORS_MM) * 1e-3
    n = len(e)
    none = np.zeros(n, dtype=bool)
    terms = reward.terms(e, np.full(n, np.inf), np.zeros((n, joints)), np.zeros((n, joints)), none, none, np.zeros(n))
    step = sum(terms.values())
    return [
        {"error_mm": float(mm), "step_reward": float(r), "score_norm": normalised(horizon * float(r), r_zero, r_dann)}
        for mm, r in zip(PRECISION_ERRORS_MM, step, strict=True)
    ]


def read_curve(path: Path) -> list[dict[str, float]]:
    """``evaluations.csv`` as numbers."""
    with path.open(newline="") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def task_result(task: str, seeds: list[int], steps: int, runs: Path, test_episodes: int, eval_every: int | None,
                trained: dict[int, dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
    """Scores, curves and run records of ``task`` (its runs must be finished)."""
    cache = ScoreCache(runs / "scores.json")
    test_seeds = [TEST_SEED + k for k in range(test_episodes)]
    base = baseline_scores(cache, task, test_seeds)
    zero, dann = np.array(base["zero"]["return"]), np.array(base["dann"]["return"])
    per_seed: dict[str, Any] = {}
    agent_returns = []
    for seed in seeds:
        out = runs / task / f"seed_{seed}"
        model = out / "model.zip"
        key = f"agent:{task}:seed_{seed}:{_digest(model)}:{test_seeds[0]}:{len(test_seeds)}"
        scores = cache.get(key, lambda: episode_scores(model, task, test_seeds))
        agent_returns.append(scores["return"])
        config = run_config(task, seed, steps, eval_every)
        validation = baseline_scores(cache, task, config.validation_seeds())
        zero_v = float(np.mean(validation["zero"]["return"]))
        dann_v = float(np.mean(validation["dann"]["return"]))
        curve = [
            {
                "env_steps": int(row["timesteps"]),
                "return_mean": row["return_mean"],
                "rms_tracking_error_mean": row["rms_tracking_error_mean"],
                "collision_rate": row["collision_rate"],
                "score_norm": normalised(row["return_mean"], zero_v, dann_v),
            }
            for row in read_curve(out / "evaluations.csv")
        ]
        record = json.loads((out / "training.json").read_text())
        per_seed[str(seed)] = {
            "score_norm": normalised(float(np.mean(scores["return"])), float(zero.mean()), float(dann.mean())),
            "R_agent": float(np.mean(scores["return"])),
            "rms_tracking_error_mean": float(np.mean(scores["rms_tracking_error"])),
            "collision_rate": float(np.mean(scores["collision"])),
            "success_rate": float(np.mean(scores["success"])),
            "env_steps": int(record["timesteps"]),
            "training_wall_time_s": float(record["wall_time_s"]),
            "env_steps_per_s": float(record["timesteps"]) / float(record["wall_time_s"]),
            "this_call": trained.get(seed),
            "validation": {"seeds": [config.validation_seeds()[0], len(config.validation_seeds())],
                           "R_zero": zero_v, "R_dann": dann_v},  # fmt: skip
            "curve": curve,
        }
    agent = np.array(agent_returns)
    score = normalised(float(agent.mean()), float(zero.mean()), float(dann.mean()))
    steps_done = sorted({v["env_steps"] for v in per_seed.values()})
    return {
        "score_norm": score,
        "score_norm_interval_95": bootstrap_interval(agent, zero, dann),
        "env_steps": steps_done[0] if len(steps_done) == 1 else steps_done,
        "seeds": seeds,
        "score_norm_per_seed": [per_seed[str(s)]["score_norm"] for s in seeds],
        "goal": GOALS[task],
        "goal_reached": bool(score >= GOALS[task]),
        "obstacle_count": TASKS[task],
        "test_seeds": {"first": test_seeds[0], "count": len(test_seeds)},
        "R_agent": float(agent.mean()),
        "R_zero": float(zero.mean()),
        "R_dann": float(dann.mean()),
        "dann": {k: float(np.mean(v)) for k, v in base["dann"].items()},
        "zero": {k: float(np.mean(v)) for k, v in base["zero"].items()},
        "per_seed": per_seed,
    }


def plot(result: dict[str, Any], path: Path) -> None:
    """The normalised validation curves of every run, one panel per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = [t for t in TASKS if t in result]
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.2 * len(tasks), 3.6), squeeze=False, sharey=True)
    for ax, task in zip(axes[0], tasks, strict=True):
        for seed, run in result[task]["per_seed"].items():
            curve = run["curve"]
            ax.plot([c["env_steps"] / 1e6 for c in curve], [c["score_norm"] for c in curve], marker=".",
                    label=f"seed {seed} (test {run['score_norm']:.2f})")  # fmt: skip
        ax.axhline(1.0, color="black", linestyle=":", label="DANN")
        ax.axhline(0.0, color="grey", linestyle="--", label="zero velocity")
        ax.axhline(GOALS[task], color="tab:red", linestyle="-.", linewidth=0.8, label=f"goal {GOALS[task]}")
        ax.set_title(f"{ENV_ID}, {TITLES[task]}", fontsize=9)
        ax.set_xlabel("env steps [millions]")
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("normalised validation return")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    write_figure(path, fig, dpi=120)
    plt.close(fig)


def document(result: dict[str, Any], figure: str) -> str:
    """The Markdown report of ``result``."""
    config = result["config"]
    h = config["hyperparameters"]
    lines = [
        "# Learnability of the v2 MDP: PPO from scratch",
        "",
        f"Written by `{result['command']}` ({result['machine']['cpus']} logical CPUs, {result['machine']['torch']} "
        f"on the {result['device']}; load average {result['load']['start']} at the start, {result['load']['end']} "
        f"at the end; {result['wall_time_s']:.0f} s in this call). The machine's cores are shared with other "
        "processes, so wall times vary with its load.",
        "",
        f"`ppo` of the parallel trainer (`agents.parallel`) with its defaults: {config['n_envs']} envs x "
        f"{h['n_steps']} steps per rollout, {h['n_epochs']} epochs of minibatches of {h['batch_size']}, learning "
        f"rate {h['learning_rate']}, initial log std {config['log_std_init']}, ({', '.join(map(str, config['net_arch']))}) "
        f"tanh networks, floored observation normalisation, reward scaling; trained on `{ENV_ID}` "
        "without obstacles (`obstacle_count=(0, 0)`) and with the env's own static obstacles. Each model is "
        f"scored on {result['obstacle_free']['test_seeds']['count'] if 'obstacle_free' in result else ''} held-out "
        f"scenarios (seeds from {TEST_SEED}, never seen in training or validation) of its task, beside the "
        "zero-velocity policy and the DANN on the same scenarios; normalised score "
        "`(R - R_zero) / (R_dann - R_zero)` of the mean returns (0: standing still, 1: the annealing network), "
        "95 % interval by a bootstrap over seeds x scenarios.",
        "",
        "| task | seeds | env steps per run | score per seed | mean score [95 % interval] | goal | R_agent | "
        "R_zero | R_dann | RMS error agent / DANN [mm] | success agent / DANN | collisions agent / DANN |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for task in TASKS:
        if task not in result:
            continue
        r = result[task]
        runs = r["per_seed"].values()
        rms = np.mean([v["rms_tracking_error_mean"] for v in runs]) * 1e3
        success = np.mean([v["success_rate"] for v in runs])
        collisions = np.mean([v["collision_rate"] for v in runs])
        low, high = r["score_norm_interval_95"]
        lines.append(
            f"| {TITLES[task]} | {', '.join(map(str, r['seeds']))} | {r['env_steps']} | "
            f"{', '.join(f'{s:.3f}' for s in r['score_norm_per_seed'])} | **{r['score_norm']:.3f}** "
            f"[{low:.3f}, {high:.3f}] | {r['goal']} ({'reached' if r['goal_reached'] else 'not reached'}) | "
            f"{r['R_agent']:.1f} | {r['R_zero']:.1f} | {r['R_dann']:.1f} | {rms:.2f} / "
            f"{r['dann']['rms_tracking_error'] * 1e3:.2f} | {success:.2f} / {r['dann']['success']:.2f} | "
            f"{collisions:.2f} / {r['dann']['collision']:.2f} |"
        )
    lines += [
        "",
        f"Learning curves (validation on the training distribution, each run's `evaluations.csv`, normalised with "
        f"the zero and DANN returns on the same validation scenarios): `{figure}`.",
        "",
        f"![learning curves]({os.path.relpath(ROOT / figure, ROOT / 'docs')})",
        "",
        "| task | seed | env steps | normalised validation return along the run |",
        "|---|---|---:|---|",
    ]
    for task in TASKS:
        if task not in result:
            continue
        for seed, run in result[task]["per_seed"].items():
            points = ", ".join(f"{c['score_norm']:.2f}" for c in run["curve"])
            lines.append(f"| {TITLES[task]} | {seed} | {run['env_steps']} | {points} |")
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5_000_000, help="env steps per training run")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds")
    parser.add_argument("--tasks", nargs="+", choices=tuple(TASKS), default=list(TASKS), help="tasks to train on")
    parser.add_argument("--test-episodes", type=int, default=32, help="held-out scenarios per task")
    parser.add_argument("--eval-every", type=int, default=None, help="env steps between validations (a tenth)")
    parser.add_argument("--runs", default="runs/learnability", help="folder of the run folders")
    parser.add_argument("--out", default="docs/results/learnability.json", help="the JSON result")
    parser.add_argument("--doc", default="docs/learnability.md", help="the Markdown report")
    parser.add_argument("--figure", default="docs/figures/learnability.png", help="the learning-curve figure")
    parser.add_argument("--train-only", action="store_true", help="train the selected runs, write nothing else")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    if not 1 <= args.test_episodes <= 1000:
        parser.error(f"--test-episodes must be in [1, 1000], got {args.test_episodes}")
    if len(set(args.seeds)) != len(args.seeds) or any(not 0 <= s < 100 for s in args.seeds):
        parser.error(f"--seeds must be distinct integers in [0, 100), got {args.seeds}")

    started, load_start = time.perf_counter(), load()
    runs = Path(args.runs)
    trained: dict[str, dict[int, dict[str, Any]]] = {}
    for task in args.tasks:
        trained[task] = {}
        for seed in args.seeds:
            out = runs / task / f"seed_{seed}"
            print(f"training {task} seed {seed} -> {out} (load {load()})", flush=True)
            trained[task][seed] = train(run_config(task, seed, args.steps, args.eval_every), out)
            print(f"  {trained[task][seed]}", flush=True)
    if args.train_only:
        return 0

    import torch

    result: dict[str, Any] = {
        "env_id": ENV_ID,
        "agent": "ppo",
        "command": "python scripts/learnability.py " + shlex.join(argv if argv is not None else sys.argv[1:]),
        "config": run_config(args.tasks[0], args.seeds[0], args.steps, args.eval_every).to_dict(),
        "defaults": PARALLEL_DEFAULTS["ppo"],
        "machine": {"platform": platform.platform(), "machine": platform.machine(), "cpus": os.cpu_count(),
                    "python": platform.python_version(), "torch": f"torch {torch.__version__}"},  # fmt: skip
        "device": "GPU" if torch.cuda.is_available() else "CPU",
    }
    for task in args.tasks:
        print(f"scoring {task}", flush=True)
        result[task] = task_result(task, args.seeds, args.steps, runs, args.test_episodes, args.eval_every,
                                   trained[task])  # fmt: skip
    result["load"] = {"start": load_start, "end": load()}
    result["wall_time_s"] = time.perf_counter() - started
    del result["config"]["seed"], result["config"]["obstacle_count"]
    write_json(Path(args.out), result)
    plot(result, Path(args.figure))
    write_text(Path(args.doc), document(result, args.figure))
    for task in args.tasks:
        r = result[task]
        print(f"{task}: score_norm {r['score_norm']:.3f} {r['score_norm_interval_95']} per seed "
              f"{[round(s, 3) for s in r['score_norm_per_seed']]}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
