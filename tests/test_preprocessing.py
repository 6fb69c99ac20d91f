import numpy as np
import pytest

from knowledge.errors import ConfigurationError
from knowledge.features.preprocessing import (
    PreprocessingParams,
    drop_repeated_samples,
    moving_average,
    preprocess,
)
from tests.conftest import make_trajectory


def test_repeated_samples_are_dropped_keeping_the_last():
    p = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]], float)
    tr = drop_repeated_samples(make_trajectory(p))
    np.testing.assert_allclose(tr.position[:, 0], [0, 1, 2])
    np.testing.assert_allclose(tr.t, [0.02, 0.06, 0.08])


def test_min_step_drops_tiny_moves():
    p = np.array([[0, 0, 0], [1e-6, 0, 0], [1, 0, 0]], float)
    assert len(drop_repeated_samples(make_trajectory(p), min_step_m=1e-5)) == 2
    assert len(drop_repeated_samples(make_trajectory(p))) == 3


def test_moving_average_keeps_ends_and_linear_signals():
    x = np.arange(10, dtype=float)[:, None]
    out = moving_average(x, 3)
    np.testing.assert_allclose(out[1:-1, 0], x[1:-1, 0])
    assert out[0, 0] == pytest.approx(0.5)
    const = np.full((7, 2), 4.0)
    np.testing.assert_allclose(moving_average(const, 5), const)


def test_window_in_seconds_or_samples():
    assert PreprocessingParams(smoothing_window=1.4).window_samples(0.02) == 70
    assert PreprocessingParams(smoothing_window=140, smoothing_unit="samples").window_samples(0.033) == 140
    with pytest.raises(ConfigurationError):
        PreprocessingParams(smoothing_unit="minutes")


def test_trim_cuts_both_ends():
    p = np.c_[np.arange(50.0), np.zeros(50), np.zeros(50)]
    tr = preprocess(make_trajectory(p), PreprocessingParams(trim_samples=20))
    assert len(tr) == 10
    assert tr.position[0, 0] == 20.0


def test_smoothing_reduces_noise(rng):
    p = rng.normal(0, 0.001, (500, 3))
    tr = preprocess(make_trajectory(p), PreprocessingParams(smoothing_window=0.5))
    assert tr.position.std() < 0.25 * p.std()
