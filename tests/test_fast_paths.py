"""The hot path's shortcuts give the results of the plain computations they replace."""

from __future__ import annotations

import math

import numpy as np
import pytest

from integration.demonstrations import (
    continuous_log,
    continuous_log_scene,
    tracking_protocol,
    vision_protocol,
)
from integration.experiment import demonstration_segment, protocol_scene
from knowledge.features.orientation import gravity_tilt_features
from knowledge.features.path_shape import PathResult
from knowledge.features.preprocessing import moving_average
from knowledge.features.ragged import (
    RaggedTrajectories,
    Ranges,
    frozen_instance,
    moving_average_columns,
    offsets_of,
    range_median,
    range_order_statistics,
    range_quantile_nearest,
    range_reduce,
    sample_periods,
)
from knowledge.features.support import SupportResult, rest_bounds
from knowledge.pipeline.analysis import classify_actions
from knowledge.pipeline.extraction import MIN_BATCH, extract_features, extract_features_batch
from knowledge.pipeline.presets import get_preset
from knowledge.records.scene import ObjectSpec, Scene, Surface
from knowledge.records.segment import Segment
from knowledge.rotation.classifier import RotationClassifier
from knowledge.segmentation import SegmentationParams, segment_recording
from knowledge.segmentation.smoothing import Smoothed, run_excursions, sample_windows
from knowledge.statistics import median, quantile_linear, quantile_nearest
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


def test_forward_of_repeated_symbols_is_kept_and_equals_the_forward_pass(packaged):
    # Sequences of one repeated symbol (upright actions) are computed once per length.
    rng = np.random.default_rng(3)
    lengths = [1, 2, 3, 9, 33, 33, 64, 65, 9, 130]
    seqs = [np.full(n, packaged._zero_symbol) for n in lengths]
    seqs += [np.full(n, s) for n, s in zip((5, 5, 40), rng.integers(0, packaged.n_symbols_, 3), strict=True)]
    seqs.insert(4, rng.integers(0, packaged.n_symbols_, 33))  # a mixed one among them
    bounds = np.cumsum([0] + [len(s) for s in seqs]).tolist()
    single = np.array([packaged._forward(packaged._start, packaged._emis, packaged._step, s) for s in seqs])
    packaged._uniform_cache.clear()
    for _ in range(2):  # computed, then read back
        np.testing.assert_array_equal(packaged._forward_many(np.concatenate(seqs), bounds), single)
    assert (packaged._zero_symbol, 33) in packaged._uniform_cache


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


def test_linear_quantile_is_numpys_bit_for_bit():
    """The Object Container's quantile of its peaks: numpy.quantile's value exactly, any q and N."""
    rng = np.random.default_rng(11)
    for _ in range(3000):
        n = int(rng.integers(1, 40))
        x = rng.lognormal(0.0, 1.0, n) * float(rng.choice([1e-3, 1.0, 1e3]))
        if rng.random() < 0.3:
            x = np.round(x, 1)  # ties
        for q in (0.0, 1.0, 0.5, 0.9, 0.95, float(rng.random())):
            assert quantile_linear(x, q) == float(np.quantile(x, q)), (x.tolist(), q)
    assert quantile_linear([2.0], 0.9) == 2.0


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
    for at_least in (0.0, 0.05, float(np.median(exc)), 10.0):
        _, bound = run_excursions(t, x, starts, stops, p.smooth_window_s, p.max_dropout_s, at_least=at_least)
        np.testing.assert_array_equal(bound >= at_least, exc >= at_least)
        assert (bound <= exc).all()
        np.testing.assert_array_equal(bound[exc < at_least], exc[exc < at_least])


@pytest.mark.parametrize("wobble_deg, upright", [(5.0, True), (30.0, False)])
def test_tilt_features_of_an_upright_action_are_zero(wobble_deg, upright):
    t = np.arange(300) / 50.0
    axis = np.c_[np.cos(t), np.sin(t), np.zeros_like(t)]
    q = quat.from_axis_angle(axis, np.radians(wobble_deg) * np.sin(t) ** 2)
    traj = Trajectory(t, np.zeros((300, 3)), q)
    f = gravity_tilt_features(traj, deadband_rad=math.radians(15.0), smoothing_samples=10)
    assert (f == 0).all() == upright


# ---------------------------------------------------------------------------
# Batched extraction (issue 7): extract_features_batch equals extract_features.

