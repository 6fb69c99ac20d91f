"""Shared test helpers: small synthetic trajectories with known properties."""

from __future__ import annotations

import numpy as np
import pytest

from knowledge.trajectories.trajectory import Trajectory


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile 0 -> 1 over s in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def make_trajectory(position: np.ndarray, rate_hz: float = 50.0, t0: float = 0.0,
                    orientation: np.ndarray | None = None, name: str = "obj") -> Trajectory:
    """A trajectory sampled at ``rate_hz`` with identity orientation unless given."""
    n = len(position)
    t = t0 + np.arange(n) / rate_hz
    if orientation is None:
        orientation = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return Trajectory(t, position, orientation, name=name)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
pytest_plugins = ["tests.db_fixtures"]
