"""The hot path's shortcuts give the results of the plain computations they replace."""

from __future__ import annotations

import math

import numpy as np
import pytest

from knowledge.features.orientation import gravity_tilt_features
from knowledge.features.support import rest_bounds
from knowledge.rotation.classifier import RotationClassifier
from knowledge.segmentation import SegmentationParams
from knowledge.segmentation.smoothing import Smoothed, run_excursions
from knowledge.statistics import median, quantile_nearest
from knowledge.trajectories import quaternion as quat
from knowledge.trajectories.trajectory import Trajectory


@pytest.fixture(scope="module")
def packaged():
    """The default model: most of its training windows are upright (all zero) copies."""
    return RotationClassifier.load_packaged("default")


def _brute_force(model: RotationClassifier, seqs: list[np.ndarray]) -> np.ndarray:
    return np.concatenate([model._symbols(s) for s in seqs])


def test_certified_knn_equals_brute_force_on_hard_queries(packaged):
    rng = np.random.default_rng(0)
    w = packaged.train_windows_
    a, b = w[rng.integers(0, len(w), 400)], w[rng.integers(0, len(w), 400)]
    queries = np.concatenate([
        rng.random((400, 3)) * w.max(axis=0),  # anywhere
        w[rng.integers(0, len(w), 400)],  # on training windows, duplicates included
        0.5 * (a + b),  # equidistant from two windows
        0.5 * (a + b) + rng.normal(0, 1e-7, a.shape),  # nearly so
        np.zeros((40, 3)),  # upright
    ])
    seqs = np.array_split(queries, 37)
    assert packaged._distinct is not None and packaged._zero_symbol is not None
    np.testing.assert_array_equal(packaged._symbols_many(seqs), _brute_force(packaged, seqs))
    for s in seqs[:5]:
        np.testing.assert_array_equal(packaged.assign_symbols(s), packaged._symbols(s))


def test_certified_knn_on_a_model_with_repeated_windows_and_ties():
    # 1-D windows on a coarse grid, many repeated: every query between two of them ties.
    windows = [0.0] * 20 + [0.25] * 3 + [0.5] * 3 + [0.75, 1.0]
    symbols = [0] * 20 + [1] * 3 + [2] * 3 + [3, 3]
    k = max(symbols) + 1
    uniform = {"startprob": [0.5, 0.5], "transmat": [[0.5, 0.5], [0.5, 0.5]],
               "emissionprob": [[1.0 / k] * k] * 2}
    model = RotationClassifier.from_dict({
        "format": "knowledge.rotation_classifier", "version": 1,
        "params": {"n_symbols": k, "n_neighbors": 3, "n_states": 2},
        "n_features_in": 1, "n_symbols": k, "codebook": [[float(i)] for i in range(k)],
        "train_windows": [[v] for v in windows], "train_symbols": symbols,
        "models": {"no_rotation": uniform, "rotation": uniform},
    })
    assert model._distinct is not None
    queries = np.concatenate([np.linspace(-0.2, 1.2, 141), [0.125, 0.375, 0.625, 0.875]])[:, None]
    seqs = np.array_split(queries, 9)
    np.testing.assert_array_equal(model._symbols_many(seqs), _brute_force(model, seqs))


def test_batched_forward_equals_one_sequence_at_a_time(packaged):
    rng = np.random.default_rng(1)
    lengths = [1, 2, 3, 4, 5, 8, 9, 16, 17, 31, 33, 48, 64, 65, 130, 3, 17, 48]
    seqs = [rng.integers(0, packaged.n_symbols_, n) for n in lengths]
    bounds = np.cumsum([0] + lengths).tolist()
    batched = packaged._forward_many(np.concatenate(seqs), bounds)
    single = np.array([packaged._forward(packaged._start, packaged._emis, packaged._step, s) for s in seqs])
    np.testing.assert_array_equal(batched, single)


def test_log_likelihoods_of_a_batch_equal_those_one_by_one(packaged):
    rng = np.random.default_rng(2)
    w = packaged.train_windows_
    seqs = [np.abs(w[rng.integers(0, len(w), n)] + rng.normal(0, 0.01, (n, 3))) for n in (1, 7, 25, 49, 50)]
    seqs.append(np.zeros((30, 3)))
    batch = packaged.log_likelihoods(seqs)
    np.testing.assert_array_equal(batch, np.vstack([packaged.log_likelihoods([s]) for s in seqs]))
    assert packaged.log_likelihoods([]).shape == (0, 2)


@pytest.mark.parametrize("n", [1, 2, 5, 6, 25, 26])
def test_median_and_quantile_equal_numpy(n):
    rng = np.random.default_rng(n)
    x = rng.normal(size=(n, 3))
    assert median(x[:, 0]) == float(np.median(x[:, 0]))
    np.testing.assert_array_equal(median(x), np.median(x, axis=0))
    np.testing.assert_array_equal(median(x, axis=1), np.median(x, axis=1))
    for q in (0.0, 0.5, 0.9, 1.0):
        assert quantile_nearest(x[:, 1], q) == float(np.sort(x[:, 1])[int(round(q * (n - 1)))])


def test_rest_bounds_are_the_trajectory_windows():
    t = np.cumsum(np.r_[0.0, np.full(99, 0.02)])
    t[60:] += 0.3  # a dropout
    traj = Trajectory(t, np.zeros((100, 3)), np.tile([0, 0, 0, 1.0], (100, 1)))
    for start, stop, window in [(0, 100, 0.5), (10, 50, 0.1), (30, 61, 0.5), (59, 70, 0.0), (1, 99, 5.0)]:
        i0, i1 = rest_bounds(t, start, stop, window)
        if start:
            before = traj.slice(0, start)
            want = before.between(before.t[-1] - window, before.t[-1])
            assert (i0, start - i0) == (start - len(want), len(want))
        else:
            assert i0 == start
        if stop < 100:
            after = traj.slice(stop, 100)
            assert i1 - stop == len(after.between(after.t[0], after.t[0] + window))
        else:
            assert i1 == stop


def test_run_excursions_equal_those_of_the_smoothed_positions():
    rng = np.random.default_rng(3)
    t = np.cumsum(np.where(rng.random(800) < 0.02, 0.7, 0.02))
    x = np.cumsum(rng.normal(0, 0.01, (800, 3)), axis=0)
    starts, stops = np.array([0, 100, 350, 700]), np.array([40, 300, 360, 800])
    p = SegmentationParams()
    sm = Smoothed(t, x, p.smooth_window_s, p.max_dropout_s)
    tr, exc = run_excursions(t, x, starts, stops, p.smooth_window_s, p.max_dropout_s)
    np.testing.assert_array_equal(tr, sm.t)
    for (s, e), got in zip(zip(starts, stops, strict=True), exc, strict=True):
        d = sm.position[s:e] - sm.position[s]
        assert got == float(np.sqrt(np.einsum("ij,ij->i", d, d).max()))


@pytest.mark.parametrize("wobble_deg, upright", [(5.0, True), (30.0, False)])
def test_tilt_features_of_an_upright_action_are_zero(wobble_deg, upright):
    t = np.arange(300) / 50.0
    axis = np.c_[np.cos(t), np.sin(t), np.zeros_like(t)]
    q = quat.from_axis_angle(axis, np.radians(wobble_deg) * np.sin(t) ** 2)
    traj = Trajectory(t, np.zeros((300, 3)), q)
    f = gravity_tilt_features(traj, deadband_rad=math.radians(15.0), smoothing_samples=10)
    assert (f == 0).all() == upright
