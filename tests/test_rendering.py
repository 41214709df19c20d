"""ArmRenderer: cached frames equal fresh ones, obstacles at scale, legible ticks, caption, human mode."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the ids)
from pa10_gym import rendering
from pa10_gym.rendering import ArmRenderer
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION

ROOT = Path(__file__).resolve().parents[1]


def _scene(q=PAPER_INITIAL_CONFIGURATION, obstacles=((0.3, 0.0, 0.6),), radii=(0.05,), trail_length=5):
    origins = PA10_7C.forward(np.asarray(q, dtype=float)).origins
    s = np.linspace(0, 2 * np.pi, 50)
    path = np.column_stack([0.2 + 0.1 * np.cos(s), 0.1 * np.sin(s), np.full_like(s, 1.0)])
    return {
        "origins": origins,
        "link_start": PA10_7C.link_start,
        "link_end": PA10_7C.link_end,
        "obstacle_positions": np.array(obstacles, dtype=float).reshape(-1, 3),
        "obstacle_radii": np.array(radii, dtype=float),
        "path": path,
        "trail": path[:trail_length],
        "target": path[trail_length],
        "title": "t = 0.05 s",
    }


def _frame(renderer, **scene):
    renderer.draw(**scene)
    return renderer.rgb_array()


@pytest.mark.parametrize("moving", [False, True])
def test_a_frame_drawn_over_the_cached_background_equals_a_freshly_drawn_one(moving):
    """Blitting leaves nothing stale: after earlier frames, a frame equals that of a new renderer."""
    cached = ArmRenderer(200, 180)
    q2 = np.asarray(PAPER_INITIAL_CONFIGURATION) + 0.3
    far = [(0.3, 0.0, 0.6)] if not moving else [(0.0, 0.3, 0.4)]
    _frame(cached, **_scene())
    _frame(cached, **_scene(q=np.asarray(PAPER_INITIAL_CONFIGURATION) - 0.2, obstacles=far, trail_length=20))
    last = _scene(q=q2, obstacles=far, trail_length=9)
    last["title"] = "t = 0.09 s"
    got = _frame(cached, **last)
    fresh = ArmRenderer(200, 180)
    if moving:  # a fresh renderer sees obstacles moving only from its second frame on
        _frame(fresh, **_scene(obstacles=[(0.3, 0.0, 0.6)]))
    expected = _frame(fresh, **last)
    np.testing.assert_array_equal(got, expected)
    assert not np.array_equal(got, _frame(ArmRenderer(200, 180), **_scene()))  # the scene did change


def _channels(frame):
    return (frame[..., k].astype(int) for k in range(3))


def _red_area(frame):
    """Pixels of the obstacle bodies (tab:red at alpha 0.6: green and blue alike, well below red)."""
    r, g, b = _channels(frame)
    return int(np.sum((r > 180) & (r - g > 60) & (np.abs(g - b) < 30)))


def _orange_area(frame):
    """Pixels of the danger shells (tab:orange: red > green > blue)."""
    r, g, b = _channels(frame)
    return int(np.sum((r > 200) & (g - b > 12) & (r - b > 25)))


def test_obstacles_are_drawn_at_scale_inside_a_visible_danger_shell():
    away = np.zeros(7)  # the arm stands upright, away from the obstacle
    empty = _frame(ArmRenderer(480, 480), **_scene(q=away, obstacles=np.zeros((0, 3)), radii=[]))
    legend = np.array([_red_area(empty), _orange_area(empty)])  # the legend's markers
    areas = []
    for radius in (0.04, 0.08):
        scene = _scene(q=away, obstacles=[(0.35, -0.35, 0.4)], radii=[radius])
        frame = _frame(ArmRenderer(480, 480, danger_distance=0.05), **scene)
        areas.append(np.array([_red_area(frame), _orange_area(frame)]) - legend)
    (body1, shell1), (body2, _) = areas
    assert body1 > 100  # a 4 cm sphere covers many pixels at 480 x 480
    assert body2 / body1 == pytest.approx(4.0, rel=0.15)  # area grows with the radius squared
    assert shell1 > 0.5 * body1  # the 5 cm danger shell around it is visible


def test_tick_labels_do_not_overlap():
    renderer = ArmRenderer(480, 480)
    renderer.draw(**_scene())
    canvas_renderer = renderer.figure.canvas.get_renderer()
    ax = renderer.axes
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        boxes = [t.get_window_extent(canvas_renderer) for t in axis.get_ticklabels() if t.get_text()]
        assert len(boxes) >= 3
        for i, a in enumerate(boxes):
            for b in boxes[i + 1 :]:
                assert not a.overlaps(b), f"{axis.axis_name}-tick labels overlap"


def test_env_caption_shows_time_tracking_error_and_min_clearance():
    env = gym.make("PA10AvoidRandom-v1", render_mode="rgb_array")
    env.reset(seed=1)
    for _ in range(3):
        _, _, _, _, info = env.step(np.zeros(7, np.float32))
    env.render()
    caption = env.unwrapped._renderer.caption
    assert "t = 0.03 s" in caption
    assert f"error = {1e3 * info['tracking_error']:.2f} mm" in caption
    assert f"min clearance = {info['min_clearance']:.3f} m" in caption
    env.close()


def test_vector_env_renders_each_env_with_its_own_trail():
    vec = gym.make_vec(
        "PA10AvoidRandom-v1", num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array"
    )
    vec.reset(seed=0)
    for _ in range(4):
        vec.step(np.full((2, 7), 0.5, np.float32))
    native = vec.unwrapped
    single = gym.make("PA10AvoidRandom-v1", render_mode="rgb_array")
    single.reset(seed=1)
    for _ in range(4):
        single.step(np.full(7, 0.5, np.float32))
    np.testing.assert_allclose(native._trails[1], single.unwrapped._trail, rtol=0, atol=1e-12)
    assert native.render_env(1).shape == (480, 480, 3)
    assert "env 1   t = 0.04 s" in native._renderers[1].caption
    vec.close()


def test_human_mode_without_a_display_warns_once_and_draws_nothing(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(rendering.sys, "platform", "linux")
    monkeypatch.setattr(rendering, "_warned_no_display", False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(2):
            env = gym.make("PA10Avoid-v1", render_mode="human")
            env.reset(seed=0)
            assert env.step(np.zeros(7, np.float32)) is not None
            assert env.render() is None
            env.close()
    messages = [str(w.message) for w in caught if "cannot open a window" in str(w.message)]
    assert messages == [
        "render_mode='human' cannot open a window (no display: DISPLAY and WAYLAND_DISPLAY are unset); "
        "nothing is drawn. Use render_mode='rgb_array' on headless machines."
    ]


HUMAN_SCRIPT = """
import gymnasium as gym, numpy as np, matplotlib.pyplot as plt, pa10_gym
env = gym.make("PA10Avoid-v1", render_mode="human")
env.reset(seed=0)
for _ in range(3):
    env.step(np.zeros(7, np.float32))
