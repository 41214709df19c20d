"""Training speed on the native vector env, against the per-env ``DummyVecEnv`` path and plain SB3 PPO.

    python benchmarks/training.py [--steps 32768] [--out BENCHMARKS-training.md] [--figure PATH]

Measured in one run on one machine (the ratios are the results; absolute rates depend on the
machine and its load, which is recorded):

1. **Rollout collection** (``collect_rollouts`` of one PPO rollout, ``n_steps x n_envs`` env steps)
   of the ``ppo`` and ``ppo-residual`` agents with the project's defaults, on the training env of
   :func:`agents.envs.make_training_env` (native vector env, the batched DANN once per step) and on
   the per-env path it replaced (``DummyVecEnv`` of ``gym.make`` envs with :class:`agents.envs.TrainingSeeds`
   and ``Monitor``; the residual base batched on top, as before), same hyper-parameters, same
   ``VecNormalize``. Target: >= 10x.
2. **Training wall time** for ``--steps`` env steps: ``pa10-gym train`` of the ``ppo`` agent with the
   project's defaults (:func:`agents.training.train`, its final validation and checkpoints
   included) against plain SB3 PPO (SB3's defaults, ``make_vec_env`` with 8 envs). Target: >= 3x.
   Both learning curves (episode return on the run's validation seeds, after every policy
   update, evaluated after the timed runs) go to ``--figure``.
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pa10_gym  # noqa: E402  (registers the env ids)
from agents.config import TrainConfig  # noqa: E402
from agents.envs.training_env import TrainingSeeds, VecResidualAction, base_policy_of, residual_action_of  # noqa: E402
from agents.training.build import build_model, normalized_training_env  # noqa: E402
from agents.training.curves import evaluate_agent  # noqa: E402
from agents.training.loop import train  # noqa: E402

ENV_ID = "PA10AvoidRandom-v1"


def agent_config(name: str, **changes) -> TrainConfig:
    """The :class:`TrainConfig` of agent ``name`` with the project's defaults (plus ``changes``)."""
    return TrainConfig.for_agent(name, env_id=ENV_ID, progress_bar=False, **changes)


def dummy_training_env(config: TrainConfig):
    """The per-env training path replaced by the native vector env, built for comparison only."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.envs.training_env import training_env_kwargs

    def factory(index: int) -> Callable[[], gym.Env]:
        return lambda: Monitor(TrainingSeeds(gym.make(config.env_id, **training_env_kwargs(config)), config, index))

    venv = DummyVecEnv([factory(i) for i in range(config.n_envs)])
    if config.residual:
        venv = VecResidualAction(
            venv, base_policy_of(config, venv.envs[0]), residual_action_of(config, venv.action_space)
        )
    return normalized_training_env(config, envs=venv)


def rollout_model(config: TrainConfig, venv):
    """A fresh model of ``config`` on ``venv``, set up to collect rollouts, after a 4-step warm-up."""
    import torch

    torch.set_num_threads(config.torch_threads)
    model = build_model(config, venv)
    _, callback = model._setup_learn(10**9, None, True, "bench", False)
    callback.on_training_start(locals(), globals())
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=4)
    return model, callback


def rollout_rate(model, callback) -> float:
    """Env steps per second of one full PPO rollout (``n_steps x n_envs`` steps) of ``model``."""
    t0 = time.perf_counter()
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
    return model.n_steps * model.n_envs / (time.perf_counter() - t0)


def rollout_rates(config: TrainConfig, repeats: int) -> tuple[float, float]:
    """Median rollout rates [steps/s] on the native and the DummyVecEnv path, timed alternately ``repeats`` times."""
    native = rollout_model(config, normalized_training_env(config))
    dummy = rollout_model(config, dummy_training_env(config))
    rates: dict[str, list[float]] = {"native": [], "dummy": []}
    for _ in range(repeats):
        rates["native"].append(rollout_rate(*native))
        rates["dummy"].append(rollout_rate(*dummy))
    native[0].env.close()
    dummy[0].env.close()
    return statistics.median(rates["native"]), statistics.median(rates["dummy"])


def reset_cost(config: TrainConfig, episodes: int = 16) -> float:
    """Seconds per scenario reset (sampling included) of one env, as the per-env path pays it."""
    env = gym.make(config.env_id)
    t0 = time.perf_counter()
    for k in range(episodes):
        env.reset(seed=config.training_seed(0, k))
    return (time.perf_counter() - t0) / episodes


def plain_sb3_ppo(steps: int, seed: int) -> tuple[float, list[tuple[int, object]]]:
    """Plain SB3 PPO (SB3 defaults, ``make_vec_env`` with 8 envs): wall time and the policy after each update."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    snapshots: list[tuple[int, dict]] = []

    class Snapshots(BaseCallback):
        def _on_rollout_start(self) -> None:
            snapshots.append((self.num_timesteps, copy.deepcopy(self.model.policy.state_dict())))

        def _on_step(self) -> bool:
            return True

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    venv = make_vec_env(ENV_ID, n_envs=8, seed=seed)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=steps, callback=Snapshots())
    wall = time.perf_counter() - t0
    snapshots.append((model.num_timesteps, copy.deepcopy(model.policy.state_dict())))
    policies = []
    for timesteps, state in snapshots:
        frozen = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0)
        frozen.policy.load_state_dict(state)
        policies.append((timesteps, frozen))
    return wall, policies


