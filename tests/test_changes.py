"""Injected changes of handling (issue 9, part 4): the generator and the benchmark's scoring.

The generator (:mod:`integration.demonstrations.changes`): each change is
really in the data from the first changed action on (measured here on the true
poses with plain numpy, not with the learner), nothing changes before it, the
same seed gives the same arrays, no change gives the plain continuous log.
The scoring (:mod:`integration.demonstrations.change_scoring`) on hand-made
action lines.
"""

from __future__ import annotations

import json
from collections import Counter
from functools import cache
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from integration.demonstrations import continuous_log
from integration.demonstrations.change_scoring import (
    explaining_states,
    false_surprises,
    score_change,
    true_indices,
)
from integration.demonstrations.changes import (
    CHANGE_KINDS,
    FLOOR_PLACE,
    VARIANTS,
    Change,
    ChangeTruth,
    StreamVariant,
    _ChangeHook,
    changed_log,
    draw_change,
    write_changed_log,
)
from integration.demonstrations.continuous import GroundTruthAction
from integration.demonstrations.rig import KITCHEN_RIG
from knowledge.errors import ConfigurationError
from knowledge.pipeline.presets import get_preset

PLAIN = StreamVariant("plain", "tracking", 50.0, True, False, None)
N_OBJECTS, DURATION_S, OBJECT, AT = 2, 150.0, 1, 5


@cache
def _ideal(kind: str | None):
    change = Change(kind, OBJECT, AT) if kind else None
    return changed_log(3, change, PLAIN, n_objects=N_OBJECTS, duration_s=DURATION_S, ideal=True)


@cache
def _habit(kind: str):
    """The same log with the changed object's habit and a change that never comes."""
    hook = _ChangeHook(3, Change(kind, OBJECT, 10_000))
    return continuous_log(3, N_OBJECTS, DURATION_S, 50.0, True, False, ideal=True, hook=hook)


def _held(log, name: str):
    """Per true action of ``name``: (times (T,), positions (T, 3) m, quaternions (T, 4)) while held."""
    traj = log.recording.bodies[name].trajectory
    out = []
    for a in (a for a in log.actions if a.object == name):
        k = (traj.t >= a.t_start) & (traj.t <= a.t_end)
        out.append((traj.t[k], traj.position[k], traj.orientation[k]))
    return out


def _changed_name(log) -> str:
    return list(log.scene.objects)[OBJECT]


def _tilt_deg(q: np.ndarray, q_rest: np.ndarray) -> np.ndarray:
    """Angle between the object's up axis and its up axis at rest, degrees (T,)."""
    from scipy.spatial.transform import Rotation

    rel = Rotation.from_quat(q) * Rotation.from_quat(q_rest).inv()
    return np.degrees(np.arccos(np.clip(rel.apply([0.0, 0.0, 1.0])[:, 2], -1.0, 1.0)))


def _peak_acceleration(t: np.ndarray, p: np.ndarray) -> float:
    """Largest acceleration magnitude of positions smoothed over 0.1 s (tremor removed), m/s^2."""
    dt = float(np.median(np.diff(t)))
    smooth = gaussian_filter1d(p, 0.1 / dt, axis=0, mode="nearest")
    acc = np.diff(smooth, 2, axis=0) / dt**2
    return float(np.linalg.norm(acc, axis=1).max())


def test_the_truth_names_the_first_changed_action():
    for kind in CHANGE_KINDS:
        log = _ideal(kind)
        truth = log.truth
        mine = [a for a in log.actions if a.object == truth.object]
        assert truth.object == _changed_name(log)
        if kind == "pushed":  # from the first action at AT or later that starts on the table
            later = [i for i, a in enumerate(mine) if i >= AT and a.start_place.startswith("table")]
            assert truth.index == later[0]
        else:
            assert truth.index == AT
        i = truth.index
        assert (truth.t_start, truth.t_end) == (mine[i].t_start, mine[i].t_end)
        assert truth.n_actions == len(mine) > i + 3
        assert truth.expected_surprise == {"tilted": "rotation_change", "new_place": "unknown_area",
                                           "pushed": "mode_change", "faster": "acceleration_change"}[kind]


