"""Acceleration, pick-up speed, contact (pushed vs lifted) and PCA path tests on known motions."""

import numpy as np
import pytest

from knowledge.acceleration_classes.batch import AccelerationClasses
from knowledge.errors import NotFittedError
from knowledge.features import ragged
from knowledge.features.acceleration import (
    AccelerationParams,
    max_acceleration,
    max_acceleration_batch,
)
from knowledge.features.path_shape import (
    PathParams,
    classify_path,
    classify_path_batch,
    window_starts,
)
from knowledge.features.pickup import PickupParams, pickup_speed, pickup_speed_batch
from knowledge.features.ragged import RaggedTrajectories, offsets_of, sample_periods
from knowledge.features.support import (
    SupportParams,
    classify_support,
    find_support,
    noise_sigma,
    support_test,
    support_test_batch,
)
from knowledge.records.scene import Surface
from knowledge.records.segment import Segment
from tests.conftest import make_trajectory, min_jerk

RATE = 50.0


def test_constant_acceleration_is_recovered():
    t = np.arange(200) / RATE
    p = np.c_[0.5 * 2.0 * t**2, np.zeros_like(t), np.zeros_like(t)]
    tr = make_trajectory(p)
    for params in (AccelerationParams(window_s=0.008, smoothing_s=0.0), AccelerationParams()):
        assert max_acceleration(tr, params) == pytest.approx(2.0, rel=0.02)


def test_smoothed_acceleration_resists_tracker_noise(rng):
    t = np.arange(500) / RATE
    x = 0.5 * min_jerk(t / 10.0)  # 0.5 m in 10 s: peak acceleration 5.77*0.5/100 = 0.029 m/s^2
    p = np.c_[x, np.zeros_like(t), np.zeros_like(t)] + rng.normal(0, 0.0005, (500, 3))
    tr = make_trajectory(p)
    raw = max_acceleration(tr, AccelerationParams(window_s=0.008, smoothing_s=0.0))
    smooth = max_acceleration(tr, AccelerationParams())
    assert raw > 3.0  # noise dominates raw second differences
    assert smooth < 0.5


def test_acceleration_classes_have_equal_counts():
    a = np.arange(1, 31, dtype=float)
    cls = AccelerationClasses(3).fit(a)
    pred = cls.predict(a)
    assert np.bincount(pred)[1:].tolist() == [10, 10, 10]
    assert cls.predict([0.0, 100.0]).tolist() == [1, 3]
    again = AccelerationClasses.from_dict(cls.to_dict())
    np.testing.assert_array_equal(again.predict(a), pred)
    with pytest.raises(NotFittedError):
        AccelerationClasses().predict([1.0])


def test_pickup_speed_counts_only_the_first_samples():
    t = np.arange(300) / RATE
    x = np.where(t < 2.0, 0.1 * t, 0.2 + 0.5 * (t - 2.0))  # 0.1 m/s for 2 s, then 0.5 m/s
    tr = make_trajectory(np.c_[x, 0 * x, 0 * x])
    assert pickup_speed(tr, PickupParams(window=50, unit="samples", smoothing_s=0.0)) == pytest.approx(0.1)
    assert pickup_speed(tr, PickupParams(window=1.0, unit="s", smoothing_s=0.0)) == pytest.approx(0.1)
    assert pickup_speed(tr, PickupParams(window=3.0, unit="s", smoothing_s=0.0)) == pytest.approx(0.5)


def _transport(lift_m: float, noise_m: float, rng, rest_s=1.0, move_s=6.0, z0=0.80):
    n_rest = int(rest_s * RATE)
    n_move = int(move_s * RATE)
    s = np.linspace(0, 1, n_move)
    x = np.r_[np.zeros(n_rest), 0.5 * min_jerk(s), np.full(n_rest, 0.5)]
    z = np.r_[np.zeros(n_rest), lift_m * np.sin(np.pi * s) ** 0.5, np.zeros(n_rest)] + z0
    p = np.c_[x, np.zeros_like(x), z] + rng.normal(0, noise_m, (len(x), 3))
    tr = make_trajectory(p)
    return Segment("cup", tr, n_rest, n_rest + n_move, "grasped")


