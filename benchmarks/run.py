"""Speed of pa10-gym beside its peers, measured in one run on one machine; writes BENCHMARKS.md.

    python benchmarks/run.py [--out BENCHMARKS.md] [--quick]

Every figure is the median of ``--repeats`` timed runs. Peers (Gymnasium's MuJoCo ``Pusher-v5``
needs the ``bench`` extra) are measured in the same process, and targets are stated as ratios
against them so that the table means the same on any machine.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import pa10_gym  # noqa: F401  (registers the env ids)

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Row:
    """One line of the results table."""

    name: str
    value: float
    unit: str
    note: str = ""


def median_time(fn: Callable[[], None], repeats: int) -> float:
    """Median wall time [s] of ``fn()`` over ``repeats`` calls (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def single_env_rate(env_id: str, steps: int, repeats: int) -> float:
    """Steps per second of ``gym.make(env_id)`` with pre-drawn random actions, resetting on episode end."""
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]

    def run() -> None:
        env.reset(seed=0)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return steps / median_time(run, repeats)


def vector_env_rate(env_id: str, num_envs: int, steps: int, repeats: int) -> float:
    """Env-steps per second of the native vector env with random actions."""
    vec = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, num_envs, 7)).astype(np.float32)

    def run() -> None:
        for a in actions:
            vec.step(a)

    return num_envs * steps / median_time(run, repeats)


