"""Training speed and learning of the parallel trainer (``agents.parallel``), against plain SB3 PPO in the same run.

    python benchmarks/training.py [--ppo-steps 2000000] [--plain-steps 32768] [--off-steps 60000]
                                  [--learn-steps 5000000] [--out BENCHMARKS-training.md]

Measured in one run on one machine; the machine's load is recorded before and after each part
(other processes may share its cores: the ratios within a run are the results):

1. **Library choice**: one PPO iteration (collection of ``n_envs x n_steps`` steps and the update) of
   stable-baselines3, rsl-rl-lib and skrl on the native vector env at the same settings (envs,
   rollout, epochs, minibatches, network, learning rate, one torch thread), built together and
   timed alternately; wall-clock and process-CPU rates (needs the ``bench`` extra for the latter two).
2. **End to end**: ``train_parallel`` of ``ppo`` and ``ppo-residual`` (start-up, evaluations and
   checkpoints included) and its pure collection-and-update rate, against plain SB3 PPO (SB3's
   defaults, ``make_vec_env`` with 8 envs) and ``pa10-gym train --agent ppo``; the time spent in env
   resets is measured inside the runs.
3. **Off-policy**: ``sac``, ``td3``, ``sac-residual`` end to end.
4. **Learning**: ``ppo`` on ``PA10AvoidRandom-v1`` without obstacles for ``--learn-steps``; its
   learning curve and the normalised score ``(R - R_zero) / (R_dann - R_zero)`` on held-out seeds.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pa10_gym  # noqa: E402, F401  (registers the env ids)
from agents.config import TEST_SEED  # noqa: E402
from agents.parallel import ParallelConfig, train_parallel  # noqa: E402

ENV_ID = "PA10AvoidRandom-v1"


def load() -> str:
    """The load average (1, 5, 15 min) as text."""
    return ", ".join(f"{v:.1f}" for v in os.getloadavg())


# ----------------------------------------------------------------------------------------------
# 1. library choice


@dataclass(frozen=True)
class LibrarySettings:
    """The PPO settings every candidate library runs with (the ``ppo`` agent's defaults)."""

    n_envs: int = 1024
    n_steps: int = 32
    epochs: int = 5
    minibatches: int = 4
    hidden: tuple[int, ...] = (64, 64)
    learning_rate: float = 1e-3
    init_std: float = 0.05


def sb3_iteration(s: LibrarySettings) -> Callable[[], float]:
    """stable-baselines3 PPO on the trainer's own envs (``agents.parallel.train.make_training_env``)."""
    from agents.parallel.train import build_model, make_training_env

    config = ParallelConfig(
        agent="ppo",
        n_envs=s.n_envs,
        net_arch=s.hidden,
        log_std_init=float(np.log(s.init_std)),
        hyperparameters={
            "n_steps": s.n_steps,
            "n_epochs": s.epochs,
            "batch_size": s.n_envs * s.n_steps // s.minibatches,
            "learning_rate": s.learning_rate,
        },
    )
    model = build_model(config, make_training_env(config))
    _, callback = model._setup_learn(10**12, None, True, "bench", False)
    callback.on_training_start(locals(), globals())

    def iteration() -> float:
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=s.n_steps)
        t0 = time.perf_counter()
        model.train()
        return time.perf_counter() - t0

    return iteration


