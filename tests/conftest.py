"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest

from pa10_gym.robot import PA10_7C


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_configurations(rng: np.random.Generator, count: int) -> np.ndarray:
    """Configurations drawn uniformly within 90 % of the joint limits, ``(count, 7)``."""
    limits = 0.9 * PA10_7C.position_limits
    return rng.uniform(-limits, limits, size=(count, PA10_7C.n_joints))
