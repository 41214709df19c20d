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
    "check_in_range",
    "check_integer",
    "check_non_negative",
    "check_positive",
]


class ConfigurationError(ValueError):
    """A constructor argument or option lies outside its allowed range."""


class ShapeError(ValueError):
    """An array has the wrong shape."""


class NonFiniteError(ValueError):
    """An array that must be finite holds NaN or inf."""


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


def check_in_range(name: str, value: float, low: float, high: float, unit: str = "") -> float:
    """Return ``value`` as float, raising :class:`ConfigurationError` unless finite and in ``[low, high]``."""
    v = _as_real(name, value)
    if not low <= v <= high:
        suffix = f" {unit}" if unit else ""
        raise ConfigurationError(f"{name} must lie in [{low:g}, {high:g}]{suffix}, got {value!r}")
    return v


def check_integer(name: str, value: int, low: int, high: int | None = None) -> int:
    """Return ``value`` as int, raising :class:`ConfigurationError` unless an integer in ``[low, high]``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigurationError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    v = int(value)
    if v < low or (high is not None and v > high):
        expected = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ConfigurationError(f"{name} must be an integer {expected}, got {value!r}")
    return v


def _as_real(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigurationError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an integer beyond float range, e.g. 10**400
        raise ConfigurationError(f"{name} must be finite, got an integer of {len(str(abs(value)))} digits") from None
    if not np.isfinite(v):
        raise ConfigurationError(f"{name} must be finite, got {value!r}")
    return v