def test_tilted_is_tilted_beyond_the_rotation_threshold_from_the_change_on():
    log = _ideal("tilted")
    threshold = get_preset("default").orientation.tilt_deadband_deg
    traj = log.recording.bodies[log.truth.object].trajectory
    peaks = []
    for t, _, q in _held(log, log.truth.object):
        rest = traj.orientation[np.searchsorted(traj.t, t[0]) - 1]
        peaks.append(_tilt_deg(q, rest).max())
    peaks = np.array(peaks)
    assert np.all(peaks[AT:] > threshold + 5.0), peaks
    assert np.all(peaks[:AT] < threshold - 5.0), peaks  # the habit: carried upright
    mine = [a for a in log.actions if a.object == log.truth.object]
    assert [a.rotation for a in mine] == [False] * AT + [True] * (len(mine) - AT)
    assert all(a.mode == "lift" for a in mine)


def test_new_place_is_on_the_floor_outside_every_surface_and_used_again():
    log = _ideal("new_place")
    name = log.truth.object
    traj = log.recording.bodies[name].trajectory
    mine = [a for a in log.actions if a.object == name]
    ends = []
    for a in mine:
        after = np.searchsorted(traj.t, a.t_end + 0.3)  # rest after the release
        ends.append(traj.position[after])
    ends = np.array(ends)

    def off_surfaces(p):
        return all(np.any(np.abs(p[:2] - s.center[:2]) > s.size / 2) or p[2] < s.center[2] - 0.4
                   for s in log.scene.surfaces)

    on_floor = np.array([off_surfaces(p) and p[2] < 0.3 for p in ends])
    assert not on_floor[:AT].any()
    assert on_floor[AT] and [a.end_place for a in mine[AT:]][::2] == [FLOOR_PLACE] * len(mine[AT::2])
    assert on_floor[AT::2].all() and not on_floor[AT + 1::2].any()  # to the floor and back
    floor = ends[AT::2]
    assert np.ptp(floor[:, :2], axis=0).max() < 0.06  # the same place each time


def test_pushed_is_never_lifted_from_the_change_on():
    log = _ideal("pushed")
    i = log.truth.index
    lift = np.array([p[:, 2].max() - p[0, 2] for _, p, _ in _held(log, log.truth.object)])
    assert np.all(lift[i:] < 0.005), lift
    assert np.all(lift[:i] > 0.015), lift  # the habit: lifted
    mine = [a for a in log.actions if a.object == log.truth.object]
    assert [a.mode for a in mine] == ["lift"] * i + ["push"] * (len(mine) - i)


def test_faster_has_a_much_higher_peak_acceleration():
    log = changed_log(3, Change("faster", OBJECT, AT), PLAIN, n_objects=N_OBJECTS, duration_s=300.0,
                      ideal=True)
    peaks = np.array([_peak_acceleration(t, p) for t, p, _ in _held(log, log.truth.object)])
    rec, actions = continuous_log(3, N_OBJECTS, 300.0, 50.0, True, False, ideal=True,
                                  hook=_ChangeHook(3, Change("faster", OBJECT, 10_000)))
    usual = np.array([_peak_acceleration(t, p) for t, p, _ in  # the same object at its usual pace
                      _held(SimpleNamespace(recording=rec, actions=actions), log.truth.object)])
    assert np.median(peaks[AT:]) > 2.0 * np.median(usual[AT:]), (peaks, usual)
    assert np.array_equal(peaks[:AT], usual[:AT])
    mine = [a for a in log.actions if a.object == log.truth.object]
    assert not any(a.rotation or a.mode == "push" for a in mine)
    durations = np.array([a.t_end - a.t_start for a in mine])
    assert durations[AT:].mean() < 0.75 * durations[:AT].mean()


@pytest.mark.parametrize("kind", CHANGE_KINDS)
def test_nothing_changes_before_the_change(kind):
    changed, habit = _ideal(kind), _habit(kind)
    t_change = changed.truth.t_start
    _, true_habit = habit
    assert [a for a in changed.actions if a.t_start < t_change] == \
        [a for a in true_habit if a.t_start < t_change]
    for name, body in changed.recording.bodies.items():
        ref = habit[0].bodies[name].trajectory
        k = body.trajectory.t < t_change - 1.0
        assert np.array_equal(body.trajectory.position[k], ref.position[:k.sum()])
        assert np.array_equal(body.trajectory.orientation[k], ref.orientation[:k.sum()])


def test_nothing_changes_before_the_change_on_a_rig_with_a_sensor():
    change = Change("pushed", 0, 4)
    a = changed_log(5, change, "vision", n_objects=3, duration_s=120.0)
    b_rec, b_truth = continuous_log(5, 3, 120.0, 30.0, True, False, rig=KITCHEN_RIG, sensor="vision",
                                    hook=_ChangeHook(5, Change("pushed", 0, 10_000)))
    t_change = a.truth.t_start
    assert [x for x in a.actions if x.t_start < t_change] == [x for x in b_truth if x.t_start < t_change]
    assert any(x.events for x in a.actions if x.t_start < t_change)  # the rig did act before the change


