"""Speed of pa10-gym beside its peers, measured in one run on one machine; writes BENCHMARKS.md.

    python benchmarks/run.py [--out BENCHMARKS.md] [--quick] [--cpu-time]

Every figure is the median of ``--repeats`` timed runs. Peers (Gymnasium's MuJoCo ``Pusher-v5``
needs the ``bench`` extra) are measured in the same process, and targets are stated as ratios
against them so that the table means the same on any machine. On a shared machine the speed of
every run drifts with the other jobs, so each ratio target is measured in rounds: Pusher-v5, the
measured rate, Pusher-v5 again, and the round's ratio is the rate over the mean of its two Pusher
readings; the table gives the median over the rounds.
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
from typing import Any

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


def paired_ratio(rate: Callable[[], float], peer: Callable[[], float], rounds: int) -> tuple[float, float, float]:
    """``(rate, peer rate, ratio)``: medians over ``rounds`` rounds of peer, rate, peer, each round's
    ratio the rate over the mean of its two peer readings."""
    rates, peers, ratios = [], [], []
    for _ in range(rounds):
        before = peer()
        value = rate()
        after = peer()
        rates.append(value)
        peers.extend((before, after))
        ratios.append(value / (0.5 * (before + after)))
    return statistics.median(rates), statistics.median(peers), statistics.median(ratios)


def random_action_run(env_id: str, steps: int) -> Callable[[], None]:
    """A run of ``steps`` steps of ``gym.make(env_id)`` with pre-drawn random actions, resetting on episode end."""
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

    return run


def single_env_rate(env_id: str, steps: int, repeats: int) -> float:
    """Steps per second of ``gym.make(env_id)`` with pre-drawn random actions (:func:`random_action_run`)."""
    return steps / median_time(random_action_run(env_id, steps), repeats)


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


def env_with_policy(env: Any, policy: Any, steps: int) -> Callable[[], None]:
    """A run of ``steps`` steps of a single env driven by ``policy`` (resets at episode ends)."""

    def run() -> None:
        obs, _ = env.reset(seed=0)  # the paper task's reset is cheap: no scenario sampling
        start = np.ones(1, bool)
        for _ in range(steps):
            action, _ = policy.predict(obs, episode_start=start)
            start = np.zeros(1, bool)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                obs, _ = env.reset()

    return run


def vector_with_policy(vec: Any, policy: Any, steps: int) -> Callable[[], None]:
    """A run of ``steps`` steps of a vector env driven by ``policy``, carrying on from the last run."""
    first, _ = vec.reset(seed=0)  # drawing N random scenarios is not part of the step rate
    carry = {"obs": first, "start": np.ones(vec.num_envs, bool)}

    def run() -> None:
        obs, start = carry["obs"], carry["start"]
        for _ in range(steps):
            action, _ = policy.predict(obs, episode_start=start)
            obs, _, terminated, truncated, _ = vec.step(action)
            start = terminated | truncated
        carry["obs"], carry["start"] = obs, start

    return run


def newton_iterations(steps: int) -> dict[str, float]:
    """Mean Newton iterations per period of the DANN in closed loop (the vector env, 64 envs of
    ``PA10AvoidRandom-v1``): the controller's own path (neurons kept between periods, each substep's
    Newton iteration from the previous substep's solution) and the compiled policy (the first
    substep's iteration warm-started from the previous period's solution); and from ``u = 0``."""
    from baselines.policy import make_policy

    out = {}
    for label in ("python", "compiled"):
        vec = gym.make_vec("PA10AvoidRandom-v1", num_envs=64, vectorization_mode="vector_entry_point")
        policy = make_policy("dann", vec)
        if label == "python":
            policy.compiled = None
        obs, _ = vec.reset(seed=0)
        start = np.ones(64, bool)
        counts = []
        for _ in range(steps):
            action, _ = policy.predict(obs, episode_start=start)
            counts.append(policy.last_result.iterations)
            obs, _, terminated, truncated, _ = vec.step(action)
            start = terminated | truncated
        out[label] = float(np.mean(counts))
    return out


def benchmark_controllers(quick: bool, repeats: int) -> tuple[list[Row], dict[str, float]]:
    """DANN step against quadprog, the paper run against tight LSODA, predict and env + policy rates."""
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
    from_zero = float(np.mean([dann.advance(p, zeros, schedule)[1][0] for p in problems]))
    rates["dann_solve"], rates["qp_solve"], rates["iterations_from_zero"] = t_dann, t_qp, from_zero
    rows.append(Row("DANN step solve, one state (from u = 0, 10 ms period)", 1e6 * t_dann, "us",
                    f"{count} states, {from_zero:.1f} Newton iterations"))  # fmt: skip
    rows.append(Row("quadprog exact QP solve, same states", 1e6 * t_qp, "us", "solve_velocity_qp"))
    t_build = median_time(lambda: [formulation(states[i]) for i in range(count)], repeats) / count
    rows.append(Row("building one state's QP (shared by both)", 1e6 * t_build, "us", "Formulation.__call__"))
    n_batch = 1024
    batch_states = sample_states(np.random.default_rng(1), n_batch, RandomTask())
    batch_problem = formulation(batch_states)
    batch_zeros = np.zeros((n_batch, 7))
    t_batch = median_time(lambda: dann.advance(batch_problem, batch_zeros, schedule), repeats) / n_batch
    rates["dann_batch"] = t_batch
    rows.append(Row("DANN step solve, batched, per env (N = 1024)", 1e6 * t_batch, "us", "one advance call, u = 0"))
    iterations = newton_iterations(60 if quick else 200)
    rates["iterations_python"], rates["iterations_compiled"] = iterations["python"], iterations["compiled"]
    rows.append(Row("DANN Newton iterations per period, closed loop, controller's path", iterations["python"], "",
                    "64 envs of PA10AvoidRandom-v1; neurons kept between periods"))  # fmt: skip
    rows.append(Row("DANN Newton iterations per period, closed loop, compiled policy", iterations["compiled"], "",
                    "first substep warm-started from the previous period's solution"))  # fmt: skip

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
        for path in ("compiled", "python"):
            pol = make_policy(name, env)
            if path == "python":
                pol.compiled = None

            def run(pol=pol) -> None:
                first = np.ones(1, bool)
                later = np.zeros(1, bool)
                for i, o in enumerate(observations):
                    pol.predict(o, episode_start=first if i == 0 else later)

            predict[name, path] = median_time(run, repeats) / len(observations)
            label = "DANN" if name == "dann" else "exact QP (quadprog)"
            how = "one compiled call" if path == "compiled" else "the controller's Python path"
            rows.append(Row(f"{label} `predict`, per observation of the paper run, {how}",
                            1e6 * predict[name, path], "us", f"{len(observations)} observations"))  # fmt: skip
    rates["predict_ratio"] = predict["dann", "compiled"] / predict["qp", "compiled"]
    rates["predict_dann"], rates["predict_qp"] = predict["dann", "compiled"], predict["qp", "compiled"]
    rates["predict_dann_python"], rates["predict_qp_python"] = predict["dann", "python"], predict["qp", "python"]

    steps = 300 if quick else 1000
    rate = steps / median_time(env_with_policy(env, make_policy("dann", env), steps), repeats)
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
        vsteps = max(5, (2000 if quick else 20000) // n)
        rate = n * vsteps / median_time(vector_with_policy(vec, make_policy("dann", vec), vsteps), repeats)
        rates[f"env_dann_{n}"] = rate
        rows.append(
            Row(f"vector env `PA10AvoidRandom-v1` + DANN policy, N = {n}", rate, "env-steps/s", f"{vsteps} steps")
        )
    return rows, rates


def ratio_targets(quick: bool, rounds: int) -> dict[str, tuple[float, float, float]]:
    """The four rate targets, each measured in rounds beside Pusher-v5 (:func:`paired_ratio`)."""
    from baselines.policy import make_policy

    steps = 1000 if quick else 4000
    pusher = gym.make("Pusher-v5")
    pusher.reset(seed=0)
    pusher.action_space.seed(0)
    push_actions = [pusher.action_space.sample() for _ in range(steps)]

    def pusher_rate() -> float:
        start = time.process_time() if CLOCK[0] is time.process_time else time.perf_counter()
        pusher.reset(seed=0)
        for a in push_actions:
            _, _, terminated, truncated, _ = pusher.step(a)
            if terminated or truncated:
                pusher.reset()
        return steps / ((time.process_time() if CLOCK[0] is time.process_time else time.perf_counter()) - start)

    def timed(run: Callable[[], None], work: int) -> Callable[[], float]:
        run()  # warm-up

        def rate() -> float:
            start = CLOCK[0]()
            run()
            return work / (CLOCK[0]() - start)

        return rate

    single = random_action_run("PA10Avoid-v1", steps)
    vec = gym.make_vec("PA10Avoid-v1", num_envs=1024, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    vec_steps = 20 if quick else 60
    vec_actions = np.random.default_rng(0).uniform(-1, 1, size=(vec_steps, 1024, 7)).astype(np.float32)

    def vector() -> None:
        for a in vec_actions:
            vec.step(a)

    dann_env = gym.make("PA10Avoid-v1")
    dann_steps = 300 if quick else 1000
    dann_vec = gym.make_vec("PA10AvoidRandom-v1", num_envs=1024, vectorization_mode="vector_entry_point")
    dann_vec_steps = 5 if quick else 20
    measures = {
        "PA10Avoid-v1": timed(single, steps),
        "vector1024": timed(vector, 1024 * vec_steps),
        "env_dann_single": timed(env_with_policy(dann_env, make_policy("dann", dann_env), dann_steps), dann_steps),
        "env_dann_1024": timed(
            vector_with_policy(dann_vec, make_policy("dann", dann_vec), dann_vec_steps), 1024 * dann_vec_steps
        ),
    }
    pusher_rate()
    return {key: paired_ratio(rate, pusher_rate, rounds) for key, rate in measures.items()}


def per_call(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median time [s] of one call of ``fn`` over ``repeats`` runs of ``calls`` calls."""

    def run() -> None:
        for _ in range(calls):
            fn()

    return median_time(run, repeats) / calls