def project_ppo(steps: int, seed: int, out: Path) -> tuple[float, TrainConfig, list[tuple[int, object]]]:
    """``pa10-gym train --agent ppo`` with the project's defaults: wall time and its checkpointed policies."""
    from agents.models.policy import load_policy
    from agents.training.build import live_policy

    config = agent_config("ppo", total_steps=steps, seed=seed, out=str(out))
    t0 = time.perf_counter()
    train(config)
    wall = time.perf_counter() - t0
    initial = build_model(config.with_overrides(out=str(out.parent / "initial")), normalized_training_env(config))
    policies = [(0, live_policy(initial, config))]  # the same seeded initial weights as the run's
    for path in sorted((out / "checkpoints").glob("step_*.zip")):
        policies.append((int(path.stem.split("_")[1]), load_policy(path, gym.make(ENV_ID), config)))
    return wall, config, policies


#: Functions whose cumulative time the profiles report: label -> (file path ending, function name).
PROFILED = {
    "PPO update (`PPO.train`)": ("stable_baselines3/ppo/ppo.py", "train"),
    "rollout collection (`collect_rollouts`)": ("common/on_policy_algorithm.py", "collect_rollouts"),
    "vector env step (`PA10AvoidVectorEnv.step`)": ("pa10_gym/vector_env.py", "step"),
    "scenario sampling at vector env resets (`_reset_envs`)": ("pa10_gym/vector_env.py", "_reset_envs"),
    "residual base, the batched DANN (`ControllerPolicy.predict`)": ("baselines/policy.py", "predict"),
    "policy inference (`ActorCriticPolicy.forward`)": ("stable_baselines3/common/policies.py", "forward"),
    "final validation (`evaluate_agent`)": ("agents/training.py", "evaluate_agent"),
    "model construction (`build_model`)": ("agents/training.py", "build_model"),
    "checkpoints (`save_checkpoint`)": ("agents/training.py", "save_checkpoint"),
}


def profile(fn: Callable[[], object]) -> tuple[float, dict[str, float]]:
    """cProfile ``fn()``: its profiled time [s] and the cumulative time of each :data:`PROFILED` function."""
    import cProfile
    import pstats

    profiler = cProfile.Profile()
    t0 = time.perf_counter()
    profiler.enable()
    fn()
    profiler.disable()
    total = time.perf_counter() - t0
    stats = pstats.Stats(profiler).stats
    shares = {}
    for label, (suffix, function) in PROFILED.items():
        shares[label] = sum(
            row[3] for (path, _, name), row in stats.items() if path.endswith(suffix) and name == function
        )
    return total, shares


def curve(policies: list[tuple[int, object]], seeds: list[int]) -> list[tuple[int, float]]:
    """Mean validation return of each ``(timesteps, policy)``."""
    return [(steps, evaluate_agent(policy, ENV_ID, seeds)["return_mean"]) for steps, policy in policies]


