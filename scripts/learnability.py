"""Learnability of the v2 MDP: PPO from scratch with the parallel trainer's defaults on ``PA10AvoidRandom-v2``.

    python scripts/learnability.py [--steps 5000000] [--seeds 0 1 2] [--tasks obstacle_free static]
        [--test-episodes 32] [--runs runs/learnability] [--out docs/results/learnability.json]
        [--doc docs/learnability.md] [--figure docs/figures/learnability.png] [--train-only] [--figure-only]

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
in separate processes; the full command then scores them). ``--figure-only`` redraws ``--figure`` from
``--out``'s results and does nothing else (no training, no scoring).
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
from agents.parallel import ParallelConfig, train_parallel  # noqa: E402
from agents.parallel.config import agent_defaults  # noqa: E402
from agents.parallel.train import latest_checkpoint  # noqa: E402
from pa10_gym.errors import ConfigurationError  # noqa: E402
from pa10_gym.files import read_manifest, write_figure, write_json, write_text  # noqa: E402

ENV_ID = "PA10AvoidRandom-v2"
#: Task name -> ``obstacle_count`` of the training, validation and test scenarios (``None``: the env's own).
TASKS: dict[str, tuple[int, int] | None] = {"obstacle_free": (0, 0), "static": None}
#: The goal of issue 20 per task: normalised score on held-out scenarios.
GOALS = {"obstacle_free": 0.9, "static": 0.7}
TITLES = {"obstacle_free": "without obstacles", "static": "static obstacles (the env's own task)"}
BASELINES = ("zero", "dann", "pinv")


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


def _env_key(config: ParallelConfig) -> str:
    """What a score on ``config``'s envs depends on besides the policy and the seeds."""
    return json.dumps([config.env_id, config.obstacle_count, config.env_options], sort_keys=True)


def episode_scores(policy_name_or_model: str | Path, config: ParallelConfig, seeds: list[int]) -> dict[str, list]:
    """Per-episode return, RMS tracking error [m], collision and success of a policy on ``seeds``, batched.

    Args:
        policy_name_or_model: a controller name (``"zero"``, ``"dann"``) or a saved model's path.
        config: the run whose envs (id, task, options) the episodes are played in.
        seeds: scenario seeds, one episode each.
    """
    from agents.models.policy import load_policy
    from baselines.policy import make_policy
    from pa10_gym.scoring import episode_metrics, run_vector_episodes

    vec = gym.make_vec(
        config.env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point", **config.env_kwargs()
    )
    if isinstance(policy_name_or_model, Path):
        policy = load_policy(policy_name_or_model, vec)
    else:
        policy = make_policy(policy_name_or_model, vec)
    with np.errstate(invalid="ignore"):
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
        """The value stored under ``key``, computed (and stored) by ``compute()`` the first time."""
        if key not in self.data:
            self.data[key] = compute()
            self.path.parent.mkdir(parents=True, exist_ok=True)
            write_json(self.path, self.data)
        return self.data[key]


def baseline_scores(cache: ScoreCache, config: ParallelConfig, seeds: list[int]) -> dict[str, dict[str, list]]:
    """The zero and DANN policies' :func:`episode_scores` on ``seeds`` of ``config``'s envs (cached)."""
    key = f"{_env_key(config)}:{seeds[0]}:{len(seeds)}"
    return {name: cache.get(f"{name}:{key}", lambda n=name: episode_scores(n, config, seeds)) for name in BASELINES}


def agent_scores(cache: ScoreCache, config: ParallelConfig, out: Path, seeds: list[int]) -> dict[str, list]:
    """:func:`episode_scores` of the model in run folder ``out`` (cached by the model file's SHA-256)."""
    model = out / "model.zip"
    key = f"agent:{_digest(model)}:{_env_key(config)}:{seeds[0]}:{len(seeds)}"
    return cache.get(key, lambda: episode_scores(model, config, seeds))