manager = plt.get_current_fig_manager()
print(plt.get_backend(), len(plt.get_fignums()), type(manager.window).__name__)
env.close()
print(len(plt.get_fignums()))
"""


def test_human_mode_opens_a_window_where_a_display_exists(tmp_path):
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (apt-get install xvfb), so no display can be started")
    pytest.importorskip("tkinter", reason="no Tk: matplotlib has no interactive backend here")
    display = f":{90 + os.getpid() % 500}"
    server = subprocess.Popen(
        ["Xvfb", display, "-screen", "0", "640x480x24", "-nolisten", "tcp"], stderr=subprocess.DEVNULL
    )
    try:
        time.sleep(1.0)
        env = {**os.environ, "DISPLAY": display, "PYTHONPATH": str(ROOT)}
        env.pop("MPLBACKEND", None)
        out = subprocess.run(
            [sys.executable, "-c", HUMAN_SCRIPT], env=env, capture_output=True, text=True, timeout=120, check=False
        )
    finally:
        server.terminate()
        server.wait(timeout=10)
    assert out.returncode == 0, out.stderr
    backend, figures, window = out.stdout.split()[:3]
    assert backend.lower() == "tkagg" and figures == "1" and window == "Tk"
    assert out.stdout.split()[3] == "0"  # close() closed the window
    assert "cannot open a window" not in out.stderr


@pytest.mark.parametrize("vector", [False, True])
def test_envs_pickle_and_deepcopy_after_rendering_and_the_copies_render_the_same_frame(vector):
    """A rendered env holds a matplotlib figure and a cached background (unpicklable): copies get fresh ones."""
    import copy
    import pickle

    if vector:
        env = gym.make_vec("PA10AvoidRandom-v2", num_envs=2, vectorization_mode="vector_entry_point",
                           render_mode="rgb_array")  # fmt: skip
        env.reset(seed=0)
        env.step(np.zeros((2, 7), np.float32))
    else:
        env = gym.make("PA10AvoidRandom-v2", render_mode="rgb_array")
        env.reset(seed=0)
        env.step(np.zeros(7, np.float32))
    frame = env.render()
    for twin in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        np.testing.assert_array_equal(twin.render(), frame)
        twin.close()


def test_gymnasiums_record_video_writes_an_episode_video(tmp_path):
    pytest.importorskip("moviepy", reason="RecordVideo needs moviepy (the video extra)")
    env = gym.wrappers.RecordVideo(
        gym.make("PA10AvoidRandom-v2", render_mode="rgb_array", max_episode_steps=30),
        str(tmp_path / "videos"),
        name_prefix="pa10",
    )
    env.reset(seed=0)
    for _ in range(30):
        *_, terminated, truncated, _ = env.step(np.zeros(7, np.float32))
        if terminated or truncated:
            break
    env.close()
    videos = sorted((tmp_path / "videos").glob("pa10-episode-0.mp4"))
    assert videos and videos[0].stat().st_size > 1000
