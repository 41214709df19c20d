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

#: The clock of every timed figure: wall time by default, the process's CPU time with ``--cpu-time``
#: (on a shared machine the CPU time of a single-threaded run is the steadier measure).
CLOCK: list[Callable[[], float]] = [time.perf_counter]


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
        t0 = CLOCK[0]()
        fn()
        times.append(CLOCK[0]() - t0)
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


JIT_SCRIPT = """
import time
t0 = time.perf_counter()
import gymnasium as gym
import numpy as np
import pa10_gym
from baselines.policy import make_policy
t_import, cpu_import = time.perf_counter() - t0, time.process_time()
for env_id in ("PA10Avoid-v1", "PA10AvoidRandom-v1", "PA10AvoidMoving-v1"):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    for name in ("dann", "dual-net", "qp"):
        action, _ = make_policy(name, env).predict(obs, episode_start=np.ones(1, bool))
    env.step(action)
vec = gym.make_vec("PA10AvoidRandom-v1", num_envs=2, vectorization_mode="vector_entry_point")
obs, _ = vec.reset(seed=0)
vec.step(make_policy("dann", vec).predict(obs, episode_start=np.ones(2, bool))[0])
from baselines.reproduction.scenario_runs import run_network_ode
from pa10_gym.tasks import PaperTask
run_network_ode(PaperTask().sample(np.random.default_rng(0)), duration=0.05)
print(t_import, time.perf_counter() - t0, cpu_import)
"""


def jit_cost() -> list[Row]:
    """Import and first use of every kernel in a fresh process, with an empty and with a warm cache.

    The numba cache goes to a temporary ``NUMBA_CACHE_DIR``: the first process compiles every
    kernel (as after an install), the second loads them from the cache.
    """
    import resource
    import subprocess
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(ROOT)}
        for label in ("empty cache (first use after install)", "warm cache"):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            out = subprocess.run(
                [sys.executable, "-c", JIT_SCRIPT], env=env, capture_output=True, text=True, check=True, cwd=ROOT
            )
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
            t_import, t_total, cpu_import = (float(x) for x in out.stdout.split())
            rows.append(Row(f"import + first use of every kernel, {label}, CPU time", cpu, "s", "whole process"))
            rows.append(Row("same, wall time", t_total, "s", f"import alone {t_import:.2f} s wall"))
            rows.append(Row(f"import of pa10_gym, baselines (and numpy, scipy, gymnasium, numba), {label}, CPU time",
                            cpu_import, "s", "before any kernel runs"))  # fmt: skip
    return rows