def step_layers(repeats: int) -> list[Row]:
    """Where the time of a step goes: the single env peeled layer by layer beside CartPole-v1, the
    vector env's step and the DANN policy at N = 1024 split into the compiled call and the rest."""
    from baselines.policy import make_policy
    from pa10_gym.env import validate_action
    from pa10_gym.vector_env import _vector_info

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
    t_validate = per_call(lambda: validate_action(action, (7,), finite=False), calls, repeats)
    rows.append(Row("of which validating the action (dtype, shape; float64)", 1e6 * t_validate, "us"))
    buffers = raw._buffers
    a64 = action.astype(float)
    t_kernel = per_call(lambda: buffers.step(a64), calls, repeats)
    rows.append(Row("of which the compiled step (`step_envs`: dispatch and the whole step)", 1e6 * t_kernel, "us"))
    t_out = per_call(raw._outputs, calls, repeats)
    rows.append(Row("of which the observation copy and the info from views", 1e6 * t_out, "us"))
    n = 1024
    vec = gym.make_vec("PA10Avoid-v1", num_envs=n, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    vec_action = np.random.default_rng(0).uniform(-1, 1, size=(n, 7)).astype(np.float32)
    vec_calls = 30
    t_vec = per_call(lambda: vec.step(vec_action), vec_calls, repeats)
    rows.append(Row("vector env step, N = 1024, per env", 1e9 * t_vec / n, "ns"))
    vbuf = vec.unwrapped._buffers
    v64 = vec_action.astype(float)
    t_vkernel = per_call(lambda: vbuf.step(v64), vec_calls, repeats)
    rows.append(Row("of which the compiled step, per env", 1e9 * t_vkernel / n, "ns"))
    t_vinfo = per_call(lambda: _vector_info(vbuf.info()), vec_calls, repeats)
    rows.append(Row("of which the vector info (17 keys and their masks, copied), per env", 1e9 * t_vinfo / n, "ns"))
    dvec = gym.make_vec("PA10AvoidRandom-v1", num_envs=n, vectorization_mode="vector_entry_point")
    policy = make_policy("dann", dvec)
    obs, _ = dvec.reset(seed=0)
    for _ in range(5):
        obs, *_ = dvec.step(policy.predict(obs)[0])
    t_predict = per_call(lambda: policy.predict(obs), vec_calls, repeats)
    rows.append(Row("DANN `predict`, N = 1024, per env", 1e9 * t_predict / n, "ns"))
    compiled = policy.compiled
    t_call = per_call(lambda: compiled(obs, (n,)), vec_calls, repeats)
    rows.append(Row("of which the compiled policy (rows, Newton, action), per env", 1e9 * t_call / n, "ns",
                    f"{float(np.mean(compiled.stats[:, 0])):.2f} Newton iterations, "
                    f"{float(np.mean(compiled.stats[:, 4])):.2f} rows per state"))  # fmt: skip
    return rows


def thread_probe(repeats: int) -> list[Row]:
    """The env step and the DANN policy, serial and threaded (:mod:`pa10_gym.threads`), wall time."""
    from baselines.policy import make_policy
    from pa10_gym import threads

    rows = []
    before, clock = threads.thread_mode(), CLOCK[0]
    CLOCK[0] = time.perf_counter  # threads: wall time, whatever the clock of the run
    try:
        for n in (64, 1024, 4096):
            vec = gym.make_vec("PA10AvoidRandom-v1", num_envs=n, vectorization_mode="vector_entry_point")
            policy = make_policy("dann", vec)
            obs, _ = vec.reset(seed=0)
            action = np.random.default_rng(0).uniform(-0.2, 0.2, size=(n, 7)).astype(np.float32)
            for mode in ("serial", "threads"):
                threads.set_thread_mode(mode)
                t_step = per_call(lambda vec=vec, action=action: vec.step(action), 10, repeats)
                t_dann = per_call(lambda policy=policy, obs=obs: policy.predict(obs), 10, repeats)
                rows.append(Row(f"vector env step, N = {n}, {mode}", 1e9 * t_step / n, "ns per env", "wall time"))
                rows.append(Row(f"DANN `predict`, N = {n}, {mode}", 1e9 * t_dann / n, "ns per env", "wall time"))
    finally:
        threads.set_thread_mode(before)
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
    names = [r.name for r in layers]
    cart_wrapped, cart_bare, wrapped, bare, validate, kernel, outputs = (layer[k] for k in names[:7])
    vec_env, vec_kernel, vec_info, dann_env, dann_kernel = (layer[k] for k in names[7:12])
    threaded = {r.name: r.value for r in probe}
    notes = []
    pusher = rates.get("Pusher-v5")
    if not pusher:
        return ["- Pusher-v5 was not measured (install the `bench` extra): no ratios."]
    us_pusher = 1e6 / rates["pusher_paired"]
    if rates["ratio_PA10Avoid-v1"] < 3:
        notes.append(
            f"- **Single env.** 3x Pusher-v5 means {us_pusher / 3:.1f} us per step; a step costs {wrapped:.1f} us "
            f"through `gym.make` and {bare:.1f} us unwrapped (CartPole-v1: {cart_wrapped:.1f} and {cart_bare:.1f} "
            f"us): the action check {validate:.1f} us, the compiled step {kernel:.1f} us, the observation and the "
            f"info {outputs:.1f} us."
        )
    if rates["ratio_vector1024"] < 100:
        serial, fast = (
            threaded.get("vector env step, N = 1024, serial"),
            threaded.get("vector env step, N = 1024, threads"),
        )
        notes.append(
            f"- **Vector env, N = 1024.** 100x Pusher-v5 means {1e3 * us_pusher / 100:.0f} ns per env-step; it "
            f"takes {vec_env:.0f} ns: the compiled step {vec_kernel:.0f} ns (14 sines and cosines of the forward "
            f"kinematics, the target's and obstacles' motion, up to 16 link-obstacle pairs, the reward's tanh, "
            f"the observation) and the vector info {vec_info:.0f} ns. Threads "
            + (f"take {fast:.0f} ns against {serial:.0f} ns serial (table below)" if serial and fast else "")
            + ": on a shared 2-core machine they compete with the other jobs."
        )
    if rates["ratio_env_dann_single"] < 1:
        notes.append(
            f"- **Env + DANN, single.** 1x Pusher-v5 means {us_pusher:.0f} us per step for env and policy; the "
            f"DANN `predict` costs {1e6 * rates['predict_dann']:.1f} us, the env step {wrapped:.1f} us."
        )
    if rates["ratio_env_dann_1024"] < 30:
        notes.append(
            f"- **Vector env + DANN, N = 1024.** 30x Pusher-v5 means {1e3 * us_pusher / 30:.0f} ns per env-step "
            f"for env and policy; the env step takes {vec_env:.0f} ns and the DANN `predict` {dann_env:.0f} ns, of "
            f"which the compiled policy {dann_kernel:.0f} ns: the rows (forward kinematics, 16 pairs) and "
            f"{rates['iterations_compiled']:.1f} semismooth Newton iterations per period (each a 7 x 7 system "
            "built and solved; one per implicit substep is the least the four substeps of the network's "
            "period allow), on one thread."
        )
    if rates["predict_ratio"] > 0.5:
        notes.append(
            f"- **DANN vs exact QP.** The compiled DANN `predict` takes {1e6 * rates['predict_dann']:.1f} us, the "
            f"compiled QP path {1e6 * rates['predict_qp']:.1f} us (quadprog's solve is most of it)."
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
            f"{rates['import_warm']:.2f} s to import with a warm cache; the largest kernels are the env step, "
            "the QP data, the annealing policy and the annealing advance."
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
        + " (medians of the repeats) but for the JIT rows, which give both, and the threads table (wall "
        "time). The ratio targets are measured in rounds beside Pusher-v5 (module docstring of "
        "`benchmarks/run.py`).",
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
        "## Where a step's time goes (median time per call)",
        "",
        "| layer | time | unit | note |",
        "| --- | ---: | --- | --- |",
        *(f"| {r.name} | {format_value(r)} | {r.unit} | {r.note} |" for r in layers),
        "",
        "## Threads (`pa10_gym.threads`; serial is the default)",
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
    parser.add_argument("--rounds", type=int, default=5, help="rounds of each ratio target beside Pusher-v5")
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
    if rates.get("Pusher-v5"):
        paired = ratio_targets(args.quick, args.rounds)
        peers = []
        for label, key, bound in (
            ("single env steps/s / Pusher-v5 >= 3", "PA10Avoid-v1", 3),
            ("vector env at N = 1024 / Pusher-v5 single >= 100", "vector1024", 100),
            ("env + DANN policy, single / Pusher-v5 >= 1", "env_dann_single", 1),
            ("vector env + batched DANN at N = 1024 / Pusher-v5 >= 30", "env_dann_1024", 30),
        ):
            rate, peer, ratio = paired[key]
            rates[f"ratio_{key}"] = ratio
            peers.append(peer)
            targets.append((label, f"{ratio:.2f}x ({rate:,.0f} against {peer:,.0f} per s)", ratio >= bound))
        rates["pusher_paired"] = statistics.median(peers)
    ratio = rates["predict_ratio"]
    targets.append(("DANN `predict` / exact-QP `predict`, paper-run observations <= 0.5", f"{ratio:.2f}", ratio <= 0.5))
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
    targets.append(
        ("fewer DANN Newton iterations per period (closed loop)",
         f"{rates['iterations_python']:.2f} -> {rates['iterations_compiled']:.2f} "
         f"({rates['iterations_from_zero']:.1f} from u = 0)",
         rates["iterations_compiled"] < rates["iterations_python"])
    )  # fmt: skip
    for r in rows:
        print(f"{r.name:55s} {format_value(r):>14s} {r.unit:12s} {r.note}")
    layers = step_layers(args.repeats)
    probe = thread_probe(args.repeats)
    profile = profile_single_env(500 if args.quick else 3000)
    if not rates.get("Pusher-v5"):
        notes = ["- Pusher-v5 was not measured (install the `bench` extra): no ratios."]
    else:
        notes = bottleneck_notes(rates, layers, probe)
    load_end = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    write_report(Path(args.out), command, rows, targets, profile, layers, probe, notes, load_end)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
