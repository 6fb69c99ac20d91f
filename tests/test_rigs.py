"""Real rigs and kitchens (issue 8, section 1): the generator's rig model and segmentation by hands on it.

The generator (:mod:`integration.demonstrations.rig`): hand markers 12-30 cm
from the object's marker, hand-overs, relays, a second hand steadying, tools
resting while held, hands passing by and bracing resting objects, hand
dropouts up to 0.5 s, duplicate CSV rows. Then the goal on logs with these
properties and no grasp column, both sensors (50 Hz marker tracking, 30 Hz
stereo vision), scored by :mod:`integration.demonstrations.scoring`.

Seeds: the hold test's thresholds (``SegmentationParams.hold_*``) were chosen
on :data:`TUNING_SEEDS`; nothing was tuned on :data:`HELD_OUT_SEEDS`.
"""

from __future__ import annotations

from collections import Counter
from functools import cache

import numpy as np
import pytest

from integration.demonstrations import continuous_log, continuous_log_scene
from integration.demonstrations.continuous import continuous_log_events
from integration.demonstrations.rig import (
    CASES_RIG,
    KITCHEN_RIG,
    RigProperties,
    write_csv_with_duplicates,
)
from integration.demonstrations.scoring import combine_scores, score_actions
from knowledge.errors import ConfigurationError
from knowledge.pipeline.presets import get_preset
from knowledge.segmentation import segment_recording
from knowledge.trajectories.quaternion import inverse_rotate

#: Seeds the hold test's thresholds were chosen on.
TUNING_SEEDS = (100, 101, 102, 103, 104)
#: Seeds nothing was tuned on.
HELD_OUT_SEEDS = (200, 201, 202, 203, 204, 205, 206, 207, 208, 209)
N_OBJECTS = 4
DURATION_S = 180.0
SENSORS = {"tracking": 50.0, "vision": 30.0}
RIGS = {"kitchen": KITCHEN_RIG, "cases": CASES_RIG}


@cache
def _log(seed: int, rig: str, sensor: str, ideal: bool = False):
    return continuous_log(seed, N_OBJECTS, DURATION_S, SENSORS[sensor], False, True,
                          rig=RIGS[rig], sensor=sensor, ideal=ideal)


@cache
def _segments(seed: int, rig: str, sensor: str):
    rec, truth = _log(seed, rig, sensor)
    scene = continuous_log_scene(N_OBJECTS, with_hands=True)
    return segment_recording(rec, scene, get_preset("default").segmentation), truth


def _events(seed: int, rig: str, sensor: str = "tracking"):
    return continuous_log_events(seed, N_OBJECTS, DURATION_S, SENSORS[sensor], rig=RIGS[rig])


def _at(traj, t0: float, t1: float) -> np.ndarray:
    return (traj.t >= t0) & (traj.t <= t1)


# --------------------------------------------------------------------------- the generator
def test_a_default_rig_changes_nothing():
    plain, truth = continuous_log(5, 3, 60.0, with_hands=True)
    same, same_truth = continuous_log(5, 3, 60.0, with_hands=True, rig=RigProperties())
    assert same_truth == truth
    for name, body in plain.bodies.items():
        other = same.bodies[name].trajectory
        assert np.array_equal(other.t, body.trajectory.t)
        assert np.array_equal(other.position, body.trajectory.position)
    assert all(not a.events for a in truth)
    kitchen, _ = continuous_log(5, 3, 60.0, with_hands=True, rig=KITCHEN_RIG)
    assert not np.array_equal(kitchen.bodies["HandRight"].trajectory.position[:100],
                              plain.bodies["HandRight"].trajectory.position[:100]) or \
        len(kitchen.bodies["HandRight"].trajectory) != len(plain.bodies["HandRight"].trajectory)


@pytest.mark.parametrize("bad, match", [
    (dict(handover_fraction=1.5), "handover_fraction"),
    (dict(hand_marker_distance_m=(0.3, 0.1)), "hand_marker_distance_m"),
    (dict(dropout_rate_hz=-1.0), "dropout_rate_hz"),
    (dict(handover_fraction=0.5, steady_fraction=0.4, tool_rest_fraction=0.3), "at most 1"),
])
def test_rig_properties_are_checked(bad, match):
    with pytest.raises(ConfigurationError, match=match):
        RigProperties(**bad)
    with pytest.raises(ConfigurationError, match="sensor"):
        continuous_log(0, sensor="sonar")