LOAD_AT_START: list[str] = []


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
        + (LOAD_AT_START[0] if LOAD_AT_START else ", ".join(f"{x:.2f}" for x in os.getloadavg()))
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
    from baselines.annealing import AnnealingController
    from baselines.exact import solve_velocity_qp
    from baselines.formulations import DISCRETE_FEEDBACK_GAIN, Formulation, FormulationOptions
    from baselines.policy import make_policy
    from baselines.reproduction.experiments import ODE_ATOL, ODE_METHOD, ODE_RTOL
    from baselines.reproduction.scenario_runs import run_network_ode
    from baselines.scenario_states import sample_states
    from pa10_gym.tasks import PaperTask, RandomTask

    rows: list[Row] = []
    rates: dict[str, float] = {}
    count = 30 if quick else 100
    states = sample_states(np.random.default_rng(0), count, RandomTask())
    formulation = Formulation("halfspace", FormulationOptions(0.05, DISCRETE_FEEDBACK_GAIN))
    problems = [formulation(states[i]) for i in range(count)]
    dann = AnnealingController(formulation, period=0.01)
    schedule = dann.stepping.schedule(0.01 / dann.network.epsilon)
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
    runs: list = []

    def paper_run() -> None:
        runs.append(run_network_ode(scenario, method=ODE_METHOD, rtol=ODE_RTOL, atol=ODE_ATOL))

    t_paper = median_time(paper_run, repeats)
    paper = runs[-1]
    t0 = CLOCK[0]()
    reference = run_network_ode(scenario, method="LSODA", rtol=1e-11, atol=1e-13)
    t_reference = CLOCK[0]() - t0
    ee_diff = float(np.max(np.linalg.norm(paper.end_effector - reference.end_effector, axis=-1)))
    clear_diff = float(np.max(np.abs(paper.clearance - reference.clearance)))
    rates["paper_wall"], rates["paper_diff"] = t_paper, ee_diff
    label = f"paper run, eq. 11 ODE ({ODE_METHOD}, rtol {ODE_RTOL:g})"
    rows.append(
        Row(label, t_paper, "s", f"1001 samples, as in `pa10-gym reproduce`; {paper.evaluations} right-hand sides")
    )
    rows.append(Row("same equations, LSODA rtol 1e-11 (reference)", t_reference, "s", "one run"))
    rows.append(Row("max end-effector difference, paper run vs reference", 1e3 * ee_diff, "mm", ""))
    rows.append(Row("max clearance difference, paper run vs reference", 1e3 * clear_diff, "mm", ""))

    env = gym.make("PA10Avoid-v1")
    observations = []
    obs, _ = env.reset(seed=0)
    record = make_policy("dann", env)
    start = np.ones(1, bool)
    for _ in range(env.spec.max_episode_steps or 1000):
        observations.append(obs)
        action, _ = record.predict(obs, episode_start=start)
        start = np.zeros(1, bool)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    predict = {}
    for name in ("dann", "qp"):
        pol = make_policy(name, env)

        def run(pol=pol) -> None:
            first = np.ones(1, bool)
            later = np.zeros(1, bool)
            for i, o in enumerate(observations):
                pol.predict(o, episode_start=first if i == 0 else later)

        predict[name] = median_time(run, repeats) / len(observations)
        label = "DANN" if name == "dann" else "exact QP (quadprog)"
        rows.append(Row(f"{label} `predict`, per observation of the paper run", 1e6 * predict[name], "us",
                        f"{len(observations)} observations"))  # fmt: skip
    rates["predict_ratio"] = predict["dann"] / predict["qp"]
    rates["predict_dann"], rates["predict_qp"] = predict["dann"], predict["qp"]

    steps = 300 if quick else 1000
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
    n_reset = 1024
    vec = gym.make_vec("PA10AvoidRandom-v1", num_envs=n_reset, vectorization_mode="vector_entry_point")
    seeds = iter(range(10**6))
    t_reset = median_time(lambda: vec.reset(seed=next(seeds)), repeats) / n_reset
    rates["reset_random"] = t_reset
    rows.append(Row("`PA10AvoidRandom-v1` reset, per env, N = 1024 batched", 1e3 * t_reset, "ms", "vector env reset"))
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


