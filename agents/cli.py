"""The ``pa10-gym`` command line.

Subcommands:
    rollout: run one policy on one env id; write a rendered frame, a time-series figure and metrics.
    reproduce: the paper's simulation study and the measurements beyond it (figures, metrics, data).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import pa10_gym
from pa10_gym.plotting import plot_timeseries
from pa10_gym.scoring import PredictPolicy, RandomPolicy, ZeroPolicy, episode_metrics, run_episode

__all__ = ["POLICY_NAMES", "main", "make_policy_by_name"]

#: Policies built into the lowest floor; controller names come from :mod:`baselines`.
BUILTIN_POLICIES = ("zero", "random")


def _controller_names() -> tuple[str, ...]:
    try:
        from baselines.policy import CONTROLLER_NAMES
    except ImportError:
        return ()
    return tuple(CONTROLLER_NAMES)


POLICY_NAMES: tuple[str, ...] = tuple(dict.fromkeys(BUILTIN_POLICIES + _controller_names()))


def make_policy_by_name(name: str, env: gym.Env, seed: int | None = None) -> PredictPolicy:
    """A policy for ``env`` from its name: a built-in, a controller of :mod:`baselines`, or a model file."""
    if name == "zero":
        return ZeroPolicy(env.action_space.shape[0])
    if name == "random":
        return RandomPolicy(env.action_space.shape[0], seed=seed)
    if name in _controller_names():
        from baselines.policy import make_policy

        return make_policy(name, env)
    if name.endswith(".zip"):
        from agents.models import load_policy

        return load_policy(name, env)
    raise SystemExit(f"--policy must be one of {POLICY_NAMES} or a path to a saved model (.zip), got {name!r}")


def _json_ready(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_ready(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else ("inf" if v > 0 else "-inf") if not np.isnan(v) else "nan"
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    return value


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON (non-finite floats as strings)."""
    path.write_text(json.dumps(_json_ready(data), indent=2) + "\n")


def cmd_rollout(args: argparse.Namespace) -> int:
    """Run one episode and write ``rollout.png``, ``timeseries.png`` and ``metrics.json``."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = gym.make(args.env, render_mode="rgb_array")
    policy = make_policy_by_name(args.policy, env, seed=args.seed)
    record, _ = run_episode(env, policy, seed=args.seed, max_steps=args.max_steps)
    frame = env.render()
    metrics = episode_metrics(record)
    import matplotlib.image

    matplotlib.image.imsave(out / "rollout.png", frame)
    danger = env.unwrapped.danger_distance
    plot_timeseries(record, out / "timeseries.png", danger, title=f"{args.policy} on {args.env} (seed {args.seed})")
    clearance = record.clearance
    pair_min = np.where(np.isfinite(clearance).any(axis=0), np.min(clearance, axis=0), np.inf)
    write_json(
        out / "metrics.json",
        {
            "env": args.env,
            "policy": args.policy,
            "seed": args.seed,
            "dt": record.dt,
            "terminated": record.terminated,
            "truncated": record.truncated,
            "metrics": asdict(metrics),
            "min_clearance_per_pair": pair_min,
        },
    )
    env.close()
    print(
        f"{args.policy} on {args.env}: {metrics.length} steps, return {metrics.episode_return:.2f}, "
        f"max tracking error {1e3 * metrics.max_tracking_error:.3f} mm, min clearance {metrics.min_clearance:.4f} m, "
        f"collision {metrics.collision}; wrote {out}/rollout.png, timeseries.png, metrics.json"
    )
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run the paper reproduction into ``--out`` (see :mod:`baselines.reproduction`)."""
    from baselines.reproduction import run_reproduction

    run_reproduction(Path(args.out), docs=Path(args.docs) if args.docs else None, quick=args.quick)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``pa10-gym``."""
    parser = argparse.ArgumentParser(prog="pa10-gym", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"pa10-gym {pa10_gym.__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("rollout", help="run one policy on one env id; write a picture and metrics")
    p.add_argument("--env", default="PA10Avoid-v0", choices=pa10_gym.ENV_IDS, help="registered env id")
    p.add_argument("--policy", default="zero", help=f"one of {POLICY_NAMES} or a saved model (.zip)")
    p.add_argument("--seed", type=int, default=0, help="reset seed")
    p.add_argument("--max-steps", type=int, default=None, help="stop after this many steps")
    p.add_argument("--out", default="outputs/rollout", help="output folder")
    p.set_defaults(func=cmd_rollout)
    p = sub.add_parser("reproduce", help="reproduce the paper's simulation study; write figures, metrics, data")
    p.add_argument("--out", default="outputs/reproduction", help="output folder")
    p.add_argument("--docs", default=None, help="also write the results document into this folder (e.g. docs)")
    p.add_argument("--quick", action="store_true", help="fewer random instances in the measurements beyond the paper")
    p.set_defaults(func=cmd_reproduce)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pa10-gym`` console script."""
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