def validation_curve(cache: ScoreCache, config: ParallelConfig, out: Path) -> tuple[list[dict[str, float]], dict]:
    """``out/evaluations.csv`` normalised with the zero and DANN returns on the same validation scenarios."""
    seeds = config.validation_seeds()
    validation = baseline_scores(cache, config, seeds)
    zero = float(np.mean(validation["zero"]["return"]))
    dann = float(np.mean(validation["dann"]["return"]))
    curve = [
        {
            "env_steps": int(row["timesteps"]),
            "return_mean": row["return_mean"],
            "rms_tracking_error_mean": row["rms_tracking_error_mean"],
            "collision_rate": row["collision_rate"],
            "score_norm": normalised(row["return_mean"], zero, dann),
        }
        for row in read_curve(out / "evaluations.csv")
    ]
    return curve, {"seeds": {"first": seeds[0], "count": len(seeds)}, "R_zero": zero, "R_dann": dann}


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


def task_result(
    task: str,
    seeds: list[int],
    steps: int,
    runs: Path,
    test_episodes: int,
    eval_every: int | None,
    trained: dict[int, dict[str, Any]],
) -> dict[str, Any]:
    """Scores, curves and run records of ``task`` (its runs must be finished)."""
    cache = ScoreCache(runs / "scores.json")
    test_seeds = [TEST_SEED + k for k in range(test_episodes)]
    base = baseline_scores(cache, run_config(task, seeds[0], steps, eval_every), test_seeds)
    zero, dann = np.array(base["zero"]["return"]), np.array(base["dann"]["return"])
    per_seed: dict[str, Any] = {}
    agent_returns = []
    for seed in seeds:
        out = runs / task / f"seed_{seed}"
        config = run_config(task, seed, steps, eval_every)
        scores = agent_scores(cache, config, out, test_seeds)
        agent_returns.append(scores["return"])
        curve, validation = validation_curve(cache, config, out)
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
            "validation": validation,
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
        "pinv_score_norm": normalised(float(np.mean(base["pinv"]["return"])), float(zero.mean()), float(dann.mean())),
        "dann": {k: float(np.mean(v)) for k, v in base["dann"].items()},
        "zero": {k: float(np.mean(v)) for k, v in base["zero"].items()},
        "pinv": {k: float(np.mean(v)) for k, v in base["pinv"].items()},
        "precision": precision_table(float(zero.mean()), float(dann.mean())),
        "per_seed": per_seed,
    }


# ----------------------------------------------------------------------------------------------
# The diagnosis: one seed, short runs, one knob at a time

#: v1's ``ppo`` defaults (those of ``PARALLEL_DEFAULTS``) spelled out, to run them on a v2 id.
V1_PPO = {"log_std_init": -3.0, "hyperparameters": {"gamma": 0.99, "n_steps": 32}}
#: Static obstacles that end nothing and cost nothing (no termination, no penalty, no shaping).
INERT = {"terminate_on_collision": False, "collision_penalty": 0.0, "clearance_weight": 0.0}


def _ppo(log_std: float, gamma: float, n_steps: int, **hyperparameters: Any) -> dict[str, Any]:
    return {"log_std_init": log_std, "hyperparameters": {"gamma": gamma, "n_steps": n_steps, **hyperparameters}}


