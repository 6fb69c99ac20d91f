"""Tests of knowledge.segmentation on synthetic rest / min-jerk transport / rest logs."""

from __future__ import annotations

import numpy as np
import pytest

from knowledge.errors import ConfigurationError, RecordingError
from knowledge.records.scene import ObjectSpec, Scene, Surface
from knowledge.segmentation import (
    SegmentationParams,
    segment_by_grasp_flag,
    segment_by_hands,
    segment_by_motion,
    segment_recording,
)
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory

P0 = np.array([0.4, -0.2, 0.75])  # a resting place on a table, metres
# (rate Hz, position noise per axis m, start / end tolerance s)
TRACKER = (50.0, (0.001, 0.001, 0.001), 0.2)  # marker tracking: 50 Hz, 1 mm noise
STEREO = (30.0, (0.008, 0.002, 0.002), 0.25)  # stereo vision: 30 Hz, 8 mm along the depth axis x
TOL_S = 0.2  # start / end accuracy of clean-ish data, seconds


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Min-jerk profile 0 -> 1 over tau in [0, 1] (clipped outside)."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def transports(t: np.ndarray, moves, start=P0) -> np.ndarray:
    """Positions (T, 3) resting at ``start`` and moved by min-jerk ``(t0, duration, displacement)``."""
    p = np.tile(np.asarray(start, float), (t.size, 1))
    for t0, dur, d in moves:
        p += min_jerk((t - t0) / dur)[:, None] * np.asarray(d, float)
    return p


def make_body(t, p, name="cup", noise=(0.0, 0.0, 0.0), seed=0, grasped=None) -> TrackedBody:
    rng = np.random.default_rng(seed)
    p = p + rng.normal(size=p.shape) * np.asarray(noise, float)
    q = np.zeros((t.size, 4))
    q[:, 3] = 1.0
    return TrackedBody(name, Trajectory(t, p, q, name=name), grasped)


def as_trajectory(t, p, name) -> Trajectory:
    q = np.zeros((t.size, 4))
    q[:, 3] = 1.0
    return Trajectory(t, p, q, name=name)


def spans(segments):
    return [(s.t_start, s.t_end) for s in segments]


# ---------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------


def test_params_reject_inverted_hysteresis_and_negative_values():
    with pytest.raises(ConfigurationError, match="speed_off_mps"):
        SegmentationParams(speed_on_mps=0.02, speed_off_mps=0.05)
    with pytest.raises(ConfigurationError, match="min_excursion_m"):
        SegmentationParams(min_excursion_m=-0.1)
    with pytest.raises(ConfigurationError, match="smooth_window_s"):
        SegmentationParams(smooth_window_s=0.0)


# ---------------------------------------------------------------------------
# 1. Grasp flag
# ---------------------------------------------------------------------------


def test_grasp_flag_runs_with_flicker_bridged():
    t = np.arange(0.0, 12.0, 0.02)
    p = transports(t, [(3.0, 2.0, [0.3, 0.1, 0.0]), (8.0, 1.5, [-0.3, 0.0, 0.0])])
    g = ((t >= 2.9) & (t <= 5.1)) | ((t >= 7.9) & (t <= 9.6))
    g[np.flatnonzero(t >= 4.0)[0]] = False  # one dropped flag sample
    k = np.flatnonzero(t >= 8.5)[0]
    g[k:k + 3] = False  # three dropped flag samples (0.06 s)
    body = make_body(t, p, grasped=g, noise=(0.001,) * 3)
    segs = segment_by_grasp_flag(body)
    assert [s.method for s in segs] == ["grasped", "grasped"]
    first_true = [np.flatnonzero(t >= 2.9)[0], np.flatnonzero(t >= 7.9)[0]]
    last_true = [np.flatnonzero(t <= 5.1)[-1], np.flatnonzero(t <= 9.6)[-1]]
    assert [s.start for s in segs] == first_true
    assert [s.stop for s in segs] == [i + 1 for i in last_true]
    assert all(s.body is body.trajectory for s in segs)


def test_grasp_flag_long_gap_splits_and_grasp_in_place_is_dropped():
    t = np.arange(0.0, 12.0, 0.02)
    p = transports(t, [(2.0, 4.0, [0.5, 0.0, 0.0])])
    # Held 1.9 .. 6.1 s with a 0.5 s gap at 3.9 .. 4.4 (longer than max_flag_gap_s);
    # held again 8 .. 10 s without moving: not an action.
    g = ((t >= 1.9) & (t < 3.9)) | ((t >= 4.4) & (t <= 6.1)) | ((t >= 8.0) & (t <= 10.0))
    segs = segment_by_grasp_flag(make_body(t, p, grasped=g))
    assert len(segs) == 2
    assert segs[0].t_start == pytest.approx(1.9, abs=0.021)
    assert segs[0].t_end == pytest.approx(3.88, abs=0.021)
    assert segs[1].t_start == pytest.approx(4.4, abs=0.021)
    assert segs[1].t_end == pytest.approx(6.1, abs=0.021)


def test_grasp_flag_absent_is_an_error_naming_the_body():
    t = np.arange(0.0, 2.0, 0.02)
    with pytest.raises(RecordingError, match="mug"):
        segment_by_grasp_flag(make_body(t, transports(t, []), name="mug"))


