"""Exception types of pa10-gym.

Each failure kind has one type, and every message says which parameter was wrong, what was
expected and what was given. All types derive from :class:`ValueError` so that callers that
only know the standard library can still catch them.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ConfigurationError",
    "NonFiniteError",
    "ShapeError",
    "check_finite",
    "check_non_negative",
    "check_positive",
    "check_shape",
]


class ConfigurationError(ValueError):
    """A constructor argument or option lies outside its allowed range."""


class ShapeError(ValueError):
    """An array has the wrong shape."""


class NonFiniteError(ValueError):
    """An array that must be finite holds NaN or inf."""


def check_shape(name: str, value: np.ndarray, expected: tuple[int | None, ...]) -> None:
    """Raise :class:`ShapeError` unless ``value.shape`` matches ``expected``.

    Args:
        name: parameter name used in the message.
        value: the array to check.
        expected: expected shape; ``None`` entries match any length.
    """
    shape = np.shape(value)
    if len(shape) != len(expected) or any(e is not None and e != s for e, s in zip(expected, shape, strict=False)):
        shown = tuple("*" if e is None else e for e in expected)
        raise ShapeError(f"{name} must have shape {shown}, got {shape}")


def check_finite(name: str, value: np.ndarray) -> None:
    """Raise :class:`NonFiniteError` if ``value`` holds NaN or inf."""
    arr = np.asarray(value)
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise NonFiniteError(f"{name} must be finite, got {bad} non-finite entries in {arr!r}")


def check_positive(name: str, value: float) -> float:
    """Return ``value`` as float, raising :class:`ConfigurationError` unless finite and > 0."""
    v = _as_real(name, value)
    if not v > 0.0:
        raise ConfigurationError(f"{name} must be > 0, got {value!r}")
    return v


def check_non_negative(name: str, value: float) -> float:
    """Return ``value`` as float, raising :class:`ConfigurationError` unless finite and >= 0."""
    v = _as_real(name, value)
    if not v >= 0.0:
        raise ConfigurationError(f"{name} must be >= 0, got {value!r}")
    return v


def _as_real(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigurationError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise ConfigurationError(f"{name} must be finite, got {value!r}")
    return v
