"""Desired end-effector trajectories, vectorised over time and over a batch of trajectories.

Every trajectory is one closed form, a path parameter ``s(t) in [0, 1]`` driven by a timing law
and a path offset made of a linear term and a few harmonics:

    r_d(t) = start + linear * s + sum_k [ a_k (cos(2 pi k s) - 1) + b_k sin(2 pi k s) ],  k = 1..H

so ``r_d(0) = start``; the path is closed when ``linear = 0``. The paper's circle, a straight
line, a figure-eight and random smooth closed paths (the ``closed`` kind of
:class:`~pa10_gym.tasks.RandomTask`) are all instances, which lets a batch of different
trajectories be evaluated in one array expression.

Timing laws (``T`` the duration; after ``T`` the target rests at the path's end):
    - ``"smooth"``: ``s = sin^2(pi t / (2T))``, zero speed at both ends (the paper's line of work);
    - ``"constant"``: ``s = t / T``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from pa10_gym.arrays import map_arrays
from pa10_gym.errors import ConfigurationError, ShapeError, check_finite, check_positive

__all__ = [
    "PA10_WORKSPACE",
    "TimingLaw",
    "Trajectory",
    "Workspace",
    "circle",
    "figure_eight",
    "line",
    "paper_circle",
]

TimingLaw = Literal["smooth", "constant"]
_TIMING_LAWS = ("smooth", "constant")

#: The paper's circle: radius [m] and tilt about the x axis [rad].
PAPER_CIRCLE_RADIUS = 0.2
PAPER_CIRCLE_TILT = np.pi / 6
#: The paper's task time [s].
PAPER_TASK_DURATION = 10.0


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A desired end-effector path with its timing law; fields may carry a batch shape ``B``.

    Attributes:
        start: position at ``t = 0`` [m], ``B + (3,)``.
        linear: coefficient of ``s`` [m], ``B + (3,)``.
        cos_coeffs: ``a_k`` [m], ``B + (H, 3)``.
        sin_coeffs: ``b_k`` [m], ``B + (H, 3)``.
        duration: task time ``T`` [s], ``B``.
        smooth: ``True`` for the smooth timing law, ``False`` for constant speed, ``B``.
    """

    start: np.ndarray
    linear: np.ndarray
    cos_coeffs: np.ndarray
    sin_coeffs: np.ndarray
    duration: np.ndarray
    smooth: np.ndarray
    _harmonic_rates: np.ndarray = field(init=False, repr=False)
    _coefficients: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        fields = {}
        for name in ("start", "linear", "cos_coeffs", "sin_coeffs", "duration"):
            arr = np.array(getattr(self, name), dtype=float)
            check_finite(name, arr)
            fields[name] = arr
        smooth = np.array(self.smooth, dtype=bool)
        batch = fields["duration"].shape
        if fields["start"].shape != batch + (3,) or fields["linear"].shape != batch + (3,):
            raise ShapeError(
                f"start and linear must have shape {batch + (3,)}, got {fields['start'].shape} "
                f"and {fields['linear'].shape}"
            )
        h_shape = fields["cos_coeffs"].shape
        if h_shape[:-2] != batch or h_shape[-1:] != (3,) or fields["sin_coeffs"].shape != h_shape:
            raise ShapeError(
                f"cos_coeffs and sin_coeffs must share shape {batch + ('H', 3)}, got {h_shape} "
                f"and {fields['sin_coeffs'].shape}"
            )
        if smooth.shape != batch:
            raise ShapeError(f"smooth must have shape {batch}, got {smooth.shape}")
        if np.any(fields["duration"] <= 0):
            raise ConfigurationError(f"duration must be > 0 s, got {fields['duration']}")
        for name, arr in fields.items():
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        smooth.setflags(write=False)
        object.__setattr__(self, "smooth", smooth)
        # Constants of `offset`: d(angle)/ds of each harmonic and the (cos, sin) coefficients stacked.
        object.__setattr__(self, "_harmonic_rates", (2.0 * np.pi) * np.arange(1, h_shape[-2] + 1))
        object.__setattr__(self, "_coefficients", np.concatenate([fields["cos_coeffs"], fields["sin_coeffs"]], axis=-2))

    # ------------------------------------------------------------------------------------------
    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch shape ``B`` (``()`` for a single trajectory)."""
        return self.duration.shape

    @property
    def n_harmonics(self) -> int:
        """Number of harmonics ``H``."""
        return self.cos_coeffs.shape[-2]

    def path_parameter(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Path parameter ``s(t)`` and its rate ``ds/dt`` [1/s], broadcast of ``t`` and ``B``."""
        T = self.duration
        raw = np.asarray(t, dtype=float) / T
        tau = np.minimum(np.maximum(raw, 0.0), 1.0)
        running = raw == tau
        if self.smooth.ndim == 0:  # one trajectory: pick the law once
            if self.smooth:
                s, rate = np.sin(0.5 * np.pi * tau) ** 2, (0.5 * np.pi / T) * np.sin(np.pi * tau)
            else:
                s, rate = tau, np.broadcast_to(1.0 / T, tau.shape)
        else:
            s = np.where(self.smooth, np.sin(0.5 * np.pi * tau) ** 2, tau)
            rate = np.where(self.smooth, (0.5 * np.pi / T) * np.sin(np.pi * tau), 1.0 / T)
        return s, np.where(running, rate, 0.0)

    def offset(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Path offset from ``start`` and its derivative with respect to ``s`` [m], ``(..., 3)``."""
        dk = self._harmonic_rates
        angle = s[..., None] * dk  # (..., H)
        c, sn = np.cos(angle), np.sin(angle)
        s_col = s[..., None]
        if self.n_harmonics == 0:
            return self.linear * s_col, np.broadcast_to(self.linear, s_col.shape[:-1] + (3,))
        # Harmonic sums over (cos, sin) pairs: (..., 2H) x (..., 2H, 3), broadcast over the batch.
        coeffs = self._coefficients
        basis = np.concatenate([c - 1.0, sn], axis=-1)[..., None, :]
        dbasis = np.concatenate([-sn * dk, c * dk], axis=-1)[..., None, :]
        pos = self.linear * s_col + np.matmul(basis, coeffs)[..., 0, :]
        dpos = self.linear + np.matmul(dbasis, coeffs)[..., 0, :]
        return pos, dpos

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Desired position [m] and velocity [m/s] at times ``t``.

        Args:
            t: times [s]; broadcast against the batch shape ``B``.

        Returns:
            ``(position, velocity)``, each of shape ``broadcast(t, B) + (3,)``.
        """
        s, rate = self.path_parameter(t)
        pos, dpos = self.offset(s)
        return self.start + pos, dpos * rate[..., None]

    def position(self, t: np.ndarray) -> np.ndarray:
        """Desired position [m], ``broadcast(t, B) + (3,)``."""
        return self.evaluate(t)[0]

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Desired velocity [m/s], ``broadcast(t, B) + (3,)``."""
        return self.evaluate(t)[1]

    def samples(self, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``n_steps + 1`` equally spaced samples of ``[0, T]``: times [s] ``(S,) + B``, positions [m]
        and velocities [m/s] ``(S,) + B + (3,)`` (``S = n_steps + 1``)."""
        times = np.linspace(0.0, self.duration, n_steps + 1)
        position, velocity = self.evaluate(times)
        return times, position, velocity

    def position_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-axis lower and upper bounds of the position over all time [m], each ``B + (3,)``.

        From the closed form: ``linear * s`` spans ``[min(0, linear), max(0, linear)]`` and, per
        axis, harmonic ``k`` adds ``a_k (cos - 1) + b_k sin = R_k cos(.) - a_k`` with
        ``R_k = sqrt(a_k^2 + b_k^2)``, which spans ``[-R_k - a_k, R_k - a_k]``.
        """
        amplitude = np.sqrt(self.cos_coeffs**2 + self.sin_coeffs**2)
        low = self.start + np.minimum(self.linear, 0.0) + np.sum(-amplitude - self.cos_coeffs, axis=-2)
        high = self.start + np.maximum(self.linear, 0.0) + np.sum(amplitude - self.cos_coeffs, axis=-2)
        return low, high

    def speed_bound(self) -> np.ndarray:
        """An upper bound of the speed over all time [m/s], ``B``.

        ``|dr/ds| <= |linear| + sum_k 2 pi k (|a_k| + |b_k|)`` times the largest rate ``ds/dt``:
        ``pi / (2T)`` for the smooth law, ``1 / T`` for constant speed.
        """
        norms = np.linalg.norm(self.cos_coeffs, axis=-1) + np.linalg.norm(self.sin_coeffs, axis=-1)
        path = np.linalg.norm(self.linear, axis=-1) + np.sum(self._harmonic_rates * norms, axis=-1)
        rate = np.where(self.smooth, 0.5 * np.pi, 1.0) / self.duration
        return path * rate

    def translated(self, shift: np.ndarray) -> Trajectory:
        """The same trajectory moved by ``shift`` [m], broadcastable to ``B + (3,)``."""
        return Trajectory(self.start + shift, self.linear, self.cos_coeffs, self.sin_coeffs, self.duration, self.smooth)

    def __getitem__(self, index) -> Trajectory:
        """The trajectory (or sub-batch) at ``index`` of the batch."""
        return map_arrays(lambda a: a[index], self)

    def with_rows(self, index: np.ndarray, rows: Trajectory) -> Trajectory:
        """A copy of this batch ``(N,)`` with entries ``index`` replaced by the batch ``rows``.

        Harmonics are zero-padded to the larger of the two counts.
        """
        h = max(self.n_harmonics, rows.n_harmonics)

        def put(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            out = a.copy()
            out[index] = b
            return out

        return map_arrays(put, self.with_harmonics(h), rows.with_harmonics(h))

    def with_harmonics(self, count: int) -> Trajectory:
        """The same trajectory with its harmonics zero-padded to ``count >= H``."""
        pad = count - self.n_harmonics
        if pad == 0:
            return self

        def grow(a: np.ndarray) -> np.ndarray:
            return np.concatenate([a, np.zeros(a.shape[:-2] + (pad, 3))], axis=-2)

        return Trajectory(
            self.start, self.linear, grow(self.cos_coeffs), grow(self.sin_coeffs), self.duration, self.smooth
        )

    @staticmethod
    def stack(trajectories: list[Trajectory]) -> Trajectory:
        """Stack single trajectories into a batch, padding harmonics with zeros."""
        if not trajectories:
            raise ConfigurationError("trajectories must hold at least one trajectory, got none")
        h = max(tr.n_harmonics for tr in trajectories)
        return map_arrays(lambda *arrays: np.stack(arrays), *(tr.with_harmonics(h) for tr in trajectories))


def _timing(timing: str) -> bool:
    if timing not in _TIMING_LAWS:
        raise ConfigurationError(f"timing must be one of {_TIMING_LAWS}, got {timing!r}")
    return timing == "smooth"


def _point(name: str, value: np.ndarray) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != (3,):
        raise ShapeError(f"{name} must have shape (3,), got {arr.shape}")
    check_finite(name, arr)
    return arr


def circle(
    start: np.ndarray,
    radius: float,
    first_axis: np.ndarray,
    second_axis: np.ndarray,
    duration: float = PAPER_TASK_DURATION,
    timing: TimingLaw = "smooth",
) -> Trajectory:
    """A circle through ``start``: ``start + r (cos(phi) - 1) u + r sin(phi) v``, ``phi = 2 pi s``.

    Args:
        start: initial position [m], shape ``(3,)``; the centre is ``start - r u``.
        radius: radius ``r`` [m], > 0.
        first_axis: ``u``, from the centre to ``start``, shape ``(3,)``.
        second_axis: ``v``, the initial direction of motion, shape ``(3,)``, orthogonal to ``u``.
        duration: task time ``T`` [s], > 0.
        timing: timing law.
    """
    start = _point("start", start)
    r = check_positive("radius", radius)
    u = _unit("first_axis", first_axis)
    v = _unit("second_axis", second_axis)
    if abs(float(u @ v)) > 1e-9:
        raise ConfigurationError(f"first_axis and second_axis must be orthogonal, got u.v = {u @ v:.3g}")
    return Trajectory(
        start=start,
        linear=np.zeros(3),
        cos_coeffs=(r * u)[None],
        sin_coeffs=(r * v)[None],
        duration=check_positive("duration", duration),
        smooth=_timing(timing),
    )


def paper_circle(
    start: np.ndarray,
    radius: float = PAPER_CIRCLE_RADIUS,
    tilt: float = PAPER_CIRCLE_TILT,
    duration: float = PAPER_TASK_DURATION,
    timing: TimingLaw = "smooth",
) -> Trajectory:
    """The paper's circle: ``r_d = start + r [cos(phi) - 1, cos(psi) sin(phi), -sin(psi) sin(phi)]``.

    Args:
        start: initial end-effector position [m], shape ``(3,)``.
        radius: circle radius ``r`` [m], > 0.
        tilt: revolute angle ``psi`` of the circle's plane about the x axis [rad]; ``pi/6`` is
            this project's reading of the paper, ``-pi/6`` the other tilt.
        duration: task time ``T`` [s], > 0.
        timing: ``"smooth"`` (``phi = 2 pi sin^2(pi t / 2T)``) or ``"constant"`` (``phi = 2 pi t / T``).
    """
    return circle(start, radius, (1.0, 0.0, 0.0), (0.0, np.cos(tilt), -np.sin(tilt)), duration, timing)


def line(
    start: np.ndarray, end: np.ndarray, duration: float = PAPER_TASK_DURATION, timing: TimingLaw = "smooth"
) -> Trajectory:
    """A straight line from ``start`` to ``end`` [m], each shape ``(3,)``, over ``duration`` [s]."""
    start = _point("start", start)
    end = _point("end", end)
    return Trajectory(
        start=start,
        linear=end - start,
        cos_coeffs=np.zeros((0, 3)),
        sin_coeffs=np.zeros((0, 3)),
        duration=check_positive("duration", duration),
        smooth=_timing(timing),
    )


def figure_eight(
    start: np.ndarray,
    width: float = 0.3,
    height: float = 0.15,
    width_axis: np.ndarray = (0.0, 1.0, 0.0),
    height_axis: np.ndarray = (0.0, 0.0, 1.0),
    duration: float = PAPER_TASK_DURATION,
    timing: TimingLaw = "smooth",
) -> Trajectory:
    """A figure-eight through ``start``: ``start + (w/2) sin(2 pi s) u + (h/2) sin(4 pi s) v``.

    Args:
        start: crossing point and initial position [m], shape ``(3,)``.
        width: extent along ``width_axis`` [m], > 0.
        height: extent along ``height_axis`` [m], > 0.
        width_axis: direction of the width, shape ``(3,)``, normalised here.
        height_axis: direction of the height, shape ``(3,)``, normalised here.
        duration: task time [s].
        timing: timing law.
    """
    start = _point("start", start)
    w = check_positive("width", width)
    h = check_positive("height", height)
    u = _unit("width_axis", width_axis)
    v = _unit("height_axis", height_axis)
    sin_coeffs = np.stack([0.5 * w * u, 0.5 * h * v])
    return Trajectory(
        start=start,
        linear=np.zeros(3),
        cos_coeffs=np.zeros((2, 3)),
        sin_coeffs=sin_coeffs,
        duration=check_positive("duration", duration),
        smooth=_timing(timing),
    )


def _unit(name: str, value: np.ndarray) -> np.ndarray:
    arr = _point(name, value)
    norm = np.linalg.norm(arr)
    if norm == 0.0:
        raise ConfigurationError(f"{name} must be a non-zero vector, got {arr}")
    return arr / norm


@dataclass(frozen=True)
class Workspace:
    """A conservative region the PA10-7C's flange reaches: a spherical shell about the shoulder
    above a floor plane.

    Attributes:
        shoulder: centre of the shell [m].
        min_radius: inner radius [m] (the folded elbow bounds it from below).
        max_radius: outer radius [m] (below the arm's 1.0 m reach, away from the stretched singularity).
        min_height: lowest allowed z [m].
    """

    shoulder: tuple[float, float, float] = (0.0, 0.0, 0.317)
    min_radius: float = 0.42
    max_radius: float = 0.9
    min_height: float = 0.15

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether each point of shape ``(..., 3)`` lies inside, shape ``(...)``."""
        dist = np.linalg.norm(np.asarray(points) - np.asarray(self.shoulder), axis=-1)
        return (dist >= self.min_radius) & (dist <= self.max_radius) & (points[..., 2] >= self.min_height)


PA10_WORKSPACE = Workspace()