def test_without_a_change_the_log_is_the_plain_continuous_log():
    log = changed_log(7, None, "offset-hands", n_objects=2, duration_s=60.0)
    rec, truth = continuous_log(7, 2, 60.0, 50.0, False, True, rig=KITCHEN_RIG)
    assert log.truth is None and log.actions == truth
    for name, body in rec.bodies.items():
        assert np.array_equal(log.recording.bodies[name].trajectory.position, body.trajectory.position)


class _IdentityHook:
    def choose(self, obj, index, place, own_places, choice):
        return choice

    def spot(self, obj, place):
        raise AssertionError("no new place")

    def duration(self, obj, index, duration):
        return duration


def test_a_hook_that_changes_nothing_leaves_every_array_as_it_was():
    plain, truth = continuous_log(11, 3, 90.0, 50.0, True, True, rig=KITCHEN_RIG)
    hooked, truth_h = continuous_log(11, 3, 90.0, 50.0, True, True, rig=KITCHEN_RIG, hook=_IdentityHook())
    assert truth == truth_h
    for name, body in plain.bodies.items():
        other = hooked.bodies[name]
        assert np.array_equal(body.trajectory.t, other.trajectory.t)
        assert np.array_equal(body.trajectory.position, other.trajectory.position)
        assert np.array_equal(body.trajectory.orientation, other.trajectory.orientation)


def test_same_seed_same_output_and_another_seed_another():
    change = Change("tilted", 0, 3)
    a = changed_log(21, change, "tracking", n_objects=2, duration_s=80.0)
    b = changed_log(21, change, "tracking", n_objects=2, duration_s=80.0)
    c = changed_log(22, change, "tracking", n_objects=2, duration_s=80.0)
    assert a.truth == b.truth and a.actions == b.actions
    for name, body in a.recording.bodies.items():
        assert np.array_equal(body.trajectory.position, b.recording.bodies[name].trajectory.position)
        assert np.array_equal(body.trajectory.orientation, b.recording.bodies[name].trajectory.orientation)
    assert a.actions != c.actions


def test_draw_change_is_seeded_and_after_the_warm_up():
    drawn = [draw_change(s, k) for s in range(20) for k in CHANGE_KINDS]
    assert drawn == [draw_change(s, k) for s in range(20) for k in CHANGE_KINDS]
    assert all(12 <= c.at < 16 and 0 <= c.object < 4 for c in drawn)
    assert len({c.object for c in drawn}) == 4


def test_bad_changes_are_refused():
    with pytest.raises(ConfigurationError, match="kind"):
        Change("dropped", 0, 3)
    with pytest.raises(ConfigurationError, match="index"):
        Change("tilted", 0, 0)
    with pytest.raises(ConfigurationError, match="objects"):
        changed_log(1, Change("tilted", 5, 3), PLAIN, n_objects=2, duration_s=30.0)
    with pytest.raises(ConfigurationError, match="none is action"):
        changed_log(1, Change("tilted", 0, 50), PLAIN, n_objects=2, duration_s=30.0)
    with pytest.raises(ConfigurationError, match="variant"):
        changed_log(1, None, "sonar")


def test_written_stream_reads_back_with_its_scene_and_truth(tmp_path):
    from integration.readers import read_recording
    from integration.scene_file import load_scene

    log = changed_log(4, Change("new_place", 0, 3), "offset-hands", n_objects=2, duration_s=90.0)
    csv_path, scene_path, truth_path = write_changed_log(log, tmp_path)
    assert csv_path.name == "offset-hands-seed4-new_place.csv"
    header = csv_path.read_text().splitlines()[0]
    assert "grasped" not in header  # the variant has no grasp column
    rec = read_recording(csv_path)
    assert set(rec.bodies) == set(log.recording.bodies)
    scene = load_scene(scene_path)
    assert [s.name for s in scene.surfaces] == ["table", "shelf"] and scene.hands == ("HandRight", "HandLeft")
    truth = json.loads(truth_path.read_text())
    assert truth["change"]["index"] == 3 and truth["change"]["t_start"] == log.truth.t_start
    assert [a["end_place"] for a in truth["actions"]] == [a.end_place for a in log.actions]


