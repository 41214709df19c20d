"""Reference rollouts of the env's step, single and batched, and the file that keeps them.

    python tests/step_reference.py [--out tests/data/step_reference.npz]

records, from the code of the checkout it runs in, the observations, rewards, flags and every
``info`` key of fixed-seed rollouts with random actions (entries beyond [-1, 1] included) on every
registered id, each v2 handicap, both action modes, ``frame_skip``, the vector env's three autoreset
modes and rollouts that end in collisions; and the annealing network's actions on recorded
observations, single and batched. ``tests/test_step_reference.py`` replays the same rollouts on the
current code and compares them with the file (the file names the revision that produced it).
"""

from __future__ import annotations

import argparse
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import pa10_gym  # registers the ids
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION

REFERENCE_FILE = Path(__file__).resolve().parent / "data" / "step_reference.npz"

#: Steps per rollout.
STEPS = 40
#: Envs of a batched rollout.
NUM_ENVS = 3


def collision_obstacle() -> np.ndarray:
    """An obstacle (centre and radius, ``(1, 4)``) that the forearm sweeps into when joint 1 turns
    positive from the paper's initial configuration: a ball on the forearm's path 0.1 rad ahead."""
    q = np.array(PAPER_INITIAL_CONFIGURATION)
    q[0] += 0.1
    origins = PA10_7C.forward(q).origins
    point = 0.5 * (origins[3] + origins[5])
    return np.concatenate([point, [0.01]])[None]


def collision_actions(size: int, rng: np.random.Generator) -> np.ndarray:
    """Random actions with joint 1 held at +0.6 (toward :func:`collision_obstacle`), ``(STEPS, size)``."""
    actions = rng.uniform(-0.05, 0.05, (STEPS, size))
    actions[:, 0] = 0.6
    return actions


def _case(env_id: str, kwargs: dict[str, Any] | None = None, **extra: Any) -> dict[str, Any]:
    return {"env_id": env_id, "kwargs": dict(kwargs or {}), **extra}


V2_HANDICAPS: dict[str, dict[str, Any]] = {
    "model_error": {"model_error": 0.03, "model_error_seed": 2},
    "sensor_noise": {"sensor_noise": 0.02},
    "latency": {"action_latency": 2},
    "hidden_velocity": {"observe_obstacle_velocity": False},
    "speed_scale": {"obstacle_speed_scale": 3.0},
    "ee_velocity": {"action_mode": "ee_velocity"},
    "frame_skip": {"frame_skip": 3},
    "horizon": {"frame_skip": 30},  # a 33-step horizon: the env truncates within the rollout
    "no_horizon": {"truncate_at_horizon": False, "dt": 0.02},
    "combined": {
        "action_mode": "ee_velocity",
        "frame_skip": 2,
        "model_error": 0.02,
        "sensor_noise": 0.01,
        "action_latency": 1,
        "observe_obstacle_velocity": False,
    },
}


def single_cases() -> dict[str, dict[str, Any]]:
    """Single-env rollouts: every id, each handicap, and rollouts into an obstacle."""
    cases = {f"single/{env_id}": _case(env_id) for env_id in pa10_gym.ENV_IDS}
    for name, kwargs in V2_HANDICAPS.items():
        cases[f"single/moving-v2/{name}"] = _case("PA10AvoidMoving-v2", kwargs)
    for version in ("v1", "v2"):
        for label, kwargs in (
            ("", {}),
            ("/frame_skip", {"frame_skip": 4}),
            ("/no_termination", {"terminate_on_collision": False}),
            ("/ee_velocity", {"action_mode": "ee_velocity", "model_error": 0.01}),
        ):
            cases[f"single/collision-{version}{label}"] = _case(f"PA10Avoid-{version}", kwargs, collide=True)
    return cases


def vector_cases() -> dict[str, dict[str, Any]]:
    """Batched rollouts: every id, the autoreset modes, the handicaps, and a rollout into an obstacle."""
    cases = {f"vector/{env_id}": _case(env_id) for env_id in pa10_gym.ENV_IDS}
    for mode in ("SameStep", "Disabled"):
        cases[f"vector/random-v2/{mode}"] = _case("PA10AvoidRandom-v2", autoreset_mode=mode)
    for name in ("model_error", "sensor_noise", "latency", "hidden_velocity", "ee_velocity", "frame_skip", "combined"):
        cases[f"vector/moving-v2/{name}"] = _case("PA10AvoidMoving-v2", V2_HANDICAPS[name])
    cases["vector/sensor_noise/SameStep"] = _case(
        "PA10AvoidRandom-v2", {"sensor_noise": 0.02}, autoreset_mode="SameStep"
    )
    for version in ("v1", "v2"):
        cases[f"vector/collision-{version}"] = _case(f"PA10Avoid-{version}", {"frame_skip": 2}, collide=True)
    return cases