def rsl_iteration(s: LibrarySettings) -> Callable[[], float]:
    """rsl-rl-lib PPO, its runner's loop, on :class:`agents.parallel.vec.ParallelEnv` (its own normaliser)."""
    import contextlib
    import io

    import torch
    from rsl_rl.algorithms import PPO
    from tensordict import TensorDict

    from agents.parallel.vec import ParallelEnv

    env = ParallelEnv(ENV_ID, s.n_envs, 0, record_actions=False)
    n = s.n_envs

    class Env:  # rsl_rl.env.VecEnv's interface
        num_envs = n
        num_actions = 7
        max_episode_length = 1000
        device = "cpu"
        cfg: dict = {}  # noqa: RUF012

        def __init__(self) -> None:
            self.obs = torch.from_numpy(env.reset())
            self.episode_length_buf = torch.zeros(n)

        def get_observations(self):
            return TensorDict({"policy": self.obs}, batch_size=[n])

        def step(self, actions):
            st = env.step(actions.numpy())
            self.obs = torch.from_numpy(st.observation)
            dones = torch.from_numpy(st.terminated | st.truncated)
            extras = {"time_outs": torch.from_numpy(st.truncated)}
            return self.get_observations(), torch.from_numpy(st.reward).float(), dones, extras

    e = Env()
    model = {"class_name": "MLPModel", "hidden_dims": list(s.hidden), "activation": "tanh", "obs_normalization": True}
    distribution = {"class_name": "GaussianDistribution", "init_std": s.init_std, "std_type": "log"}
    cfg = {
        "algorithm": {
            "class_name": "PPO",
            "num_learning_epochs": s.epochs,
            "num_mini_batches": s.minibatches,
            "learning_rate": s.learning_rate,
            "schedule": "fixed",
        },
        "actor": {**model, "distribution_cfg": distribution},
        "critic": dict(model),
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "num_steps_per_env": s.n_steps,
        "multi_gpu": None,
    }
    with contextlib.redirect_stdout(io.StringIO()):  # it prints the networks
        alg = PPO.construct_algorithm(e.get_observations(), e, cfg, "cpu")
    state = {"obs": e.get_observations()}

    def iteration() -> float:
        obs = state["obs"]
        with torch.inference_mode():
            for _ in range(s.n_steps):
                actions = alg.act(obs)
                obs, rewards, dones, extras = e.step(actions)
                alg.process_env_step(obs, rewards, dones, extras)
            alg.compute_returns(obs)
        t0 = time.perf_counter()
        alg.update()
        state["obs"] = obs
        return time.perf_counter() - t0

    return iteration


def skrl_iteration(s: LibrarySettings) -> Callable[[], float]:
    """skrl PPO with its ``SequentialTrainer`` and Gymnasium wrapper on the native vector env."""
    import torch
    import torch.nn as nn
    from skrl.agents.torch.ppo import PPO, PPO_CFG
    from skrl.envs.wrappers.torch import wrap_env
    from skrl.memories.torch import RandomMemory
    from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
    from skrl.resources.preprocessors.torch import RunningStandardScaler
    from skrl.trainers.torch import SequentialTrainer

    vec = gym.make_vec(ENV_ID, num_envs=s.n_envs, vectorization_mode="vector_entry_point")
    env = wrap_env(vec, wrapper="gymnasium", verbose=False)
    width = env.observation_space.shape[0]

    def mlp(out: int) -> nn.Sequential:
        layers, d = [], width
        for h in s.hidden:
            layers += [nn.Linear(d, h), nn.Tanh()]
            d = h
        return nn.Sequential(*layers, nn.Linear(d, out))

    class Policy(GaussianMixin, Model):
        def __init__(self) -> None:
            Model.__init__(self, observation_space=env.observation_space, action_space=env.action_space, device="cpu")
            GaussianMixin.__init__(self, clip_actions=False)
            self.net = mlp(7)
            self.log_std_parameter = nn.Parameter(torch.full((7,), float(np.log(s.init_std))))

        def compute(self, inputs, role):
            return self.net(inputs["observations"]), {"log_std": self.log_std_parameter}

    class Value(DeterministicMixin, Model):
        def __init__(self) -> None:
            Model.__init__(self, observation_space=env.observation_space, action_space=env.action_space, device="cpu")
            DeterministicMixin.__init__(self)
            self.net = mlp(1)

        def compute(self, inputs, role):
            return self.net(inputs["observations"]), {}

    cfg = PPO_CFG(
        rollouts=s.n_steps,
        learning_epochs=s.epochs,
        mini_batches=s.minibatches,
        learning_rate=s.learning_rate,
        observation_preprocessor=RunningStandardScaler,
        observation_preprocessor_kwargs={"size": env.observation_space, "device": "cpu"},
        time_limit_bootstrap=True,
    )
    cfg.experiment.write_interval = 0
    cfg.experiment.checkpoint_interval = 0
    agent = PPO(
        models={"policy": Policy(), "value": Value()},
        memory=RandomMemory(memory_size=s.n_steps, num_envs=s.n_envs, device="cpu"),
        observation_space=env.observation_space,
        action_space=env.action_space,
        device="cpu",
        cfg=cfg,
    )
    trainer = SequentialTrainer(
        env=env, agents=agent, cfg={"timesteps": s.n_steps, "headless": True, "disable_progressbar": True}
    )
    spent = [0.0]
    update = agent.update

    def timed_update(**kwargs) -> None:
        t0 = time.perf_counter()
        update(**kwargs)
        spent[0] += time.perf_counter() - t0

    agent.update = timed_update

    def iteration() -> float:
        spent[0] = 0.0
        trainer.train()  # n_steps steps; the update runs at the last one
        return spent[0]

    return iteration