#: name -> (task, env steps, ParallelConfig changes, what it varies). Seed 0, validation every 250k steps.
ABLATIONS: dict[str, tuple[str, int, dict[str, Any], str]] = {
    "v1-defaults": ("obstacle_free", 2_000_000, V1_PPO, "v1's defaults: std exp(-3), gamma 0.99, 32 steps"),
    "std-1.6": ("obstacle_free", 1_500_000, _ppo(-1.6, 0.99, 32), "std exp(-1.6)"),
    "std-1.0": ("obstacle_free", 1_500_000, _ppo(-1.0, 0.99, 32), "std exp(-1)"),
    "std-1.0-epochs-10": ("obstacle_free", 1_500_000, _ppo(-1.0, 0.99, 32, n_epochs=10), "std exp(-1), 10 epochs"),
    "std-1.0-256-envs": (
        "obstacle_free",
        1_500_000,
        {**_ppo(-1.0, 0.99, 64), "n_envs": 256},
        "std exp(-1), 256 envs x 64 steps",
    ),
    "std-1.0-gamma-0.95": ("obstacle_free", 1_500_000, _ppo(-1.0, 0.95, 32), "std exp(-1), gamma 0.95"),
    "std-1.0-gamma-0.9": ("obstacle_free", 1_500_000, _ppo(-1.0, 0.9, 32), "std exp(-1), gamma 0.9"),
    "std-1.6-gamma-0.9": ("obstacle_free", 1_500_000, _ppo(-1.6, 0.9, 32), "std exp(-1.6), gamma 0.9"),
    "std-1.0-gamma-0.8": ("obstacle_free", 1_500_000, _ppo(-1.0, 0.8, 32), "std exp(-1), gamma 0.8"),
    "std-0.5-gamma-0.8": ("obstacle_free", 1_500_000, _ppo(-0.5, 0.8, 32), "std exp(-0.5), gamma 0.8"),
    "std-1.0-gamma-0.8-16-steps": (
        "obstacle_free",
        1_500_000,
        _ppo(-1.0, 0.8, 16),
        "std exp(-1), gamma 0.8, 16 steps",
    ),
    "v2-defaults": ("obstacle_free", 1_500_000, {}, "the v2 defaults: std exp(-0.5), gamma 0.8, 16 steps"),
    "static-v2-defaults": ("static", 1_500_000, {}, "the v2 defaults"),
    "static-gamma-0.95": ("static", 1_500_000, _ppo(-0.5, 0.95, 16), "gamma 0.95"),
    "static-no-reward-scaling": ("static", 1_500_000, {"normalize_reward": False}, "rewards not scaled"),
    "static-std-1.0": ("static", 1_500_000, _ppo(-1.0, 0.8, 16), "std exp(-1)"),
    "static-std-1.6": ("static", 1_500_000, _ppo(-1.6, 0.8, 16), "std exp(-1.6)"),
    "static-no-termination": (
        "static",
        1_000_000,
        {"env_options": {"terminate_on_collision": False}},
        "collisions do not end the episode (each colliding step costs 200)",
    ),
    "static-inert-obstacles": (
        "static",
        1_000_000,
        {"env_options": INERT},
        "obstacles only observed: no termination, no collision penalty, no clearance shaping",
    ),
}


def ablation_config(name: str) -> ParallelConfig:
    """The configuration of diagnosis run ``name`` (:data:`ABLATIONS`)."""
    task, steps, changes, _ = ABLATIONS[name]
    return ParallelConfig(
        agent="ppo",
        env_id=ENV_ID,
        total_steps=steps,
        seed=0,
        obstacle_count=TASKS[task],
        eval_every=250_000,
        **changes,
    )


def ablation_results(runs: Path) -> dict[str, Any]:
    """Train (or find) every diagnosis run, and its normalised validation curve."""
    cache = ScoreCache(runs / "scores.json")
    results = {}
    for name, (task, _steps, _, what) in ABLATIONS.items():
        config = ablation_config(name)
        out = runs / "ablation" / name
        print(f"diagnosis run {name} -> {out} (load {load()})", flush=True)
        train(config, out)
        curve, validation = validation_curve(cache, config, out)
        h = config.hyperparameters
        results[name] = {
            "task": task,
            "varies": what,
            "env_steps": curve[-1]["env_steps"],
            "log_std_init": config.log_std_init,
            "gamma": h["gamma"],
            "n_envs": config.n_envs,
            "n_steps": h["n_steps"],
            "n_epochs": h["n_epochs"],
            "normalize_reward": config.normalize_reward,
            "env_options": config.env_options,
            "final": curve[-1],
            "validation": validation,
            "curve": curve,
        }
    return results


