"""Acceleration, pick-up speed, contact (pushed vs lifted) and PCA path tests on known motions."""

import numpy as np
import pytest

from knowledge.acceleration_classes.batch import AccelerationClasses
from knowledge.errors import NotFittedError
from knowledge.features.acceleration import AccelerationParams, max_acceleration
from knowledge.features.path_shape import PathParams, classify_path, window_starts
from knowledge.features.pickup import PickupParams, pickup_speed
from knowledge.features.support import SupportParams, classify_support, find_support, noise_sigma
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