CANDIDATES = {"stable-baselines3": sb3_iteration, "rsl-rl-lib": rsl_iteration, "skrl": skrl_iteration}


def library_rates(settings: LibrarySettings, rounds: int) -> dict[str, dict[str, float]]:
    """Median rates per library [env steps/s]: ``total``, ``collect``, ``update`` (wall) and ``cpu`` (process time)."""
    from importlib import metadata

    import torch

    torch.set_num_threads(1)
    iterations = {name: build(settings) for name, build in CANDIDATES.items()}
    for iterate in iterations.values():
        iterate()  # warm-up
    samples: dict[str, list[tuple[float, float, float, float]]] = {name: [] for name in iterations}
    steps = settings.n_envs * settings.n_steps
    for _ in range(rounds):
        for name, iterate in iterations.items():
            t0, c0 = time.perf_counter(), time.process_time()
            update = iterate()
            total, cpu = time.perf_counter() - t0, time.process_time() - c0
            samples[name].append((steps / total, steps / (total - update), steps / update, steps / cpu))
    out = {}
    for name, rows in samples.items():
        package = {"stable-baselines3": "stable_baselines3", "rsl-rl-lib": "rsl-rl-lib", "skrl": "skrl"}[name]
        medians = [statistics.median(row[k] for row in rows) for k in range(4)]
        out[name] = dict(zip(("total", "collect", "update", "cpu"), medians, strict=True))
        out[name]["version"] = metadata.version(package)
    return out


# ----------------------------------------------------------------------------------------------
# 2.-4. runs


def parallel_run(agent: str, steps: int, out: Path, **changes) -> dict:
    """``train_parallel`` of ``agent`` for ``steps``: its timing record (``training.json``'s invocation)."""
    import json

    config = ParallelConfig(agent=agent, total_steps=steps, **changes)
    before = load()
    result = train_parallel(config, out)
    record = json.loads((out / "training.json").read_text())["invocations"][-1]
    record.update(agent=agent, config=config, load_before=before, load_after=load(), result=result)
    return record


def plain_sb3_ppo(steps: int, seed: int) -> tuple[float, int]:
    """Wall time [s] and env steps of plain SB3 PPO (SB3's defaults, ``make_vec_env`` with 8 envs) for ``steps``
    env steps (whole rollouts of 2048 x 8 steps)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    venv = make_vec_env(ENV_ID, n_envs=8, seed=seed)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0).learn(total_timesteps=steps)
    return time.perf_counter() - t0, int(model.num_timesteps)


def project_ppo(steps: int, seed: int, out: Path) -> tuple[float, int]:
    """Wall time [s] and env steps of ``pa10-gym train --agent ppo`` (its validation included)."""
    from agents.config import TrainConfig
    from agents.training.loop import train

    config = TrainConfig.for_agent("ppo", env_id=ENV_ID, total_steps=steps, seed=seed, out=str(out), progress_bar=False)
    t0 = time.perf_counter()
    result = train(config)
    return time.perf_counter() - t0, int(result.timesteps)


def normalised_scores(model_path: Path, config: ParallelConfig, episodes: int) -> dict[str, float]:
    """Mean return of the saved agent, the zero and the DANN policies on ``episodes`` held-out test scenarios
    of the training distribution (seeds from ``TEST_SEED``), and the agent's normalised score."""
    from agents.models.policy import load_policy
    from baselines.policy import make_policy
    from pa10_gym.scoring import episode_metrics, run_vector_episodes

    vec = gym.make_vec(ENV_ID, num_envs=episodes, vectorization_mode="vector_entry_point", **config.env_kwargs())
    seeds = [TEST_SEED + k for k in range(episodes)]
    policies = {
        "agent": load_policy(model_path, vec),
        "zero": make_policy("zero", vec),
        "dann": make_policy("dann", vec),
    }
    means = {}
    for name, policy in policies.items():
        returns = [episode_metrics(r).episode_return for r in run_vector_episodes(vec, policy, seeds)]
        means[name] = float(np.mean(returns))
    means["score_norm"] = (means["agent"] - means["zero"]) / (means["dann"] - means["zero"])
    return means