def learnability_figure(result: dict[str, Any]):
    """The normalised validation curves of every run, one panel per task, each seed in its own colour
    and marker; the legend of each panel below it, outside the data.

    Args:
        result: the results (``--out``'s JSON): per task, ``per_seed`` with each seed's ``curve`` and
            ``score_norm``.
    """
    from pa10_gym.plotting import new_figure, run_styles

    tasks = [t for t in TASKS if t in result]
    fig = new_figure(5.2 * len(tasks), 4.6)
    axes = fig.subplots(1, len(tasks), squeeze=False, sharey=True)[0]
    for ax, task in zip(axes, tasks, strict=True):
        seeds = result[task]["per_seed"]
        for (seed, run), style in zip(seeds.items(), run_styles(len(seeds)), strict=True):
            curve = run["curve"]
            ax.plot([c["env_steps"] / 1e6 for c in curve], [c["score_norm"] for c in curve], markersize=4,
                    label=f"seed {seed} (test score {run['score_norm']:.2f})", **style)  # fmt: skip
        ax.axhline(1.0, color="black", linestyle=":", label="DANN (score 1)")
        ax.axhline(0.0, color="grey", linestyle="--", label="zero velocity (score 0)")
        ax.axhline(GOALS[task], color="tab:red", linestyle="-.", linewidth=0.8, label=f"goal {GOALS[task]}")
        ax.set_title(f"{ENV_ID}, {TITLES[task]}", fontsize=9)
        ax.set_xlabel("env steps [millions]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    axes[0].set_ylabel("normalised validation return")
    fig.suptitle(
        "PPO from scratch: normalised validation return (R - R_zero) / (R_dann - R_zero) during training", fontsize=10
    )
    return fig


def plot(result: dict[str, Any], path: Path) -> None:
    """Write :func:`learnability_figure` of ``result`` as a PNG at ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_figure(path, learnability_figure(result), dpi=120)


def _mm(value: float) -> str:
    return f"{value * 1e3:.2f}"


def _ablation_row(name: str, run: dict[str, Any]) -> str:
    final = run["final"]
    changes = f"{run['n_envs']} x {run['n_steps']}, {run['n_epochs']} epochs" + (
        "" if run["normalize_reward"] else ", rewards not scaled"
    )
    return (
        f"| `{name}` | {TITLES[run['task']].split(' (')[0]} | {run['varies']} | {run['log_std_init']} | "
        f"{run['gamma']} | "
        f"{changes} | {run['env_steps']} | {final['return_mean']:.1f} | {final['score_norm']:.3f} | "
        f"{_mm(final['rms_tracking_error_mean'])} | {final['collision_rate']:.3f} |"
    )


def document(result: dict[str, Any], doc: Path, figure: Path) -> str:
    """The Markdown report of ``result``, to be written at ``doc`` (``figure`` is linked relative to it)."""
    config = result["config"]
    h = config["hyperparameters"]
    tasks = [t for t in TASKS if t in result]
    first = result[tasks[0]]
    lines = [
        "# Learnability of the v2 MDP: PPO from scratch",
        "",
        f"Written by `{result['command']}` in {result['wall_time_s']:.0f} s ({result['machine']['cpus']} logical "
        f"CPUs, {result['machine']['torch']} on the {result['device']}; load average {result['load']['start']} "
        f"at the start, {result['load']['end']} at the end). Training runs already in the run folders are not "
        "trained again, so the training time is each run's own (below); the machine's cores are shared with "
        "other processes, so wall times vary with its load.",
        "",
        "## What was run",
        "",
        f"`ppo` of the parallel trainer (`agents.parallel.train_parallel`) with its defaults on v2 ids: "
        f"{config['n_envs']} envs x {h['n_steps']} steps per rollout, {h['n_epochs']} epochs of minibatches of "
        f"{h['batch_size']}, learning rate {h['learning_rate']}, gamma {h['gamma']}, GAE {h['gae_lambda']}, clip "
        f"{h['clip_range']}, initial log std {config['log_std_init']}, ({', '.join(map(str, config['net_arch']))}) "
        f"tanh actor and critic, floored observation normalisation, reward scaling. It trains from scratch on "
        f"`{ENV_ID}` without obstacles (`obstacle_count=(0, 0)`) and with the env's own static obstacles (1-3 per "
        f"scenario), {len(first['seeds'])} training seeds each, for {first['env_steps']} env steps per run. Each "
        f"final model is scored on {first['test_seeds']['count']} held-out scenarios of its task (seeds "
        f"{first['test_seeds']['first']}...{first['test_seeds']['first'] + first['test_seeds']['count'] - 1}, never "
        "seen in training or validation) beside the zero-velocity policy, the DANN and `pinv` (resolved-rate "
        "tracking without avoidance) on the same scenarios. Normalised score: `(R - R_zero) / (R_dann - R_zero)` "
        "of the mean returns (0: the arm stands still, 1: the annealing network); the interval is a 95 % "
        "bootstrap over seeds x scenarios.",
        "",
        "## Result",
        "",
        "| task | seeds | env steps per run | score per seed | mean score [95 % interval] | goal | R_agent | "
        "R_zero | R_dann | pinv score | RMS error agent / DANN [mm] | success agent / DANN | collisions agent / DANN |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for task in tasks:
        r = result[task]
        runs = r["per_seed"].values()
        rms = float(np.mean([v["rms_tracking_error_mean"] for v in runs]))
        success = np.mean([v["success_rate"] for v in runs])
        collisions = np.mean([v["collision_rate"] for v in runs])
        low, high = r["score_norm_interval_95"]
        lines.append(
            f"| {TITLES[task]} | {', '.join(map(str, r['seeds']))} | {r['env_steps']} | "
            f"{', '.join(f'{s:.3f}' for s in r['score_norm_per_seed'])} | **{r['score_norm']:.3f}** "
            f"[{low:.3f}, {high:.3f}] | {r['goal']} ({'reached' if r['goal_reached'] else 'not reached'}) | "
            f"{r['R_agent']:.1f} | {r['R_zero']:.1f} | {r['R_dann']:.1f} | {r['pinv_score_norm']:.3f} | "
            f"{_mm(rms)} / {_mm(r['dann']['rms_tracking_error'])} | {success:.2f} / {r['dann']['success']:.2f} | "
            f"{collisions:.3f} / {r['dann']['collision']:.3f} |"
        )
    lines += [
        "",
        "RMS error, success and collisions are means over the test scenarios (and seeds); an episode ended by a "
        "collision counts its forfeited steps at the worst error (`pa10_gym.scoring`).",
        "",
        "## Learning curves",
        "",
        f"Validation on the training distribution (each run's `evaluations.csv`: {config['eval_episodes']} validation "
        f"scenarios of its seed every {config['eval_every']} env steps), normalised with the zero and DANN returns "
        "on the same validation scenarios:",
        "",
        f"![learning curves]({os.path.relpath(figure, doc.parent)})",
        "",
        f"| task | seed | normalised validation return at each evaluation (every {config['eval_every']} steps) |",
        "|---|---|---|",
    ]
    for task in tasks:
        for seed, run in result[task]["per_seed"].items():
            points = ", ".join(f"{c['score_norm']:.2f}" for c in run["curve"])
            lines.append(f"| {TITLES[task]} | {seed} | {points} |")
    precision = first["precision"]
    lines += [
        "",
        "## What a normalised score asks for",
        "",
        "The DANN tracks the obstacle-free paths almost exactly, so the scale is set by an exact controller. The "
        "normalised score of a policy that holds a constant tracking error on every step (every other reward "
        "term at its full weight: an upper bound), against this page's obstacle-free anchors "
        f"(R_zero {first['R_zero']:.1f}, R_dann {first['R_dann']:.1f}):",
        "",
        "| constant error [mm] | " + " | ".join(f"{p['error_mm']:g}" for p in precision) + " |",
        "|---|" + "---:|" * len(precision),
        "| normalised score | " + " | ".join(f"{p['score_norm']:.2f}" for p in precision) + " |",
        "",
        "A policy at the success tolerance (5 mm RMS) scores about "
        f"{next(p['score_norm'] for p in precision if p['error_mm'] == 5.0):.2f}; the goal of 0.9 asks for about "
        "half a millimetre.",
        "",
    ]
    if "ablation" in result:
        lines += [
            "## Diagnosis: one knob at a time",
            "",
            "One seed (0), short runs, validation every 250k steps (the last evaluation shown; normalised with "
            "the zero and DANN returns on the same validation scenarios and env options). Defaults of the "
            "trainer before this page: v1's (`PARALLEL_DEFAULTS`: std exp(-3), gamma 0.99, 32 steps per rollout).",
            "",
            "| run | task | what it varies | log std | gamma | envs x steps, epochs | env steps | validation "
            "return | normalised | RMS error [mm] | collision rate |",
            "|---|---|---|---:|---:|---|---:|---:|---:|---:|---:|",
        ]
        lines += [_ablation_row(name, run) for name, run in result["ablation"].items()]
        lines.append("")
    lines += findings(result)
    return "\n".join(lines)


def findings(result: dict[str, Any]) -> list[str]:
    """The section "What it shows", from the numbers in ``result``."""
    lines = ["## What it shows", ""]
    if "obstacle_free" in result:
        r = result["obstacle_free"]
        rms = float(np.mean([v["rms_tracking_error_mean"] for v in r["per_seed"].values()]))
        lines.append(
            f"- Without obstacles, PPO from scratch with the v2 defaults reaches a normalised score of "
            f"{r['score_norm']:.3f} (seeds {', '.join(f'{s:.3f}' for s in r['score_norm_per_seed'])}) at "
            f"{r['env_steps']} env steps: the goal of {r['goal']} is "
            f"{'reached' if r['goal_reached'] else 'not reached'}"
            f"; its RMS tracking error on held-out scenarios is {_mm(rms)} mm (the DANN's "
            f"{_mm(r['dann']['rms_tracking_error'])} mm)."
        )
    ablation = result.get("ablation", {})
    if {"v1-defaults", "v2-defaults"} <= set(ablation):
        old, new = ablation["v1-defaults"]["final"], ablation["v2-defaults"]["final"]
        lines.append(
            f"- The v1 defaults do not learn on v2: after {ablation['v1-defaults']['env_steps']} steps their "
            f"validation score is {old['score_norm']:.3f} (RMS error {_mm(old['rms_tracking_error_mean'])} mm), "
            f"against {new['score_norm']:.3f} ({_mm(new['rms_tracking_error_mean'])} mm) for the v2 defaults after "
            f"{ablation['v2-defaults']['env_steps']}. Three changes each help (table above): a larger initial std "
            "(the v2 action curve's unit is 0.25 rad/s near zero, so std exp(-3) is 0.012 rad/s and PPO, whose "
            "steps are bounded in units of the std, barely moves its mean), a shorter discount (gamma 0.8: the "
            "tracking reward pays the error of each step, so a long horizon only adds the noise of later "
            "actions to each action's advantage), and shorter rollouts (16 steps: twice the updates per env step "
            "at the same compute per transition)."
        )
    if "static" in result:
        r = result["static"]
        runs = r["per_seed"].values()
        rms = float(np.mean([v["rms_tracking_error_mean"] for v in runs]))
        collisions = float(np.mean([v["collision_rate"] for v in runs]))
        lines.append(
            f"- With static obstacles, the same defaults reach {r['score_norm']:.3f} (seeds "
            f"{', '.join(f'{s:.3f}' for s in r['score_norm_per_seed'])}) at {r['env_steps']} env steps: the goal of "
            f"{r['goal']} is {'reached' if r['goal_reached'] else 'not reached'} (RMS error {_mm(rms)} mm, "
            f"collision rate {collisions:.3f}; `pinv`, which tracks exactly and never avoids, scores "
            f"{r['pinv_score_norm']:.3f} with collision rate {r['pinv']['collision']:.3f})."
        )
    if {"static-inert-obstacles", "v2-defaults"} <= set(ablation):
        inert = ablation["static-inert-obstacles"]
        free = ablation["v2-defaults"]
        at = inert["env_steps"]
        free_at = min(free["curve"], key=lambda c: abs(c["env_steps"] - at))
        static_runs = {
            n: run for n, run in ablation.items() if run["task"] == "static" and n != "static-inert-obstacles"
        }
        scores = [run["final"]["score_norm"] for run in static_runs.values()]
        lines.append(
            f"- The obstacles in the observation are not what stops it: with obstacles that are observed but end "
            f"and cost nothing (`static-inert-obstacles`), PPO learns to track as fast as without obstacles (RMS "
            f"error {_mm(inert['final']['rms_tracking_error_mean'])} mm after {at} steps, against "
            f"{_mm(free_at['rms_tracking_error_mean'])} mm without obstacles at {free_at['env_steps']}; it then "
            f"passes through obstacles in {inert['final']['collision_rate']:.0%} of the validation scenarios). With "
            f"the v2 reward's collision term, each of the {len(static_runs)} static settings tried ends below the "
            f"zero policy (validation scores {min(scores):.2f} to {max(scores):.2f}): gamma 0.8 or 0.95, std "
            "exp(-0.5), exp(-1) or exp(-1.6), rewards scaled or not, collisions ending the episode or not. The "
            "scenarios place each obstacle next to the nominal motion of link 2 or 3 (0-4 cm from its surface), so "
            "a policy that tracks brings a link to the obstacle and, with exploration noise, into it, while "
            "standing still never collides: early in training the collision (200 and the forfeited steps, "
            "against a tracking gain of at most 0.6 per step) teaches PPO to move little before it has learned to "
            "track, and no setting tried gets it out of that at this budget."
        )
    lines.append("")
    return lines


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
    parser.add_argument("--figure-only", action="store_true", help="redraw --figure from --out's results, nothing else")
    parser.add_argument("--ablation", action="store_true", help="also train and report the diagnosis runs")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    if not 1 <= args.test_episodes <= 1000:
        parser.error(f"--test-episodes must be in [1, 1000], got {args.test_episodes}")
    if len(set(args.seeds)) != len(args.seeds) or any(not 0 <= s < 100 for s in args.seeds):
        parser.error(f"--seeds must be distinct integers in [0, 100), got {args.seeds}")

    if args.figure_only:
        if not Path(args.out).is_file():
            parser.error(f"--figure-only needs the results file --out, got {args.out!r}, which does not exist")
        plot(json.loads(Path(args.out).read_text()), Path(args.figure))
        return 0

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
        if args.ablation:
            ablation_results(runs)
        return 0

    import torch

    result: dict[str, Any] = {
        "env_id": ENV_ID,
        "agent": "ppo",
        "command": "python scripts/learnability.py " + shlex.join(argv if argv is not None else sys.argv[1:]),
        "config": run_config(args.tasks[0], args.seeds[0], args.steps, args.eval_every).to_dict(),
        "defaults": agent_defaults("ppo", ENV_ID),
        "machine": {
            "platform": platform.platform(),
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "torch": f"torch {torch.__version__}",
        },
        "device": "GPU" if torch.cuda.is_available() else "CPU",
    }
    for task in args.tasks:
        print(f"scoring {task}", flush=True)
        result[task] = task_result(
            task, args.seeds, args.steps, runs, args.test_episodes, args.eval_every, trained[task]
        )
    if args.ablation:
        result["ablation"] = ablation_results(runs)
    result["load"] = {"start": load_start, "end": load()}
    result["wall_time_s"] = time.perf_counter() - started
    del result["config"]["seed"], result["config"]["obstacle_count"]
    write_json(Path(args.out), result)
    plot(result, Path(args.figure))
    write_text(Path(args.doc), document(result, Path(args.doc).resolve(), Path(args.figure).resolve()))
    for task in args.tasks:
        r = result[task]
        print(
            f"{task}: score_norm {r['score_norm']:.3f} {r['score_norm_interval_95']} per seed "
            f"{[round(s, 3) for s in r['score_norm_per_seed']]}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