def test_variants_cover_both_sensors_and_the_segmentation_cases():
    v = VARIANTS
    assert v["tracking"].with_grasp_flag and v["vision"].sensor == "vision" and v["vision"].rate_hz == 30.0
    assert not v["offset-hands"].with_grasp_flag and v["offset-hands"].rig.hand_marker_distance_m == (0.12, 0.30)
    assert not v["no-grasp"].with_grasp_flag and not v["no-grasp"].with_hands


# --- scoring on hand-made action lines --------------------------------------------------------

def _gt(obj: str, t0: float) -> GroundTruthAction:
    return GroundTruthAction(obj, t0, t0 + 5.0, "a", "b", "lift", "constrained", False)


def _line(obj: str, t0: float, surprises=(), hypotheses=()) -> dict:
    return {"object": obj, "t_start": t0 + 0.2, "t_end": t0 + 4.9, "surprises": list(surprises),
            "hypotheses": list(hypotheses)}


def _s(kind: str, hyp: str | None = "H1", score: float = 9.0) -> dict:
    return {"kind": kind, "score": score, "expected": {}, "observed": True, "hypothesis": hyp}


def _h(status: str, prop: str = "rotation", kind: str = "state_change", frm: str = "filled",
       to: str = "empty", hid: str = "H1") -> dict:
    return {"id": hid, "object": "cup-1", "kind": kind, "from": frm, "to": to, "status": status,
            "revision": None, "property": prop}


def _stream(n: int = 16):
    """cup-1 and vase-2 each with ``n`` true actions 10 s apart; times of cup-1's."""
    actions = [_gt(o, 10.0 * i + (0.0 if o == "cup-1" else 5.5)) for i in range(n) for o in ("cup-1", "vase-2")]
    return actions, [10.0 * i for i in range(n)]


def _truth(kind: str, index: int, times) -> ChangeTruth:
    return ChangeTruth(kind, "cup-1", "cup", "handle", index, times[index], times[index] + 5.0,
                       {"tilted": "rotation_change", "new_place": "unknown_area", "pushed": "mode_change",
                        "faster": "acceleration_change"}[kind], len(times))


def test_true_indices_pick_the_most_overlapping_true_action_of_the_same_object():
    actions, times = _stream(4)
    lines = [_line("cup-1", times[2]), _line("vase-2", times[2]),  # vase-2's action 1 starts at 25.5
             {"object": "cup-1", "t_start": 200.0, "t_end": 201.0}]
    assert true_indices(lines, actions) == [2, 1, None]


def test_false_surprises_skip_the_warm_up_and_the_change():
    actions, times = _stream(16)
    truth = _truth("tilted", 12, times)
    lines = []
    for i, t in enumerate(times):
        lines.append(_line("cup-1", t, [_s("rotation_change")] if i in (3, 11, 12, 13) else ()))
        lines.append(_line("vase-2", t + 5.5, [_s("acceleration_change"), _s("path_change")]
                           if i in (9, 10) else (), [_h("confirmed")] if i == 10 else ()))
    fs = false_surprises(lines, actions, truth)
    # cup-1: actions 10, 11 judged (12.. changed); vase-2: actions 10..15 judged
    assert fs.n_actions == 2 + 6 and fs.n_surprises == 1 + 2 and fs.n_confirmed == 1
    assert fs.by_kind == Counter({"rotation_change": 1, "acceleration_change": 1, "path_change": 1})
    assert fs.by_object == Counter({"cup-1": 1, "vase-2": 2})
    assert fs.per_100 == pytest.approx(100 * 3 / 8)
    no_change = false_surprises(lines, actions, None)
    assert no_change.n_actions == 12 and no_change.by_kind["rotation_change"] == 3


def test_a_late_surprise_and_its_confirmation_are_counted_in_actions_of_the_object():
    actions, times = _stream(18)
    truth = _truth("tilted", 12, times)
    lines = [_line("cup-1", t) for t in times[:12]]
    lines += [_line("cup-1", times[12], [_s("acceleration_change", "H7")]),
              _line("vase-2", times[12] + 5.5, [_s("rotation_change", "H2")], [_h("confirmed", hid="H2")]),
              _line("cup-1", times[13], [_s("rotation_change", "H3")], [_h("open", hid="H3")]),
              _line("cup-1", times[14], [], [_h("confirmed", hid="H3")]),
              _line("cup-1", times[15])]
    d = score_change(lines, actions, truth, explaining=("empty",))
    assert d.detected and d.delay == 1 and d.hypothesis == "H3" and d.score == 9.0
    assert d.confirmed_delay == 2 and d.confirmed_within(3) and not d.confirmed_within(1)
    assert d.right_property and d.right_state and d.right
    assert d.other_kinds == Counter({"acceleration_change": 1})