def rates_row(label: str, record: dict, reference: float) -> str:
    """A row of the end-to-end table; ``reference`` is plain SB3 PPO's rate [env steps/s]."""
    seconds = record["seconds"]
    steps = record["env_steps"]
    rate = record["env_steps_per_s"]
    free = steps / max(seconds["learn"] - seconds["resets"], 1e-9)
    return (
        f"| {label} | {steps} | {record['wall_time_s']:.1f} | {rate:.0f} | "
        f"{record['collect_update_steps_per_s']:.0f} | "
        f"{free:.0f} | {seconds['startup']:.1f} / {seconds['learn']:.1f} / {seconds['evaluation']:.1f} / "
        f"{seconds['checkpoint']:.1f} / {seconds['resets']:.1f} | {rate / reference:.0f}x | "
        f"{record['load_before']} -> {record['load_after']} |"
    )


def ppo_label(config: ParallelConfig) -> str:
    h = config.hyperparameters
    minibatches = config.n_envs * h["n_steps"] // h["batch_size"]
    return (
        f"{config.n_envs} envs x {h['n_steps']} steps, {h['n_epochs']} epochs x {minibatches} minibatches, "
        f"({', '.join(map(str, config.net_arch))})"
    )


def curve_figure(rows: list[dict[str, str]], zero: float, dann: float):
    """The learning run's validation curve (mean return against env steps) beside the zero-velocity
    policy's and the DANN's mean returns on held-out scenarios; the legend to the right of the axes.

    Args:
        rows: ``evaluations.csv``'s rows (``timesteps``, ``return_mean``).
        zero, dann: the zero-velocity policy's and the DANN's mean return on the held-out scenarios.
    """
    from pa10_gym.plotting import new_figure, run_styles

    fig = new_figure(8.0, 3.6)
    ax = fig.subplots()
    (style,) = run_styles(1)
    ax.plot([int(r["timesteps"]) for r in rows], [float(r["return_mean"]) for r in rows], label="ppo (parallel)",
            markersize=4, **style)  # fmt: skip
    ax.axhline(zero, color="grey", linestyle="--", label="zero velocity (held-out seeds)")
    ax.axhline(dann, color="black", linestyle=":", label="DANN (held-out seeds)")
    ax.set_xlabel("env steps")
    ax.set_ylabel("mean validation return")
    ax.grid(alpha=0.3)
    fig.suptitle(f"{ENV_ID} without obstacles: mean episode return on the validation scenarios during training")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right center", fontsize=8)
    return fig


def plot_curve(rows: list[dict[str, str]], zero: float, dann: float, path: Path) -> None:
    """Write :func:`curve_figure` as a PNG at ``path``."""
    from pa10_gym.files import write_figure

    path.parent.mkdir(parents=True, exist_ok=True)
    write_figure(path, curve_figure(rows, zero, dann), dpi=120)


