import numpy as np
import pytest

from knowledge.errors import ConfigurationError
from knowledge.features.preprocessing import (
    PreprocessingParams,
    drop_repeated_samples,
    moving_average,
    preprocess,
    preprocess_batch,
)
from knowledge.features.ragged import RaggedTrajectories, moving_average_columns, offsets_of
from knowledge.trajectories import quaternion as quat
from knowledge.trajectories.trajectory import Trajectory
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


# ---------------------------------------------------------------------------
# Batched preprocessing (knowledge.features.ragged): bit for bit the per-trajectory results.

def _ragged_trajectories(rng, lengths, rate_hz=50.0):
    """Trajectories of the given lengths with repeated samples and sign flips, and their concatenation."""
    trajs = []
    for k, n in enumerate(lengths):
        t = 10.0 * k + np.arange(n) / rate_hz
        p = np.cumsum(rng.normal(0, 0.003, (n, 3)), axis=0) + [0.1 * k, 0.0, 0.8]
        q = quat.from_axis_angle(rng.normal(size=(n, 3)) * 0.1 + [0, 0, 1], np.linspace(0, 1.5, n))
        if n > 6:
            p[2:5] = p[2]  # a tracker repeating its frame
            q[2:5] = q[2]
            p[n // 2] = p[n // 2 - 1] + 2e-6  # a tiny move with the same orientation
            q[n // 2] = q[n // 2 - 1]
            q[n // 3:] *= -1
        trajs.append(Trajectory(t, p, q, name=f"obj{k}", min_samples=1))
    batch = RaggedTrajectories(np.concatenate([tr.t for tr in trajs]),
                               np.concatenate([tr.position for tr in trajs]),
                               np.concatenate([tr.orientation for tr in trajs]),
                               offsets_of(np.array(lengths)))
    return trajs, batch


@pytest.mark.parametrize("params", [
    PreprocessingParams(),
    PreprocessingParams(drop_repeated=False),
    PreprocessingParams(min_step_m=1e-5),
    PreprocessingParams(smoothing_window=1.4, smoothing_unit="s"),  # paper-tracking
    PreprocessingParams(min_step_m=1e-5, smoothing_window=140, smoothing_unit="samples",
                        trim_samples=20),  # paper-vision
    PreprocessingParams(smoothing_window=5, smoothing_unit="samples", trim_samples=3),
])
def test_batched_preprocessing_is_bit_for_bit_the_per_trajectory_one(rng, params):
    lengths = [1, 2, 3, 4, 7, 40, 150, 400, 3, 260]
    trajs, batch = _ragged_trajectories(rng, lengths)
    out = preprocess_batch(batch, params)
    assert len(out) == len(trajs)
    for k, tr in enumerate(trajs):
        want = preprocess(tr, params)
        a, b = out.offsets[k], out.offsets[k + 1]
        np.testing.assert_array_equal(out.t[a:b], want.t)
        np.testing.assert_array_equal(out.position[a:b], want.position)
        np.testing.assert_array_equal(out.orientation[a:b], want.orientation)
    # The column copies the kernels read are the same samples.
    np.testing.assert_array_equal(out.position_columns, out.position.T)
    np.testing.assert_array_equal(out.orientation_columns, out.orientation.T)


def test_batched_moving_average_is_bit_for_bit_per_range(rng):
    lengths = np.array([1, 2, 3, 5, 9, 30, 31, 200, 701, 64, 2, 1500])
    offsets = offsets_of(lengths)
    x = rng.normal(size=(3, offsets[-1])) * 100.0 + 7.0
    for windows in (np.full(len(lengths), 15), rng.integers(0, 90, len(lengths)), lengths + 3,
                    np.ones(len(lengths), dtype=int)):
        out = moving_average_columns(x, offsets, windows)
        for k in range(len(lengths)):
            a, b = offsets[k], offsets[k + 1]
            np.testing.assert_array_equal(out[:, a:b].T, moving_average(x[:, a:b].T, int(windows[k])))