def test_unknown_area_counts_only_at_the_changed_action():
    actions, times = _stream(16)
    truth = _truth("new_place", 12, times)
    late = [_line("cup-1", t) for t in times[:13]] + [_line("cup-1", times[13], [_s("unknown_area")])]
    assert not score_change(late, actions, truth).detected
    on_time = [_line("cup-1", t) for t in times[:12]] + [_line("cup-1", times[12], [_s("unknown_area")])]
    d = score_change(on_time, actions, truth)
    assert d.detected and d.delay == 0 and d.confirmed is None and not d.right


def test_a_surprise_before_the_change_is_no_detection():
    actions, times = _stream(16)
    truth = _truth("pushed", 12, times)
    lines = [_line("cup-1", t, [_s("mode_change")] if i == 11 else ()) for i, t in enumerate(times)]
    assert not score_change(lines, actions, truth).detected


@pytest.mark.parametrize(("hyp", "right_state"), [
    (_h("confirmed", frm="filled", to="empty"), True),
    (_h("confirmed", kind="handling_change", frm="false", to="true"), False),
    (_h("confirmed", frm="empty", to="empty"), False),
    (_h("confirmed", prop="mode", frm="filled", to="empty"), True),
])
def test_the_right_hypothesis_needs_the_property_and_the_explaining_state(hyp, right_state):
    actions, times = _stream(16)
    truth = _truth("tilted", 12, times)
    lines = [_line("cup-1", t) for t in times[:12]]
    lines += [_line("cup-1", times[12], [_s("rotation_change")]), _line("cup-1", times[13], [], [hyp])]
    d = score_change(lines, actions, truth, explaining=("empty",))
    assert d.right_state is right_state
    assert d.right == (right_state and hyp["property"] == "rotation")
    without_state = score_change(lines, actions, truth)
    assert without_state.right_state is None and without_state.right == (hyp["property"] == "rotation")


def _states(*rows):
    return [SimpleNamespace(state=s, max_acceleration=a, allow_rotation=r, mode=m) for s, a, r, m in rows]


def test_explaining_states_from_the_atlas_parameters():
    cup = _states(("empty", 4.0, True, "lift"), ("filled", 1.5, False, "lift"))
    assert explaining_states("tilted", cup) == ("empty",)
    assert explaining_states("faster", cup) == ("empty",)
    assert explaining_states("pushed", cup) == ()
    assert explaining_states("new_place", cup) == ()
    box = _states(("empty", 6.0, True, "lift"), ("loaded", 2.0, False, "push"))
    assert explaining_states("pushed", box) == ("loaded",)
    jar = _states(("empty", 4.0, True, "lift"), ("filled", 2.5, True, "lift"))
    assert explaining_states("tilted", jar) == () and explaining_states("faster", jar) == ()
    assert explaining_states("tilted", _states(("idle", 8.0, True, "lift"))) == ()


def test_explaining_states_of_the_generated_objects_in_the_atlas():
    from atlas import default_atlas

    atlas = default_atlas()
    prior = atlas.registration_prior("cup", "handle")
    assert explaining_states("tilted", [prior, *prior.alternatives]) == ("empty",)
    spoon = atlas.registration_prior("spoon", "precision")
    assert set(explaining_states("faster", [spoon, *spoon.alternatives])) == {"clean", "dirty"}


def _bench():
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "bench" / "bench_surprise.py"
    spec = importlib.util.spec_from_file_location("bench_surprise", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_the_bench_overrides_surprise_parameters_by_name_and_type():
    from dataclasses import replace

    bench = _bench()
    params = get_preset("default").surprise
    out = bench.settings(params, ["rotation_bits=6", "enabled=false"], ["confirm_window=3,4"])
    assert list(out.values()) == [{"rotation_bits": 6.0, "enabled": False, "confirm_window": 3},
                                  {"rotation_bits": 6.0, "enabled": False, "confirm_window": 4}]
    assert all(isinstance(o["confirm_window"], int) for o in out.values())
    assert replace(params, **out[next(iter(out))]).rotation_bits == 6.0
    assert list(bench.settings(params, [], [])) == ["preset"]
    with pytest.raises(SystemExit, match="NAME=VALUE"):
        bench.settings(params, ["no_such_bits=3"], [])
    with pytest.raises(SystemExit, match="float"):
        bench.settings(params, ["rotation_bits=high"], [])