# ---------------------------------------------------------------------------
# 2. Tracked hands
# ---------------------------------------------------------------------------


def _hand_carrying(t_hand, grasp=2.5, t0=3.0, dur=2.0, release=5.3, d=(0.35, 0.15, 0.0)):
    """A hand that approaches, holds the object 8 cm above its centre, carries it, leaves."""
    above = np.array([0.0, 0.0, 0.08])
    far = np.array([0.0, -0.5, 0.3])
    p = np.tile(P0 + above + far, (t_hand.size, 1))
    p -= min_jerk((t_hand - (grasp - 1.0)) / 1.0)[:, None] * far  # approach
    p += min_jerk((t_hand - t0) / dur)[:, None] * np.asarray(d)  # carry
    p += min_jerk((t_hand - release) / 1.0)[:, None] * far  # leave
    return p


def test_hands_find_the_carrying_hand_and_ignore_a_passing_hand():
    t = np.arange(0.0, 10.0, 0.02)  # object at 50 Hz
    obj = make_body(t, transports(t, [(3.0, 2.0, [0.35, 0.15, 0.0])]), noise=(0.001,) * 3)
    th = np.arange(0.005, 10.0, 0.01)  # hands at 100 Hz, on their own clock
    rng = np.random.default_rng(3)
    right = as_trajectory(th, _hand_carrying(th) + rng.normal(size=(th.size, 3)) * 0.002,
                          "HandRight")
    # The left hand sweeps past the resting object at 7.5 s, 5 cm from it, at 0.6 m/s.
    left_p = P0 + np.array([0.0, 0.05, 0.0]) + np.outer(th - 7.5, [0.6, 0.0, 0.0])
    left = as_trajectory(th, left_p, "HandLeft")
    segs = segment_by_hands(obj, [left, right])
    assert len(segs) == 1
    s = segs[0]
    assert (s.method, s.hand, s.object) == ("hands", "HandRight", "cup")
    assert abs(s.t_start - 2.5) < TOL_S
    assert abs(s.t_end - 5.3) < TOL_S
    # Alone, the passing hand holds nothing.
    assert segment_by_hands(obj, [left]) == []


def test_the_rigid_test_returns_its_runs_on_request_and_the_same_holds():
    """``_held_rigidly(..., runs=True)``: the per-hand runs of rigid evaluations and their evidence.

    The other values are those of the default call; the held mask is the
    windows (``a[s] .. b[e - 1]``) of the runs that hold, per hand.
    """
    from knowledge.segmentation.hands import _held_rigidly
    from knowledge.segmentation.params import resolve_params
    t = np.arange(0.0, 10.0, 0.02)
    obj = make_body(t, transports(t, [(3.0, 2.0, [0.35, 0.15, 0.0])]), noise=(0.001,) * 3)
    th = np.arange(0.005, 10.0, 0.01)
    rng = np.random.default_rng(3)
    right = as_trajectory(th, _hand_carrying(th) + rng.normal(size=(th.size, 3)) * 0.002,
                          "HandRight")
    left = as_trajectory(th, P0 + np.array([0.0, 0.05, 0.0]) + np.outer(th - 7.5, [0.6, 0.0, 0.0]),
                         "HandLeft")
    p = resolve_params(None)
    plain = _held_rigidly(obj.trajectory, [left, right], p)
    found = _held_rigidly(obj.trajectory, [left, right], p, runs=True)
    assert len(plain) == 5 and len(found) == 6
    for x, y in zip(plain, found[:5], strict=True):
        assert np.array_equal(x, y)
    rr = found[5]
    nd = rr.t.shape[0]
    assert rr.rigid.shape == (2, nd) and len(rr.runs) == 2
    assert np.array_equal(rr.t, t[::rr.step])
    for k, (starts, stops, holds) in enumerate(rr.runs):
        held_d = np.zeros(nd, dtype=bool)
        for s, e in zip(starts[holds], stops[holds], strict=True):
            assert rr.rigid[k, s] and rr.rigid[k, e - 1]
            held_d[rr.a[s]:rr.b[e - 1] + 1] = True
        assert np.array_equal(held_d, plain[0][k, ::rr.step])
    assert rr.runs[1][2].sum() == 1 and not rr.runs[0][2].any()  # the carrying hand holds


def test_hands_holding_and_jiggling_in_place_is_no_action():
    t = np.arange(0.0, 10.0, 0.02)
    wobble = np.zeros((t.size, 3))
    held = (t > 3.0) & (t < 6.0)
    wobble[:, 0] = held * 0.015 * np.sin(2 * np.pi * 1.0 * (t - 3.0))
    obj = make_body(t, transports(t, []) + wobble, noise=(0.001,) * 3)
    th = np.arange(0.0, 10.0, 0.01)
    wobble_h = np.column_stack([np.interp(th, t, w) for w in wobble.T])
    hand_p = _hand_carrying(th, grasp=2.5, t0=20.0, release=6.5) + wobble_h
    hand = as_trajectory(th, hand_p, "HandLeft")
    assert segment_by_hands(obj, [hand]) == []
    assert segment_by_hands(obj, [hand], SegmentationParams(hold_test="radius")) == []
    # The hold itself is found: only the excursion test (and, for the rigid
    # test, the evidence of 10 cm of motion) rejects it.
    found = segment_by_hands(obj, [hand], SegmentationParams(min_excursion_m=0.005,
                                                             hold_evidence_m=0.01))
    assert [s.hand for s in found] == ["HandLeft"]
    found = segment_by_hands(obj, [hand], SegmentationParams(hold_test="radius",
                                                             min_excursion_m=0.005))
    assert [s.hand for s in found] == ["HandLeft"]


