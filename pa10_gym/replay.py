"""An interactive replay of one episode as a single self-contained HTML file (plotly).

The page shows the arm in 3-D with the obstacles (spheres at scale), their danger zones (shells of
depth ``d_T``), the desired path and the end-effector trail; a time slider and a play button step
through the episode, and the tracking-error and minimum-clearance timelines below carry a cursor
that follows the slider (clicking a timeline jumps there). plotly.js is embedded in the file, so
it opens offline and fetches nothing: every user-given string (the title) is HTML-escaped before
plotly renders it, so a policy file named like markup stays text. plotly is imported only here
(``pip install 'pa10-gym[replay]'``).
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pa10_gym.errors import ConfigurationError
from pa10_gym.robot import RobotModel
from pa10_gym.scoring import EpisodeRecord
from pa10_gym.tasks import Scenario

__all__ = [
    "FrameGrid",
    "ReplayData",
    "build_replay",
    "frame_grid",
    "replay_data",
    "slider_ticks",
    "write_episode_replay",
    "write_replay",
]

ARM_COLOR = "#1f77b4"
TRAIL_COLOR = "#2ca02c"
OBSTACLE_COLOR = "#d62728"
SHELL_COLOR = "#ff7f0e"


#: Relative tolerance [1] for a time to be a multiple of a grid step.
_GRID_TOLERANCE = 1e-9


def _round_steps(smallest: float, largest: float) -> list[float]:
    """The 1-2-5 values (1, 2, 5 times a power of ten) from ``smallest`` to the first one >= ``largest``."""
    values = []
    exponent = int(np.floor(np.log10(smallest)))
    while not values or values[-1] < largest:
        for mantissa in (1.0, 2.0, 5.0):
            value = mantissa * 10.0**exponent
            if value >= smallest * (1.0 - _GRID_TOLERANCE):
                values.append(value)
        exponent += 1
    return values


def _multiple(value: float, step: float) -> int | None:
    """``value / step`` if it is an integer within the grid tolerance, else None."""
    ratio = value / step
    return round(ratio) if abs(ratio - round(ratio)) <= _GRID_TOLERANCE * max(1.0, abs(ratio)) else None


def _decimals(step: float) -> int:
    """Decimals that write every multiple of ``step`` [s] exactly (2 for 0.01 or 0.05, 0 for 2), at most 6."""
    return next((d for d in range(7) if abs(round(step, d) - step) <= _GRID_TOLERANCE * step), 6)


@dataclass(frozen=True)
class FrameGrid:
    """Which steps of an episode the replay shows, and which of them the slider labels.

    Attributes:
        index: the steps shown, ``(F,)``: every ``stride``-th step from the first, and the last step
            (the episode's end) when it is not on the grid.
        frame_step: time between frames [s]; a 1-2-5 value when ``round`` (else ``stride`` periods).
        tick_step: time between labelled ticks [s], a 1-2-5 multiple of ``frame_step`` when ``round``.
        round: whether the grid is round (some 1-2-5 value is a whole number of step periods).
    """

    index: np.ndarray
    frame_step: float
    tick_step: float
    round: bool


@dataclass(frozen=True)
class ReplayData:
    """What the replay shows, sampled at ``F`` frames of an episode.

    Attributes:
        time: frame times [s], ``(F,)``.
        origins: frame origins of the arm [m], ``(F, n + 1, 3)``.
        link_start, link_end: origin indices of each link's ends, ``(L,)``.
        ee_position: end-effector positions [m], ``(F, 3)``.
        target_position: desired positions [m], ``(F, 3)``.
        obstacle_positions: obstacle centres [m], ``(F, K, 3)``.
        obstacle_radii: radii [m], ``(K,)``.
        danger_distance: ``d_T`` [m].
        path: the desired path [m], ``(P, 3)``.
        series_time: every step's time [s], ``(T + 1,)``.
        tracking_error: every step's tracking error [m], ``(T + 1,)``.
        min_clearance: every step's smallest link-obstacle clearance [m], ``(T + 1,)`` (NaN: no obstacle).
        grid: the time grid the frames were taken on (:func:`frame_grid`).
        title: page title.
    """

    time: np.ndarray
    origins: np.ndarray
    link_start: np.ndarray
    link_end: np.ndarray
    ee_position: np.ndarray
    target_position: np.ndarray
    obstacle_positions: np.ndarray
    obstacle_radii: np.ndarray
    danger_distance: float
    path: np.ndarray
    series_time: np.ndarray
    tracking_error: np.ndarray
    min_clearance: np.ndarray
    grid: FrameGrid
    title: str = ""

    @property
    def static_obstacles(self) -> bool:
        """Whether no obstacle moves over the sampled frames."""
        return bool(np.all(self.obstacle_positions == self.obstacle_positions[:1]))


def frame_grid(time: np.ndarray, max_frames: int = 200, max_ticks: int = 10) -> FrameGrid:
    """The frames of a replay on a round time grid.

    The frame step is the smallest 1-2-5 value (..., 0.01, 0.02, 0.05, 0.1, ... s) that is a whole
    number of the episode's step periods and leaves at most ``max_frames`` frames; each frame is the
    step whose time is that multiple (no interpolation), and the episode's last step is added as
    the last frame when it is not on the grid (an episode that terminated early). The labelled tick
    step is the smallest 1-2-5 multiple of the frame step with at most ``max_ticks`` multiples in
    the episode. When no 1-2-5 value is a whole number of periods (a period such as 0.003 s), the
    frames are every ``ceil((T - 1) / (max_frames - 1))``-th step and the ticks every few frames,
    at the steps' own (not round) times.

    Args:
        time: the episode's step times [s], ``(T,)``, from 0 at a constant period.
        max_frames: at most this many frames, >= 2.
        max_ticks: at most this many labelled ticks, >= 2.

    Raises:
        ConfigurationError: for a ``max_frames`` or ``max_ticks`` that is no integer >= 2.
    """
    for name, value in (("max_frames", max_frames), ("max_ticks", max_ticks)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 2:
            raise ConfigurationError(f"{name} must be an integer >= 2, got {value!r}")
    time = np.asarray(time, dtype=float)
    steps = len(time)
    if steps < 2:
        return FrameGrid(np.zeros(1, dtype=int), 0.0, 0.0, False)
    period, end = float(time[1] - time[0]), float(time[-1])

    def with_end(index: np.ndarray) -> np.ndarray:
        return index if index[-1] == steps - 1 else np.append(index, steps - 1)

    for step in _round_steps(period, end):
        stride = _multiple(step, period)
        if stride is None:
            continue
        index = with_end(np.arange(0, steps, stride))
        if len(index) <= max_frames:
            for tick in _round_steps(step, end):
                if (
                    _multiple(tick, step) is not None
                    and int(np.floor(end / tick * (1 + _GRID_TOLERANCE))) + 1 <= max_ticks
                ):
                    return FrameGrid(index, step, tick, True)
    stride = int(np.ceil((steps - 1) / (max_frames - 1)))
    index = with_end(np.arange(0, steps, stride))
    every = int(np.ceil(len(index) / max_ticks))
    return FrameGrid(index, stride * period, every * stride * period, False)


def slider_ticks(frame_time: np.ndarray, grid: FrameGrid) -> list[tuple[int, str]]:
    """``(frame, label)`` of the slider's labelled ticks: the frames at multiples of ``grid.tick_step``.

    On a grid that is not round, every ``tick_step / frame_step``-th frame from the first, labelled
    with its time to three decimals.

    Args:
        frame_time: the frames' times [s], ``(F,)``.
        grid: the grid the frames were taken on.
    """
    if not grid.round:
        every = max(1, round(grid.tick_step / grid.frame_step)) if grid.frame_step > 0 else 1
        return [(f, f"{frame_time[f]:.3f}") for f in range(0, len(frame_time), every)]
    decimals = _decimals(grid.tick_step)
    ticks = []
    for f, t in enumerate(frame_time):
        k = _multiple(float(t), grid.tick_step)
        if k is not None:
            ticks.append((f, f"{k * grid.tick_step:.{decimals}f}"))
    return ticks


def replay_data(
    record: EpisodeRecord,
    scenario: Scenario,
    robot: RobotModel,
    danger_distance: float,
    max_frames: int = 200,
    title: str = "",
) -> ReplayData:
    """Sample an episode for :func:`build_replay`.

    Args:
        record: the episode (from :func:`~pa10_gym.scoring.run_episode`).
        scenario: its scenario (``env.unwrapped.scenario`` after the episode).
        robot: the arm.
        danger_distance: ``d_T`` [m].
        max_frames: at most this many animation frames, >= 2, on the round time grid of
            :func:`frame_grid` (the first and last steps kept).
        title: page title.
    """
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or max_frames < 2:
        raise ConfigurationError(f"max_frames must be an integer >= 2, got {max_frames!r}")
    steps = len(record.time)
    time = np.asarray(record.time, dtype=float)
    grid = frame_grid(time, int(max_frames))
    index = grid.index
    q = np.asarray(record.q, dtype=float)[index]
    origins = robot.forward(q).origins
    centers, _ = scenario.obstacles.state(time[index])
    clearance = np.asarray(record.clearance, dtype=float).reshape(steps, -1)
    finite = np.isfinite(clearance)
    min_clearance = np.where(finite.any(axis=1), np.min(np.where(finite, clearance, np.inf), axis=1), np.nan)
    trajectory = scenario.trajectory
    path = trajectory.position(np.linspace(0.0, float(trajectory.duration), 200))
    return ReplayData(
        time=time[index],
        origins=origins,
        link_start=np.asarray(robot.link_start),
        link_end=np.asarray(robot.link_end),
        ee_position=np.asarray(record.ee_position, dtype=float)[index],
        target_position=np.asarray(record.target_position, dtype=float)[index],
        obstacle_positions=np.asarray(centers).reshape(len(index), -1, 3),
        obstacle_radii=np.asarray(scenario.obstacles.radii, dtype=float),
        danger_distance=float(danger_distance),
        path=np.asarray(path, dtype=float),
        series_time=time,
        tracking_error=np.asarray(record.tracking_error, dtype=float),
        min_clearance=min_clearance,
        grid=grid,
        title=title,
    )


# ------------------------------------------------------------------------------------------------
_U, _V = np.meshgrid(np.linspace(0, 2 * np.pi, 13)[:-1], np.linspace(0, np.pi, 8)[1:-1])
_SPHERE_POINTS = np.concatenate(
    [
        [[0.0, 0.0, 1.0]],
        np.stack([np.cos(_U) * np.sin(_V), np.sin(_U) * np.sin(_V), np.cos(_V)], axis=-1).reshape(-1, 3),
        [[0.0, 0.0, -1.0]],
    ]
)


def _sphere_faces() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles of the unit sphere of ``_SPHERE_POINTS`` (12 longitudes, 6 latitude rings)."""
    rings, per = _V.shape[0], _U.shape[1]
    faces = []
    for j in range(per):  # caps
        a, b = 1 + j, 1 + (j + 1) % per
        faces.append((0, a, b))
        last = len(_SPHERE_POINTS) - 1
        faces.append((last, 1 + (rings - 1) * per + (j + 1) % per, 1 + (rings - 1) * per + j))
    for r in range(rings - 1):
        for j in range(per):
            a, b = 1 + r * per + j, 1 + r * per + (j + 1) % per
            c, d = a + per, b + per
            faces += [(a, c, b), (b, c, d)]
    return tuple(np.array(col) for col in zip(*faces, strict=True))


_FACES = _sphere_faces()


def _spheres(centers: np.ndarray, radii: np.ndarray) -> dict[str, np.ndarray]:
    """One Mesh3d's vertices and faces for spheres ``centers`` ``(K, 3)`` of ``radii`` ``(K,)``."""
    m = len(_SPHERE_POINTS)
    points = (centers[:, None, :] + radii[:, None, None] * _SPHERE_POINTS).reshape(-1, 3)
    offsets = m * np.arange(len(radii))[:, None]
    i, j, k = ((offsets + face[None, :]).ravel() for face in _FACES)
    return {"x": points[:, 0], "y": points[:, 1], "z": points[:, 2], "i": i, "j": j, "k": k}


def _arm_xyz(origins: np.ndarray, link_start: np.ndarray, link_end: np.ndarray) -> dict[str, list]:
    """Link segments as one line with gaps (``None``) between links."""
    xyz: dict[str, list] = {"x": [], "y": [], "z": []}
    for s, e in zip(link_start, link_end, strict=True):
        for axis, key in enumerate("xyz"):
            xyz[key] += [float(origins[s, axis]), float(origins[e, axis]), None]
    return xyz


def _faces(mesh: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {key: mesh[key] for key in "ijk"}


def _dynamic_traces(data: ReplayData, f: int, go: Any) -> list:
    """The traces that change from frame to frame, in a fixed order."""
    origins = data.origins[f]
    trail = data.ee_position[: f + 1]
    traces = [
        go.Scatter3d(**_arm_xyz(origins, data.link_start, data.link_end), mode="lines"),
        go.Scatter3d(x=origins[:, 0], y=origins[:, 1], z=origins[:, 2], mode="markers"),
        go.Scatter3d(x=trail[:, 0], y=trail[:, 1], z=trail[:, 2], mode="lines"),
        go.Scatter3d(x=[data.target_position[f, 0]], y=[data.target_position[f, 1]], z=[data.target_position[f, 2]]),
    ]
    t = float(data.time[f])
    traces.append(go.Scatter(x=[t, t], y=_span(1e3 * data.tracking_error)))
    traces.append(go.Scatter(x=[t, t], y=_span(data.min_clearance)))
    if not data.static_obstacles:
        centers = data.obstacle_positions[f]
        shell = _spheres(centers, data.obstacle_radii + data.danger_distance)
        body = _spheres(centers, data.obstacle_radii)
        traces += [
            go.Mesh3d(x=shell["x"], y=shell["y"], z=shell["z"]),
            go.Mesh3d(x=body["x"], y=body["y"], z=body["z"]),
            go.Scatter3d(x=centers[:, 0], y=centers[:, 1], z=centers[:, 2]),
        ]
    return traces


def _span(values: np.ndarray) -> list[float]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return [0.0, 1.0]
    lo, hi = float(finite.min()), float(finite.max())
    pad = 0.05 * (hi - lo) if hi > lo else 1e-3
    return [min(lo, 0.0) - pad, hi + pad]


def build_replay(data: ReplayData) -> Any:
    """The replay as a ``plotly.graph_objects.Figure`` (frames, slider and play button included)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(rows=3, cols=1, specs=[[{"type": "scene"}], [{"type": "xy"}], [{"type": "xy"}]])
    # Dynamic traces first (frames address them by index), their styles set once here.
    dynamic = _dynamic_traces(data, 0, go)
    styles = [
        {"name": "arm", "line": {"color": ARM_COLOR, "width": 9}},
        {"name": "joints", "marker": {"color": "navy", "size": 4}, "showlegend": False},
        {"name": "end-effector trail", "line": {"color": TRAIL_COLOR, "width": 4}},
        {"name": "target", "mode": "markers", "marker": {"color": TRAIL_COLOR, "symbol": "x", "size": 5}},
        {"name": "now", "mode": "lines", "line": {"color": "black", "width": 1}, "showlegend": False},
        {"name": "now", "mode": "lines", "line": {"color": "black", "width": 1}, "showlegend": False},
    ]
    rows = [1, 1, 1, 1, 2, 3]
    if not data.static_obstacles:  # moving obstacles are frame traces too; frames update their vertices only
        faces = _spheres(data.obstacle_positions[0], data.obstacle_radii)
        styles += [{**_OBSTACLE_STYLES[0], **_faces(faces)}, {**_OBSTACLE_STYLES[1], **_faces(faces)}]
        styles.append(_OBSTACLE_STYLES[2])
        rows += [1, 1, 1]
    for trace, style, row in zip(dynamic, styles, rows, strict=True):
        trace.update(**style)
        fig.add_trace(trace, row=row, col=1)
    n_dynamic = len(dynamic)
    if data.static_obstacles:
        centers = data.obstacle_positions[0]
        shell = _spheres(centers, data.obstacle_radii + data.danger_distance)
        body = _spheres(centers, data.obstacle_radii)
        fig.add_trace(go.Mesh3d(**shell, **_OBSTACLE_STYLES[0]), row=1, col=1)
        fig.add_trace(go.Mesh3d(**body, **_OBSTACLE_STYLES[1]), row=1, col=1)
        fig.add_trace(go.Scatter3d(x=centers[:, 0], y=centers[:, 1], z=centers[:, 2], **_OBSTACLE_STYLES[2]), 1, 1)
    path = data.path
    fig.add_trace(
        go.Scatter3d(
            x=path[:, 0], y=path[:, 1], z=path[:, 2], mode="lines", name="desired path",
            line={"color": "gray", "width": 3, "dash": "dash"},
        ),
        row=1, col=1,
    )  # fmt: skip
    fig.add_trace(
        go.Scatter(x=data.series_time, y=1e3 * data.tracking_error, name="tracking error", showlegend=False),
        row=2,
        col=1,
    )
    fig.add_trace(
        go.Scatter(
            x=data.series_time,
            y=np.where(np.isfinite(data.min_clearance), data.min_clearance, None),
            name="min clearance",
            showlegend=False,
            line={"color": OBSTACLE_COLOR},
        ),
        row=3,
        col=1,
    )
    fig.add_hline(y=data.danger_distance, line={"color": SHELL_COLOR, "dash": "dash", "width": 1}, row=3, col=1)
    fig.update_xaxes(title_text="t [s]", row=3, col=1)
    fig.update_xaxes(matches="x", row=3, col=1)
    fig.update_xaxes(showticklabels=False, row=2, col=1)
    fig.update_yaxes(title_text="tracking error [mm]", domain=[0.16, 0.28], row=2, col=1)
    fig.update_yaxes(title_text="min clearance [m]", domain=[0.0, 0.12], row=3, col=1)

    # Frame names (the slider's steps and its readout) give each frame's time to the period's decimals;
    # the labelled ticks, at round times, are drawn by _ROUND_TICKS from layout.meta (plotly labels
    # every n-th step at a stride of its own choosing, so its labels fall at arbitrary times).
    decimals = _decimals(data.series_time[1] - data.series_time[0]) if len(data.series_time) > 1 else 2
    names = [f"{t:.{decimals}f}" for t in data.time]
    ticks = slider_ticks(data.time, data.grid)
    fig.frames = [
        go.Frame(name=name, data=_dynamic_traces(data, f, go), traces=list(range(n_dynamic)))
        for f, name in enumerate(names)
    ]
    ranges = _cube(data)
    animate = {"frame": {"duration": 0, "redraw": True}, "mode": "immediate", "transition": {"duration": 0}}
    play = {"frame": {"duration": 40, "redraw": True}, "fromcurrent": True, "transition": {"duration": 0}}
    fig.update_layout(
        # plotly renders a subset of HTML in text (spans with styles, links); the title is user-given (a
        # policy's file name), so it is escaped and shown as the characters it holds
        title={"text": html.escape(data.title, quote=False), "x": 0.5},
        height=980,
        margin={"l": 40, "r": 20, "t": 50, "b": 30},
        legend={"orientation": "h", "y": 1.02, "x": 0.0},
        meta={"slider_ticks": {"frame": [f for f, _ in ticks], "label": [label for _, label in ticks]}},
        scene={
            "domain": {"x": [0.0, 1.0], "y": [0.4, 1.0]},
            "aspectmode": "cube",
            "xaxis": {"title": {"text": "x [m]"}, "range": ranges[0]},
            "yaxis": {"title": {"text": "y [m]"}, "range": ranges[1]},
            "zaxis": {"title": {"text": "z [m]"}, "range": ranges[2]},
            "camera": {"eye": {"x": 1.7, "y": 1.5, "z": 0.75}},
        },
        updatemenus=[
            {
                "type": "buttons",
                "direction": "left",
                "x": 0.0,
                "y": 0.39,
                "xanchor": "left",
                "yanchor": "top",
                "buttons": [
                    {"label": "play", "method": "animate", "args": [None, play]},
                    {"label": "pause", "method": "animate", "args": [[None], animate]},
                ],
            }
        ],
        sliders=[
            {
                "active": 0,
                "x": 0.16,
                "len": 0.84,
                "y": 0.395,
                "yanchor": "top",
                "currentvalue": {"prefix": "t = ", "suffix": " s"},
                "ticklen": 7,
                "minorticklen": 3,
                "tickcolor": "#aaaaaa",
                "steps": [{"label": name, "method": "animate", "args": [[name], animate]} for name in names],
            }
        ],
    )
    return fig


_OBSTACLE_STYLES = (
    {"name": "danger zone", "color": SHELL_COLOR, "opacity": 0.18, "showlegend": True, "flatshading": True},
    {"name": "obstacle", "color": OBSTACLE_COLOR, "opacity": 0.7, "showlegend": True, "flatshading": True},
    {"name": "obstacle centre", "mode": "markers", "marker": {"color": OBSTACLE_COLOR, "size": 3}, "showlegend": False},
)


def _cube(data: ReplayData) -> list[list[float]]:
    """Axis ranges [m] of one cube holding the arm, path and obstacle shells over the whole episode."""
    reach = (data.obstacle_radii + data.danger_distance)[:, None]
    points = np.concatenate(
        [
            data.origins.reshape(-1, 3),
            data.path,
            (data.obstacle_positions + reach).reshape(-1, 3),
            (data.obstacle_positions - reach).reshape(-1, 3),
        ]
    )
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 + 0.05
    return [[float(c - half), float(c + half)] for c in centre]


_CLICK_TO_SEEK = """
var gd = document.getElementById('{plot_id}');
var names = gd._transitionData._frames.map(function (f) { return f.name; });
var seek = {mode: 'immediate', frame: {duration: 0, redraw: true}, transition: {duration: 0}};
gd.on('plotly_click', function (event) {
  var point = event.points[0];
  if (!point || point.data.type !== 'scatter') { return; }
  var best = 0;
  for (var i = 1; i < names.length; i++) {
    if (Math.abs(names[i] - point.x) < Math.abs(names[best] - point.x)) { best = i; }
  }
  Plotly.animate(gd, [names[best]], seek);
});
"""


_ROUND_TICKS = """
var ticks = (gd.layout.meta || {}).slider_ticks;
function roundTicks() {
  var group = gd.querySelector('.slider-group');
  if (!ticks || !group) { return; }
  var labels = group.querySelector('.slider-labels');
  var rects = group.querySelectorAll('.slider-tick-rect');
  var own = labels ? labels.querySelectorAll('.slider-label-group') : [];
  if (!own.length || rects.length !== names.length) { return; }
  var slider = gd._fullLayout.sliders[0];
  labels.querySelectorAll('.replay-tick').forEach(function (node) { node.remove(); });
  var template = own[0];
  var y = template.transform.baseVal.consolidate().matrix.f;
  own.forEach(function (node) { node.style.display = 'none'; });
  rects.forEach(function (rect) { rect.setAttribute('height', slider.minorticklen); });
  ticks.frame.forEach(function (f, i) {
    var rect = rects[f];
    rect.setAttribute('height', slider.ticklen);
    rect.style.fill = slider.font.color;
    var label = template.cloneNode(true);
    label.setAttribute('class', 'replay-tick');
    label.style.display = '';
    var x = rect.transform.baseVal.consolidate().matrix.e + 0.5 * slider.tickwidth;
    label.setAttribute('transform', 'translate(' + x + ',' + y + ')');
    label.querySelector('text').textContent = ticks.label[i];
    labels.appendChild(label);
  });
}
roundTicks();
gd.on('plotly_afterplot', roundTicks);
"""


def write_replay(path: str | Path, data: ReplayData) -> Path:
    """Write the replay as one self-contained HTML file (plotly.js embedded; opens offline)."""
    try:
        import plotly  # noqa: F401
    except ImportError as error:
        raise ConfigurationError("the HTML replay needs plotly: pip install 'pa10-gym[replay]'") from error
    fig = build_replay(data)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.write_html(
        path,
        include_plotlyjs=True,
        include_mathjax=False,
        full_html=True,
        auto_play=False,
        post_script=_CLICK_TO_SEEK + _ROUND_TICKS,
        config={"displaylogo": False, "responsive": True},
    )
    return path


def write_episode_replay(path: str | Path, record: EpisodeRecord, env: Any, title: str = "") -> Path:
    """:func:`write_replay` of an episode just run on ``env`` (a ``PA10AvoidEnv``, wrapped or not)."""
    base = env.unwrapped
    return write_replay(path, replay_data(record, base.scenario, base.robot, base.danger_distance, title=title))