def test_pushed_object_within_5mm_and_lifted_above(rng):
    table = Surface("table", [0.2, 0, 0.75], [0, 0, 1], [1.6, 1.0])
    paper = SupportParams(smoothing_s=0.0, noise_factor=0.0, quantile=1.0, rest_window_s=0.0)
    pushed = _transport(0.0, 0.0003, rng)
    lifted = _transport(0.03, 0.0003, rng)
    for params in (paper, SupportParams()):
        assert classify_support(pushed, params, surfaces=[table]).mode == "push"
        assert classify_support(lifted, params, surfaces=[table]).mode == "lift"
        assert classify_support(pushed, params).surface is None  # estimated from the rest pose
        assert classify_support(lifted, params).mode == "lift"
    assert classify_support(pushed, paper, surfaces=[table]).surface == "table"


def test_noise_aware_contact_test_survives_stereo_depth_noise(rng):
    pushed = _transport(0.0, 0.006, rng)  # 6 mm noise, e.g. stereo depth projected on the vertical
    paper = SupportParams(smoothing_s=0.0, noise_factor=0.0, quantile=1.0, rest_window_s=0.0)
    assert classify_support(pushed, paper).mode == "lift"  # the paper's fixed 5 mm band fails
    assert classify_support(pushed, SupportParams()).mode == "push"
    lifted = _transport(0.04, 0.006, rng)
    assert classify_support(lifted, SupportParams()).mode == "lift"


def test_leaving_the_surface_extent_is_not_pushing(rng):
    small = Surface("shelf", [0.0, 0, 0.75], [0, 0, 1], [0.3, 0.3])
    seg = _transport(0.0, 0.0002, rng)  # slides 0.5 m, off the 0.3 m shelf
    assert classify_support(seg, SupportParams(), surfaces=[small]).mode == "lift"


def test_find_support_picks_the_surface_below():
    table = Surface("table", [0, 0, 0.75], [0, 0, 1], [1.6, 1.0])
    box = Surface("box", [0.3, 0, 0.90], [0, 0, 1], [0.2, 0.2])
    assert find_support(np.array([0.3, 0.0, 0.95]), [table, box]).name == "box"
    assert find_support(np.array([-0.3, 0.0, 0.80]), [table, box]).name == "table"
    assert find_support(np.array([3.0, 0.0, 0.80]), [table, box]) is None


def test_noise_sigma_ignores_smooth_motion(rng):
    t = np.linspace(0, 10, 500)
    assert noise_sigma(0.3 * np.sin(t)) < 1e-4
    assert noise_sigma(rng.normal(0, 0.002, 2000)) == pytest.approx(0.002, rel=0.15)


def test_window_starts_cover_the_action():
    t = np.arange(0, 10.0, 0.02)
    starts, stops = window_starts(t, 4.8, 2.4)
    assert len(starts) == 3
    assert starts[0] == 0 and stops[-1] == len(t)
    s, e = window_starts(t[:100], 4.8, 2.4)
    assert (s.tolist(), e.tolist()) == ([0], [100])


def _path(kind, rng, noise=0.0003):
    s = np.linspace(0, 1, 400)
    if kind == "line":
        p = np.c_[0.6 * s, 0.1 * s, np.zeros_like(s)]
    elif kind == "curve":  # planar: lift and sideways bow share one profile
        b = np.sin(np.pi * s)
        p = np.c_[0.6 * s, 0.15 * b, 0.08 * b]
    else:  # arbitrary: wandering in all three directions
        w = 2 * np.pi * s
        p = 0.15 * np.c_[np.sin(2 * w), np.sin(3 * w + 1), np.sin(5 * w + 2)]
    return make_trajectory(p + rng.normal(0, noise, p.shape))


@pytest.mark.parametrize("params", [PathParams(), PathParams(min_third_m=0.02, min_arbitrary_fraction=0.5,
                                                             smoothing_s=0.2)])