def test_held_hand_markers_are_12_to_30_cm_off_and_fixed_in_the_objects_frame():
    rec, _ = _log(100, "kitchen", "tracking", ideal=True)
    holds = [e for e in _events(100, "kitchen") if e.kind in ("hold", "hand-over", "steadied")]
    assert len(holds) >= 20
    for e in holds:
        obj, hand = rec.bodies[e.object].trajectory, rec.bodies[e.hand].trajectory
        m = _at(obj, e.t_start, e.t_end)
        assert np.array_equal(obj.t[m], hand.t[_at(hand, e.t_start, e.t_end)])  # ideal: one clock
        rel = hand.position[_at(hand, e.t_start, e.t_end)] - obj.position[m]
        dist = np.linalg.norm(rel, axis=1)
        assert 0.12 - 0.02 <= dist.min() and dist.max() <= 0.30 + 0.02, e
        offset = inverse_rotate(obj.orientation[m], rel)  # the object's frame
        assert np.ptp(offset, axis=0).max() <= 2 * 0.02 + 1e-9, e  # wrist flexion only (+-2 cm)


def test_every_kitchen_case_is_generated():
    kinds = Counter()
    events = Counter()
    for seed in TUNING_SEEDS[:3]:
        kinds.update(e.kind for e in _events(seed, "cases"))
        events.update(ev for a in _log(seed, "cases", "tracking")[1] for ev in a.events)
    assert {"hold", "hand-over", "steadied", "pass-by", "brace"} <= set(kinds), kinds
    assert {"hand-over", "relay", "steadied", "tool-rest"} <= set(events), events


def test_a_tool_rests_while_the_hand_keeps_its_grip():
    rec, truth = _log(100, "cases", "tracking", ideal=True)
    rests = [a for a in truth if "tool-rest" in a.events]
    assert rests
    for a in rests:
        obj, hand = rec.bodies[a.object].trajectory, rec.bodies[a.hand].trajectory
        m = _at(obj, a.t_start, a.t_end)
        step = np.linalg.norm(np.diff(obj.position[m], axis=0), axis=1)
        still = np.flatnonzero(step < 1e-9)
        # a stretch of at least 0.8 s in which the object does not move at all
        runs = np.split(still, np.flatnonzero(np.diff(still) > 1) + 1)
        longest = max(runs, key=len)
        assert len(longest) * 0.02 >= 0.75, a
        i = np.flatnonzero(m)[longest]
        offset = inverse_rotate(obj.orientation[i], hand.position[i] - obj.position[i])
        assert np.ptp(offset, axis=0).max() <= 2 * 0.02  # still held where it was (the wrist flexing)


def test_a_hand_over_has_both_hands_on_the_object_at_once():
    found = 0
    for seed in TUNING_SEEDS:
        events = _events(seed, "cases")
        for e in (e for e in events if e.kind == "hand-over"):
            main = [g for g in events if g.kind == "hold" and g.object == e.object
                    and g.t_start < e.t_start < g.t_end]
            assert len(main) == 1 and main[0].hand != e.hand
            assert e.t_start < main[0].t_end < e.t_end  # overlap, then the other hand goes on
            found += 1
    assert found >= 3


def test_passing_and_bracing_hands_stay_at_resting_objects():
    rec, truth = _log(102, "cases", "tracking", ideal=True)
    visits = [e for e in _events(102, "cases") if e.kind in ("pass-by", "brace")]
    assert {e.kind for e in visits} == {"pass-by", "brace"}
    for e in visits:
        obj, hand = rec.bodies[e.object].trajectory, rec.bodies[e.hand].trajectory
        m = _at(obj, e.t_start - 0.5, e.t_end + 0.5)
        assert np.ptp(obj.position[m], axis=0).max() <= 0.004  # rests (a brace jiggles it)
        d = np.linalg.norm(hand.position[_at(hand, e.t_start, e.t_end)]
                           - obj.position[_at(obj, e.t_start, e.t_end)], axis=1)
        lo, hi = (0.03, 0.10) if e.kind == "pass-by" else (0.12, 0.30)
        assert lo - 1e-6 <= d.min() <= hi + 1e-6, e
        assert not any(a.object == e.object and a.t_start < e.t_end and a.t_end > e.t_start
                       for a in truth)


def test_hand_dropouts_last_at_most_half_a_second():
    rec, _ = _log(100, "cases", "tracking")
    for hand in ("HandLeft", "HandRight"):
        gaps = np.diff(rec.bodies[hand].trajectory.t)
        assert (gaps > 0.2).sum() >= 5  # there are long ones
        assert gaps.max() <= 0.5 + 4 * 0.02  # 0.5 s lost, plus the tracker's own few frames
    obj_gaps = np.diff(rec.bodies["cup-1"].trajectory.t)
    assert obj_gaps.max() < 0.2  # the rig loses hands, not objects


def test_the_vision_variant_is_a_noisier_30_hz_camera():
    cam, truth = _log(100, "kitchen", "vision")
    ideal, same_truth = _log(100, "kitchen", "vision", ideal=True)
    assert same_truth == truth
    t = cam.bodies["cup-1"].trajectory.t
    assert np.median(np.diff(t)) == pytest.approx(1 / 30, rel=0.05)
    tracked, _ = _log(100, "kitchen", "tracking")

    def noise(rec):
        p = rec.bodies["cup-1"].trajectory.position[:60]  # resting at the start
        return float(np.linalg.norm(p - p.mean(axis=0), axis=1).mean())

    assert noise(cam) > 5 * noise(tracked)
    assert 0.002 < noise(cam) < 0.03


