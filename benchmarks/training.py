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
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pa10_gym  # noqa: E402, F401  (registers the env ids)
from agents.agent_names import AGENTS  # noqa: E402
from agents.config import TrainConfig  # noqa: E402
from agents.envs import TrainingSeeds, VecResidualAction, base_policy_of, residual_action_of  # noqa: E402
from agents.training import build_model, evaluate_agent, normalized_training_env, train  # noqa: E402

ENV_ID = "PA10AvoidRandom-v1"


def agent_config(name: str, **changes) -> TrainConfig:
    """The :class:`TrainConfig` of agent ``name`` with the project's defaults (plus ``changes``)."""
    spec = AGENTS[name]
    return TrainConfig(algo=spec.algo, mode=spec.mode, env_id=ENV_ID, progress_bar=False, **{**spec.config, **changes})


def dummy_training_env(config: TrainConfig):
    """The per-env training path replaced by the native vector env, built for comparison only."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    def factory(index: int) -> Callable[[], gym.Env]:
        return lambda: Monitor(TrainingSeeds(gym.make(config.env_id), config, index))

    venv = DummyVecEnv([factory(i) for i in range(config.n_envs)])
    if config.residual:
        venv = VecResidualAction(
            venv, base_policy_of(config, venv.envs[0]), residual_action_of(config, venv.action_space)
        )
    return VecNormalize(
        venv,
        norm_obs=config.normalize_observation,
        norm_reward=config.normalize_reward,
        clip_obs=10.0,
        gamma=config.algorithm_kwargs()["gamma"],
    )


def rollout_rate(config: TrainConfig, venv) -> float:
    """Env steps per second of one full PPO rollout (``n_steps x n_envs`` steps) on ``venv``."""
    import torch

    torch.set_num_threads(config.torch_threads)
    model = build_model(config, venv)
    _, callback = model._setup_learn(10**9, None, True, "bench", False)
    callback.on_training_start(locals(), globals())
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=4)  # warm-up
    t0 = time.perf_counter()
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
    rate = model.n_steps * model.n_envs / (time.perf_counter() - t0)
    venv.close()
    return rate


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
    from agents.models import load_policy

    config = agent_config("ppo", total_steps=steps, seed=seed, out=str(out))
    t0 = time.perf_counter()
    train(config)
    wall = time.perf_counter() - t0
    policies = []
    for path in sorted((out / "checkpoints").glob("step_*.zip")):
        policies.append((int(path.stem.split("_")[1]), load_policy(path, gym.make(ENV_ID), config)))
    return wall, config, policies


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
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS-training.md"), help="results file")
    parser.add_argument("--figure", default=str(ROOT / "docs/figures/training-curves.png"), help="learning curves")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    started = time.perf_counter()
    lines = []

    rollout_rows = []
    for name in ("ppo", "ppo-residual"):
        config = agent_config(name, out=tempfile.mkdtemp())
        native = rollout_rate(config, normalized_training_env(config))
        dummy = rollout_rate(config, dummy_training_env(config))
        rollout_rows.append((name, config, native, dummy))
        print(f"{name}: native {native:.0f} steps/s, DummyVecEnv {dummy:.0f} steps/s", flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        ours_wall, config, ours = project_ppo(args.steps, args.seed, Path(tmp) / "run")
        print(f"pa10-gym train --agent ppo: {ours_wall:.1f} s", flush=True)
        plain_wall, plain = plain_sb3_ppo(args.steps, args.seed)
        print(f"plain SB3 PPO: {plain_wall:.1f} s", flush=True)
        load_after = os.getloadavg()
        seeds = config.validation_seeds()
        curves = {
            "pa10-gym train --agent ppo": curve(ours, seeds),
            "plain SB3 PPO (defaults, 8 envs)": curve(plain, seeds),
        }
    plot(curves, Path(args.figure))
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
        "One PPO rollout (`n_steps x n_envs` env steps, policy inference and `VecNormalize` included) after a "
        "4-step warm-up, same agent defaults on both paths.",
        "",
        "| agent | n_envs | n_steps | native vector env [steps/s] | DummyVecEnv [steps/s] | ratio | target |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for name, cfg, native, dummy in rollout_rows:
        ratio = native / dummy
        verdict = "met" if ratio >= 10 else "missed"
        lines.append(
            f"| `{name}` | {cfg.n_envs} | {cfg.algorithm_kwargs()['n_steps']} | {native:.0f} | {dummy:.0f} | "
            f"{ratio:.1f}x | >= 10x: {verdict} |"
        )
    final_ours, final_plain = curves["pa10-gym train --agent ppo"][-1], curves["plain SB3 PPO (defaults, 8 envs)"][-1]
    speedup = plain_wall / ours_wall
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
        "includes its final validation (the `eval_episodes` validation episodes) and checkpoints; plain SB3 "
        "evaluates nothing. Learning: the final mean validation return is "
        f"{'at least as good' if final_ours[1] >= final_plain[1] else 'worse'} "
        f"({final_ours[1]:.2f} vs {final_plain[1]:.2f}, validation seeds {seeds[0]}..{seeds[-1]}).",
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
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
