"""Matplotlib 3-D rendering of the arm, obstacles, danger zones, desired path and trail.

Frames for ``rgb_array`` are drawn on an off-screen Agg canvas (no display needed). ``human``
mode draws the same scene in a pyplot window when an interactive backend is available and
draws off-screen otherwise, so it is safe on headless machines.
"""

from __future__ import annotations

import numpy as np

from pa10_gym.reward import DANGER_DISTANCE

__all__ = ["ArmRenderer"]

_SPHERE_U, _SPHERE_V = np.meshgrid(np.linspace(0, 2 * np.pi, 13), np.linspace(0, np.pi, 7))
_SPHERE = np.stack(
    [np.cos(_SPHERE_U) * np.sin(_SPHERE_V), np.sin(_SPHERE_U) * np.sin(_SPHERE_V), np.cos(_SPHERE_V)], axis=-1
)


class ArmRenderer:
    """Draws one scene per call.

    Args:
        width: image width [px].
        height: image height [px].
        danger_distance: depth of the drawn danger-zone shells [m].
        human: open a pyplot window (when the backend is interactive) instead of an off-screen canvas.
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
        import matplotlib

        self.width, self.height = int(width), int(height)
        self.danger_distance = danger_distance
        self.limits = limits
        self.view = (elevation, azimuth)
        dpi = 100
        size = (self.width / dpi, self.height / dpi)
        self._interactive = False
        if human:
            import matplotlib.pyplot as plt

            self._plt = plt
            self.figure = plt.figure(figsize=size, dpi=dpi)
            self._interactive = matplotlib.get_backend().lower() not in {"agg", "pdf", "svg", "ps", "cairo", "template"}
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.figure = Figure(figsize=size, dpi=dpi)
            FigureCanvasAgg(self.figure)
        self.axes = self.figure.add_subplot(projection="3d")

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
            title: text above the plot.
        """
        ax = self.axes
        ax.cla()
        (x0, x1), (y0, y1), (z0, z1) = self.limits
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_zlim(z0, z1)
        ax.set_box_aspect((x1 - x0, y1 - y0, z1 - z0))
        ax.view_init(*self.view)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.plot(path[:, 0], path[:, 1], path[:, 2], color="0.55", linestyle="--", linewidth=1.0)
        if len(trail):
            ax.plot(trail[:, 0], trail[:, 1], trail[:, 2], color="tab:green", linewidth=1.5)
        for s, e in zip(link_start, link_end, strict=True):
            seg = origins[[s, e]]
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="tab:blue", linewidth=4.0, solid_capstyle="round")
        ax.scatter(*origins.T, color="navy", s=18, depthshade=False)
        ax.scatter(*target, color="tab:green", marker="x", s=40, depthshade=False)
        for center, radius in zip(obstacle_positions, obstacle_radii, strict=True):
            ax.scatter(*center, color="tab:red", s=30, depthshade=False)
            if radius > 0:
                body = center + radius * _SPHERE
                ax.plot_surface(*np.moveaxis(body, -1, 0), color="tab:red", alpha=0.5, linewidth=0)
            shell = center + (radius + self.danger_distance) * _SPHERE
            ax.plot_wireframe(*np.moveaxis(shell, -1, 0), color="tab:orange", alpha=0.35, linewidth=0.5)
        if title:
            ax.set_title(title, fontsize=9)
        if self._interactive:
            self._plt.pause(1e-3)
        else:
            self.figure.canvas.draw()

    def rgb_array(self) -> np.ndarray:
        """The last drawn frame, ``(height, width, 3)`` uint8."""
        canvas = self.figure.canvas
        if self._interactive:
            canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[..., :3])

    def close(self) -> None:
        """Release the figure."""
        if hasattr(self, "_plt"):
            self._plt.close(self.figure)
        self.figure = None