def plot(curves: dict[str, list[tuple[int, float]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for label, points in curves.items():
        ax.plot([p[0] for p in points], [p[1] for p in points], marker="o", label=label)
    ax.set_xlabel("env steps")
    ax.set_ylabel("mean validation return")
    ax.set_title(f"PPO on {ENV_ID}: learning curves")
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=32_768, help="env steps of each training run")
    parser.add_argument("--seed", type=int, default=0, help="run seed of both trainings")
    parser.add_argument("--repeats", type=int, default=3, help="timed rollouts per path (median)")
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS-training.md"), help="results file")
    parser.add_argument("--figure", default=str(ROOT / "docs/figures/training-curves.png"), help="learning curves")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    started = time.perf_counter()
    lines = []

    rollout_rows = []
    for name in ("ppo", "ppo-residual"):
        config = agent_config(name, out=tempfile.mkdtemp())
        native, dummy = rollout_rates(config, args.repeats)
        rollout_rows.append((name, config, native, dummy))
        print(f"{name}: native {native:.0f} steps/s, DummyVecEnv {dummy:.0f} steps/s", flush=True)
    per_reset = reset_cost(rollout_rows[0][1])
    length = pa10_gym.MAX_EPISODE_STEPS

    with tempfile.TemporaryDirectory() as tmp:
        ours_wall, config, ours = project_ppo(args.steps, args.seed, Path(tmp) / "run")
        print(f"pa10-gym train --agent ppo: {ours_wall:.1f} s", flush=True)
        t0 = time.perf_counter()
        evaluate_agent(ours[-1][1], ENV_ID, config.validation_seeds())
        validation_wall = time.perf_counter() - t0
        plain_wall, plain = plain_sb3_ppo(args.steps, args.seed)
        print(f"plain SB3 PPO: {plain_wall:.1f} s", flush=True)
        load_after = os.getloadavg()
        seeds = config.validation_seeds()
        curves = {
            "pa10-gym train --agent ppo": curve(ours, seeds),
            "plain SB3 PPO (defaults, 8 envs)": curve(plain, seeds),
        }
    plot(curves, Path(args.figure))
    profiles = {}
    with tempfile.TemporaryDirectory() as tmp:
        config = agent_config("ppo", total_steps=args.steps, seed=args.seed, out=str(Path(tmp) / "run"))
        profiles[f"`pa10-gym train --agent ppo`, {args.steps} steps"] = profile(lambda: train(config))
    residual = agent_config("ppo-residual", out=tempfile.mkdtemp())
    residual_model = rollout_model(residual, normalized_training_env(residual))
    profiles[f"`ppo-residual`: one rollout on the native vector env ({residual.n_envs} x 128 steps)"] = profile(
        lambda: rollout_rate(*residual_model)
    )
    total = time.perf_counter() - started

    lines += [
        "# Training benchmarks",
        "",
        f"Written by `python benchmarks/training.py --steps {args.steps} --seed {args.seed}` in {total:.0f} s "
        f"on {platform.machine()} with {os.cpu_count()} logical CPUs, Python {platform.python_version()}; "
        f"load average (1, 5, 15 min) {load_before[0]:.1f}, {load_before[1]:.1f}, {load_before[2]:.1f} at the start "
        f"and {load_after[0]:.1f}, {load_after[1]:.1f}, {load_after[2]:.1f} after the training runs. The machine is "
        "shared: absolute rates vary with its load, the ratios (same run) are the results.",
        "",
        "## Rollout collection: native vector env vs the per-env DummyVecEnv path",
        "",
        f"One PPO rollout (`n_steps x n_envs` env steps, policy inference and `VecNormalize` included), median "
        f"of {args.repeats} timed alternately on the two paths after a 4-step warm-up, same agent defaults on "
        "both. No episode ends inside these rollouts; in training every env is reset once per "
        f"{length}-step episode, and a reset (the scenario sampler of the task, the same on both paths) took "
        f"{1e3 * per_reset:.1f} ms, {1e6 * per_reset / length:.1f} us per env step: the last columns add it.",
        "",
        "| agent | n_envs | n_steps | native [steps/s] | DummyVecEnv [steps/s] | ratio | "
        "ratio with resets | target >= 10x |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for name, cfg, native, dummy in rollout_rows:
        ratio = native / dummy
        amortised = (1 / dummy + per_reset / length) / (1 / native + per_reset / length)
        verdict = "met" if ratio >= 10 else "missed"
        lines.append(
            f"| `{name}` | {cfg.n_envs} | {cfg.algorithm_kwargs()['n_steps']} | {native:.0f} | {dummy:.0f} | "
            f"{ratio:.1f}x | {amortised:.1f}x | {verdict} |"
        )
    final_ours, final_plain = curves["pa10-gym train --agent ppo"][-1], curves["plain SB3 PPO (defaults, 8 envs)"][-1]
    first_ours, first_plain = curves["pa10-gym train --agent ppo"][0], curves["plain SB3 PPO (defaults, 8 envs)"][0]
    speedup = plain_wall / ours_wall
    gained = max(final_ours[1] - first_ours[1], final_plain[1] - first_plain[1])
    trend = "so neither improves on its initial policy within this budget" if gained < 0 else "see the curves"
    lines += [
        "",
        f"## Training wall time, {args.steps} env steps",
        "",
        "| run | wall time [s] | final validation return | evaluated after steps |",
        "|---|---:|---:|---:|",
        f"| `pa10-gym train --agent ppo` (project defaults: {config.n_envs} envs, "
        f"n_steps {config.algorithm_kwargs()['n_steps']}, batch {config.algorithm_kwargs()['batch_size']}) "
        f"| {ours_wall:.1f} | {final_ours[1]:.2f} | {final_ours[0]} |",
        f"| plain SB3 PPO (SB3 defaults, `make_vec_env`, 8 envs) | {plain_wall:.1f} | {final_plain[1]:.2f} "
        f"| {final_plain[0]} |",
        "",
        f"Speed-up: {speedup:.1f}x (target >= 3x: {'met' if speedup >= 3 else 'missed'}). The project's wall time "
        f"includes its final validation ({config.eval_episodes} episodes on single envs; the same validation "
        f"timed alone took {validation_wall:.1f} s) and checkpoints; plain SB3 evaluates nothing. Without that "
        f"validation the speed-up is {plain_wall / (ours_wall - validation_wall):.1f}x. "
        "Learning: the final mean validation return is "
        f"{'at least as good' if final_ours[1] >= final_plain[1] else 'worse'} "
        f"({final_ours[1]:.2f} vs {final_plain[1]:.2f}, validation seeds {seeds[0]}..{seeds[-1]}); from the "
        f"initial policies ({first_ours[1]:.2f} and {first_plain[1]:.2f}) the project's run changed by "
        f"{final_ours[1] - first_ours[1]:+.2f} and plain SB3's by {final_plain[1] - first_plain[1]:+.2f}, "
        f"{trend}.",
        "",
        f"Learning curves (mean return on the validation seeds after every policy update): "
        f"`{Path(args.figure).relative_to(ROOT) if Path(args.figure).is_relative_to(ROOT) else args.figure}`.",
        "",
        "| steps | " + " | ".join(curves) + " |",
        "|---|" + "---:|" * len(curves),
    ]
    steps_all = sorted({s for points in curves.values() for s, _ in points})
    for s in steps_all:
        cells = []
        for points in curves.values():
            value = dict(points).get(s)
            cells.append("" if value is None else f"{value:.2f}")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Where the time goes (cProfile, cumulative seconds, share of the profiled run)",
        "",
        "Profiled after the timed runs (profiling slows Python-heavy parts more than numpy and torch ones). "
        "Times are cumulative per function; parts overlap (the env step and inference lie inside the rollout "
        "collection, the validation's inference inside the final validation).",
        "",
    ]
    for title, (profiled, shares) in profiles.items():
        lines += [f"**{title}**: {profiled:.1f} s profiled.", "", "| part | time [s] | share |", "|---|---:|---:|"]
        for label, seconds in shares.items():
            if seconds > 0:
                lines.append(f"| {label} | {seconds:.2f} | {100 * seconds / profiled:.0f} % |")
        lines.append("")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
