"""Matplotlib 3-D rendering of the arm, obstacles, danger zones, desired path and trail.

One figure and one set of artists live for the renderer's lifetime. What does not move within an
episode (axes, ticks, legend, desired path, static obstacles) is drawn once into a cached
background; each frame restores that background and draws only the arm, the trail, the target,
moving obstacles and the caption (blitting). The camera is orthographic with equal axis scales, so
an obstacle of radius ``r`` is drawn as a disc of radius ``r`` at scale, inside a shell of radius
``r + d_T`` (the danger zone).

``rgb_array`` frames are drawn on an off-screen Agg canvas (no display needed). ``human`` mode
opens a pyplot window when a display and an interactive backend exist; otherwise it warns once
per process and draws nothing.
"""

from __future__ import annotations

import os
import sys
import warnings

import numpy as np

from pa10_gym.state import DANGER_DISTANCE

__all__ = ["ArmRenderer", "display_available"]

_POINT_RADIUS = 2.5  # [px] the smallest drawn disc
_NON_INTERACTIVE = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}
_warned_no_display = False


def display_available() -> bool:
    """Whether a window can be opened: a desktop OS, or ``DISPLAY`` / ``WAYLAND_DISPLAY`` set."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _warn_no_window(reason: str) -> None:
    global _warned_no_display
    if not _warned_no_display:
        _warned_no_display = True
        warnings.warn(
            f"render_mode='human' cannot open a window ({reason}); nothing is drawn. "
            "Use render_mode='rgb_array' on headless machines.",
            UserWarning,
            stacklevel=4,
        )


class ArmRenderer:
    """Draws the scene of one env, one frame per :meth:`draw`.

    Args:
        width: image width [px].
        height: image height [px].
        danger_distance: depth ``d_T`` of the drawn danger-zone shells [m].
        human: draw in a pyplot window instead of an off-screen canvas (see the module docstring).
        limits: axis limits ``((x0, x1), (y0, y1), (z0, z1))`` [m].
        elevation, azimuth: camera angles [deg].
    """

    def __init__(
        self,
        width: int = 480,
        height: int = 480,
        danger_distance: float = DANGER_DISTANCE,
        human: bool = False,
        limits: tuple[tuple[float, float], ...] = ((-0.7, 0.7), (-0.7, 0.7), (0.0, 1.4)),
        elevation: float = 20.0,
        azimuth: float = 40.0,
    ) -> None:
        self._arguments = (width, height, danger_distance, human, limits, elevation, azimuth)
        self.width, self.height = int(width), int(height)
        self.danger_distance = float(danger_distance)
        self.limits = limits
        self.view = (float(elevation), float(azimuth))
        self.human = bool(human)
        self.figure = None
        self._window = False
        dpi = 100
        size = (self.width / dpi, self.height / dpi)
        if self.human:
            if not display_available():
                _warn_no_window("no display: DISPLAY and WAYLAND_DISPLAY are unset")
                return
            import matplotlib.pyplot as plt

            if plt.get_backend().lower() in _NON_INTERACTIVE:
                _warn_no_window(f"matplotlib backend {plt.get_backend()!r} is not interactive")
                return
            self._plt = plt
            self.figure = plt.figure(figsize=size, dpi=dpi)
            self._window = True
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.figure = Figure(figsize=size, dpi=dpi)
            FigureCanvasAgg(self.figure)
        self._build()
        if self._window:
            self._plt.show(block=False)

    def __getstate__(self) -> dict:
        """What a copy needs: the constructor's arguments. The figure, its cached background (a
        matplotlib ``BufferRegion``, which cannot be pickled) and the window are made anew."""
        return {"arguments": self._arguments}

    def __setstate__(self, state: dict) -> None:
        """A fresh renderer with the same arguments (its first frame redraws the scene)."""
        self.__init__(*state["arguments"])

    # ------------------------------------------------------------------------------------------
    def _build(self) -> None:
        """The axes, their static decoration and every artist (data filled in by :meth:`draw`)."""
        from matplotlib.lines import Line2D

        fig = self.figure
        small = max(6.0, min(self.width, self.height) / 60.0)  # font size [pt]
        ax = fig.add_axes((0.0, 0.05, 1.0, 0.87), projection="3d")
        self.axes = ax
        (x0, x1), (y0, y1), (z0, z1) = self.limits
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_zlim(z0, z1)
        ax.set_box_aspect((x1 - x0, y1 - y0, z1 - z0), zoom=1.1)
        ax.set_proj_type("ortho")
        ax.view_init(*self.view)
        for axis, (lo, hi), name in ((ax.xaxis, (x0, x1), "x"), (ax.yaxis, (y0, y1), "y"), (ax.zaxis, (z0, z1), "z")):
            axis.set_ticks(_ticks(lo, hi))
            axis.set_label_text(f"{name} [m]", fontsize=small)
            axis.labelpad = -small / 2
        ax.tick_params(labelsize=small * 0.9, pad=-2)
        ax.set_facecolor("white")
        for pane in (ax.xaxis.pane, ax.yaxis.pane, ax.zaxis.pane):
            pane.set_facecolor((0.96, 0.96, 0.97, 1.0))
            pane.set_edgecolor("0.8")
        self._path = ax.plot([], [], [], color="0.45", linestyle="--", linewidth=1.0)[0]
        self._trail = ax.plot([], [], [], color="tab:green", linewidth=1.6)[0]
        self._links: list = []
        self._joints = ax.plot([], [], [], linestyle="none", marker="o", markersize=4, color="navy")[0]
        self._target = ax.plot([], [], [], linestyle="none", marker="x", markersize=7, mew=2, color="tab:green")[0]
        self._caption = fig.text(0.5, 0.955, "", ha="center", va="center", fontsize=small * 1.1, family="monospace")
        self._glyphs = None if self._window else _GlyphCache(small * 1.1, fig.dpi)
        handles = [
            Line2D([], [], color="tab:blue", linewidth=4, label="arm"),
            Line2D([], [], color="0.45", linestyle="--", label="desired path"),
            Line2D([], [], color="tab:green", label="end-effector trail"),
            Line2D([], [], linestyle="none", marker="o", markersize=8, color="tab:red", alpha=0.6, label="obstacle"),
            Line2D(
                [], [], linestyle="none", marker="o", markersize=10, markerfacecolor=(1.0, 0.6, 0.1, 0.2),
                markeredgecolor="tab:orange", label=f"danger zone (+{100 * self.danger_distance:.0f} cm)",
            ),
        ]  # fmt: skip
        fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=small * 0.85, frameon=False)
        self._obstacle_patches: list = []
        self._scene: tuple | None = None  # what the cached background shows
        self._moving = False
        self._background = None

    def draw(
        self,
        origins: np.ndarray,
        link_start: np.ndarray,
        link_end: np.ndarray,
        obstacle_positions: np.ndarray,
        obstacle_radii: np.ndarray,
        path: np.ndarray,
        trail: np.ndarray,
        target: np.ndarray,
        title: str = "",
    ) -> None:
        """Draw the scene.

        Args:
            origins: frame origins [m], ``(n + 1, 3)``.
            link_start, link_end: origin indices of each link's ends, ``(L,)``.
            obstacle_positions: present obstacles' centres [m], ``(K, 3)``.
            obstacle_radii: their radii [m], ``(K,)``.
            path: desired path samples [m], ``(P, 3)``.
            trail: past end-effector positions [m], ``(T, 3)``.
            target: current desired position [m], ``(3,)``.
            title: the caption above the plot (time, tracking error, clearance).
        """
        if self.figure is None:  # human mode without a window
            return
        positions = np.asarray(obstacle_positions, dtype=float).reshape(-1, 3)
        radii = np.asarray(obstacle_radii, dtype=float).reshape(-1)
        path = np.asarray(path, dtype=float)
        scene = self._scene
        same_scene = (
            scene is not None
            and scene[0].shape == path.shape
            and np.array_equal(scene[0], path)
            and np.array_equal(scene[1], radii)
        )
        if not same_scene:
            self._moving = False
        elif not self._moving and not np.array_equal(scene[2], positions):
            self._moving = True  # obstacles move in this episode: draw them with every frame
            same_scene = False
        if not same_scene or self._background is None:
            self._new_background(path, positions, radii, link_start)
        canvas = self.figure.canvas
        canvas.restore_region(self._background)
        if self._moving:
            self._place_obstacles(positions, radii)
            for patch in self._obstacle_patches:
                self.figure.draw_artist(patch)
        trail = np.asarray(trail, dtype=float).reshape(-1, 3)
        self._trail.set_data_3d(trail[:, 0], trail[:, 1], trail[:, 2])
        for line, s, e in zip(self._links, link_start, link_end, strict=True):
            seg = origins[[s, e]]
            line.set_data_3d(seg[:, 0], seg[:, 1], seg[:, 2])
        self._joints.set_data_3d(origins[:, 0], origins[:, 1], origins[:, 2])
        self._target.set_data_3d([target[0]], [target[1]], [target[2]])
        self._caption.set_text(title)
        ax = self.axes
        for artist in (self._trail, *self._links, self._joints, self._target):
            ax.draw_artist(artist)
        if self._window:
            self.figure.draw_artist(self._caption)
            canvas.blit(self.figure.bbox)
            canvas.flush_events()

    @property
    def caption(self) -> str:
        """The caption of the last frame."""
        return self._caption.get_text() if self.figure is not None else ""

    def rgb_array(self) -> np.ndarray:
        """The last drawn frame, ``(height, width, 3)`` uint8."""
        if self.figure is None:
            raise RuntimeError("no frame: human mode could not open a window")
        frame = np.array(np.asarray(self.figure.canvas.buffer_rgba())[..., :3])
        if self._glyphs is not None:
            self._glyphs.paint(frame, self._caption.get_text(), row=round((1 - 0.955) * self.height))
        return frame

    def close(self) -> None:
        """Release the figure (and close its window)."""
        if self._window:
            self._plt.close(self.figure)
        self.figure = None

    # ------------------------------------------------------------------------------------------
    def _new_background(self, path: np.ndarray, positions: np.ndarray, radii: np.ndarray, link_start) -> None:
        """Redraw everything static and cache it; the moving artists are excluded (animated)."""
        from matplotlib.patches import Circle
        from matplotlib.transforms import IdentityTransform

        self._path.set_data_3d(path[:, 0], path[:, 1], path[:, 2])
        while len(self._links) < len(link_start):
            line = self.axes.plot([], [], [], color="tab:blue", linewidth=4.0, solid_capstyle="round")[0]
            self._links.append(line)
        for patch in self._obstacle_patches:
            patch.remove()
        self._obstacle_patches = []
        for _ in range(len(radii)):
            for face, edge, style, alpha in (
                ((1.0, 0.6, 0.1, 0.16), "tab:orange", "--", None),  # danger shell
                ("tab:red", "darkred", "-", 0.6),  # body
            ):
                patch = Circle((0, 0), 1, transform=IdentityTransform(), facecolor=face, edgecolor=edge)
                patch.set_linestyle(style)
                patch.set_linewidth(1.0)
                if alpha is not None:
                    patch.set_alpha(alpha)
                self.figure.add_artist(patch)
                self._obstacle_patches.append(patch)
        for artist in (self._trail, *self._links, self._joints, self._target, self._caption):
            artist.set_animated(True)
        for patch in self._obstacle_patches:
            patch.set_animated(self._moving)
        canvas = self.figure.canvas
        self._place_obstacles(positions, radii, project=False)  # hidden until the projection exists
        canvas.draw()  # computes the projection (axes.M) and draws the static scene
        if not self._moving and len(radii):
            self._place_obstacles(positions, radii)
            canvas.draw()
        self._background = canvas.copy_from_bbox(self.figure.bbox)
        self._scene = (path.copy(), radii.copy(), positions.copy())

    def _place_obstacles(self, positions: np.ndarray, radii: np.ndarray, project: bool = True) -> None:
        """Move the obstacle discs to the projections of their spheres (orthographic: exact circles)."""
        if not project:
            for patch in self._obstacle_patches:
                patch.set_visible(False)
            return
        from mpl_toolkits.mplot3d import proj3d

        ax = self.axes
        azimuth = np.deg2rad(ax.azim)
        side = np.array([-np.sin(azimuth), np.cos(azimuth), 0.0])  # perpendicular to the line of sight
        shell = radii + self.danger_distance
        points = np.concatenate([positions, positions + shell[:, None] * side])
        xs, ys, _ = proj3d.proj_transform(points[:, 0], points[:, 1], points[:, 2], ax.get_proj())
        pixels = ax.transData.transform(np.column_stack([xs, ys]))
        k = len(radii)
        centres = pixels[:k]
        scale = np.linalg.norm(pixels[k:] - centres, axis=1) / shell  # [px / m]
        for i in range(k):
            for patch, r in zip(self._obstacle_patches[2 * i : 2 * i + 2], (shell[i], radii[i]), strict=True):
                patch.set_center(centres[i])
                patch.set_radius(max(scale[i] * r, _POINT_RADIUS))  # point obstacles (r = 0) stay visible
                patch.set_visible(True)


class _GlyphCache:
    """A one-line monospace caption composited from cached glyph bitmaps.

    Agg rasterises every glyph of a text on every draw (about 80 us a glyph, most of a frame's
    cost); the caption changes every frame but uses few characters, so each is drawn once.

    Args:
        size: font size [pt].
        dpi: resolution [px / in].
    """

    def __init__(self, size: float, dpi: float) -> None:
        from matplotlib.backends.backend_agg import RendererAgg
        from matplotlib.font_manager import FontProperties

        self.props = FontProperties(family="monospace", size=size)
        self.dpi = dpi
        width, height, descent = RendererAgg(64, 64, dpi).get_text_width_height_descent("0" * 10, self.props, False)
        self.cell = (int(np.ceil(height)) + 2, int(np.ceil(width / 10)))  # (rows, cols) [px]
        self.baseline = (descent + 1) / self.cell[0]
        self.coverage: dict[str, np.ndarray] = {}

    def _glyph(self, char: str) -> np.ndarray:
        """Ink coverage of ``char`` in its cell, ``(rows, cols)`` in [0, 1]."""
        if char not in self.coverage:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            rows, cols = self.cell
            fig = Figure(figsize=(cols / self.dpi, rows / self.dpi), dpi=self.dpi)
            FigureCanvasAgg(fig)
            fig.text(0.0, self.baseline, char, fontproperties=self.props, va="baseline", ha="left", color="black")
            fig.canvas.draw()
            grey = np.asarray(fig.canvas.buffer_rgba())[..., 0].astype(float)
            self.coverage[char] = 1.0 - grey / 255.0
        return self.coverage[char]

    def paint(self, frame: np.ndarray, text: str, row: int) -> None:
        """Blend ``text`` (black, centred) into ``frame`` ``(H, W, 3)`` uint8 with its middle at ``row``."""
        rows, cols = self.cell
        height, width = frame.shape[:2]
        text = text[: width // cols]
        if not text:
            return
        ink = np.concatenate([self._glyph(c) for c in text], axis=1)
        top, left = max(0, row - rows // 2), (width - ink.shape[1]) // 2
        ink = ink[: height - top]
        region = frame[top : top + ink.shape[0], left : left + ink.shape[1]]
        region[...] = np.round(region * (1.0 - ink[..., None])).astype(np.uint8)


def _ticks(lo: float, hi: float) -> np.ndarray:
    """Three or four round tick positions within ``[lo, hi]`` (few enough to stay legible)."""
    span = hi - lo
    step = min((s for s in (0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0) if span / s <= 4), default=span / 3)
    first = np.ceil(lo / step - 1e-9) * step
    return np.round(np.arange(first, hi + 1e-9, step), 6)