def test_hands_do_not_segment_an_object_moved_without_a_hand():
    t = np.arange(0.0, 10.0, 0.02)
    p = transports(t, [(3.0, 2.0, [0.35, 0.15, 0.0])])
    obj = make_body(t, p, noise=(0.001,) * 3)
    th = np.arange(0.0, 10.0, 0.01)
    idle = as_trajectory(th, np.tile(P0 + [0.6, 0.4, 0.2], (th.size, 1)), "HandLeft")
    assert segment_by_hands(obj, [idle]) == []
    # A hand sweeping past the object (0.8 m/s, 4 cm from it) while something else
    # moves it is close but does not move with it.
    at = np.interp(4.0, t, p[:, 0]), np.interp(4.0, t, p[:, 1])
    sweep_p = np.column_stack((np.full(th.size, at[0] + 0.04), at[1] + 0.8 * (th - 4.0),
                               np.full(th.size, P0[2])))
    sweep = as_trajectory(th, sweep_p, "HandRight")
    assert segment_by_hands(obj, [idle, sweep]) == []
    assert segment_by_hands(obj, [idle, sweep], SegmentationParams(hold_test="radius")) == []
    # Without the moving-with tests the sweep would be taken for a hold.
    careless = SegmentationParams(hold_offset_floor_m=1.0, hold_evidence_ratio=100.0)
    assert [s.hand for s in segment_by_hands(obj, [idle, sweep], careless)] == ["HandRight"]
    careless = SegmentationParams(hold_test="radius", hand_comove_ratio=100.0)
    assert [s.hand for s in segment_by_hands(obj, [idle, sweep], careless)] == ["HandRight"]


# ---------------------------------------------------------------------------
# 2b. The rigid hold test: hand markers 12-30 cm from the object's marker
# ---------------------------------------------------------------------------

RATE = 50.0


def _rotations(t, tilts):
    """Quaternions (T, 4) of an object tilted about x by ``(t0, duration, angle rad)`` bumps."""
    angle = np.zeros(t.size)
    for t0, dur, a in tilts:
        tau = np.clip((t - t0) / dur, 0.0, 1.0)
        angle += a * np.sin(np.pi * tau) ** 2
    return np.column_stack((np.sin(angle / 2), 0 * t, 0 * t, np.cos(angle / 2)))


def _rotate(q, v):
    """World vectors (T, 3) of object-frame vectors ``v`` (3,) or (T, 3) under quaternions ``q``."""
    u, w = q[:, :3], q[:, 3:4]
    tt = 2.0 * np.cross(u, v)
    return v + w * tt + np.cross(u, tt)


def _object(t, p, q, name="whisk", noise=0.0005, seed=0):
    rng = np.random.default_rng(seed)
    return TrackedBody(name, Trajectory(t, p + rng.normal(0.0, noise, p.shape), q, name=name))


def _gripping_hand(t, p, q, offset, grips, idle, name, noise=0.0005, seed=1):
    """A hand at ``offset`` (object frame) from the object's marker during ``grips`` ((on, off) s).

    Between grips it rests at ``idle``; it reaches and withdraws over 0.8 s.
    """
    held_at = p + _rotate(q, np.asarray(offset, float))
    pos = np.tile(np.asarray(idle, float), (t.size, 1))
    for on, off in grips:
        f_in = min_jerk((t - (on - 0.8)) / 0.8)
        f_out = 1.0 - min_jerk((t - off) / 0.8)
        f = np.minimum(f_in, f_out)[:, None]
        pos = (1 - f) * pos + f * held_at
    rng = np.random.default_rng(seed)
    return as_trajectory(t, pos + rng.normal(0.0, noise, pos.shape), name)


def test_rigid_finds_a_hold_whose_markers_are_22_cm_apart_and_the_radius_test_does_not():
    t = np.arange(0.0, 12.0, 1 / RATE)
    p = transports(t, [(3.0, 3.0, [0.4, 0.2, 0.0])])
    p[:, 2] += 0.12 * np.sin(np.pi * np.clip((t - 3.0) / 3.0, 0, 1))  # lifted on the way
    q = _rotations(t, [(3.5, 2.0, 1.2)])  # poured: tilted 69 degrees about the grip
    offset = [0.05, -0.12, -0.18]  # the wrist band, 22 cm from the marker on the far end
    hand = _gripping_hand(t, p, q, offset, [(2.5, 6.6)], [0.3, -0.6, 0.9], "HandRight")
    obj = _object(t, p, q)
    segs = segment_by_hands(obj, [hand])
    assert [(s.method, s.hand) for s in segs] == [("hands", "HandRight")]
    assert abs(segs[0].t_start - 2.5) < 0.5 and abs(segs[0].t_end - 6.6) < 0.5
    assert segment_by_hands(obj, [hand], SegmentationParams(hold_test="radius")) == []