def machine_description() -> list[str]:
    """Lines describing the machine and the software versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass

    def version(name: str) -> str:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return "not installed"

    packages = ("numpy", "scipy", "gymnasium", "mujoco", "quadprog", "stable-baselines3", "torch")
    return [
        f"- CPU: {cpu}, {os.cpu_count()} cores; Python {platform.python_version()} on {platform.system()}",
        "- " + ", ".join(f"{p} {version(p)}" for p in packages),
        f"- OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '(unset)')}",
        "- load average (1, 5, 15 min) at the start: "
        + ", ".join(f"{x:.2f}" for x in os.getloadavg())
        + " (other jobs on the machine slow every measurement; the ratios are taken within this run)",
    ]


def benchmark_envs(quick: bool, repeats: int) -> tuple[list[Row], dict[str, float]]:
    """Single-env and vector-env rates, with the peers."""
    rows: list[Row] = []
    rates: dict[str, float] = {}
    steps = 2000 if quick else 10000
    for env_id in ("PA10Avoid-v1", "Pusher-v5", "CartPole-v1"):
        try:
            rate = single_env_rate(env_id, steps, repeats)
        except (gym.error.DependencyNotInstalled, ImportError) as exc:
            rows.append(Row(f"single env `{env_id}`", float("nan"), "steps/s", f"not measured: {exc}"))
            continue
        rates[env_id] = rate
        rows.append(Row(f"single env `{env_id}`", rate, "steps/s", "random actions, gym.make wrappers"))
    for n in (1, 64, 1024, 4096):
        vsteps = max(20, (20000 if quick else 100000) // n)
        rate = vector_env_rate("PA10Avoid-v1", n, vsteps, repeats)
        rates[f"vector{n}"] = rate
        rows.append(Row(f"vector env `PA10Avoid-v1`, N = {n}", rate, "env-steps/s", f"{vsteps} steps"))
    return rows, rates


def benchmark_controllers(quick: bool, repeats: int) -> tuple[list[Row], dict[str, float]]:
    """DANN step against quadprog, the paper run against tight LSODA, env + DANN rates."""
    from baselines.annealing import AnnealingController, substep_schedule
    from baselines.exact import solve_velocity_qp
    from baselines.formulations import DISCRETE_FEEDBACK_GAIN, Formulation, FormulationOptions
    from baselines.policy import make_policy
    from baselines.reproduction import ODE_ATOL, ODE_METHOD, ODE_RTOL
    from baselines.simulation import run_network_ode, sample_states
    from pa10_gym.tasks import PaperTask, RandomTask

    rows: list[Row] = []
    rates: dict[str, float] = {}
    count = 30 if quick else 100
    states = sample_states(np.random.default_rng(0), count, RandomTask())
    formulation = Formulation("halfspace", FormulationOptions(0.05, DISCRETE_FEEDBACK_GAIN))
    problems = [formulation(states[i]) for i in range(count)]
    dann = AnnealingController(formulation, period=0.01)
    schedule = substep_schedule(0.01 / dann.network.epsilon, dann.substeps, dann.substep_ratio)
    zeros = np.zeros((1, 7))

    def dann_solves() -> None:
        for p in problems:
            dann.advance(p, zeros, schedule)

    def qp_solves() -> None:
        for p in problems:
            solve_velocity_qp(p)

    t_dann = median_time(dann_solves, repeats) / count
    t_qp = median_time(qp_solves, repeats) / count
    rates["dann_solve"], rates["qp_solve"] = t_dann, t_qp
    rows.append(Row("DANN step solve, one state (from u = 0, 10 ms period)", 1e6 * t_dann, "us", f"{count} states"))
    rows.append(Row("quadprog exact QP solve, same states", 1e6 * t_qp, "us", "solve_velocity_qp"))
    t_build = median_time(lambda: [formulation(states[i]) for i in range(count)], repeats) / count
    rows.append(Row("building one state's QP (shared by both)", 1e6 * t_build, "us", "Formulation.__call__"))
    n_batch = 1024
    batch_states = sample_states(np.random.default_rng(1), n_batch, RandomTask())
    batch_problem = formulation(batch_states)
    batch_zeros = np.zeros((n_batch, 7))
    t_batch = median_time(lambda: dann.advance(batch_problem, batch_zeros, schedule), repeats) / n_batch
    rates["dann_batch"] = t_batch
    rows.append(Row("DANN step solve, batched, per env (N = 1024)", 1e6 * t_batch, "us", "one advance call"))

    scenario = PaperTask().sample(np.random.default_rng(0))
    paper = run_network_ode(scenario, method=ODE_METHOD, rtol=ODE_RTOL, atol=ODE_ATOL)
    reference = run_network_ode(scenario, method="LSODA", rtol=1e-11, atol=1e-13)
    ee_diff = float(np.max(np.linalg.norm(paper.end_effector - reference.end_effector, axis=-1)))
    clear_diff = float(np.max(np.abs(paper.clearance - reference.clearance)))
    rates["paper_wall"], rates["paper_diff"] = paper.wall_time, ee_diff
    label = f"paper run, eq. 11 ODE ({ODE_METHOD}, rtol {ODE_RTOL:g}), wall time"
    rows.append(Row(label, paper.wall_time, "s", "1001 samples, as in `pa10-gym reproduce`"))
    rows.append(Row("same equations, LSODA rtol 1e-11 (reference), wall time", reference.wall_time, "s", ""))
    rows.append(Row("max end-effector difference, paper run vs reference", 1e3 * ee_diff, "mm", ""))
    rows.append(Row("max clearance difference, paper run vs reference", 1e3 * clear_diff, "mm", ""))

    steps = 300 if quick else 1000
    env = gym.make("PA10Avoid-v1")
    policy = make_policy("dann", env)

    def env_with_dann() -> None:
        obs, _ = env.reset(seed=0)  # the paper task's reset is cheap: no scenario sampling
        start = np.ones(1, bool)
        for _ in range(steps):
            action, _ = policy.predict(obs, episode_start=start)
            start = np.zeros(1, bool)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                obs, _ = env.reset()

    rate = steps / median_time(env_with_dann, repeats)
    rates["env_dann_single"] = rate
    rows.append(Row("env + DANN policy, single env", rate, "steps/s", "PA10Avoid-v1"))
    for n in (64, 1024):
        vec = gym.make_vec("PA10AvoidRandom-v1", num_envs=n, vectorization_mode="vector_entry_point")
        vpolicy = make_policy("dann", vec)
        vsteps = max(5, (2000 if quick else 20000) // n)

        first, _ = vec.reset(seed=0)  # drawing N random scenarios is not part of the step rate
        carry = {"obs": first, "start": np.ones(n, bool)}

        def vec_with_dann(vec=vec, vpolicy=vpolicy, vsteps=vsteps, carry=carry) -> None:
            obs, start = carry["obs"], carry["start"]
            for _ in range(vsteps):
                action, _ = vpolicy.predict(obs, episode_start=start)
                obs, _, terminated, truncated, _ = vec.step(action)
                start = terminated | truncated
            carry["obs"], carry["start"] = obs, start

        rate = n * vsteps / median_time(vec_with_dann, repeats)
        rates[f"env_dann_{n}"] = rate
        rows.append(
            Row(f"vector env `PA10AvoidRandom-v1` + DANN policy, N = {n}", rate, "env-steps/s", f"{vsteps} steps")
        )
    return rows, rates


def profile_single_env(steps: int) -> list[tuple[str, float, int]]:
    """Where a single-env step spends its time: ``(function, share of total, calls per step)``."""
    import cProfile
    import pstats

    env = gym.make("PA10Avoid-v1").unwrapped
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, 7)).astype(np.float32)
    profiler = cProfile.Profile()
    profiler.enable()
    for a in actions:
        env.step(a)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    total = sum(tt for (_cc, _nc, tt, _ct, _callers) in stats.values())
    rows = []
    for (filename, line, name), (_cc, calls, tottime, _ct, _callers) in stats.items():
        where = f"{Path(filename).name}:{line} {name}" if line else name
        rows.append((where, tottime / total, round(calls / steps)))
    rows.sort(key=lambda r: -r[1])
    numpy_calls = sum(
        calls for (filename, _l, _n), (_cc, calls, *_rest) in stats.items() if "numpy" in filename or filename == "~"
    )
    rows.append(("all numpy and built-in calls per step (count)", float("nan"), round(numpy_calls / steps)))
    return rows[:10] + rows[-1:]


def format_value(row: Row) -> str:
    """The value with sensible precision."""
    if not np.isfinite(row.value):
        return "n/a"
    if row.unit.endswith("steps/s"):
        return f"{row.value:,.0f}"
    return f"{row.value:.3g}"


def write_report(
    path: Path,
    command: str,
    rows: list[Row],
    targets: list[tuple[str, str, bool | None]],
    profile: list[tuple[str, float, int]],
) -> None:
    """Write the markdown report."""
    lines = [
        "# Benchmarks",
        "",
        f"Produced by `{command}`; every number below comes from that one run.",
        "",
        *machine_description(),
        "",
        "| measurement | value | unit | note |",
        "| --- | ---: | --- | --- |",
        *(f"| {r.name} | {format_value(r)} | {r.unit} | {r.note} |" for r in rows),
        "",
        "## Targets (ratios from this run)",
        "",
        "| target | measured | met |",
        "| --- | --- | --- |",
        *(f"| {t} | {m} | {'yes' if ok else 'no' if ok is not None else 'n/a'} |" for t, m, ok in targets),
        "",
        "## Where a single-env step spends its time (cProfile, own time)",
        "",
        "| function | share of step time | calls per step |",
        "| --- | ---: | ---: |",
        *(
            f"| `{name}` | {'' if share != share else f'{100 * share:.1f} %'} | {calls} |"
            for name, share, calls in profile
        ),
        "",
    ]
    path.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and write the report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"), help="report file")
    parser.add_argument("--quick", action="store_true", help="fewer steps (for a smoke run)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per measurement")
    args = parser.parse_args(argv)
    command = "python benchmarks/run.py" + (" --quick" if args.quick else "")
    rows, rates = benchmark_envs(args.quick, args.repeats)
    more_rows, more = benchmark_controllers(args.quick, args.repeats)
    rows += more_rows
    rates.update(more)
    targets: list[tuple[str, str, bool | None]] = []
    pusher = rates.get("Pusher-v5")
    if pusher:
        ratio = rates["PA10Avoid-v1"] / pusher
        targets.append(("single env >= 2x Pusher-v5", f"{ratio:.2f}x", ratio >= 2))
        ratio = rates["vector1024"] / pusher
        targets.append(("vector env at N = 1024 >= 100x Pusher-v5 single", f"{ratio:.1f}x", ratio >= 100))
    ratio = rates["dann_solve"] / rates["qp_solve"]
    targets.append(("DANN step <= 3x the quadprog solve", f"{ratio:.1f}x", ratio <= 3))
    targets.append(
        ("batched DANN <= 5 us per env at N = 1024", f"{1e6 * rates['dann_batch']:.1f} us", rates["dann_batch"] <= 5e-6)
    )
    ok = rates["paper_wall"] <= 1.0 and rates["paper_diff"] <= 1e-4
    targets.append(
        ("paper run <= 1 s and within 0.1 mm of the reference",
         f"{rates['paper_wall']:.2f} s, {1e3 * rates['paper_diff']:.2e} mm", ok)
    )  # fmt: skip
    rate = rates["env_dann_single"]
    targets.append(("env + DANN single >= 10k steps/s", f"{rate:,.0f} steps/s", rate >= 1e4))
    for r in rows:
        print(f"{r.name:55s} {format_value(r):>14s} {r.unit:12s} {r.note}")
    profile = profile_single_env(500 if args.quick else 3000)
    write_report(Path(args.out), command, rows, targets, profile)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