def test_pca_separates_constrained_from_arbitrary(params, rng):
    assert classify_path(_path("line", rng), params).path == "constrained"
    assert classify_path(_path("curve", rng), params).path == "constrained"
    res = classify_path(_path("arbitrary", rng), params)
    assert res.path == "arbitrary"
    assert res.components.shape[1] == 3
    assert (np.diff(res.components, axis=1) <= 1e-12).all()


def test_metric_guard_ignores_isotropic_noise_at_rest(rng):
    rest = make_trajectory(np.full((400, 3), 0.5) + rng.normal(0, 0.0005, (400, 3)))
    assert classify_path(rest, PathParams()).path == "arbitrary"  # the paper's relative test
    assert classify_path(rest, PathParams(min_third_m=0.02)).path == "constrained"


def test_pickup_phase_can_start_at_motion_onset_not_at_the_grasp():
    # 1 s held still after the grasp, then a ramp up to 0.5 m/s within 2 s.
    t = np.arange(400) / RATE
    x = np.where(t < 1.0, 0.0, 0.125 * np.clip(t - 1.0, 0, 2.0) ** 2)
    x = np.where(t > 3.0, 0.5 + 0.5 * (t - 3.0), x)
    tr = make_trajectory(np.c_[x, 0 * x, 0 * x])
    at_grasp = PickupParams(window=1.0, unit="s", smoothing_s=0.0)
    at_onset = PickupParams(window=1.0, unit="s", smoothing_s=0.0, onset_m=0.01)
    late_cut = tr.slice(45, len(tr))  # the same action cut where the object starts to move
    assert pickup_speed(tr, at_grasp) < 0.05  # the first second is the still hand
    assert pickup_speed(tr, at_onset) == pytest.approx(pickup_speed(late_cut, at_onset), abs=0.01)
    assert pickup_speed(tr, at_onset) > 0.15


# ---------------------------------------------------------------------------
# Batched kernels (issue 7): each equals its per-action function on every action.

def _batch_of(trajs):
    batch = RaggedTrajectories(np.concatenate([tr.t for tr in trajs]),
                               np.concatenate([tr.position for tr in trajs]),
                               np.concatenate([tr.orientation for tr in trajs]),
                               offsets_of(np.array([len(tr) for tr in trajs])))
    return batch, sample_periods(batch)


def _motions(rng, lengths=(5, 6, 9, 17, 60, 250, 400, 31), rate=RATE):
    trajs = []
    for k, n in enumerate(lengths):
        t = np.arange(n) / rate
        x = (0.2 + 0.1 * k) * min_jerk(t / max(t[-1], 1e-9))
        lift = (0.03 if k % 2 else 0.001) * np.sin(np.pi * t / max(t[-1], 1e-9))
        wiggle = (0.08 if k % 3 == 0 else 0.0) * np.sin(6 * t)
        p = np.c_[x, wiggle, 0.8 + lift] + rng.normal(0, 0.0004, (n, 3))
        trajs.append(make_trajectory(p, rate, t0=20.0 * k))
    return trajs


@pytest.mark.parametrize("params", [AccelerationParams(), AccelerationParams(window_s=0.008, smoothing_s=0.0),
                                    AccelerationParams(window_s=0.3, smoothing_s=0.1)])
def test_batched_max_acceleration_equals_per_action(rng, params):
    trajs = _motions(rng)
    batch, periods = _batch_of(trajs)
    got = max_acceleration_batch(batch, params, periods)
    np.testing.assert_allclose(got, [max_acceleration(tr, params) for tr in trajs], rtol=1e-12)


@pytest.mark.parametrize("params", [PickupParams(window=1.0, unit="s", smoothing_s=0.3, onset_m=0.01),
                                    PickupParams(window=50, unit="samples", smoothing_s=0.0),
                                    PickupParams(window=0.5, unit="s", smoothing_s=0.0, onset_m=0.05)])