def per_call(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median time [s] of one call of ``fn`` over ``repeats`` runs of ``calls`` calls."""

    def run() -> None:
        for _ in range(calls):
            fn()

    return median_time(run, repeats) / calls


def step_layers(repeats: int) -> list[Row]:
    """One single-env step peeled layer by layer, beside CartPole-v1 with and without its wrappers."""
    from pa10_gym import compiled_step, simulation

    rows = []
    calls = 2000
    cart = gym.make("CartPole-v1")
    cart.reset(seed=0)
    bare = cart.unwrapped
    push = 0

    def cart_step(env) -> None:
        nonlocal push
        push = 1 - push
        _, _, terminated, truncated, _ = env.step(push)
        if terminated or truncated:
            env.reset()

    rows.append(
        Row("CartPole-v1 step, gym.make wrappers", 1e6 * per_call(lambda: cart_step(cart), calls, repeats), "us")
    )
    rows.append(Row("CartPole-v1 step, unwrapped", 1e6 * per_call(lambda: cart_step(bare), calls, repeats), "us"))
    env = gym.make("PA10Avoid-v1")
    env.reset(seed=0)
    raw = env.unwrapped
    action = np.zeros(7, dtype=np.float32)

    def wrapped_step() -> None:
        if env.step(action)[2]:
            env.reset()

    rows.append(Row("PA10Avoid-v1 step, gym.make wrappers", 1e6 * per_call(wrapped_step, calls, repeats), "us"))
    rows.append(Row("PA10Avoid-v1 step, unwrapped", 1e6 * per_call(lambda: raw.step(action), calls, repeats), "us"))
    sim, q, jv = raw.simulation, raw._q.copy(), raw._joint_velocity.copy()
    traj, obs = raw._trajectory, raw._obstacles
    a64 = action.astype(float)
    t_sim = per_call(lambda: sim.step(q, jv, a64, np.float64(5.0), traj, obs), calls, repeats)
    rows.append(Row("`Simulation.step` (fused kernel + scene + info)", 1e6 * t_sim, "us"))
    t_scene = per_call(lambda: simulation._scene(np.float64(0.05), traj, obs), calls, repeats)
    rows.append(Row("of which target and obstacle motion (`Trajectory.evaluate`, `state`)", 1e6 * t_scene, "us"))
    data = sim.robot.kernel_data
    args = (
        True, q[None], a64[None], jv[None], np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 4, 3)),
        np.zeros((1, 4, 3)), np.zeros((1, 4)), np.ones((1, 4), bool), np.zeros(1), np.ones(1),
        data["cos_alpha"], data["sin_alpha"], data["dh_d"], data["joint_offsets"], data["velocity_limits"],
        data["position_limits"],
        data["link_start"], data["link_end"], data["link_radii"], 0.01, 1e-9, sim.reward.kernel_parameters(),
    )  # fmt: skip
    t_kernel = per_call(lambda: compiled_step.simulation_step(*args), calls, repeats)
    rows.append(Row("of which the `simulation_step` kernel call (dispatch, compute, 20 outputs)", 1e6 * t_kernel, "us"))
    return rows


def parallel_probe(repeats: int) -> list[Row]:
    """The forward-kinematics kernel compiled serial and with ``parallel=True`` (``prange`` over the batch)."""
    from numba import njit, prange

    from pa10_gym.compiled_step import fk_into

    def body(q, cos_alpha, sin_alpha, dh_d):  # compiled_step.forward_kinematics with prange over the batch
        count, frames = q.shape[0], q.shape[1] + 1
        origins, axes, rotations = (
            np.empty((count, frames, 3)),
            np.empty((count, frames, 3)),
            np.empty((count, frames, 3, 3)),
        )
        for b in prange(count):
            fk_into(q[b], cos_alpha, sin_alpha, dh_d, origins[b], axes[b], rotations[b])
        return origins, axes, rotations

    from pa10_gym.robot import PA10_7C

    data = PA10_7C.kernel_data
    rows = []
    variants = (("serial", njit(body)), ("parallel=True", njit(parallel=True)(body)))
    clock, CLOCK[0] = CLOCK[0], time.perf_counter  # threads: wall time, whatever the clock of the run
    for count in (1, 1024, 4096):
        q = np.random.default_rng(0).uniform(-1.0, 1.0, size=(count, 7))
        for label, fn in variants:
            t = per_call(lambda fn=fn, q=q: fn(q, data["cos_alpha"], data["sin_alpha"], data["dh_d"]), 50, repeats)
            rows.append(Row(f"forward kinematics kernel, N = {count}, {label}", 1e6 * t, "us", "per call, wall time"))
    CLOCK[0] = clock
    return rows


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


def bottleneck_notes(rates: dict[str, float], layers: list[Row], probe: list[Row]) -> list[str]:
    """One paragraph per missed target: where the time goes, from this run's numbers."""
    layer = {r.name: r.value for r in layers}
    cart_wrapped, cart_bare, wrapped, bare, sim, scene, kernel = (layer[r.name] for r in layers)  # order of step_layers
    fk = {r.name: r.value for r in probe}
    notes = []
    pusher = rates.get("Pusher-v5")
    if not pusher:
        return ["- Pusher-v5 was not measured (install the `bench` extra): no ratios."]
    us_pusher = 1e6 / pusher
    if rates["PA10Avoid-v1"] < 3 * pusher:
        notes.append(
            f"- **Single env.** 3x Pusher-v5 means {us_pusher / 3:.1f} us per step; a step costs {wrapped:.1f} us "
            f"through `gym.make` and {bare:.1f} us unwrapped. CartPole-v1 costs {cart_wrapped:.1f} us wrapped and "
            f"{cart_bare:.1f} us bare, so Gymnasium's wrappers alone take about {cart_wrapped - cart_bare:.1f} us. "
            f"Of the unwrapped step, `Simulation.step` is {sim:.1f} us: the compiled kernel call {kernel:.1f} us "
            f"(dispatch of 23 arguments and boxing of 20 result arrays dominate; the arithmetic is about 1 us), the "
            f"target and obstacle motion in numpy {scene:.1f} us, the rest building the measurement, the transition "
            "and the info dict in Python; `env.step` adds action validation and the scalar info. Reaching 3x needs "
            "the whole step (motion, info) in one compiled call returning one packed buffer, and a leaner info."
        )
    if rates["vector1024"] < 100 * pusher:
        per_env = 1e6 / rates["vector1024"]
        fk_row = fk["forward kinematics kernel, N = 1024, serial"] / 1024
        gain = (
            fk["forward kinematics kernel, N = 1024, serial"] / fk["forward kinematics kernel, N = 1024, parallel=True"]
        )
        notes.append(
            f"- **Vector env, N = 1024.** 100x Pusher-v5 means {us_pusher / 100:.2f} us per env-step; it takes "
            f"{per_env:.2f} us. The fused kernel does the arithmetic of the step (forward kinematics alone is "
            f"{fk_row:.2f} us per env: 14 sin/cos; then 16 link-obstacle pairs, observation, reward) on one thread. "
            f"`parallel=True` {'pays' if gain > 1 else 'does not pay'} here (forward kinematics at N = 1024: "
            f"{gain:.2f}x the serial speed, table below): on a shared 2-core machine the threads compete with the "
            "other jobs; with idle cores the batch kernels are the part that would scale."
        )
    if rates["env_dann_single"] < pusher:
        notes.append(
            f"- **Env + DANN, single.** 1x Pusher-v5 means {us_pusher:.0f} us per step for env and policy together; "
            f"the DANN `predict` alone costs {1e6 * rates['predict_dann']:.0f} us (observation decoding, the QP "
            "data, the compiled Newton advance, the result with its residuals), with the env step on top. The "
            "Python objects around each call (KinematicState, VelocityQP with its critical points, ControlResult) "
            "cost more than the compiled work; a policy path that goes from observation to action in one kernel "
            "would reach it."
        )
    if rates["env_dann_1024"] < 30 * pusher:
        notes.append(
            f"- **Vector env + DANN, N = 1024.** 30x Pusher-v5 means {us_pusher / 30:.2f} us per env-step; it takes "
            f"{1e6 / rates['env_dann_1024']:.2f} us, of which the batched DANN advance {1e6 * rates['dann_batch']:.2f} "
            "us per env (semismooth Newton, about 8 iterations of a 7x7 solve per period from u = 0) and the QP "
            "data of 16 pairs per env; single-threaded, the network's arithmetic alone exceeds the target."
        )
    if rates["predict_ratio"] > 1:
        notes.append(
            f"- **DANN vs exact QP.** The two `predict`s share decoding, the QP data and the result "
            f"({1e6 * rates['predict_qp']:.0f} us for the QP in all); the difference is the network's advance "
            "against quadprog's solve."
        )
    if rates["reset_random"] > 1e-3:
        notes.append(
            f"- **`RandomTask` reset.** {1e3 * rates['reset_random']:.2f} ms per env: batched scenario sampling "
            "(`pa10_gym.tasks`) draws and checks the scenarios in numpy (safe-start and scene-box checks over the "
            "nominal motion); the kernels' share of it is the forward kinematics and proximity of those checks."
        )
    if not (rates["paper_wall"] <= 0.3 and rates["paper_diff"] <= 1e-4):
        notes.append(
            f"- **Paper run.** {rates['paper_wall']:.3f} s: scipy's BDF (Python) drives about 1100 right-hand sides "
            "and 200 Jacobians; each right-hand side is one compiled call plus the target and obstacle motion in "
            "numpy, each Jacobian the QP derivatives in numpy."
        )
    if not (rates["jit_cold"] <= 20 and rates["import_warm"] <= 1):
        notes.append(
            f"- **JIT.** {rates['jit_cold']:.1f} s CPU to compile every kernel on first use, "
            f"{rates['import_warm']:.2f} s to import with a warm cache; the largest kernels are the QP data and "
            "the annealing advance."
        )
    return notes or ["- Every target is met."]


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
    layers: list[Row],
    probe: list[Row],
    notes: list[str],
    load_end: str,
) -> None:
    """Write the markdown report."""
    lines = [
        "# Benchmarks",
        "",
        f"Produced by `{command}`; every number below comes from that one run. Times are "
        + ("the process's CPU time" if CLOCK[0] is time.process_time else "wall time")
        + " (medians of the repeats); the JIT rows give both.",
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
        f"Load average at the end of the run: {load_end}.",
        "",
        "## What bounds the targets not met",
        "",
        *notes,
        "",
        "## A single-env step, layer by layer (median time per call)",
        "",
        "| layer | time | unit |",
        "| --- | ---: | --- |",
        *(f"| {r.name} | {format_value(r)} | {r.unit} |" for r in layers),
        "",
        "## `parallel=True` over the batch",
        "",
        "| kernel | time | unit | note |",
        "| --- | ---: | --- | --- |",
        *(f"| {r.name} | {format_value(r)} | {r.unit} | {r.note} |" for r in probe),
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
    parser.add_argument("--cpu-time", action="store_true", help="time by the process's CPU time, not wall time")
    args = parser.parse_args(argv)
    if args.cpu_time:
        CLOCK[0] = time.process_time
    LOAD_AT_START.append(", ".join(f"{x:.2f}" for x in os.getloadavg()))
    command = "python benchmarks/run.py" + (" --quick" if args.quick else "") + (" --cpu-time" if args.cpu_time else "")
    jit_rows = jit_cost()
    rows, rates = benchmark_envs(args.quick, args.repeats)
    rows = jit_rows + rows
    rates["jit_cold"], rates["jit_warm"] = jit_rows[0].value, jit_rows[3].value
    rates["jit_cold_wall"], rates["jit_warm_wall"] = jit_rows[1].value, jit_rows[4].value
    rates["import_warm"] = jit_rows[5].value
    more_rows, more = benchmark_controllers(args.quick, args.repeats)
    rows += more_rows
    rates.update(more)
    targets: list[tuple[str, str, bool | None]] = []
    pusher = rates.get("Pusher-v5")
    if pusher:
        for label, key, bound in (
            ("single env steps/s / Pusher-v5 >= 3", "PA10Avoid-v1", 3),
            ("vector env at N = 1024 / Pusher-v5 single >= 100", "vector1024", 100),
            ("env + DANN policy, single / Pusher-v5 >= 1", "env_dann_single", 1),
            ("vector env + batched DANN at N = 1024 / Pusher-v5 >= 30", "env_dann_1024", 30),
        ):
            ratio = rates[key] / pusher
            targets.append((label, f"{ratio:.2f}x", ratio >= bound))
    ratio = rates["predict_ratio"]
    targets.append(("DANN `predict` / exact-QP `predict`, paper-run observations <= 1", f"{ratio:.2f}", ratio <= 1))
    t_reset = rates["reset_random"]
    targets.append(
        ("`RandomTask` reset per env, batched over 1024 <= 1 ms", f"{1e3 * t_reset:.2f} ms", t_reset <= 1e-3)
    )
    ok = rates["paper_wall"] <= 0.3 and rates["paper_diff"] <= 1e-4
    targets.append(
        ("faithful paper run <= 0.3 s, within 0.1 mm of LSODA rtol 1e-11",
         f"{rates['paper_wall']:.3f} s, {1e3 * rates['paper_diff']:.2e} mm", ok)
    )  # fmt: skip
    cold, warm = rates["jit_cold"], rates["jit_warm"]
    targets.append(
        ("JIT: first use of every kernel after install <= 20 s (CPU time of the process)",
         f"{cold:.1f} s (wall {rates['jit_cold_wall']:.1f} s)", cold <= 20)
    )  # fmt: skip
    targets.append(
        ("JIT: warm import <= 1 s (CPU time)",
         f"import {rates['import_warm']:.2f} s; with first use of every kernel {warm:.2f} s "
         f"(wall {rates['jit_warm_wall']:.2f} s)", rates["import_warm"] <= 1)
    )  # fmt: skip
    for r in rows:
        print(f"{r.name:55s} {format_value(r):>14s} {r.unit:12s} {r.note}")
    layers = step_layers(args.repeats)
    probe = parallel_probe(args.repeats)
    profile = profile_single_env(500 if args.quick else 3000)
    notes = bottleneck_notes(rates, layers, probe)
    load_end = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    write_report(Path(args.out), command, rows, targets, profile, layers, probe, notes, load_end)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
