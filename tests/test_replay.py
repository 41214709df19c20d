"""The HTML replay: its data against the episode, the file's content, the CLI, and a real headless browser."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the ids)
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError
from pa10_gym.replay import build_replay, frame_grid, replay_data, slider_ticks, write_replay
from pa10_gym.scoring import run_episode

pytest.importorskip("plotly", reason="the replay needs plotly (pip install -e '.[replay]')")

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # software WebGL for the 3-D scene (a local, trusted file)
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--window-size=1000,1000",
    "--virtual-time-budget=60000",
]


def _episode(env_id, steps, policy="dann"):
    env = gym.make(env_id)
    record, _ = run_episode(env, make_policy(policy, env), seed=3, max_steps=steps)
    return record, env.unwrapped


@pytest.fixture(scope="module")
def moving():
    record, env = _episode("PA10AvoidMoving-v1", 60)
    return record, env, replay_data(record, env.scenario, env.robot, env.danger_distance, max_frames=25, title="m")


def _on_grid(t: float, step: float) -> bool:
    return abs(t / step - round(t / step)) <= 1e-9 * max(1.0, t / step)


def test_replay_data_samples_the_episode_as_it_happened(moving):
    record, env, data = moving
    # 61 steps of 0.01 s, at most 25 frames: every 0.01 s makes 61 frames, 0.02 s 31, 0.05 s 13
    assert data.grid.frame_step == pytest.approx(0.05, rel=1e-12) and data.grid.round
    index = [i for i, t in enumerate(record.time) if _on_grid(t, 0.05)]
    assert len(index) == 13 and index[-1] == len(record.time) - 1
    np.testing.assert_array_equal(data.time, record.time[index])
    assert data.time[0] == 0.0 and data.time[-1] == record.time[-1]
    for f, i in enumerate(index):
        kin = env.robot.forward(record.q[i])
        np.testing.assert_allclose(data.origins[f], kin.origins, rtol=0, atol=1e-12)
        # the arm's tip is the recorded end effector
        np.testing.assert_allclose(data.origins[f, -1], record.ee_position[i], rtol=0, atol=1e-9)
        centers, _ = env.scenario.obstacles.state(record.time[i])
        np.testing.assert_allclose(data.obstacle_positions[f], centers, rtol=0, atol=1e-12)
    assert not data.static_obstacles
    brute = [min(c for c in row.ravel() if np.isfinite(c)) for row in record.clearance]
    np.testing.assert_allclose(data.min_clearance, brute, rtol=0, atol=0)


def test_frames_move_the_arm_trail_cursor_and_obstacles(moving):
    _, _, data = moving
    fig = build_replay(data)
    assert len(fig.frames) == len(data.time) == 13
    slider = fig.layout.sliders[0]
    assert [step["args"][0][0] for step in slider.steps] == [f.name for f in fig.frames]
    # the readout (a step's label) is the frame's time to the period's two decimals
    assert [step.label for step in slider.steps] == [f"{t:.2f}" for t in data.time]
    assert (slider.currentvalue.prefix, slider.currentvalue.suffix) == ("t = ", " s")
    last = fig.frames[-1]
    arm = last.data[0]
    assert [v for v in arm.x if v is not None][-1] == pytest.approx(data.origins[-1, -1, 0])
    assert len(last.data[2].x) == 13  # the trail holds every frame so far
    assert list(last.data[4].x) == [data.time[-1]] * 2  # the timeline cursor is at the frame's time
    shells = np.column_stack([last.data[6].x, last.data[6].y, last.data[6].z]).reshape(len(data.obstacle_radii), -1, 3)
    radii = np.linalg.norm(shells - data.obstacle_positions[-1][:, None, :], axis=-1)
    np.testing.assert_allclose(radii, (data.obstacle_radii + data.danger_distance)[:, None] * np.ones_like(radii))
    lo, hi = np.array([r for r in (fig.layout.scene[a].range for a in ("xaxis", "yaxis", "zaxis"))]).T
    assert np.all(hi - lo == pytest.approx(hi[0] - lo[0]))  # one cube: the scene is at scale
    assert np.all(data.origins >= lo) and np.all(data.origins <= hi)


def test_the_labelled_ticks_are_round_times(moving):
    _, _, data = moving
    fig = build_replay(data)
    ticks = fig.layout.meta["slider_ticks"]
    # 0.6 s with frames every 0.05 s: 0.05 s would make 13 labels and 0.1 s 7, at most 10 allowed
    assert data.grid.tick_step == pytest.approx(0.1, rel=1e-12)
    assert ticks["label"] == ["0.0", "0.1", "0.2", "0.3", "0.4", "0.5", "0.6"]
    assert ticks["frame"] == [0, 2, 4, 6, 8, 10, 12]
    for f, label in zip(ticks["frame"], ticks["label"], strict=True):
        assert _on_grid(data.time[f], 0.1) and float(label) == pytest.approx(data.time[f], abs=1e-9)


ROUND_STEPS = [m * 10.0**e for e in range(-3, 3) for m in (1, 2, 5)]


@pytest.mark.parametrize(
    ("steps", "dt", "max_frames"),
    [(1001, 0.01, 200), (1001, 0.01, 60), (123, 0.01, 200), (347, 0.01, 50), (1001, 0.004, 200), (16, 0.01, 200)],
)
def test_the_frame_grid_is_round_and_ends_at_the_episode_end(steps, dt, max_frames):
    time = np.arange(steps) * dt  # the env's clock: steps times dt
    grid = frame_grid(time, max_frames)
    assert grid.round and grid.index[0] == 0 and grid.index[-1] == steps - 1 and len(grid.index) <= max_frames
    assert any(grid.frame_step == pytest.approx(r, rel=1e-12) for r in ROUND_STEPS)
    frames = time[grid.index]
    assert all(_on_grid(t, grid.frame_step) for t in frames[:-1])  # the last may be an early end
    assert np.all(np.diff(grid.index[:-1]) == round(grid.frame_step / dt))
    # the frame step is the finest round one that fits: the next finer one that is whole periods has too many
    finer = [r for r in ROUND_STEPS if r < grid.frame_step * (1 - 1e-9) and r >= dt * (1 - 1e-9) and _on_grid(r, dt)]
    if finer:
        assert len(np.arange(0, steps, round(finer[-1] / dt))) + ((steps - 1) % round(finer[-1] / dt) > 0) > max_frames
    ticks = slider_ticks(frames, grid)
    assert 2 <= len(ticks) <= 10 and ticks[0] == (0, ticks[0][1])
    assert any(grid.tick_step == pytest.approx(r, rel=1e-12) for r in ROUND_STEPS)
    for f, label in ticks:
        assert _on_grid(frames[f], grid.tick_step) and float(label) == pytest.approx(frames[f], abs=1e-9)
    # every multiple of the tick step in the episode is labelled
    assert len(ticks) == int(np.floor(time[-1] / grid.tick_step + 1e-9)) + 1


def test_a_period_no_round_step_divides_takes_every_nth_step():
    time = np.arange(500) * 0.003  # 0.01, 0.02, 0.05, ... s are no whole number of 0.003 s
    grid = frame_grid(time, 200)
    assert not grid.round
    assert np.all(np.diff(grid.index[:-1]) == 3) and grid.index[-1] == 499 and len(grid.index) <= 200


def test_bad_grid_limits_are_rejected():
    with pytest.raises(ConfigurationError, match="max_ticks must be an integer >= 2, got 1"):
        frame_grid(np.arange(10) * 0.01, 20, max_ticks=1)
    with pytest.raises(ConfigurationError, match=r"max_frames must be an integer >= 2, got 2\.5"):
        frame_grid(np.arange(10) * 0.01, 2.5)


def test_the_file_is_self_contained(tmp_path, moving):
    _, _, data = moving
    path = write_replay(tmp_path / "sub" / "replay.html", data)
    text = path.read_text()
    assert not re.search(r"<script[^>]+src=", text)  # plotly.js is inline
    assert not re.search(r"<link[^>]+href=", text)
    assert "Plotly.newPlot" in text and len(text) > 3_000_000


def test_bad_frame_count_is_rejected(moving):
    record, env, _ = moving
    with pytest.raises(ConfigurationError, match="max_frames must be an integer >= 2, got 1"):
        replay_data(record, env.scenario, env.robot, env.danger_distance, max_frames=1)


def test_rollout_command_writes_the_replay(tmp_path):
    target = tmp_path / "replay.html"
    command = [sys.executable, "-m", "agents.cli", "rollout", "--policy", "zero", "--max-steps", "15"]
    command += ["--out", str(tmp_path / "out"), "--html", str(target)]
    out = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr
    assert target.stat().st_size > 3_000_000 and str(target) in out.stdout
    assert "zero on PA10Avoid-v1 (seed 0)" in target.read_text()


# ------------------------------------------------------------------------------------------------
# A real browser. A probe script, put first in a copy of the page, records console errors, uncaught
# exceptions and every loaded resource, seeks to the last frame, and writes its findings into the DOM.
PROBE = """<script>
var probe = {errors: [], seek: null};
var consoleError = console.error;
console.error = function () {
  probe.errors.push(Array.from(arguments).join(' '));
  consoleError.apply(console, arguments);
};
window.addEventListener('error', function (e) {
  probe.errors.push('error: ' + (e.message || e.target.src || e.target.href));
}, true);
window.addEventListener('unhandledrejection', function (e) { probe.errors.push('rejection: ' + e.reason); });
function report() {
  probe.resources = performance.getEntriesByType('resource').map(function (r) { return r.name; });
  var out = document.createElement('pre');
  out.id = 'probe';
  out.textContent = JSON.stringify(probe);
  document.body.appendChild(out);
}
function seek(tries) {
  var gd = document.querySelector('.plotly-graph-div');
  if (!(gd && gd._fullLayout && gd._transitionData && gd._transitionData._frames.length)) {
    if (tries > 0) {
      setTimeout(function () { seek(tries - 1); }, 100);
    } else {
      probe.errors.push('no plot');
      report();
    }
    return;
  }
  var frames = gd._transitionData._frames;
  var now = {mode: 'immediate', frame: {duration: 0, redraw: true}, transition: {duration: 0}};
  try {
    Plotly.animate(gd, [frames[frames.length - 1].name], now)
      .then(function () {
        var shown = function (sel) {
          return Array.from(document.querySelectorAll(sel)).filter(function (g) { return g.style.display !== 'none'; })
            .map(function (g) { return g.textContent; });
        };
        probe.seek = {
          x: gd.data[0].x,
          slider: gd._fullLayout.sliders[0].active,
          readout: document.querySelector('.slider-group > text.slider-label').textContent,
          ticks: shown('.replay-tick'),
          plotlyLabels: shown('.slider-label-group'),
        };
      })
      .catch(function (e) { probe.errors.push('animate: ' + e); })
      .finally(report);
  } catch (e) {
    probe.errors.push('animate: ' + e);
    report();
  }
}
window.addEventListener('load', function () { seek(300); });
</script>"""


def _probe_json(text: str) -> dict:
    return json.loads(html.unescape(text))


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    pytest.skip("no Chromium here (the test setup installs it: apt-get install -y chromium)")


def _browser(tmp_path: Path, page: Path, *action: str) -> subprocess.CompletedProcess:
    profile = tmp_path / f"profile-{len(list(tmp_path.glob('profile-*')))}"
    return subprocess.run(
        [_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *action, page.as_uri()],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )


def test_the_replay_loads_without_errors_and_draws_in_a_headless_browser(tmp_path):
    record, env = _episode("PA10Avoid-v1", 80)
    data = replay_data(record, env.scenario, env.robot, env.danger_distance, max_frames=20)
    page = write_replay(tmp_path / "replay.html", data)
    probed = tmp_path / "probed.html"
    probed.write_text(page.read_text().replace("<head>", "<head>" + PROBE, 1))

    dom = _browser(tmp_path, probed, "--dump-dom")
    assert dom.returncode == 0, dom.stderr[-2000:]
    found = re.search(r'<pre id="probe">(.*?)</pre>', dom.stdout, re.S)
    assert found, f"the page did not finish loading: {dom.stdout[-1500:]}"
    probe = _probe_json(found.group(1))
    assert probe["errors"] == []
    assert [r for r in probe["resources"] if not r.startswith(("file:", "data:", "blob:"))] == []  # nothing fetched
    assert probe["seek"] is not None, "Plotly.animate to the last frame failed"
    tip_x = [v for v in probe["seek"]["x"] if v is not None][-1]
    assert tip_x == pytest.approx(data.origins[-1, -1, 0])  # the drawn arm is the last frame's
    assert probe["seek"]["slider"] == len(data.time) - 1  # the slider followed
    # 0.8 s in frames of 0.05 s: labelled every 0.1 s, and only there (plotly's own labels hidden)
    assert probe["seek"]["ticks"] == ["0.0", "0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8"]
    assert probe["seek"]["plotlyLabels"] == []
    assert probe["seek"]["readout"] == "t = 0.80 s"

    shot = tmp_path / "shot.png"
    run = _browser(tmp_path, page, f"--screenshot={shot}")
    assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    import matplotlib.image

    pixels = (matplotlib.image.imread(shot)[..., :3] * 255).astype(int)
    scene = pixels[80:560]  # the 3-D scene (a WebGL canvas) fills the top of the page
    r, g, b = scene[..., 0], scene[..., 1], scene[..., 2]
    arm = (np.abs(r - 0x1F) < 40) & (np.abs(g - 0x77) < 40) & (np.abs(b - 0xB4) < 40)
    assert arm.sum() > 200, "the arm is not drawn: the WebGL canvas is blank"
    assert np.mean(np.any(scene < 235, axis=-1)) > 0.05  # axes, panes, obstacles


def test_the_browser_probe_reports_errors_and_a_missing_plot(tmp_path):
    """The probe is not blind: a broken page without a plot is reported as such."""
    page = tmp_path / "broken.html"
    page.write_text("<html><head>" + PROBE + "</head><body><script>notDefined();</script></body></html>")
    dom = _browser(tmp_path, page, "--dump-dom")
    found = re.search(r'<pre id="probe">(.*?)</pre>', dom.stdout, re.S)
    assert found, dom.stdout[-1500:]
    errors = _probe_json(found.group(1))["errors"]
    assert any("notDefined" in e for e in errors) and "no plot" in errors


#: A policy file name that is markup with a style that fetches an image (issue 23, case 10).
HOSTILE_NAME = 'p<span style="background:url(http://x.invalid/a.png)">S</span>.json'


def _net_log_of(tmp_path: Path, page: Path) -> tuple[str, str]:
    """The page's DOM after loading, and Chromium's network log of the load (every request and lookup)."""
    log = tmp_path / f"net-{len(list(tmp_path.glob('net-*')))}.json"
    dom = _browser(tmp_path, page, f"--log-net-log={log}", "--dump-dom")
    assert dom.returncode == 0, dom.stderr[-2000:]
    return dom.stdout, log.read_text()


def test_a_hostile_policy_name_is_shown_as_text_and_the_replay_fetches_nothing(tmp_path, monkeypatch):
    """The replay's title (the policy's file name) is escaped: no request to the name's host, the name shown as is."""
    from agents.cli import main

    policy = tmp_path / HOSTILE_NAME  # the name's slashes make folders
    policy.parent.mkdir(parents=True)
    policy.write_text(json.dumps({"policy": "zero"}))
    page = tmp_path / "replay.html"
    argv = ["rollout", "--policy", str(policy), "--max-steps", "5", "--out", str(tmp_path / "out"), "--html", str(page)]
    assert main(argv) == 0
    dom, net = _net_log_of(tmp_path, page)
    assert "x.invalid" not in net  # neither a lookup nor a request of the name's host
    shown = re.search(r'<text class="gtitle"[^>]*>(.*?)</text>', dom, re.S)
    assert shown and html.unescape(shown.group(1)) == f"{policy} on PA10Avoid-v1 (seed 0)"

    # The check has teeth: the same title unescaped makes the page fetch from the name's host.
    import pa10_gym.replay

    monkeypatch.setattr(pa10_gym.replay, "html", type("Raw", (), {"escape": staticmethod(lambda text, quote: text)}))
    record, env = _episode("PA10Avoid-v1", 5, policy="zero")
    raw = write_replay(tmp_path / "raw.html", replay_data(record, env.scenario, env.robot, 0.05, title=HOSTILE_NAME))
    assert "x.invalid/a.png" in _net_log_of(tmp_path, raw)[1]
