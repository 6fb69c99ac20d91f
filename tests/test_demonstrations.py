"""Tests of the demonstration generator (integration.demonstrations)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from integration.demonstrations import (
    CONTINUOUS_PLACES,
    TABLE_I,
    TABLE_IV,
    continuous_log,
    continuous_log_scene,
    tracking_protocol,
    vision_protocol,
)
from integration.demonstrations.rotations import random_rotation, slerp, yaw_rotation
from knowledge.errors import ConfigurationError
from knowledge.trajectories.quaternion import inverse_rotate, multiply

UP = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def tracking():
    return tracking_protocol(0)


@pytest.fixture(scope="module")
def tracking_ideal():
    return tracking_protocol(0, ideal=True)


@pytest.fixture(scope="module")
def vision():
    return vision_protocol(0)


@pytest.fixture(scope="module")
def vision_ideal():
    return vision_protocol(0, ideal=True)


@pytest.fixture(scope="module")
def log_with_hands():
    return continuous_log(0, n_objects=4, duration_s=120.0, with_hands=True)


def _held(d):
    t = d.trajectory.t
    return (t >= d.grasp_start) & (t <= d.grasp_end)


def _tilt_change_deg(d):
    """Angle between gravity seen in the tracked frame now and at the grasp, over the action."""
    m = _held(d)
    g = inverse_rotate(d.trajectory.orientation[m], UP)
    return np.degrees(np.arccos(np.clip(g @ g[0], -1.0, 1.0)))


def _rotation_change_deg(d):
    """Angle of the rotation from the grasp pose, over the action."""
    q = d.trajectory.orientation[_held(d)]
    conj0 = q[0] * np.array([-1.0, -1.0, -1.0, 1.0])
    rel = multiply(q, conj0)
    return np.degrees(2 * np.arccos(np.clip(np.abs(rel[:, 3]), 0.0, 1.0)))


def _by(protocol, obj, seq):
    (d,) = [d for d in protocol.demonstrations if d.object == obj and d.sequence == seq]
    return d


# ---- counts and labels ---------------------------------------------------------------------


def test_counts_and_objects(tracking, vision):
    assert len(tracking.demonstrations) == 90
    assert len(vision.demonstrations) == 40
    assert sorted({d.object for d in tracking.demonstrations}) == sorted(
        ["milk", "spoon", "cup-handle", "cup-side", "vase"])
    for obj in ("milk", "spoon", "cup-handle", "cup-side", "vase"):
        assert sorted(d.sequence for d in tracking.demonstrations if d.object == obj) == list(range(1, 19))
    assert [d.sequence for d in vision.demonstrations] == list(range(1, 41))
    assert [d.object for d in vision.demonstrations] == (
        ["object-1"] * 10 + ["object-2"] * 10 + ["object-3"] * 10 + ["object-4"] * 10)


@pytest.mark.parametrize("seq, movement, rotation, mode, path, start, end", [
    (1, "line", False, "lift", "constrained", "table-start", "box"),
    (2, "line", False, "lift", "constrained", "box", "table-start"),
    (3, "pushed", False, "push", "constrained", "table-start", "corner"),
    (4, "pushed", False, "push", "constrained", "corner", "table-start"),
    (5, "curve", False, "lift", "constrained", "table-start", "box"),
    (8, "curve", False, "lift", "constrained", "corner", "table-start"),
    (10, "line", True, "lift", "constrained", "box", "table-start"),
    (11, "line", True, "lift", "constrained", "table-start", "corner"),
    (14, "curve", True, "lift", "constrained", "box", "table-start"),
    (15, "curve", True, "lift", "constrained", "table-start", "corner"),
    (17, "arbitrary", False, "lift", "arbitrary", "table-start", "table-start"),
    (18, "arbitrary", True, "lift", "arbitrary", "table-start", "table-start"),
])
def test_table_i_rows(tracking, seq, movement, rotation, mode, path, start, end):
    for obj in ("milk", "spoon", "cup-handle", "cup-side", "vase"):
        d = _by(tracking, obj, seq)
        assert (d.protocol, d.movement, d.rotation, d.mode, d.path, d.start_place, d.end_place) == (
            "tracking", movement, rotation, mode, path, start, end)


def test_tracking_classes_and_grasps(tracking):
    d = {x.object: x for x in tracking.demonstrations if x.sequence == 1}
    assert (d["milk"].class_name, d["spoon"].class_name, d["vase"].class_name) == (
        "milk_carton", "spoon", "vase")
    assert d["cup-handle"].class_name == d["cup-side"].class_name == "cup"
    assert d["cup-handle"].grasp == "handle" and d["cup-side"].grasp == "side"
    assert isinstance(d["milk"].grasp, str)
    assert tracking.scene.objects["cup-side"].grasp == "side"


@pytest.mark.parametrize("seq, obj, movement, rotation, start, end", [
    (1, "object-1", "pushed", False, "br", "tl"),
    (12, "object-2", "pushed", False, "tl", "bl"),
    (23, "object-3", "curve", False, "bl", "br"),
    (24, "object-3", "arbitrary", False, "br", "br"),
    (35, "object-4", "curve", False, "br", "tl"),
    (6, "object-1", "curve", False, "tl", "br"),
    (17, "object-2", "curve", True, "br", "tr"),
    (28, "object-3", "curve", True, "tr", "br"),
    (39, "object-4", "curve", True, "br", "bl"),
    (40, "object-4", "curve", True, "bl", "br"),
])
def test_table_iv_rows(vision, seq, obj, movement, rotation, start, end):
    d = vision.demonstrations[seq - 1]
    assert (d.sequence, d.object, d.movement, d.rotation, d.start_place, d.end_place) == (
        seq, obj, movement, rotation, start, end)
    assert d.mode == ("push" if movement == "pushed" else "lift")
    assert d.path == ("arbitrary" if movement == "arbitrary" else "constrained")
    assert d.grasp == "power"


def test_tables_exported():
    assert len(TABLE_I) == 18 and len(TABLE_IV) == 10
    assert sum(r.rotation for r in TABLE_I) == 9
    assert sum(r.rotation for r in TABLE_IV) == 4


# ---- determinism, rates, clocks -------------------------------------------------------------


def test_same_seed_same_arrays_other_seed_differs(tracking):
    again = tracking_protocol(0)
    for a, b in zip(tracking.demonstrations, again.demonstrations):
        np.testing.assert_array_equal(a.trajectory.t, b.trajectory.t)
        np.testing.assert_array_equal(a.trajectory.position, b.trajectory.position)
        np.testing.assert_array_equal(a.trajectory.orientation, b.trajectory.orientation)
        assert a.grasp_start == b.grasp_start
    other = tracking_protocol(1)
    a, b = tracking.demonstrations[0].trajectory, other.demonstrations[0].trajectory
    assert len(a) != len(b) or not np.allclose(a.position, b.position)


def test_vision_deterministic(vision):
    again = vision_protocol(0)
    np.testing.assert_array_equal(vision.demonstrations[5].trajectory.position,
                                  again.demonstrations[5].trajectory.position)


def test_sample_rates(tracking, vision):
    assert tracking.rate_hz == 50 and vision.rate_hz == 30
    for d in tracking.demonstrations:
        assert d.trajectory.sample_period == pytest.approx(0.02, abs=1e-6)
    for d in vision.demonstrations:
        assert d.trajectory.sample_period == pytest.approx(1 / 30, abs=1e-3)


def test_clock_offsets_and_rest_around_action(tracking, vision):
    starts = [d.trajectory.t[0] for d in tracking.demonstrations]
    assert min(starts) > 5.0 and len(set(np.round(starts, 3))) == 90
    for d in tracking.demonstrations + vision.demonstrations:
        t = d.trajectory.t
        assert 0.4 <= d.grasp_start - t[0] <= 1.6
        assert 0.4 <= t[-1] - d.grasp_end <= 1.6


def test_durations_like_the_paper(tracking):
    dur = np.array([d.grasp_end - d.grasp_start for d in tracking.demonstrations])
    assert dur.min() >= 4.3 - 1e-6 and dur.max() <= 17.72
    assert 6.5 <= dur.mean() <= 8.5  # paper: mean 7.45 s
    vase = np.mean([d.grasp_end - d.grasp_start for d in tracking.demonstrations if d.object == "vase"])
    spoon = np.mean([d.grasp_end - d.grasp_start for d in tracking.demonstrations if d.object == "spoon"])
    assert vase > spoon


# ---- geometry ------------------------------------------------------------------------------


def test_scene_surfaces(tracking, vision):
    surf = {s.name: s for s in tracking.scene.surfaces}
    assert set(surf) == {"table", "box"}
    assert surf["table"].center[2] == pytest.approx(0.75)
    np.testing.assert_allclose(surf["table"].size, [1.6, 1.0])
    assert 0.12 <= surf["box"].center[2] - 0.75 <= 0.15
    p = tracking.places
    assert 0.5 <= np.linalg.norm(p["table-start"][:2] - p["corner"][:2]) <= 0.7
    assert [s.name for s in vision.scene.surfaces] == ["table"]
    assert set(vision.places) == {"br", "bl", "tr", "tl"}
    assert vision.places["br"][0] > vision.places["bl"][0]  # right is +x
    assert vision.places["tl"][1] > vision.places["bl"][1]  # top is farther from the camera


def test_pushed_true_height_constant(tracking_ideal, vision_ideal):
    n = 0
    for d in tracking_ideal.demonstrations + vision_ideal.demonstrations:
        if d.movement != "pushed":
            continue
        z = d.trajectory.position[:, 2]
        assert np.abs(z - z[0]).max() < 0.6e-3, (d.object, d.sequence)
        n += 1
    assert n == 10 + 8


def test_pushed_measured_height_within_2mm(tracking):
    for d in tracking.demonstrations:
        if d.movement == "pushed":
            z = d.trajectory.position[_held(d), 2]
            lo, hi = np.percentile(z, [1, 99])
            assert hi - lo < 2.5e-3, (d.object, d.sequence)  # tracker noise, up to 0.42 mm sigma while held


def test_lifted_objects_leave_the_surface(tracking_ideal):
    for d in tracking_ideal.demonstrations:
        if d.movement != "pushed":
            z = d.trajectory.position[:, 2]
            rest = min(z[0], z[-1])
            assert z.max() - rest > 0.02, (d.object, d.sequence)


def test_rest_positions_near_places(tracking, vision):
    # placement scatter (clipped at 4-5 cm) plus the tracked point's offset from the base centre
    for proto, tol in ((tracking, 0.08), (vision, 0.08)):
        for d in proto.demonstrations:
            tr = d.trajectory
            before = tr.position[tr.t < d.grasp_start - 0.05].mean(axis=0)
            after = tr.position[tr.t > d.grasp_end + 0.05].mean(axis=0)
            for pos, place in ((before, d.start_place), (after, d.end_place)):
                spot = proto.places[place]
                assert np.linalg.norm(pos[:2] - spot[:2]) < tol, (d.object, d.sequence, place)
                assert 0.0 < pos[2] - spot[2] < 0.3
    # the tracked point rests at the object's own height (marker on top)
    d = _by(tracking, "milk", 1)
    z = d.trajectory.position[d.trajectory.t < d.grasp_start, 2].mean()
    assert z - 0.75 == pytest.approx(0.255, abs=0.01)
    assert np.linalg.norm(d.trajectory.position[0] - d.start_position) < 3e-3


def test_sequences_chain(tracking_ideal):
    for obj in ("milk", "vase"):
        demos = sorted((d for d in tracking_ideal.demonstrations if d.object == obj), key=lambda d: d.sequence)
        for a, b in zip(demos, demos[1:]):
            assert a.end_place == b.start_place
            np.testing.assert_allclose(a.trajectory.position[-1], b.trajectory.position[0], atol=1e-9)


# ---- orientation ---------------------------------------------------------------------------


def test_tilt_with_and_without_rotation(tracking_ideal, vision_ideal, tracking):
    turned = 0
    for d in tracking_ideal.demonstrations + vision_ideal.demonstrations + tracking.demonstrations:
        tilt = _tilt_change_deg(d)
        if d.rotation:
            assert tilt.max() >= 20.0, (d.protocol, d.object, d.sequence)
        else:
            assert tilt.max() < 6.0, (d.protocol, d.object, d.sequence)
            if _rotation_change_deg(d).max() > 20.0:  # turned about the vertical only
                turned += 1
    assert turned >= 10


def test_rotation_returns_upright_before_release(tracking_ideal):
    for d in tracking_ideal.demonstrations:
        if d.rotation:
            tilt = _tilt_change_deg(d)
            assert tilt[-1] < 6.0


# ---- sensor effects ------------------------------------------------------------------------


def test_tracker_repeats_and_drops(tracking):
    reps = drops = total = 0
    for d in tracking.demonstrations:
        tr = d.trajectory
        same = np.all(tr.position[1:] == tr.position[:-1], axis=1) & np.all(
            tr.orientation[1:] == tr.orientation[:-1], axis=1)
        reps += int(same.sum())
        gaps = np.round(np.diff(tr.t) / 0.02).astype(int) - 1
        drops += int(gaps.sum())
        total += len(tr) + int(gaps.sum())
    assert 0.005 < reps / total < 0.04
    assert 0.003 < drops / total < 0.03


def test_tracker_noise_level(tracking, tracking_ideal):
    res = []
    for d, di in zip(tracking.demonstrations, tracking_ideal.demonstrations):
        tr = d.trajectory
        idx = np.round((tr.t - di.trajectory.t[0]) / 0.02).astype(int)
        rest = ~_held(d)  # at rest a repeated frame differs from the truth by noise only
        res.append(tr.position[rest] - di.trajectory.position[idx[rest]])
    rms = np.sqrt(np.mean(np.sum(np.concatenate(res) ** 2, axis=1)))
    assert 0.2e-3 < rms < 0.5e-3


def test_vision_noise_larger_along_viewing_ray(vision):
    cam = vision.camera_position
    along, across = [], []
    for d in vision.demonstrations:
        tr = d.trajectory
        for m in (tr.t < d.grasp_start - 0.75, tr.t > d.grasp_end + 0.75):
            if m.sum() < 5:
                continue
            p = tr.position[m]
            r = p - p.mean(axis=0)
            ray = p.mean(axis=0) - cam
            ray /= np.linalg.norm(ray)
            a = r @ ray
            along.append(a)
            across.append(np.linalg.norm(r - a[:, None] * ray, axis=1) / np.sqrt(2))
    along, across = np.concatenate(along), np.concatenate(across)
    mad = lambda x: 1.4826 * np.median(np.abs(x - np.median(x)))  # noqa: E731 (robust to outliers)
    s_along, s_across = mad(along), np.sqrt(np.median(across**2) / 0.4549)
    assert 3e-3 < s_along < 2e-2
    assert 0.5e-3 < s_across < 4e-3
    assert s_along > 2.5 * s_across


def test_vision_drops_frames_while_occluded(vision):
    near = far = n_near = n_far = 0
    for d in vision.demonstrations:
        t = d.trajectory.t
        k = np.round((t - t[0]) * 30).astype(int)
        grid = np.arange(k[-1] + 1) / 30 + t[0]
        lost = ~np.isin(np.arange(k[-1] + 1), k)
        m_near = (np.abs(grid - d.grasp_start) < 0.3) | (np.abs(grid - d.grasp_end) < 0.3)
        m_far = (grid < d.grasp_start - 0.8) | (grid > d.grasp_end + 0.8)
        near += lost[m_near].sum()
        n_near += m_near.sum()
        far += lost[m_far].sum()
        n_far += m_far.sum()
    assert near / n_near > 3 * far / max(n_far, 1)


# ---- continuous log ------------------------------------------------------------------------


def _runs(flag):
    f = np.concatenate([[False], flag, [False]]).astype(int)
    starts = np.flatnonzero(np.diff(f) == 1)
    stops = np.flatnonzero(np.diff(f) == -1)
    return list(zip(starts, stops))


def test_continuous_ground_truth_matches_grasp_flags(log_with_hands):
    rec, actions = log_with_hands
    assert rec.source == "generated:continuous-log:seed=0"
    assert [a.t_start for a in actions] == sorted(a.t_start for a in actions)
    assert len(actions) >= 8
    held_episodes = 0
    for name, body in rec.bodies.items():
        if name.startswith("Hand"):
            assert body.grasped is None
            continue
        tr = body.trajectory
        mine = [a for a in actions if a.object == name]
        matched = set()
        for i0, i1 in _runs(body.grasped):
            t0, t1 = tr.t[i0], tr.t[i1 - 1]
            hit = [k for k, a in enumerate(mine)
                   if a.t_start <= t0 <= a.t_start + 0.2 and a.t_end - 0.2 <= t1 <= a.t_end]
            p = tr.position[i0:i1]
            excursion = np.linalg.norm(p - p[0], axis=1).max()
            if hit:
                matched.add(hit[0])
                assert excursion > 0.04
            else:  # held in place: not an action
                assert excursion < 0.02
                held_episodes += 1
        assert matched == set(range(len(mine)))
    assert held_episodes >= 1


def test_continuous_labels_consistent(log_with_hands):
    rec, actions = log_with_hands
    scene = continuous_log_scene(4, with_hands=True)
    assert set(scene.objects) == {n for n in rec.bodies if not n.startswith("Hand")}
    assert scene.hands == ("HandRight", "HandLeft")
    for a in actions:
        assert a.start_place in CONTINUOUS_PLACES and a.end_place in CONTINUOUS_PLACES
        assert a.mode in ("lift", "push") and a.path in ("constrained", "arbitrary")
        assert a.class_name == scene.objects[a.object].class_name
        if a.mode == "push":
            assert not a.rotation and a.start_place != "shelf" and a.end_place != "shelf"
        if a.path == "constrained":
            assert a.start_place != a.end_place


def test_continuous_hands_follow_objects(log_with_hands):
    rec, actions = log_with_hands
    for a in actions[:6]:
        obj = rec.bodies[a.object].trajectory.between(a.t_start + 0.5, a.t_end - 0.5)
        hand = rec.bodies[a.hand].trajectory
        idx = np.clip(np.searchsorted(hand.t, obj.t), 0, len(hand) - 1)
        dist = np.linalg.norm(hand.position[idx] - obj.position, axis=1)
        assert np.median(dist) < 0.15
        before = hand.between(a.t_start - 30.0, a.t_start - 1.5)
        obj_rest = rec.bodies[a.object].trajectory.between(a.t_start - 1.0, a.t_start).position.mean(axis=0)
        if len(before):
            assert np.linalg.norm(before.position - obj_rest, axis=1).max() > 0.15


def test_continuous_options_and_determinism(log_with_hands):
    rec, actions = continuous_log(0, n_objects=4, duration_s=120.0, with_grasp_flag=False)
    assert all(b.grasped is None for b in rec.bodies.values())
    assert set(rec.bodies) == {"cup-1", "milk-2", "spoon-3", "vase-4"}
    ref_rec, ref_actions = log_with_hands
    assert actions == ref_actions
    np.testing.assert_array_equal(rec.bodies["cup-1"].trajectory.position,
                                  ref_rec.bodies["cup-1"].trajectory.position)
    _, other = continuous_log(1, n_objects=4, duration_s=120.0)
    assert other != actions
    for bad in ({"n_objects": 0}, {"duration_s": 1.0}, {"rate_hz": 0.0}):
        with pytest.raises(ConfigurationError):
            continuous_log(0, **bad)


def test_continuous_log_scales():
    start = time.perf_counter()
    rec, actions = continuous_log(3, n_objects=20, duration_s=600.0, rate_hz=50.0, with_hands=True)
    elapsed = time.perf_counter() - start
    assert len(rec.bodies) == 22
    assert len(actions) >= 60
    assert len({a.object for a in actions}) == 20
    n = len(rec.bodies["cup-1"].trajectory)
    assert 0.97 * 30000 < n <= 30000
    assert elapsed < 20.0


# ---- the generator's rotations -------------------------------------------------------------


def test_yaw_rotation_is_a_turn_about_the_vertical():
    yaw = np.array([-4.0, -np.pi / 2, 0.0, 0.3, np.pi, 7.0])
    q = yaw_rotation(yaw).as_quat()
    np.testing.assert_allclose(q, np.c_[np.zeros((6, 2)), np.sin(yaw / 2), np.cos(yaw / 2)], atol=1e-15)
    single = yaw_rotation(0.3)
    assert single.single
    np.testing.assert_allclose(single.apply([1.0, 0.0, 0.5]), [np.cos(0.3), np.sin(0.3), 0.5], atol=1e-15)


def test_slerp_goes_the_shorter_way_at_a_constant_rate():
    q0 = Rotation.from_rotvec([0.0, 0.0, 0.2]).as_quat()
    q1 = -Rotation.from_rotvec([0.0, 1.0, 0.2]).as_quat()  # the sign must not matter
    fraction = np.linspace(0.0, 1.0, 11)
    q = slerp(q0, q1, fraction)
    assert q.shape == (11, 4)
    got = Rotation.from_quat(q)
    np.testing.assert_allclose(got[0].as_matrix(), Rotation.from_quat(q0).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(got[-1].as_matrix(), Rotation.from_quat(q1).as_matrix(), atol=1e-14)
    total = (Rotation.from_quat(q0).inv() * Rotation.from_quat(q1)).magnitude()
    assert total < np.pi  # the shorter way (the other is 2 pi - total)
    from_start = (Rotation.from_quat(q0).inv() * got).magnitude()
    np.testing.assert_allclose(from_start, fraction * total, atol=1e-12)


def test_random_rotation_is_seeded_canonical_and_uniform():
    q = np.array([random_rotation(np.random.default_rng([7, k])) for k in range(2000)])
    np.testing.assert_array_equal(q[0], random_rotation(np.random.default_rng([7, 0])))
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    assert (q[:, 3] >= 0).all()
    # uniform on SO(3): the mean rotation matrix is 0, the mean angle pi / 2 + 2 / pi
    assert np.abs(Rotation.from_quat(q).as_matrix().mean(axis=0)).max() < 0.05
    assert Rotation.from_quat(q).magnitude().mean() == pytest.approx(np.pi / 2 + 2 / np.pi, abs=0.03)


def test_reported_quaternions_are_unit_and_canonical(tracking, vision, log_with_hands):
    trajectories = [d.trajectory for d in tracking.demonstrations + vision.demonstrations]
    trajectories += [b.trajectory for b in log_with_hands[0].bodies.values()]
    for traj in trajectories:
        q = traj.orientation
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        assert (q[:, 3] >= 0).all(), traj.name