def test_rigid_keeps_holding_while_the_tool_rests_in_a_bowl():
    t = np.arange(0.0, 14.0, 1 / RATE)
    # carried 3 .. 5 s into the bowl, rests there (still held) 5 .. 7.5 s, carried on 7.5 .. 9.5 s
    p = transports(t, [(3.0, 2.0, [0.3, 0.0, 0.05]), (7.5, 2.0, [0.2, 0.3, -0.05])])
    q = _rotations(t, [])
    hand = _gripping_hand(t, p, q, [0.0, -0.1, 0.15], [(2.6, 9.9)], [0.3, -0.6, 0.9], "HandLeft")
    obj = _object(t, p, q)
    segs = segment_by_hands(obj, [hand])
    assert len(segs) == 1
    assert abs(segs[0].t_start - 2.6) < 0.5 and abs(segs[0].t_end - 9.9) < 0.5
    # the object's own motion, or a hand let go during the rest, makes two actions of it
    assert len(segment_by_motion(obj)) == 2
    let_go = _gripping_hand(t, p, q, [0.0, -0.1, 0.15], [(2.6, 5.5), (6.8, 9.9)],
                            [0.3, -0.6, 0.9], "HandLeft")
    assert len(segment_by_hands(obj, [let_go])) == 2


def test_rigid_a_hand_passing_or_hovering_at_a_resting_object_is_no_action():
    t = np.arange(0.0, 10.0, 1 / RATE)
    p = transports(t, [])
    q = _rotations(t, [])
    obj = _object(t, p, q)
    # passes 4 cm from the marker at 0.6 m/s, then hovers 5 cm above it for 2 s
    sweep = P0 + np.array([0.0, 0.04, 0.0]) + np.outer(t - 3.0, [0.6, 0.0, 0.0])
    hover = _gripping_hand(t, p, q, [0.0, 0.0, 0.05], [(6.0, 8.0)], [0.3, -0.6, 0.9], "HandLeft")
    assert segment_by_hands(obj, [as_trajectory(t, sweep, "HandRight"), hover]) == []


def test_rigid_a_hand_still_beside_a_carried_object_is_not_its_holder():
    t = np.arange(0.0, 10.0, 1 / RATE)
    p = transports(t, [(3.0, 2.5, [0.45, 0.1, 0.0])])
    q = _rotations(t, [])
    carrier = _gripping_hand(t, p, q, [0.0, -0.2, 0.1], [(2.6, 5.9)], [0.3, -0.6, 0.9], "HandRight")
    still = as_trajectory(t, np.tile(P0 + [0.1, 0.2, 0.05], (t.size, 1)), "HandLeft")  # 23 cm off
    segs = segment_by_hands(_object(t, p, q), [still, carrier])
    assert [s.hand for s in segs] == ["HandRight"]
    assert segment_by_hands(_object(t, p, q), [still]) == []


def test_rigid_a_hand_over_in_mid_air_is_one_action_a_relay_with_a_rest_two():
    t = np.arange(0.0, 16.0, 1 / RATE)
    idle_r, idle_l = [0.3, -0.6, 0.9], [-0.3, -0.6, 0.9]
    # mid-air: carried 3 .. 5 s, slows down (hand-over 5 .. 5.6 s), carried on 5.4 .. 7.4 s
    p = transports(t, [(3.0, 2.2, [0.3, 0.0, 0.15]), (5.4, 2.0, [-0.5, 0.2, -0.15])])
    q = _rotations(t, [])
    right = _gripping_hand(t, p, q, [0.0, -0.15, 0.1], [(2.6, 5.5)], idle_r, "HandRight", seed=1)
    left = _gripping_hand(t, p, q, [0.05, 0.2, 0.1], [(5.2, 7.8)], idle_l, "HandLeft", seed=2)
    segs = segment_by_hands(_object(t, p, q), [right, left])
    assert len(segs) == 1
    assert abs(segs[0].t_start - 2.6) < 0.5 and abs(segs[0].t_end - 7.8) < 0.5
    # relay: put down at 5.2 s, resting 1.5 s, picked up by the other hand
    p = transports(t, [(3.0, 2.2, [0.3, 0.0, 0.0]), (7.6, 2.0, [-0.5, 0.2, 0.0])])
    right = _gripping_hand(t, p, q, [0.0, -0.15, 0.1], [(2.6, 5.4)], idle_r, "HandRight", seed=1)
    left = _gripping_hand(t, p, q, [0.05, 0.2, 0.1], [(6.9, 9.9)], idle_l, "HandLeft", seed=2)
    segs = segment_by_hands(_object(t, p, q), [right, left])
    assert [s.hand for s in segs] == ["HandRight", "HandLeft"]
    assert segs[0].t_end < 6.0 < 6.5 < segs[1].t_start


def test_rigid_a_second_hand_steadying_changes_nothing():
    t = np.arange(0.0, 12.0, 1 / RATE)
    p = transports(t, [(3.0, 4.0, [0.5, 0.2, 0.0])])
    q = _rotations(t, [])
    main = _gripping_hand(t, p, q, [0.0, -0.18, 0.1], [(2.6, 7.4)], [0.3, -0.6, 0.9], "HandRight")
    steady = _gripping_hand(t, p, q, [0.1, 0.2, -0.05], [(4.0, 5.5)], [-0.3, -0.6, 0.9], "HandLeft")
    segs = segment_by_hands(_object(t, p, q), [steady, main])
    assert [s.hand for s in segs] == ["HandRight"]
    assert abs(segs[0].t_start - 2.6) < 0.5 and abs(segs[0].t_end - 7.4) < 0.5