def test_duplicate_csv_rows_read_back_as_the_recording(tmp_path):
    from integration.readers.csv_log import read_csv_log

    rec, _ = continuous_log(100, 2, 20.0, with_grasp_flag=False, with_hands=True, rig=KITCHEN_RIG)
    path = tmp_path / "natnet.csv"
    added = write_csv_with_duplicates(path, rec, seed=100)
    rows = [line.split(",", 2)[:2] for line in path.read_text().splitlines()[1:]]
    repeated = len(rows) - len({tuple(r) for r in rows})
    assert repeated == added > 0.03 * len(rows)
    back = read_csv_log(path)
    for name, body in rec.bodies.items():
        assert np.array_equal(back.bodies[name].trajectory.t, body.trajectory.t)
        assert np.array_equal(back.bodies[name].trajectory.position, body.trajectory.position)


def test_duplicate_csv_rows_are_not_reported_as_time_going_backwards(tmp_path):
    from integration.readers.csv_log import read_csv_log

    rec, _ = continuous_log(100, 2, 20.0, with_grasp_flag=False, with_hands=True)
    path = tmp_path / "natnet.csv"
    write_csv_with_duplicates(path, rec, seed=100)
    back = read_csv_log(path, strict=True)
    assert back.issues == []


# --------------------------------------------------------------------------- the goal
def _scores(seeds, rig, sensor):
    return combine_scores(score_actions(truth, segments, with_properties=False)
                          for segments, truth in (_segments(s, rig, sensor) for s in seeds))


@pytest.mark.parametrize("rig", list(RIGS))
@pytest.mark.parametrize("sensor", list(SENSORS))
@pytest.mark.parametrize("seeds", [
    TUNING_SEEDS,
    pytest.param(HELD_OUT_SEEDS, marks=pytest.mark.slow),
], ids=["tuning", "held-out"])
def test_hands_find_the_actions_of_a_real_rig(seeds, sensor, rig):
    s = _scores(seeds, rig, sensor)
    assert s.n_true >= 100
    assert s.found_rate >= 0.97, (s.summary(), s.missed)
    assert s.spurious_rate <= 0.05, (s.summary(), s.spurious)
    assert {seg.method for seed in seeds for seg in _segments(seed, rig, sensor)[0]} == {"hands"}


def test_each_case_is_found_as_its_actions():
    """Hand-overs one action, relays two, tool rests and steadied carries one; visits none."""
    for seed in TUNING_SEEDS[:3]:
        segments, truth = _segments(seed, "cases", "tracking")
        s = score_actions(truth, segments, with_properties=False)
        assert s.n_spurious == 0
        cases = [a for a in truth if a.events]
        assert cases
        assert not [a for a in s.missed if a.events], s.missed
        for e in (e for e in _events(seed, "cases") if e.kind in ("pass-by", "brace")):
            assert not any(g.object == e.object and g.t_start < e.t_end and g.t_end > e.t_start
                           and not any(a.object == g.object and a.t_start < g.t_end
                                       and a.t_end > g.t_start for a in truth)
                           for g in segments)


def test_the_radius_test_misses_most_of_a_real_rigs_actions():
    """The issue's finding: markers 12-30 cm apart defeat a fixed 15 cm radius."""
    from dataclasses import replace

    params = replace(get_preset("default").segmentation, hold_test="radius")
    rec, truth = _log(100, "kitchen", "tracking")
    scene = continuous_log_scene(N_OBJECTS, with_hands=True)
    s = score_actions(truth, segment_recording(rec, scene, params), with_properties=False)
    assert s.found_rate < 0.6


@cache
def _analysed(seeds: tuple[int, ...], rig: str, sensor: str):
    from knowledge.pipeline.analysis import analyze_segments
    from knowledge.rotation.classifier import RotationClassifier

    preset = get_preset("default")
    model = RotationClassifier.load_packaged("default")
    scene = continuous_log_scene(N_OBJECTS, with_hands=True)
    out = []
    for seed in seeds:
        segments, truth = _segments(seed, rig, sensor)
        out.append(score_actions(truth, analyze_segments(segments, preset, model, scene).records))
    return combine_scores(out)


@pytest.mark.slow
@pytest.mark.parametrize("sensor", list(SENSORS))
def test_properties_and_location_areas_of_a_real_rigs_actions(sensor):
    s = _analysed(HELD_OUT_SEEDS, "kitchen", sensor)
    assert s.found_rate >= 0.97 and s.spurious_rate <= 0.05, s.summary()
    for prop in ("mode", "rotation", "path"):
        assert s.property_rate(prop) >= 0.97, s.summary()
    assert s.area_rate >= 0.99 and s.areas_distinct, s.summary()