def rollout_actions(case: dict[str, Any], size: int, num_envs: int | None = None) -> np.ndarray:
    """The actions of a rollout, ``(STEPS, size)`` or ``(STEPS, num_envs, size)``: uniform in
    [-1.4, 1.4], or toward :func:`collision_obstacle` for the collision cases."""
    if num_envs is None:
        rng = np.random.default_rng(7)
        return collision_actions(size, rng) if case.get("collide") else rng.uniform(-1.4, 1.4, (STEPS, size))
    rng = np.random.default_rng(8)
    if case.get("collide"):
        actions = np.stack([collision_actions(size, rng) for _ in range(num_envs)], axis=1)
        actions[:, 1, 0] = 0.2  # one env slower: the episodes end at different steps
        return actions
    return rng.uniform(-1.4, 1.4, (STEPS, num_envs, size))


def _flat(prefix: str, info: dict[str, Any], out: dict[str, np.ndarray]) -> None:
    for key, value in info.items():
        if key == "final_info":
            _flat(f"{prefix}final_info.", value, out)
        elif key == "final_obs":
            size = next((len(o) for o in value if o is not None), 0)
            out[f"{prefix}final_obs"] = np.stack([np.full(size, np.nan, np.float32) if o is None else o for o in value])
        else:
            out[f"{prefix}{key}"] = np.asarray(value)