@pytest.mark.parametrize("lost_s, n_actions", [(0.5, 1), (1.2, 2)])
def test_rigid_bridges_hand_dropouts_up_to_half_a_second(lost_s, n_actions):
    t = np.arange(0.0, 12.0, 1 / RATE)
    p = transports(t, [(3.0, 3.5, [0.6, 0.1, 0.0])])
    q = _rotations(t, [])
    hand = _gripping_hand(t, p, q, [0.0, -0.2, 0.12], [(2.6, 6.9)], [0.3, -0.6, 0.9], "HandRight")
    keep = ~((hand.t > 4.2) & (hand.t < 4.2 + lost_s))  # lost while carrying at ~0.25 m/s
    hand = as_trajectory(hand.t[keep], hand.position[keep], "HandRight")
    segs = segment_by_hands(_object(t, p, q), [hand])
    assert len(segs) == n_actions
    assert abs(segs[0].t_start - 2.6) < 0.5 and abs(segs[-1].t_end - 6.9) < 0.5


def test_rigid_carries_an_object_across_its_own_tracking_gap():
    t_full = np.arange(0.0, 12.0, 1 / RATE)
    p_full = transports(t_full, [(3.0, 3.5, [0.6, 0.1, 0.0])])
    q_full = _rotations(t_full, [])
    hand = _gripping_hand(t_full, p_full, q_full, [0.0, -0.2, 0.12], [(2.6, 6.9)],
                          [0.3, -0.6, 0.9], "HandRight")
    keep = ~((t_full > 4.0) & (t_full < 4.7))  # the object's marker hidden for 0.7 s
    obj = _object(t_full[keep], p_full[keep], q_full[keep])
    assert len(segment_by_hands(obj, [hand])) == 1
    assert len(segment_by_hands(obj, [hand], SegmentationParams(hold_test="radius",
                                                                hand_radius_m=0.3))) == 2


def test_hold_parameters_are_checked():
    with pytest.raises(ConfigurationError, match="hold_test"):
        SegmentationParams(hold_test="nearby")
    with pytest.raises(ConfigurationError, match="hold_offset_ratio"):
        SegmentationParams(hold_offset_ratio=1.0)
    with pytest.raises(ConfigurationError, match="hold_window_s"):
        SegmentationParams(hold_window_s=0.0)