def main(argv: list[str] | None = None) -> int:
    import csv

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ppo-steps", type=int, default=2_000_000, help="env steps of the ppo and ppo-residual runs")
    parser.add_argument("--plain-steps", type=int, default=32_768, help="env steps of plain SB3 PPO and pa10-gym train")
    parser.add_argument("--off-steps", type=int, default=60_000, help="env steps of each off-policy run")
    parser.add_argument("--learn-steps", type=int, default=5_000_000, help="env steps of the learning run")
    parser.add_argument("--test-episodes", type=int, default=32, help="held-out scenarios of the normalised score")
    parser.add_argument("--rounds", type=int, default=3, help="timed iterations per library (median)")
    parser.add_argument("--seed", type=int, default=0, help="run seed")
    parser.add_argument("--skip-libraries", action="store_true", help="leave out the library comparison")
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS-training.md"), help="results file")
    parser.add_argument("--figure", default=str(ROOT / "docs/figures/training-curves.png"), help="learning curve")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    lines: list[str] = []
    load_start = load()

    libraries = None
    if not args.skip_libraries:
        settings = LibrarySettings()
        before = load()
        libraries = library_rates(settings, args.rounds)
        libraries_load = (before, load())
        print(libraries, flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ppo = parallel_run("ppo", args.ppo_steps, tmp / "ppo", seed=args.seed)
        print("ppo", ppo["env_steps_per_s"], flush=True)
        before = load()
        plain_wall, plain_steps = plain_sb3_ppo(args.plain_steps, args.seed)
        plain_load = (before, load())
        print("plain", plain_steps / plain_wall, flush=True)
        residual = parallel_run("ppo-residual", args.ppo_steps, tmp / "ppo-residual", seed=args.seed)
        print("ppo-residual", residual["env_steps_per_s"], flush=True)
        before = load()
        project_wall, project_steps = project_ppo(args.plain_steps, args.seed, tmp / "project")
        project_load = (before, load())
        off = [parallel_run(a, args.off_steps, tmp / a, seed=args.seed) for a in ("sac", "td3", "sac-residual")]
        print("off", [r["env_steps_per_s"] for r in off], flush=True)
        learn = parallel_run("ppo", args.learn_steps, tmp / "learn", seed=args.seed, obstacle_count=(0, 0))
        with (tmp / "learn" / "evaluations.csv").open() as handle:
            curve = list(csv.DictReader(handle))
        scores = normalised_scores(tmp / "learn" / "model.zip", learn["config"], args.test_episodes)
        print("scores", scores, flush=True)
    total = time.perf_counter() - started
    plot_curve(curve, scores["zero"], scores["dann"], Path(args.figure))

    command = (
        f"python benchmarks/training.py --ppo-steps {args.ppo_steps} --plain-steps {args.plain_steps} "
        f"--off-steps {args.off_steps} --learn-steps {args.learn_steps} --seed {args.seed}"
        + (" --skip-libraries" if args.skip_libraries else "")
    )
    plain_rate = plain_steps / plain_wall
    lines += [
        "# Training benchmarks",
        "",
        f"Written by `{command}` in {total:.0f} s on {platform.machine()} with {os.cpu_count()} logical CPUs, "
        f"Python {platform.python_version()}, torch on the CPU (no GPU was lent to this run); load average "
        f"(1, 5, 15 min) {load_start} at the start. The machine's cores are shared with other processes: absolute "
        "rates vary with its load (recorded beside each measurement), the ratios within this run are the results.",
        "",
    ]
    if libraries is not None:
        s = LibrarySettings()
        best = max(libraries, key=lambda name: libraries[name]["cpu"])
        lines += [
            "## Choice of the on-policy library",
            "",
            f"One PPO iteration ({s.n_envs} envs x {s.n_steps} steps = {s.n_envs * s.n_steps} transitions, then "
            f"{s.epochs} epochs of {s.minibatches} minibatches; ({', '.join(map(str, s.hidden))}) tanh actor and "
            "critic, "
            f"learning rate {s.learning_rate}, initial std {s.init_std}, observation normalisation, one torch thread) "
            f"on the native vector env, the three libraries built in one process and timed alternately, median of "
            f"{args.rounds} iterations after a warm-up; load {libraries_load[0]} -> {libraries_load[1]}. Process CPU "
            "time counts the work done whatever else runs on the machine.",
            "",
            "| library | version | steps/s (wall) | collection steps/s | update steps/s | steps per CPU-second "
            "| verdict |",
            "|---|---|---:|---:|---:|---:|---|",
        ]
        reasons = {
            "stable-baselines3": "its models are the project's format (`pa10-gym evaluate`, `load_policy` and SB3 "
            "`predict` need no conversion), it has PPO, SAC and TD3, and it bootstraps a truncation from the value "
            "of the last observation",
            "rsl-rl-lib": "no TD3; bootstraps a truncation from the value of the state before it, not of the last "
            "observation; its models would need conversion",
            "skrl": "its Gymnasium wrapper records the next-step autoreset step as a transition; its models would "
            "need conversion",
        }
        reference = libraries["stable-baselines3"]["cpu"]
        for name, r in libraries.items():
            relative = r["cpu"] / reference
            verdict = "chosen" if name == "stable-baselines3" else f"not chosen ({relative:.2f}x SB3's CPU-time rate)"
            lines.append(
                f"| {name} | {r['version']} | {r['total']:.0f} | {r['collect']:.0f} | {r['update']:.0f} "
                f"| {r['cpu']:.0f} | {verdict}: {reasons[name]} |"
            )
        lines += [
            "",
            f"Highest CPU-time rate in this run: {best} ({libraries[best]['cpu'] / reference:.2f}x SB3's). "
            "stable-baselines3 is kept unless another library is clearly faster, since a "
            "faster one would also need its models converted and, for the off-policy agents, a second library.",
            "",
        ]
    header = (
        "| run | env steps | wall [s] | env steps/s end to end | collection + update steps/s | "
        "the same without reset time | start-up / learn / evaluation / checkpoints / resets [s] | "
        "vs plain SB3 PPO | load |"
    )
    lines += [
        "## End to end: the parallel trainer against plain SB3 PPO",
        "",
        f"`train_parallel` with each agent's defaults (`agents/parallel/config.py`), start-up, evaluations "
        f"({ppo['config'].eval_episodes} validation episodes every {ppo['config'].eval_every} steps, batched) and "
        "checkpoints included; the collection-and-update rate leaves out start-up, evaluations and checkpoints; "
        "the next column also leaves out the time spent in env resets (scenario sampling), measured inside the "
        "run, so the gain of resets that cost nothing shows. Plain SB3 PPO: SB3's defaults, `make_vec_env` with 8 "
        f"envs, {plain_steps} steps in {plain_wall:.1f} s = {plain_rate:.0f} steps/s (load {plain_load[0]} -> "
        f"{plain_load[1]}); `pa10-gym train --agent ppo` (the project's current trainer, its validation included): "
        f"{project_steps / project_wall:.0f} steps/s (load {project_load[0]} -> {project_load[1]}).",
        "",
        header,
        "|---|---:|---:|---:|---:|---:|---|---:|---|",
        rates_row(f"`ppo` ({ppo_label(ppo['config'])})", ppo, plain_rate),
        rates_row("`ppo-residual` (the same, the batched DANN as base)", residual, plain_rate),
    ]
    for record in off:
        h = record["config"].hyperparameters
        label = (
            f"`{record['agent']}` ({record['config'].n_envs} envs, {h['gradient_steps']} gradient "
            f"step{'s' if h['gradient_steps'] != 1 else ''} on a batch of {h['batch_size']} per vector step)"
        )
        lines.append(rates_row(label, record, plain_rate))
    h = off[0]["config"].hyperparameters
    ratio = residual["env_steps_per_s"] / ppo["env_steps_per_s"]
    lines += [
        "",
        f"Targets: `ppo` >= 50,000 env steps/s end to end: {'met' if ppo['env_steps_per_s'] >= 50_000 else 'missed'} "
        f"({ppo['env_steps_per_s']:.0f}); `ppo-residual` within 1.5x of `ppo`: "
        f"{'met' if ratio >= 1 / 1.5 else 'missed'} (rate ratio {ratio:.2f}); off-policy agents >= 2,000 env steps/s: "
        + ", ".join(f"`{r['agent']}` {r['env_steps_per_s']:.0f}" for r in off)
        + ". The update-to-data ratio of the off-policy agents: `gradient_steps / n_envs` gradient steps per "
        f"transition ({h['gradient_steps']} / {off[0]['config'].n_envs}), each drawing `batch_size` samples "
        f"({h['batch_size']}), so a transition is replayed `gradient_steps * batch_size / n_envs` = "
        f"{h['gradient_steps'] * h['batch_size'] / off[0]['config'].n_envs:.0f} times on average while it is in "
        "the buffer.",
        "",
        "## Learning: `ppo` without obstacles",
        "",
        f"`ppo` with its defaults on `{ENV_ID}` with `obstacle_count=(0, 0)` for {learn['env_steps']} env steps "
        f"({learn['wall_time_s']:.0f} s, {learn['env_steps_per_s']:.0f} env steps/s end to end, load "
        f"{learn['load_before']} -> {learn['load_after']}). Validation curve (mean return on "
        f"{learn['config'].eval_episodes} validation seeds of the same distribution), figure "
        f"`{Path(args.figure).relative_to(ROOT) if Path(args.figure).is_relative_to(ROOT) else args.figure}`:",
        "",
        "| env steps | mean return | RMS tracking error [m] |",
        "|---:|---:|---:|",
    ]
    for row in curve:
        lines.append(
            f"| {row['timesteps']} | {float(row['return_mean']):.1f} | {float(row['rms_tracking_error_mean']):.4f} |"
        )
    beats = scores["agent"] > scores["zero"]
    reason = (
        ""
        if beats
        else " v1's tracking reward `1 - tanh(e / 0.05)` is flat beyond a few centimetres, where the zero policy's "
        "error lies (issue 20), so most of an episode gives little signal; the v2 reward addresses that."
    )
    lines += [
        "",
        f"On {args.test_episodes} held-out test scenarios of the same distribution (seeds {TEST_SEED}..."
        f"{TEST_SEED + args.test_episodes - 1}), the saved model (loaded with `agents.models.load_policy`) returns "
        f"{scores['agent']:.1f}, the zero-velocity policy {scores['zero']:.1f}, the DANN {scores['dann']:.1f}: "
        f"normalised score (R - R_zero) / (R_dann - R_zero) = {scores['score_norm']:.3f}; PPO "
        f"{'beats' if beats else 'does not beat'} the zero-velocity policy at this budget.{reason}",
        "",
    ]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
