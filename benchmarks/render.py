"""Rendering speed: milliseconds per ``rgb_array`` frame and seconds per recorded 1000-step episode.

    python benchmarks/render.py [--frames 200] [--baseline REV] [--size 480] [--save-frames DIR]

For each env id, steps an episode with small random actions and times ``env.render()`` on every
step (median and 95th percentile). ``--baseline REV`` times the renderer of git revision ``REV``
(e.g. ``8b49e52``) on the same frames, for the speed-up. The recorded episode is Gymnasium's
``RecordVideo`` over one full 1000-step episode, encoding included (needs ``moviepy``); without
moviepy the frame capture alone (1000 steps, one frame each) is timed.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import gymnasium as gym
import numpy as np

import pa10_gym

ROOT = Path(__file__).resolve().parents[1]


def renderer_at(revision: str) -> type:
    """``ArmRenderer`` as it was at git ``revision``."""
    source = subprocess.run(
        ["git", "show", f"{revision}:pa10_gym/rendering.py"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout
    module = types.ModuleType(f"rendering_{revision}")
    exec(compile(source, f"{revision}:pa10_gym/rendering.py", "exec"), module.__dict__)
    return module.ArmRenderer


def frame_times(env_id: str, frames: int, size: int, renderer: type | None, save: Path | None) -> np.ndarray:
    """Wall and CPU seconds per ``env.render()``, ``(frames, 2)``, over one episode (a fresh renderer each run).

    The CPU time of this process is the steadier figure on a machine shared with other work.
    """
    env = gym.make(env_id, render_mode="rgb_array", render_width=size, render_height=size)
    env.reset(seed=0)
    env.action_space.seed(0)
    if renderer is not None:
        env.unwrapped._renderer = renderer(size, size, env.unwrapped.danger_distance)
    env.render()  # the first frame builds the figure and the background
    times = []
    for k in range(frames):
        env.step(0.3 * env.action_space.sample())
        t0, c0 = time.perf_counter(), time.process_time()
        frame = env.render()
        times.append((time.perf_counter() - t0, time.process_time() - c0))
        if save is not None and k in (0, frames - 1):
            import matplotlib.image

            matplotlib.image.imsave(save / f"{env_id}_{'new' if renderer is None else 'old'}_{k}.png", frame)
    env.close()
    return np.array(times)


def recorded_episode(env_id: str, size: int) -> tuple[float, str]:
    """Seconds for one recorded 1000-step episode (zero actions), and what was timed."""
    env = gym.make(env_id, render_mode="rgb_array", render_width=size, render_height=size)
    has_moviepy = importlib.util.find_spec("moviepy") is not None
    with tempfile.TemporaryDirectory() as folder:
        if has_moviepy:
            env = gym.wrappers.RecordVideo(env, folder, episode_trigger=lambda _: True, disable_logger=True)
        t0 = time.perf_counter()
        env.reset(seed=0)
        steps = 0
        while True:
            steps += 1
            _, _, terminated, truncated, _ = env.step(np.zeros(7, np.float32))
            if not has_moviepy:
                env.render()
            if terminated or truncated:
                break
        captured = time.perf_counter() - t0
        env.close()  # RecordVideo encodes the mp4 here
        elapsed = time.perf_counter() - t0
    if has_moviepy:
        what = f"RecordVideo: {steps} steps and frames {captured:.1f} s, mp4 encoding {elapsed - captured:.1f} s"
    else:
        what = f"{steps} steps and frames; no moviepy, so no encoding"
    return elapsed, what


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--size", type=int, default=480)
    parser.add_argument("--baseline", default=None, help="git revision whose renderer to time beside the current one")
    parser.add_argument("--save-frames", type=Path, default=None, help="write the first and last frames as PNG here")
    parser.add_argument("--no-episode", action="store_true", help="skip the recorded-episode timing")
    args = parser.parse_args(argv)
    if args.save_frames is not None:
        args.save_frames.mkdir(parents=True, exist_ok=True)
    old = renderer_at(args.baseline) if args.baseline else None
    print(f"{args.size} x {args.size} rgb_array frames, {args.frames} per env id; python {sys.version.split()[0]}")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; medians in ms (wall / CPU)")
    head = f"{'env id':24} {'wall':>7} {'cpu':>7} {'p95 wall':>9}"
    print(head + (f" {'old wall':>9} {'old cpu':>8} {'speed-up (cpu)':>15}" if old else ""))
    for env_id in pa10_gym.ENV_IDS:
        new = 1e3 * frame_times(env_id, args.frames, args.size, None, args.save_frames)
        wall, cpu = np.median(new, axis=0)
        line = f"{env_id:24} {wall:7.2f} {cpu:7.2f} {np.percentile(new[:, 0], 95):9.2f}"
        if old is not None:
            before = 1e3 * frame_times(env_id, max(20, args.frames // 5), args.size, old, args.save_frames)
            old_wall, old_cpu = np.median(before, axis=0)
            line += f" {old_wall:9.2f} {old_cpu:8.2f} {old_cpu / cpu:14.1f}x"
        print(line, flush=True)
    if not args.no_episode:
        seconds, what = recorded_episode("PA10Avoid-v1", args.size)
        print(f"recorded episode (PA10Avoid-v1): {seconds:.1f} s ({what})")


if __name__ == "__main__":
    main()