def _stack(records: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Each field stacked over the records; a field some records lack gets ``<field>@index``, the records
    that have it (``final_obs`` and ``final_info`` come only with the steps where an episode ended)."""
    out = {}
    for key in sorted({k for r in records for k in r}):
        have = [i for i, r in enumerate(records) if key in r]
        out[key] = np.stack([records[i][key] for i in have])
        if len(have) < len(records):
            out[f"{key}@index"] = np.array(have)
    return out


def run_single(case: dict[str, Any]) -> dict[str, np.ndarray]:
    """A single env's rollout: ``{"step/<field>": (steps, ...), "reset/<field>": (resets, ...)}``."""
    env = gym.make(case["env_id"], max_episode_steps=25, **case["kwargs"])
    options = {"obstacles": collision_obstacle()} if case.get("collide") else None
    actions = rollout_actions(case, env.action_space.shape[0])
    resets, steps = [], []

    def reset(seed: int | None) -> None:
        obs, info = env.reset(seed=seed, options=options)
        record = {"obs": obs}
        _flat("info.", info, record)
        resets.append(record)

    reset(3)
    for i, action in enumerate(actions):
        dtype = np.float32 if i % 2 else np.float64
        obs, reward, terminated, truncated, info = env.step(action.astype(dtype))
        record = {"obs": obs, "reward": np.float64(reward), "terminated": terminated, "truncated": truncated}
        _flat("info.", info, record)
        steps.append(record)
        if terminated or truncated:
            reset(None)
    env.close()
    return {
        **{f"step/{k}": v for k, v in _stack(steps).items()},
        **{f"reset/{k}": v for k, v in _stack(resets).items()},
    }


def run_vector(case: dict[str, Any]) -> dict[str, np.ndarray]:
    """A vector env's rollout of :data:`NUM_ENVS` envs, as :func:`run_single`."""
    mode = case.get("autoreset_mode", "NextStep")
    vec = gym.make_vec(
        case["env_id"],
        num_envs=NUM_ENVS,
        vectorization_mode="vector_entry_point",
        max_episode_steps=15,
        autoreset_mode=mode,
        **case["kwargs"],
    )
    options = {"obstacles": collision_obstacle()} if case.get("collide") else None
    actions = rollout_actions(case, vec.single_action_space.shape[0], NUM_ENVS)
    resets, steps = [], []

    def reset(**kwargs: Any) -> None:
        obs, info = vec.reset(**kwargs)
        record = {"obs": obs}
        _flat("info.", info, record)
        resets.append(record)

    reset(seed=5, options=options)
    for i, action in enumerate(actions):
        dtype = np.float32 if i % 2 else np.float64
        obs, reward, terminated, truncated, info = vec.step(action.astype(dtype))
        record = {"obs": obs, "reward": reward, "terminated": terminated, "truncated": truncated}
        _flat("info.", info, record)
        steps.append(record)
        done = terminated | truncated
        if mode == "Disabled" and done.any():
            reset(options={**(options or {}), "reset_mask": done})
    vec.close()
    return {
        **{f"step/{k}": v for k, v in _stack(steps).items()},
        **{f"reset/{k}": v for k, v in _stack(resets).items()},
    }


def dann_observations() -> dict[str, dict[str, Any]]:
    """Observation sequences for the annealing network's policy: an env driven by the network."""
    return {
        "dann/paper-v1": {"env_id": "PA10Avoid-v1", "kwargs": {}, "num_envs": None},
        "dann/random-v2": {"env_id": "PA10AvoidRandom-v2", "kwargs": {}, "num_envs": None},
        "dann/moving-v2/ee_velocity": {
            "env_id": "PA10AvoidMoving-v2",
            "kwargs": {"action_mode": "ee_velocity"},
            "num_envs": None,
        },
        "dann/vector-random-v1": {"env_id": "PA10AvoidRandom-v1", "kwargs": {}, "num_envs": 4},
        "dann/vector-moving-v2": {"env_id": "PA10AvoidMoving-v2", "kwargs": {}, "num_envs": 4},
    }


def run_dann(case: dict[str, Any], observations: np.ndarray | None = None, starts: np.ndarray | None = None,
             policy_name: str = "dann") -> dict[str, np.ndarray]:  # fmt: skip
    """The network's actions on an observation sequence.

    Without ``observations`` the sequence is recorded here (the env driven by the network's own
    actions, ``episode_start`` true at the resets); with them, the given sequence is replayed, so
    the actions of two revisions are compared on the same inputs.
    """
    from baselines.policy import make_policy

    n = case["num_envs"]
    if n is None:
        env = gym.make(case["env_id"], **case["kwargs"])
    else:
        env = gym.make_vec(case["env_id"], num_envs=n, vectorization_mode="vector_entry_point", **case["kwargs"])
    policy = make_policy(policy_name, env)
    record = observations is None
    if record:
        obs, _ = env.reset(seed=4)
        recorded, recorded_starts = [], []
        start = np.ones(1 if n is None else n, bool)
        for _ in range(STEPS):
            recorded.append(obs)
            recorded_starts.append(start)
            action, _ = policy.predict(obs, episode_start=start)
            obs, _, terminated, truncated, _ = env.step(action)
            start = np.atleast_1d(np.asarray(terminated | truncated))
            if n is None and start.any():
                obs, _ = env.reset()
        observations, starts = np.stack(recorded), np.stack(recorded_starts)
        policy.reset()
    env.close()
    actions, excursions, iterations = [], [], []
    for obs, start in zip(observations, starts, strict=True):
        action, _ = policy.predict(obs, episode_start=start)
        actions.append(action)
        excursions.append(policy.last_excursion)
        iterations.append(policy.last_result.iterations)
    return {
        "observations": observations,
        "starts": starts,
        "actions": np.stack(actions),
        "excursion": np.stack(excursions),
        "iterations": np.stack(iterations),
    }


def all_cases() -> dict[str, tuple[Callable[[dict[str, Any]], dict[str, np.ndarray]], dict[str, Any]]]:
    """Every rollout by name, with its runner."""
    cases: dict[str, tuple[Callable, dict[str, Any]]] = {}
    cases.update({name: (run_single, case) for name, case in single_cases().items()})
    cases.update({name: (run_vector, case) for name, case in vector_cases().items()})
    cases.update({name: (run_dann, case) for name, case in dann_observations().items()})
    return cases


def revision() -> str:
    """The checkout's commit, with ``+changes`` when its tracked files differ from it."""
    root = Path(__file__).resolve().parents[1]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                           capture_output=True, text=True).stdout.strip()  # fmt: skip
    return head + ("+changes" if dirty else "")


def load_reference(path: Path = REFERENCE_FILE) -> tuple[str, dict[str, dict[str, np.ndarray]]]:
    """``(revision, {case: {field: array}})`` of a reference file."""
    with np.load(path, allow_pickle=False) as data:
        cases: dict[str, dict[str, np.ndarray]] = {}
        for key in data.files:
            if key == "revision":
                continue
            case, field = key.split("|", 1)
            cases.setdefault(case, {})[field] = data[key]
        return str(data["revision"]), cases


def main(argv: list[str] | None = None) -> int:
    """Record every rollout and write the reference file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REFERENCE_FILE), help="reference file (.npz)")
    args = parser.parse_args(argv)
    arrays: dict[str, np.ndarray] = {"revision": np.array(revision())}
    for name, (runner, case) in all_cases().items():
        for field, value in runner(case).items():
            arrays[f"{name}|{field}"] = value
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **arrays)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB, {len(arrays) - 1} arrays) at revision {arrays['revision']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