# ---------------------------------------------------------------------------
# 3. The object's own motion
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("rate, noise, tol", [TRACKER, STEREO], ids=["tracker-50Hz", "stereo-30Hz"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_motion_finds_each_transport_within_tolerance(rate, noise, tol, seed):
    t = np.arange(0.0, 16.0, 1.0 / rate)
    moves = [(2.5, 1.8, [0.35, 0.1, 0.0]), (8.0, 1.5, [-0.1, 0.3, 0.05]),
             (12.5, 2.0, [-0.25, -0.4, -0.05])]
    body = make_body(t, transports(t, moves), noise=noise, seed=seed)
    segs = segment_by_motion(body)
    assert len(segs) == 3
    for s, (t0, dur, _) in zip(segs, moves, strict=True):
        assert s.method == "motion"
        assert abs(s.t_start - t0) < tol
        assert abs(s.t_end - (t0 + dur)) < tol


@pytest.mark.parametrize("rate, noise, tol", [TRACKER, STEREO], ids=["tracker-50Hz", "stereo-30Hz"])
def test_motion_rest_and_jiggle_in_place_are_no_action(rate, noise, tol):
    t = np.arange(0.0, 12.0, 1.0 / rate)
    p = transports(t, [])
    assert segment_by_motion(make_body(t, p, noise=noise, seed=4)) == []
    # Held and jiggled in place for 4 s, at most 2 cm from where it rests.
    held = (t > 3.0) & (t < 7.0)
    tau = t - 3.0
    p[:, 0] += held * 0.012 * np.sin(2 * np.pi * 1.0 * tau)
    p[:, 2] += held * 0.008 * (1.0 - np.cos(2 * np.pi * 0.75 * tau))
    assert np.linalg.norm(p - P0, axis=1).max() <= 0.02
    body = make_body(t, p, noise=noise, seed=5)
    assert segment_by_motion(body) == []
    # With a lower speed threshold the jiggle is a motion bout, and it is the
    # excursion test that rejects it.
    sensitive = SegmentationParams(speed_on_mps=0.04)
    assert segment_by_motion(body, sensitive) == []
    loose = SegmentationParams(speed_on_mps=0.04, min_excursion_m=0.005)
    assert len(segment_by_motion(body, loose)) == 1


@pytest.mark.parametrize("rate, noise, tol", [TRACKER, STEREO], ids=["tracker-50Hz", "stereo-30Hz"])
def test_motion_hesitation_mid_transport_does_not_split(rate, noise, tol):
    t = np.arange(0.0, 10.0, 1.0 / rate)
    # Lift-and-carry 3.0 .. 4.2 s, hold still in the air 0.5 s, carry on 4.7 .. 5.9 s.
    moves = [(3.0, 1.2, [0.2, 0.0, 0.1]), (4.7, 1.2, [0.2, 0.05, -0.1])]
    segs = segment_by_motion(make_body(t, transports(t, moves), noise=noise, seed=6))
    assert len(segs) == 1
    assert abs(segs[0].t_start - 3.0) < tol
    assert abs(segs[0].t_end - 5.9) < tol


def test_motion_a_long_rest_does_split():
    t = np.arange(0.0, 12.0, 0.02)
    moves = [(3.0, 1.2, [0.2, 0.0, 0.0]), (6.2, 1.2, [0.2, 0.0, 0.0])]  # 2 s apart
    segs = segment_by_motion(make_body(t, transports(t, moves), noise=(0.001,) * 3))
    assert len(segs) == 2


@pytest.mark.parametrize("rate, noise, tol", [TRACKER, STEREO], ids=["tracker-50Hz", "stereo-30Hz"])
def test_motion_dropout_mid_action_does_not_split(rate, noise, tol):
    t_full = np.arange(0.0, 10.0, 1.0 / rate)
    p_full = transports(t_full, [(3.0, 2.0, [0.4, 0.1, 0.0])])
    keep = ~((t_full > 3.8) & (t_full < 4.1))  # 0.3 s of missing samples
    body = make_body(t_full[keep], p_full[keep], noise=noise, seed=7)
    segs = segment_by_motion(body)
    assert len(segs) == 1
    assert abs(segs[0].t_start - 3.0) < tol
    assert abs(segs[0].t_end - 5.0) < tol


def test_motion_no_action_spans_a_gap_longer_than_max_dropout():
    t_full = np.arange(0.0, 14.0, 0.02)
    p_full = transports(t_full, [(3.0, 2.0, [0.4, 0.1, 0.0]), (8.0, 3.0, [-0.5, 0.0, 0.0])])
    keep = ~((t_full > 9.0) & (t_full < 10.0))  # tracker lost for 1 s mid-transport
    t, p = t_full[keep], p_full[keep]
    segs = segment_by_motion(make_body(t, p, noise=(0.001,) * 3))
    assert abs(segs[0].t_start - 3.0) < TOL_S and abs(segs[0].t_end - 5.0) < TOL_S
    assert len(segs) >= 2
    for s in segs:
        assert not (s.t_start < 9.5 < s.t_end)


def test_motion_waving_back_to_the_start_is_one_action():
    t = np.arange(0.0, 10.0, 0.02)
    p = transports(t, [(2.0, 1.0, [0.0, 0.0, 0.15])])  # lift 15 cm
    p += transports(t, [(6.0, 1.0, [0.0, 0.0, -0.15])], start=(0, 0, 0))  # put back
    # Wave around in the air 3 .. 6 s: two loops of 12 cm radius, back where it was.
    s = min_jerk((t - 3.0) / 3.0) * 4.0 * np.pi
    p[:, 0] += 0.12 * np.sin(s)
    p[:, 1] += 0.12 * (1.0 - np.cos(s))
    assert np.allclose(p[0], p[-1])
    segs = segment_by_motion(make_body(t, p, noise=(0.001,) * 3))
    assert len(segs) == 1
    assert abs(segs[0].t_start - 2.0) < TOL_S
    assert abs(segs[0].t_end - 7.0) < TOL_S


def test_motion_is_independent_of_the_clock_origin():
    t = np.arange(0.0, 10.0, 0.02)
    p = transports(t, [(3.0, 2.0, [0.4, 0.1, 0.0])])
    near = segment_by_motion(make_body(t, p, noise=(0.001,) * 3))
    far = segment_by_motion(make_body(t + 1.7e9, p, noise=(0.001,) * 3))  # Unix stamps
    assert [(s.start, s.stop) for s in far] == [(s.start, s.stop) for s in near]
    assert len(near) == 1


# A table under P0 (its top at P0's height: the tracked point stands 0 m above it) and the
# floor beside it, which the scene does not list.
TABLE = Surface("table", np.array([0.4, 0.0, 0.75]), np.array([0.0, 0.0, 1.0]), np.array([1.2, 0.8]))
FLOOR_SPOT = np.array([1.3, -0.2, 0.0])


def _held_in_mid_air(rate, hold_s=2.5, lift=0.15):
    """Lift 3.0 .. 4.2 s, rest ``hold_s`` in the air ``lift`` m above the table, carry on and put down."""
    t = np.arange(0.0, 12.0, 1.0 / rate)
    moves = [(3.0, 1.2, [0.2, 0.0, lift]), (4.2 + hold_s, 1.2, [0.2, 0.05, -lift])]
    return t, transports(t, moves), 4.2 + hold_s + 1.2


@pytest.mark.parametrize("rate, noise, tol", [TRACKER, STEREO], ids=["tracker-50Hz", "stereo-30Hz"])
def test_motion_a_rest_in_mid_air_above_a_surface_is_one_action(rate, noise, tol):
    t, p, end = _held_in_mid_air(rate)
    body = make_body(t, p, noise=noise, seed=8)
    # Without surfaces 2.5 s of rest (longer than min_rest_s) splits the action ...
    assert len(segment_by_motion(body)) == 2
    # ... with the table under it the object stood nowhere between the motions: one action.
    segs = segment_by_motion(body, surfaces=(TABLE,))
    assert len(segs) == 1
    assert abs(segs[0].t_start - 3.0) < tol and abs(segs[0].t_end - end) < tol
    scene = Scene(name="kitchen", surfaces=(TABLE,))
    assert len(segment_recording(Recording("r", {"cup": body}), scene)) == 1


@pytest.mark.parametrize("where", ["table", "floor", "higher"])
def test_motion_a_rest_where_the_object_stands_still_splits(where):
    """Put down on the table, on the floor (no listed surface), or 4 cm higher where it then stays."""
    t = np.arange(0.0, 14.0, 0.02)
    if where == "floor":
        moves = [(3.0, 1.5, FLOOR_SPOT - P0), (7.0, 1.5, P0 - FLOOR_SPOT + [0.1, 0.0, 0.0])]
    elif where == "higher":  # onto something 4 cm high the scene does not list, and on it again
        moves = [(3.0, 1.5, [0.3, 0.0, 0.04]), (7.0, 1.5, [-0.2, 0.2, 0.0])]
    else:
        moves = [(3.0, 1.5, [0.3, 0.0, 0.0]), (7.0, 1.5, [-0.2, 0.2, 0.0])]
    body = make_body(t, transports(t, moves), noise=(0.001,) * 3, seed=9)
    segs = segment_by_motion(body, surfaces=(TABLE,))
    assert len(segs) == 2
    assert np.ravel(spans(segs)) == pytest.approx([3.0, 4.5, 7.0, 8.5], abs=TOL_S)


def test_motion_standing_tolerance_is_a_parameter():
    t, p, _ = _held_in_mid_air(50.0, lift=0.03)  # held 3 cm above where it stood
    body = make_body(t, p, noise=(0.001,) * 3, seed=10)
    assert len(segment_by_motion(body, surfaces=(TABLE,))) == 1
    loose = SegmentationParams(standing_tolerance_m=0.05)
    assert len(segment_by_motion(body, loose, surfaces=(TABLE,))) == 2


def test_motion_a_start_part_way_up_a_slow_lift_joins_nothing():
    """A slow lift (below speed_on) before the carry: its start is no standing height."""
    t = np.arange(0.0, 20.0, 0.02)
    p = transports(t, [(2.0, 3.0, [0.0, 0.0, 0.05]), (5.0, 1.2, [0.3, 0.0, -0.05]),
                       (9.0, 1.2, [-0.2, 0.2, 0.0]), (13.0, 1.2, [0.1, -0.2, 0.0])])
    body = make_body(t, p, noise=(0.001,) * 3, seed=11)
    assert len(segment_by_motion(body, surfaces=(TABLE,))) == 3


# ---------------------------------------------------------------------------
# 4. Whole recordings
# ---------------------------------------------------------------------------


def _recording():
    t = np.arange(0.0, 20.0, 0.02)
    cup = make_body(t, transports(t, [(3.0, 1.5, [0.3, 0.0, 0.0]), (14.0, 1.5, [-0.3, 0.0, 0.0])]),
                    name="cup-7", noise=(0.001,) * 3, seed=1)
    milk = make_body(t, transports(t, [(8.0, 2.0, [0.0, 0.3, 0.1])], start=P0 + [0.3, 0, 0]),
                     name="milk", noise=(0.001,) * 3, seed=2)
    g = (t >= 10.5) & (t <= 12.5)
    vase = make_body(t, transports(t, [(10.6, 1.8, [0.2, 0.2, 0.0])], start=P0 - [0.3, 0, 0]),
                     name="vase", grasped=g, seed=3)
    # A hand that keeps moving all the time (a waving arm).
    hand_p = P0 + np.column_stack((0.4 * np.sin(t), 0.3 * np.cos(0.7 * t), 0.2 + 0 * t))
    hand = make_body(t, hand_p, name="HandRight")
    bodies = {b.name: b for b in (cup, milk, vase, hand)}
    return Recording("synthetic", bodies)


def test_recording_segments_all_objects_sorted_by_time():
    rec = _recording()
    del rec.bodies["HandRight"]
    segs = segment_recording(rec, Scene(name="kitchen", hands=("HandMissing",)))
    assert [s.object for s in segs] == ["cup-7", "milk", "vase", "cup-7"]
    assert [s.t_start for s in segs] == sorted(s.t_start for s in segs)
    methods = {s.object: s.method for s in segs}
    # The flag wins for the vase; the named hand is not in the recording: motion.
    assert methods == {"cup-7": "motion", "milk": "motion", "vase": "grasped"}
    assert [s.t_start for s in segs] == pytest.approx([3.0, 8.0, 10.5, 14.0], abs=TOL_S)


def test_recording_hands_named_in_the_scene_are_never_objects():
    rec = _recording()
    without_scene = segment_recording(rec)
    assert "HandRight" in {s.object for s in without_scene}  # a body like any other
    segs = segment_recording(rec, Scene(name="kitchen", hands=("HandRight",)))
    assert "HandRight" not in {s.object for s in segs}
    # The scene's hand is present, so objects without a flag use the hands method;
    # this hand never holds anything, so only the flagged vase is left.
    assert [(s.object, s.method) for s in segs] == [("vase", "grasped")]


def test_recording_objects_listed_in_the_scene_only():
    scene = Scene(name="kitchen", objects={"milk": ObjectSpec("milk")})
    segs = segment_recording(_recording(), scene)
    assert [s.object for s in segs] == ["milk"]


def test_tiny_bodies_give_no_action():
    for n in (1, 2, 5):
        t = np.arange(n) * 0.02
        q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        traj = Trajectory(t, np.outer(t, [1.0, 0.0, 0.0]), q, name="cup", min_samples=1)
        assert segment_by_motion(TrackedBody("cup", traj)) == []
        assert segment_by_grasp_flag(TrackedBody("cup", traj, np.ones(n, bool))) == []
        assert segment_by_hands(TrackedBody("cup", traj), [traj]) == []


# ---------------------------------------------------------------------------
# Put-downs: an object standing where it was put ends the hold's action

TABLE = Surface("table", [0.5, 0.0, 0.75], [0, 0, 1], [1.6, 1.0])  # P0 stands on it (marker at its top)


def _put_down_log(rest_z_m: float = 0.0):
    """Carried 3 .. 5 s, rests 5 .. 7.5 s (``rest_z_m`` above where it stood), carried on 7.5 .. 9.5 s.

    One hand grips it throughout (2.6 .. 9.9 s) and withdraws after.
    """
    t = np.arange(0.0, 14.0, 1 / RATE)
    p = transports(t, [(3.0, 2.0, [0.3, 0.0, rest_z_m]), (7.5, 2.0, [0.2, 0.3, -rest_z_m])])
    q = _rotations(t, [])
    hand = _gripping_hand(t, p, q, [0.0, -0.1, 0.15], [(2.6, 9.9)], [0.3, -0.6, 0.9], "HandLeft")
    return t, _object(t, p, q), hand


def test_rigid_an_object_put_down_and_moved_on_in_the_same_grip_is_two_actions():
    t, obj, hand = _put_down_log()
    segs = segment_by_hands(obj, [hand], surfaces=[TABLE])
    assert len(segs) == 2
    p = SegmentationParams()
    # the first ends max_idle_hold_s after its motion (about 5 s), though the hand stays
    assert abs(segs[0].t_end - (5.0 + p.max_idle_hold_s)) < 0.25
    assert abs(segs[1].t_start - (7.5 - p.max_idle_hold_s)) < 0.25 and abs(segs[1].t_end - 9.9) < 0.5
    assert all(s.hand == "HandLeft" for s in segs)
    # without surfaces, or with the rule off, the grip is one action (the paper's rule)
    assert len(segment_by_hands(obj, [hand])) == 1
    assert len(segment_by_hands(obj, [hand], SegmentationParams(put_down_rest_s=0.0),
                                surfaces=[TABLE])) == 1
    # the recording's segmentation passes the scene's surfaces on
    scene = Scene("t", surfaces=(TABLE,), objects={"whisk": ObjectSpec("spoon")}, hands=("HandLeft",))
    rec = Recording("r", {"whisk": obj, "HandLeft": TrackedBody("HandLeft", hand)})
    assert spans(segment_recording(rec, scene)) == spans(segs)


def test_rigid_a_tool_resting_held_above_the_table_is_still_one_action():
    # the rest 5 cm above where it stood: in a bowl, not put down
    t, obj, hand = _put_down_log(rest_z_m=0.05)
    assert len(segment_by_hands(obj, [hand], surfaces=[TABLE])) == 1


def test_rigid_a_put_down_is_decided_from_the_samples_up_to_it():
    """What the segmentation says before a cut is the same with the samples up to shortly after it.

    The live monitor relies on it: with the samples up to the cut plus the
    evaluations' reach (two steps, half a hold window, half a smoothing
    window) the first action is as the whole recording has it; earlier than
    a smoothing window after the cut no cut is made.
    """
    from knowledge.segmentation.hands import put_down_cuts
    from knowledge.segmentation.smoothing import Smoothed, speeds

    t, obj, hand = _put_down_log()
    p = SegmentationParams()
    full = segment_by_hands(obj, [hand], surfaces=[TABLE])
    traj = obj.trajectory
    so = speeds(Smoothed(traj.t, traj.position, p.smooth_window_s, p.max_dropout_s).velocity)
    c, after_second = put_down_cuts(traj.t, traj.position, so, [TABLE], p)
    assert abs(traj.t[c] - (5.0 + p.put_down_rest_s)) < 0.3
    assert abs(traj.t[after_second] - (9.5 + p.put_down_rest_s)) < 0.3
    reach = 2 * p.hold_step_s + 0.5 * p.hold_window_s + 0.5 * p.smooth_window_s

    def until(t_cut):
        k = int(traj.t.searchsorted(t_cut, side="right"))
        body = TrackedBody("whisk", Trajectory(traj.t[:k], traj.position[:k], traj.orientation[:k],
                                               name="whisk"))
        hk = int(hand.t.searchsorted(t_cut, side="right"))
        return body, Trajectory(hand.t[:hk], hand.position[:hk], hand.orientation[:hk], name="HandLeft")

    for t_cut in np.arange(traj.t[c] + reach, traj.t[c] + reach + 1.0, 0.07):
        body, h = until(float(t_cut))
        first = segment_by_hands(body, [h], surfaces=[TABLE])[0]
        assert (first.start, first.stop, first.hand) == (full[0].start, full[0].stop, full[0].hand)
    body, _ = until(float(traj.t[c]) + 0.5 * p.smooth_window_s)
    bt = body.trajectory
    so_early = speeds(Smoothed(bt.t, bt.position, p.smooth_window_s, p.max_dropout_s).velocity)
    assert put_down_cuts(bt.t, bt.position, so_early, [TABLE], p).size == 0