PRESETS = ("default", "paper-tracking", "paper-vision")


def assert_features_equal(batched, single, rtol=1e-9):
    """Every field of two ActionFeatures: decisions and samples exactly, measurements to ``rtol``."""
    assert batched.segment is single.segment
    for name in ("t", "position", "orientation"):
        np.testing.assert_array_equal(getattr(batched.trajectory, name), getattr(single.trajectory, name))
    assert batched.trajectory.name == single.trajectory.name
    assert (batched.class_name, batched.grasp) == (single.class_name, single.grasp)
    assert batched.max_acceleration == pytest.approx(single.max_acceleration, rel=rtol, abs=1e-12)
    assert batched.pickup_speed == pytest.approx(single.pickup_speed, rel=rtol, abs=1e-12)
    a, b = batched.support, single.support
    assert (a.mode, a.surface) == (b.mode, b.surface)
    for field in ("max_deviation_m", "tested_deviation_m", "tolerance_m"):
        assert getattr(a, field) == pytest.approx(getattr(b, field), rel=rtol, abs=1e-12), field
    a, b = batched.path, single.path
    assert a.path == b.path
    np.testing.assert_array_equal(a.arbitrary_windows, b.arbitrary_windows)
    np.testing.assert_allclose(a.components, b.components, rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(a.extents, b.extents, rtol=rtol, atol=1e-12)
    assert a.reversal_ratio == pytest.approx(b.reversal_ratio, rel=rtol)
    for field in ("wander_m", "noise_m"):  # NaN for the methods that do not measure them
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(a.wander_parts, b.wander_parts, rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(a.pivot, b.pivot, rtol=rtol, atol=1e-12)
    assert batched.orientation_features.shape == single.orientation_features.shape
    np.testing.assert_allclose(batched.orientation_features, single.orientation_features,
                               rtol=rtol, atol=1e-12)
    # Upright windows are exactly 0 on both paths (the codebook has a symbol for them).
    np.testing.assert_array_equal(batched.orientation_features == 0, single.orientation_features == 0)
    np.testing.assert_allclose(batched.start_position, single.start_position, rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(batched.end_position, single.end_position, rtol=rtol, atol=1e-12)


def _generated_batches():
    """(label, segments, scene) of generated recordings: dense, interleaved, 30 Hz vision, protocols."""
    out = []
    for label, kw in (("1 object", dict(seed=1, n_objects=1, duration_s=120.0)),
                      ("5 objects", dict(seed=2, n_objects=5, duration_s=90.0)),
                      ("vision 30 Hz", dict(seed=3, n_objects=3, duration_s=90.0, rate_hz=30.0,
                                            sensor="vision"))):
        rec, _ = continuous_log(**kw)
        scene = continuous_log_scene(kw["n_objects"])
        out.append((label, rec, scene))
    batches = []
    for label, rec, scene in out:
        batches.append((label, lambda preset, rec=rec, scene=scene: segment_recording(
            rec, scene, preset.segmentation), scene))
    for label, proto in (("tracking protocol", tracking_protocol(seed=0)),
                         ("vision protocol", vision_protocol(seed=0))):
        segs = [demonstration_segment(d) for d in proto.demonstrations]
        batches.append((label, lambda preset, segs=segs: segs, protocol_scene(proto)))
    return batches


@pytest.fixture(scope="module")
def generated_batches():
    return _generated_batches()


@pytest.mark.parametrize("preset_name", PRESETS)
def test_batched_extraction_equals_per_action_on_generated_recordings(generated_batches, preset_name):
    preset = get_preset(preset_name)
    model = RotationClassifier.load_packaged(preset.rotation_model)
    for label, segments_of, scene in generated_batches:
        segments = segments_of(preset)
        assert len(segments) >= 8, label
        batched = extract_features_batch(segments, preset, scene)
        single = [extract_features(s, preset, scene) for s in segments]
        assert len(batched) == len(single)
        for a, b in zip(batched, single, strict=True):
            assert_features_equal(a, b)
        # The decisions that need a trained model are the same too.
        decided = [(r.object, r.mode, r.path, r.rotation, r.grasp, r.class_name)
                   for r in classify_actions(batched, preset, model)]
        assert decided == [(r.object, r.mode, r.path, r.rotation, r.grasp, r.class_name)
                           for r in classify_actions(single, preset, model)], label


def test_batched_extraction_of_mixed_odd_and_short_segments():
    """Any order, several bodies and rates, duplicates, overlaps, segments at a body's ends, short ones."""
    rng = np.random.default_rng(7)

    def body(n, rate, name):
        t = np.arange(n) / rate
        t[n // 2:] += 0.55  # a dropout longer than an orientation window
        p = np.c_[0.3 * np.sin(t / 3), 0.2 * np.cos(t / 2), 0.8 + 0.05 * np.sin(t)] + rng.normal(0, 5e-4, (n, 3))
        p[10:14] = p[10]  # repeated samples
        angle = 0.6 * np.sin(t / 4) ** 2
        q = quat.from_axis_angle(np.tile([1.0, 0.2, 0.0], (n, 1)), angle)
        q[10:14] = q[10]
        q[40:80] *= -1  # the same rotations with the other sign
        return Trajectory(t, p, q, name=name)

    a, b = body(900, 50.0, "cup"), body(500, 30.0, "milk")
    segs = [Segment("cup", a, 100, 400, "grasped", grasp="handle"), Segment("milk", b, 0, 200),
            Segment("cup", a, 350, 900), Segment("milk", b, 250, 254), Segment("cup", a, 5, 16),
            Segment("milk", b, 210, 500), Segment("cup", a, 100, 400), Segment("cup", a, 600, 603)]
    table = Surface("table", center=np.array([0.0, 0.0, 0.75]), normal=np.array([0, 0, 1.0]),
                    size=(2.0, 2.0))
    scenes = (Scene(), Scene(name="lab", surfaces=(table,), objects={"cup": ObjectSpec("cup", "side")}))
    assert len(segs) >= MIN_BATCH
    for preset_name in PRESETS:
        preset = get_preset(preset_name)
        for scene in scenes:
            for order in (range(len(segs)), rng.permutation(len(segs))):
                batch = [segs[i] for i in order]
                for x, y in zip(extract_features_batch(batch, preset, scene),
                                (extract_features(s, preset, scene) for s in batch), strict=True):
                    assert_features_equal(x, y)
    assert extract_features_batch([], get_preset("default")) == []


# ---------------------------------------------------------------------------
# Segment-wise primitives (knowledge.features.ragged) against per-range numpy.

def _ranges(rng):
    n_values = 3000
    starts = np.r_[rng.integers(0, n_values - 1, 40), 0, n_values - 1, 100, 2500]
    lengths = np.r_[rng.integers(1, 60, 20), rng.integers(60, 400, 20), n_values, 1, 700, 500]
    stops = np.minimum(starts + lengths, n_values)
    return Ranges(starts, stops), n_values


def test_range_reductions_and_order_statistics_equal_numpy_per_range():
    rng = np.random.default_rng(5)
    ranges, n_values = _ranges(rng)  # overlapping, unordered, touching the end
    x = rng.normal(size=(3, n_values))
    x[:, 200:260] = 1.25  # ties
    spans = list(zip(ranges.starts.tolist(), ranges.stops.tolist(), strict=True))
    for ufunc in (np.maximum, np.minimum, np.add):
        got = range_reduce(ufunc, x, ranges)
        want = np.array([ufunc.reduce(x[:, a:b], axis=1) for a, b in spans]).T
        if ufunc is np.add:
            np.testing.assert_allclose(got, want, rtol=1e-12)
        else:
            np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(range_median(x, ranges),
                                  np.array([median(x[:, a:b], axis=1) for a, b in spans]).T)
    np.testing.assert_array_equal(range_median(x[0], ranges), [median(x[0, a:b]) for a, b in spans])
    for q in (0.0, 0.3, 0.9, 1.0):
        np.testing.assert_array_equal(range_quantile_nearest(x[1], ranges, q),
                                      [quantile_nearest(x[1, a:b], q) for a, b in spans])
    low = np.array([rng.integers(0, b - a) for a, b in spans])
    high = np.minimum(low + 1, ranges.lengths - 1)
    at_low, at_high = range_order_statistics(x[2], ranges, low, high)
    for k, (a, b) in enumerate(spans):
        s = np.sort(x[2, a:b])
        assert (at_low[k], at_high[k]) == (s[low[k]], s[high[k]])


@pytest.mark.parametrize("jitter_s", [0.0, 1e-4])
def test_sample_periods_are_the_trajectories_median_steps(jitter_s):
    rng = np.random.default_rng(6)
    lengths = np.array([1, 2, 3, 4, 50, 51, 300, 7])
    t = np.concatenate([100.0 * k + np.arange(n) / 50.0 for k, n in enumerate(lengths)])
    t[60:] += 0.1  # a dropout inside one action
    t += rng.uniform(0, jitter_s, len(t))
    offsets = offsets_of(lengths)
    for k in range(len(lengths)):
        t[offsets[k]:offsets[k + 1]].sort()
    batch = RaggedTrajectories(t, np.zeros((len(t), 3)), np.tile([0, 0, 0, 1.0], (len(t), 1)), offsets)
    want = [Trajectory.trusted(t[a:b], np.zeros((b - a, 3)), np.zeros((b - a, 4))).sample_period
            for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
    np.testing.assert_array_equal(sample_periods(batch), want)


def test_frozen_instance_equals_the_constructed_dataclass():
    a = frozen_instance(SupportResult, mode="push", max_deviation_m=0.01, tested_deviation_m=0.004,
                        tolerance_m=0.005, surface=None)
    assert a == SupportResult("push", 0.01, 0.004, 0.005, None) and repr(a).startswith("SupportResult(")
    with pytest.raises(AttributeError):
        a.mode = "lift"
    p = frozen_instance(PathResult, path="arbitrary", components=np.ones((1, 3)),
                        arbitrary_windows=np.array([True]), reversal_ratio=2.0, extents=np.zeros(3))
    assert p.path == "arbitrary" and p.reversal_ratio == 2.0


def test_moving_average_columns_equal_moving_average_bit_for_bit():
    rng = np.random.default_rng(8)
    for lengths in (np.array([1, 2, 3, 4, 5, 14, 15, 16, 40, 300, 7, 2]),  # short: box means
                    np.array([15, 16, 200, 345, 712, 99, 17, 400])):  # long: slices
        offsets = offsets_of(lengths)
        x = np.cumsum(rng.normal(0, 0.01, (3, offsets[-1])), axis=1) + 0.8
        for windows in (np.full(len(lengths), 15), np.full(len(lengths), 2), rng.integers(0, 20, len(lengths)),
                        np.ones(len(lengths), int)):
            got = moving_average_columns(x, offsets, windows)
            for k, (a, b) in enumerate(zip(offsets[:-1], offsets[1:], strict=True)):
                np.testing.assert_array_equal(got[:, a:b], moving_average(x[:, a:b].T, int(windows[k])).T)


@pytest.mark.parametrize("clock", ["regular", "jittered", "dropouts", "uneven"])
def test_sample_windows_are_the_searchsorted_bounds(clock):
    rng = np.random.default_rng(9)
    steps = {"regular": np.full(3000, 0.02), "jittered": 0.02 + rng.uniform(-0.008, 0.008, 3000),
             "dropouts": np.where(rng.random(3000) < 0.01, 0.9, 0.02),
             "uneven": rng.exponential(0.02, 3000) + 1e-6}[clock]
    tv = np.cumsum(steps)
    rows = np.sort(rng.choice(3000, 1700, replace=False))
    for half in (0.0, 0.01, 0.15, 0.2, 3.0):
        for r in (rows, None):
            key = tv if r is None else tv[r]
            lo, hi = sample_windows(tv, r, half)
            np.testing.assert_array_equal(lo, tv.searchsorted(key - half, side="left"))
            np.testing.assert_array_equal(hi, tv.searchsorted(key + half, side="right"))


def test_reference_cosines_are_body_gravity_dot_reference():
    from knowledge.features.orientation import _body_gravity, _dot_columns, _reference_cosines
    rng = np.random.default_rng(10)
    q = rng.normal(size=(4, 500))
    q /= np.linalg.norm(q, axis=0)
    lengths = np.array([100, 1, 250, 149])
    g_ref = rng.normal(size=(4, 3))
    g_ref /= np.linalg.norm(g_ref, axis=1)[:, None]
    for g in ([0, 0, -1.0], [0.6, 0, -0.8], [0.3, -0.5, 0.81], [1.0, 0, 0]):
        g = np.asarray(g) / np.linalg.norm(g)
        np.testing.assert_allclose(_reference_cosines(q, g, g_ref, lengths),
                                   _dot_columns(_body_gravity(q, g), g_ref, lengths), rtol=0, atol=1e-14)