def test_batched_pickup_speed_equals_per_action(rng, params):
    trajs = _motions(rng)
    batch, periods = _batch_of(trajs)
    smoothed = None
    if params.smoothing_s > 0:
        w = np.rint(params.smoothing_s / periods).astype(int)
        smoothed = ragged.moving_average_columns(batch.position_columns, batch.offsets, w)
    want = [pickup_speed(tr, params, None if smoothed is None else
                         smoothed[:, batch.offsets[k]:batch.offsets[k + 1]].T)
            for k, tr in enumerate(trajs)]
    np.testing.assert_allclose(pickup_speed_batch(batch, params, smoothed), want, rtol=1e-12)
    if params.smoothing_s > 0:
        with pytest.raises(ValueError):
            pickup_speed_batch(batch, params)


@pytest.mark.parametrize("params", [SupportParams(), SupportParams(smoothing_s=0.0, noise_factor=0.0, quantile=1.0)])
def test_batched_support_test_equals_per_action(rng, params):
    trajs = _motions(rng)
    batch, periods = _batch_of(trajs)
    rests = [tr.position[:max(1, len(tr) // 5)] + [0, 0, 0.0005] for tr in trajs]
    starts = np.array([np.median(r, axis=0) for r in rests])
    starts[2] += [5.0, 0, 0]  # off the table: supported by no surface
    table = Surface("table", center=np.array([0.3, 0.0, 0.75]), normal=np.array([0, 0, 1.0]), size=(1.2, 0.4))
    smoothed = None
    if params.smoothing_s > 0:
        w = np.rint(params.smoothing_s / periods).astype(int)
        smoothed = ragged.moving_average_columns(batch.position_columns, batch.offsets, w)
    for surfaces in ((), (table,)):
        got = support_test_batch(batch.position_columns, batch.offsets, starts,
                                 np.ascontiguousarray(np.concatenate(rests).T),
                                 offsets_of(np.array([len(r) for r in rests])), params,
                                 surfaces=surfaces, smoothed_position=smoothed)
        for k, tr in enumerate(trajs):
            sm = None if smoothed is None else smoothed[:, batch.offsets[k]:batch.offsets[k + 1]].T
            want = support_test(tr.position, starts[k], rests[k], params, surfaces=surfaces,
                                smoothed_position=sm)
            assert (got[k].mode, got[k].surface) == (want.mode, want.surface)
            np.testing.assert_allclose([got[k].max_deviation_m, got[k].tested_deviation_m, got[k].tolerance_m],
                                       [want.max_deviation_m, want.tested_deviation_m, want.tolerance_m],
                                       rtol=1e-9, atol=1e-15)
        assert {r.mode for r in got} == {"push", "lift"}


@pytest.mark.parametrize("params", [PathParams(), PathParams(method="reversals", smoothing_s=0.3),
                                    PathParams(method="wander", smoothing_s=0.3)])
def test_batched_path_classes_equal_per_action(rng, params):
    t = np.arange(400) / RATE
    scribble = 0.1 * np.c_[np.sin(3.0 * t), np.sin(4.1 * t), np.sin(5.3 * t)] + [0.0, 0.0, 0.9]
    trajs = _motions(rng) + [make_trajectory(scribble + rng.normal(0, 0.0004, (400, 3)), RATE, t0=500.0)]
    batch, _ = _batch_of(trajs)
    got = classify_path_batch(batch.t, batch.position_columns, batch.offsets, params)
    for k, tr in enumerate(trajs):
        want = classify_path(tr, params.__class__(**{**params.__dict__, "smoothing_s": 0.0}))
        assert got[k].path == want.path
        np.testing.assert_array_equal(got[k].arbitrary_windows, want.arbitrary_windows)
        np.testing.assert_allclose(got[k].components, want.components, rtol=1e-9, atol=1e-13)
        np.testing.assert_allclose(got[k].extents, want.extents, rtol=1e-9, atol=1e-13)
        assert got[k].reversal_ratio == pytest.approx(want.reversal_ratio, rel=1e-9)
        np.testing.assert_allclose(got[k].wander_parts, want.wander_parts, rtol=1e-9, atol=1e-13)
    assert {r.path for r in got} == {"constrained", "arbitrary"}
