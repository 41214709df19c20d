"""What the two recurrent-network controllers share: their implicit substeps and their neurons between calls.

The annealing network (:class:`~baselines.annealing.AnnealingController`) and the dual network
(:class:`~baselines.dual_network.DualNetworkController`) each advance their neurons over one
control period per call, in the network's scaled time, by implicit substeps of geometrically
growing size (variable-step BDF2 started by implicit Euler, or implicit Euler throughout), each
solved by semismooth Newton in :mod:`baselines.compiled_qp`. Both hold

- a :class:`SubstepSettings`: the period, the substeps and their growth, the method and the
  Newton limits, validated once, with the substep schedule and its coefficients;
- a :class:`NeuronState`: the neurons kept between calls, one row per state of the batch, reset
  per state at an episode start.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from pa10_gym.errors import ConfigurationError, ShapeError, check_positive

__all__ = ["NeuronState", "StepMethod", "SubstepSettings", "coefficient_array", "schedule_coefficients",
           "substep_schedule"]  # fmt: skip

StepMethod = Literal["euler", "bdf2"]


def substep_schedule(total: float, count: int, ratio: float) -> np.ndarray:
    """``count`` substep sizes growing by ``ratio`` that add up to ``total``."""
    if ratio == 1.0:
        return np.full(count, total / count)
    powers = ratio ** np.arange(count)
    return total * powers / powers.sum()


def schedule_coefficients(schedule: np.ndarray, method: StepMethod) -> list[tuple[float, float, float]]:
    """Per-substep coefficients ``(c, a, b)`` of ``u_{k+1} - c F(u_{k+1}) = a u_k - b u_{k-1}``.

    ``"euler"``: implicit Euler, ``(h_k, 1, 0)``. ``"bdf2"``: the variable-step second-order BDF,
    ``c = h_k (1 + w) / (1 + 2 w)``, ``a = (1 + w)^2 / (1 + 2 w)``, ``b = w^2 / (1 + 2 w)`` with
    ``w = h_k / h_{k-1}`` (zero-stable for ``w < 1 + sqrt 2``), started by one implicit-Euler substep.
    """
    coefficients = [(float(schedule[0]), 1.0, 0.0)]
    for k in range(1, len(schedule)):
        h = float(schedule[k])
        if method == "euler":
            coefficients.append((h, 1.0, 0.0))
            continue
        w = h / float(schedule[k - 1])
        coefficients.append((h * (1 + w) / (1 + 2 * w), (1 + w) ** 2 / (1 + 2 * w), w * w / (1 + 2 * w)))
    return coefficients


def coefficient_array(schedule: np.ndarray, method: StepMethod) -> np.ndarray:
    """:func:`schedule_coefficients` as a float64 array ``(S, 3)`` of rows ``(c, a, b)``, for the compiled kernels."""
    return np.array(schedule_coefficients(schedule, method), dtype=np.float64).reshape(-1, 3)


@dataclass(frozen=True)
class SubstepSettings:
    """How a recurrent network is advanced over one control period.

    Args:
        period: control period ``dt`` [s], > 0.
        substeps: implicit substeps per period, >= 1.
        substep_ratio: growth factor of consecutive substeps, in ``[1, 1 + sqrt 2)`` (variable-step
            BDF2 is zero-stable below ``1 + sqrt 2``).
        method: ``"bdf2"`` or ``"euler"``.
        newton_tolerance: Newton stops when a substep's residual is at most this (the neurons' units), > 0.
        max_newton_iterations: Newton iterations per substep, >= 1; beyond them the state is
            flagged ``NOT_CONVERGED``.
    """

    period: float
    substeps: int
    substep_ratio: float
    method: StepMethod
    newton_tolerance: float
    max_newton_iterations: int

    def __post_init__(self) -> None:
        if not (isinstance(self.substeps, (int, np.integer)) and self.substeps >= 1):
            raise ConfigurationError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        iterations = self.max_newton_iterations
        if not (isinstance(iterations, (int, np.integer)) and iterations >= 1):
            raise ConfigurationError(f"max_newton_iterations must be an integer >= 1, got {iterations!r}")
        if not 1.0 <= self.substep_ratio < 1.0 + np.sqrt(2.0):
            raise ConfigurationError(f"substep_ratio must lie in [1, 1 + sqrt 2), got {self.substep_ratio!r}")
        if self.method not in ("euler", "bdf2"):
            raise ConfigurationError(f"method must be 'euler' or 'bdf2', got {self.method!r}")
        object.__setattr__(self, "period", check_positive("period", self.period))
        object.__setattr__(self, "newton_tolerance", check_positive("newton_tolerance", self.newton_tolerance))
        object.__setattr__(self, "substeps", int(self.substeps))
        object.__setattr__(self, "substep_ratio", float(self.substep_ratio))
        object.__setattr__(self, "max_newton_iterations", int(iterations))

    def schedule(self, total: float) -> np.ndarray:
        """The substep sizes over ``total`` scaled time (:func:`substep_schedule`), ``(substeps,)``."""
        return substep_schedule(total, self.substeps, self.substep_ratio)

    def coefficients(self, schedule: np.ndarray) -> np.ndarray:
        """The ``(c, a, b)`` rows of ``schedule`` for :attr:`method` (:func:`coefficient_array`), ``(S, 3)``."""
        return coefficient_array(schedule, self.method)


class NeuronState:
    """The neurons of a recurrent-network controller, kept between calls and reset per state.

    ``value`` is ``None`` before the first call (and after a full reset), else an array of shape
    ``B + (M,)`` for the batch shape ``B`` of the last call and ``M`` neurons.
    """

    def __init__(self) -> None:
        self.value: np.ndarray | None = None

    def snapshot(self) -> np.ndarray | None:
        """A copy of the neurons, or ``None`` before the first call."""
        return None if self.value is None else self.value.copy()

    def for_shape(self, shape: tuple[int, ...]) -> np.ndarray:
        """The neurons, restarted at zero when their shape is not ``shape`` (a new batch)."""
        if self.value is None or self.value.shape != shape:
            self.value = np.zeros(shape)
        return self.value

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zero the neurons everywhere (``mask=None``) or of the states where ``mask`` is true.

        Raises:
            ShapeError: if ``mask`` does not have the batch shape of the last call.
        """
        if mask is None or self.value is None:
            self.value = None
            return
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self.value.shape[:-1]:
            raise ShapeError(f"mask must have shape {self.value.shape[:-1]}, got {mask.shape}")
        self.value[mask] = 0.0
