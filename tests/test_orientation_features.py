"""Tests of the windowed orientation features (paper Sec. II-C-1-b)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from knowledge.errors import ConfigurationError, NotFittedError, TrajectoryError
from knowledge.features.orientation import (
    PerObjectAngleScale,
    axis_angle_features,
    gravity_tilt_features,
    gravity_tilt_features_batch,
    window_bounds,
    window_bounds_batch,
    window_counts_batch,
)
from knowledge.features.ragged import RaggedTrajectories, offsets_of
from knowledge.trajectories import quaternion as quat
from knowledge.trajectories.trajectory import Trajectory

RATE_HZ = 50.0


def _trajectory(q: np.ndarray, rate_hz: float = RATE_HZ) -> Trajectory:
    t = np.arange(len(q)) / rate_hz
    return Trajectory(t, np.zeros((len(q), 3)), q)


def _ramp(n: int, n_ramp: int, final: float) -> np.ndarray:
    """Angle rising linearly from 0 to ``final`` over ``n_ramp`` samples, then held."""
    return np.minimum(np.arange(n) / n_ramp, 1.0) * final


# --------------------------------------------------------------- window_bounds
@pytest.mark.parametrize(
    ("n_samples", "expected"),
    [
        (501, 49),  # 10.00 s: floor((10 - 0.4) / 0.2) + 1
        (500, 48),  # 9.98 s
        (21, 1),  # 0.40 s: exactly one window
        (31, 2),  # 0.60 s
        (11, 1),  # 0.20 s: shorter than a window
    ],
)
def test_window_count_for_known_durations(n_samples, expected):
    starts, stops = window_bounds(np.arange(n_samples) / RATE_HZ)
    assert len(starts) == expected


def test_windows_are_400ms_every_200ms():
    starts, stops = window_bounds(np.arange(501) / RATE_HZ)
    # 50 Hz: a window starts every 10 samples and spans 0.4 s = 21 samples (closed).
    np.testing.assert_array_equal(starts, np.arange(49) * 10)
    np.testing.assert_array_equal(stops - starts, np.full(49, 21))
    assert stops[-1] == 501


def test_short_trajectory_gives_one_window_over_everything():
    starts, stops = window_bounds(np.array([0.0, 0.05, 0.1]))
    np.testing.assert_array_equal(starts, [0])
    np.testing.assert_array_equal(stops, [3])


def test_window_without_samples_is_left_out():
    t = np.concatenate([np.arange(0, 0.5, 0.02), np.arange(1.5, 2.0, 0.02)])
    starts, stops = window_bounds(t)
    assert np.all(stops > starts)
    assert len(starts) == 5  # of 8: those starting at 0, 0.2, 0.4, 1.2, 1.4 s
    # windows starting at 0.6, 0.8 and 1.0 s hold no sample (gap 0.5 .. 1.5 s)
    begin = t[starts]
    assert not np.any((begin > 0.5) & (begin < 1.5 - 1e-9))


@pytest.mark.parametrize(("window_s", "step_s"), [(0.0, 0.2), (0.4, -1.0), (float("nan"), 0.2)])
def test_bad_window_parameters_are_rejected(window_s, step_s):
    with pytest.raises(ConfigurationError):
        window_bounds(np.arange(10) / RATE_HZ, window_s, step_s)


# ---------------------------------------------------------- gravity tilt vs yaw
def test_yaw_turn_about_vertical_is_no_tilt_but_large_paper_angles():
    n = 501
    q = quat.from_axis_angle([0.0, 0.0, 1.0], _ramp(n, 250, math.pi / 2))
    traj = _trajectory(q)
    tilt = gravity_tilt_features(traj)
    assert tilt.shape == (49, 3)
    assert np.abs(tilt).max() < 1e-6
    axes = axis_angle_features(traj)
    assert axes.shape == (49, 3)
    # held at 90 deg yaw: body x and y are 90 deg from their start, z unchanged
    np.testing.assert_allclose(np.degrees(axes[-1]), [90.0, 90.0, 0.0], atol=1e-6)


def test_45_degree_tilt_gives_45_degree_features():
    n = 301
    q = quat.from_axis_angle([1.0, 0.0, 0.0], _ramp(n, 100, math.radians(45.0)))
    feats = gravity_tilt_features(_trajectory(q))
    held = feats[-5:]  # windows long after the ramp (2 s) ended
    np.testing.assert_allclose(np.degrees(held[:, 0] * math.pi), 45.0, atol=1e-6)
    np.testing.assert_allclose(np.degrees(held[:, 1] * math.pi), 45.0, atol=1e-6)
    np.testing.assert_allclose(held[:, 2], 0.0, atol=1e-9)
    # first window: tilt ramps 0 .. 9 deg over samples 0..20 -> mean 4.5, max 9, range 9
    np.testing.assert_allclose(np.degrees(feats[0] * math.pi), [4.5, 9.0, 9.0], atol=1e-6)


def test_tilt_is_unchanged_by_a_later_yaw():
    n = 201
    tilt = quat.from_axis_angle([0.0, 1.0, 0.0], np.full(n, math.radians(30.0)))
    yaw = quat.from_axis_angle([0.0, 0.0, 1.0], _ramp(n, 200, math.pi))
    q = quat.multiply(yaw, tilt)  # tilted, then turned about the world vertical
    feats = gravity_tilt_features(_trajectory(q), reference=[0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(np.degrees(feats[:, :2] * math.pi), 30.0, atol=1e-6)


def test_reference_orientation_defaults_to_first_sample():
    n = 101
    q = quat.from_axis_angle([1.0, 0.0, 0.0], np.full(n, math.radians(60.0)))
    traj = _trajectory(q)
    np.testing.assert_allclose(gravity_tilt_features(traj), 0.0, atol=1e-7)
    feats = gravity_tilt_features(traj, reference=np.array([0.0, 0.0, 0.0, 2.0]))  # normalised
    np.testing.assert_allclose(feats[:, 0] * 180.0, 60.0, atol=1e-6)


def test_gravity_direction_and_length_are_honoured():
    n = 101
    q = quat.from_axis_angle([0.0, 1.0, 0.0], np.full(n, math.radians(50.0)))
    traj = _trajectory(q)
    ident = [0.0, 0.0, 0.0, 1.0]
    a = gravity_tilt_features(traj, gravity=(0.0, 0.0, -9.81), reference=ident)
    np.testing.assert_allclose(a[:, 0] * 180.0, 50.0, atol=1e-6)
    # a rotation about the gravity axis is no tilt, whatever that axis is
    b = gravity_tilt_features(traj, gravity=(0.0, -1.0, 0.0), reference=ident)
    np.testing.assert_allclose(b, 0.0, atol=1e-7)


def test_sensor_noise_of_a_few_degrees_stays_small():
    rng = np.random.default_rng(7)
    n = 501
    axes = rng.normal(size=(n, 3))
    q = quat.from_axis_angle(axes, np.radians(rng.normal(0.0, 3.0, n)))  # ~3 deg vision noise
    feats = gravity_tilt_features(_trajectory(q), reference=[0.0, 0.0, 0.0, 1.0])
    assert feats[:, 0].max() < 5.0 / 180.0  # mean tilt below 5 deg
    assert feats.max() < 15.0 / 180.0  # nothing near the 0.25 of a 45 deg tilt


def test_window_statistics_match_a_plain_loop():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.01, 0.06, 200))
    q = quat.from_axis_angle(rng.normal(size=(200, 3)), rng.uniform(0, math.pi, 200))
    traj = Trajectory(t, np.zeros((200, 3)), q)
    feats = gravity_tilt_features(traj, window_s=0.3, step_s=0.1)
    axes = axis_angle_features(traj, 0.3, 0.1)
    starts, stops = window_bounds(t, 0.3, 0.1)
    g = np.array([0.0, 0.0, -1.0])
    r = quat.as_matrix(q)
    g_body = np.einsum("tji,j->ti", r, g)  # R^T g
    for k, (a, b) in enumerate(zip(starts, stops, strict=True)):
        tilt = [math.acos(np.clip(g_body[i] @ g_body[0], -1, 1)) for i in range(a, b)]
        want = np.array([np.mean(tilt), max(tilt), max(tilt) - min(tilt)]) / math.pi
        np.testing.assert_allclose(feats[k], want, atol=1e-9)
        ang = [[math.acos(np.clip(r[i][:, j] @ r[0][:, j], -1, 1)) for j in range(3)]
               for i in range(a, b)]
        np.testing.assert_allclose(axes[k], np.mean(ang, axis=0), atol=1e-9)


def test_bad_gravity_and_reference_are_rejected():
    traj = _trajectory(np.tile([0.0, 0.0, 0.0, 1.0], (30, 1)))
    with pytest.raises(ConfigurationError, match="gravity"):
        gravity_tilt_features(traj, gravity=(0.0, 0.0, 0.0))
    with pytest.raises(TrajectoryError, match="reference"):
        gravity_tilt_features(traj, reference=[0.0, 0.0, 1.0])
    with pytest.raises(TrajectoryError, match="reference"):
        axis_angle_features(traj, reference=[0.0, 0.0, 0.0, 0.0])
    with pytest.raises(TrajectoryError):
        gravity_tilt_features(np.zeros((30, 4)))


# ---------------------------------------------------------- PerObjectAngleScale
def _seq(values) -> np.ndarray:
    return np.array(values, dtype=float).reshape(-1, 1) * np.ones((1, 3))


def test_per_object_scale_divides_by_the_object_maximum_over_all_movements():
    seqs = [_seq([0.1, 0.5]), _seq([0.2, 1.0]), _seq([0.05, 0.2]), _seq([0.0, 0.0])]
    objects = ["cup", "cup", "plate", "bowl"]
    scale = PerObjectAngleScale().fit(seqs, objects)
    assert scale.scales_ == {"cup": 1.0, "plate": 0.2, "bowl": 1.0}  # zero maximum -> 1
    assert scale.overall_scale_ == 1.0
    out = scale.transform([_seq([0.1]), _seq([0.1]), _seq([0.3]), _seq([0.3])],
                          ["cup", "plate", "bowl", "spoon"])
    np.testing.assert_allclose([o[0, 0] for o in out], [0.1, 0.5, 0.3, 0.3])


def test_unseen_object_uses_the_overall_maximum():
    scale = PerObjectAngleScale().fit([_seq([0.4]), _seq([0.8])], ["a", "b"])
    (out,) = scale.transform([_seq([0.4])], ["new"])
    np.testing.assert_allclose(out, 0.5)
    assert scale.scale_for("new") == 0.8


def test_per_object_scale_checks_its_input_and_state():
    with pytest.raises(NotFittedError):
        PerObjectAngleScale().transform([_seq([0.1])], ["a"])
    with pytest.raises(ConfigurationError, match="one object name per feature sequence"):
        PerObjectAngleScale().fit([_seq([0.1])], ["a", "b"])
    scale = PerObjectAngleScale().fit([_seq([0.1])], ["a"])
    with pytest.raises(TrajectoryError, match="columns"):
        scale.transform([np.zeros((2, 2))], ["a"])
    with pytest.raises(TrajectoryError, match="sequence 1"):
        PerObjectAngleScale().fit([_seq([0.1]), np.array([[np.nan, 0, 0]])], ["a", "b"])


def test_per_object_scale_round_trips_through_a_dict():
    scale = PerObjectAngleScale().fit([_seq([0.4]), _seq([0.8])], ["a", "b"])
    back = PerObjectAngleScale.from_dict(scale.to_dict())
    assert back.scales_ == scale.scales_ and back.overall_scale_ == scale.overall_scale_
    bad = scale.to_dict()
    bad["overall_scale"] = -1
    with pytest.raises(ConfigurationError, match="overall_scale"):
        PerObjectAngleScale.from_dict(bad)


# ------------------------------------------------- batched features (issue 7)
def _actions(rng, lengths, rate_hz=RATE_HZ, gap_at=None):
    """Tilting trajectories (some upright), optional dropouts, and their concatenation."""
    trajs = []
    for k, n in enumerate(lengths):
        t = 5.0 * k + np.arange(n) / rate_hz
        if gap_at is not None and n > gap_at:
            t[gap_at:] += 0.9  # longer than a window: some windows hold no sample
        tilt = np.radians(40.0 if k % 3 else 4.0) * np.sin(np.linspace(0, np.pi, n)) ** 2
        axis = np.c_[np.cos(t), np.sin(t), 0.2 * np.ones(n)]
        q = quat.from_axis_angle(axis, tilt + rng.normal(0, 0.01, n))
        trajs.append(Trajectory(t, np.zeros((n, 3)), q, min_samples=1))
    batch = RaggedTrajectories(np.concatenate([tr.t for tr in trajs]), np.zeros((sum(lengths), 3)),
                               np.concatenate([tr.orientation for tr in trajs]),
                               offsets_of(np.array(lengths)))
    return trajs, batch


@pytest.mark.parametrize("gap_at", [None, 30])
def test_batched_windows_equal_the_per_action_windows(gap_at):
    rng = np.random.default_rng(0)
    lengths = [1, 2, 20, 21, 22, 31, 50, 120, 333]
    trajs, batch = _actions(rng, lengths, gap_at=gap_at)
    offsets, windows = window_bounds_batch(batch.t, batch.offsets, 0.4, 0.2)
    np.testing.assert_array_equal(np.diff(offsets), window_counts_batch(batch.t, batch.offsets, 0.4, 0.2))
    for k, tr in enumerate(trajs):
        starts, stops = window_bounds(tr.t, 0.4, 0.2)
        w = slice(offsets[k], offsets[k + 1])
        np.testing.assert_array_equal(windows.starts[w] - batch.offsets[k], starts)
        np.testing.assert_array_equal(windows.stops[w] - batch.offsets[k], stops)
    # With the dropout, some actions have windows without samples, left out on both paths.
    full = [int(np.floor((tr.duration - 0.4) / 0.2 + 1e-9)) + 1 if tr.duration > 0.4 + 1e-6 else 1
            for tr in trajs]
    assert (np.diff(offsets) < full).any() == (gap_at is not None)


@pytest.mark.parametrize(("deadband_deg", "smoothing", "with_rest"), [
    (15.0, 10, True), (0.0, 10, True), (15.0, 10, False), (15.0, 1, True), (0.0, 3, False)])
def test_batched_tilt_features_equal_the_per_action_features(deadband_deg, smoothing, with_rest):
    rng = np.random.default_rng(1)
    lengths = [3, 12, 40, 200, 333, 90, 61]
    trajs, batch = _actions(rng, lengths, gap_at=50)
    rests = [quat.from_axis_angle(np.tile([1.0, 0, 0], (r, 1)), rng.normal(0, 0.02, r))
             for r in (1, 5, 0, 25, 2, 0, 8)] if with_rest else [np.zeros((0, 4))] * len(lengths)
    refs = (np.concatenate(rests), offsets_of(np.array([len(r) for r in rests])))
    gravity = (0.1, 0.0, -9.81)
    feats, offsets = gravity_tilt_features_batch(
        batch, gravity, 0.4, 0.2, refs, math.radians(deadband_deg), np.full(len(lengths), smoothing))
    tilted = 0
    for k, tr in enumerate(trajs):
        want = gravity_tilt_features(tr, gravity, 0.4, 0.2, rests[k] if len(rests[k]) else None,
                                     math.radians(deadband_deg), smoothing)
        got = feats[offsets[k]:offsets[k + 1]]
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(got == 0, want == 0)
        tilted += bool(want.any())
    assert 0 < tilted < len(trajs) or deadband_deg == 0
