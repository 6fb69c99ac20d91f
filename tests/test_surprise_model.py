"""The hierarchical parts of the expectation: where an object could have been pushed, objects
handled their own way, and peak accelerations per path shape (knowledge/surprise, knowledge/maps)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from atlas import default_atlas
from knowledge.maps.object_container import ObjectContainer, is_level, level_count
from knowledge.maps.scene_knowledge import SceneKnowledge
from knowledge.pipeline.learning import register_object
from knowledge.pipeline.presets import get_preset
from knowledge.records.action import ActionRecord
from knowledge.surprise import predictive as pred

TABLE = np.array([0.6, 0.0, 0.75])
TABLE_2 = np.array([0.6, 0.5, 0.75])
HIGH_SHELF = np.array([0.0, 0.0, 1.1])


def _action(i: int, start, end, *, obj="cup", mode="lift", path="constrained", acc=1.0,
            rng: np.random.Generator, spread: float = 0.15) -> ActionRecord:
    return ActionRecord(object=obj, class_name="cup", t_start=10.0 * i, t_end=10.0 * i + 3,
                        mode=mode, path=path, rotation=False,
                        max_acceleration=acc * float(np.exp(rng.normal(0, spread))), pickup_speed=0.2,
                        start_position=tuple(map(float, start)), end_position=tuple(map(float, end)),
                        grasp="medium_wrap")


def _scene(names=("cup",), params: pred.SurpriseParams | None = None) -> SceneKnowledge:
    preset = get_preset("default")
    k = SceneKnowledge("kitchen", preset if params is None else preset.with_changes(surprise=params))
    for name in names:
        register_object(k, name, "cup", "handle", default_atlas().registration_prior)
    return k


# ------------------------------------------------------------------ level
def test_only_an_action_along_one_surface_to_another_place_could_have_been_a_push():
    rng = np.random.default_rng(1)
    assert is_level(_action(0, TABLE, TABLE_2, rng=rng))
    assert not is_level(_action(0, TABLE, HIGH_SHELF, rng=rng))  # up to the shelf: lifted
    assert not is_level(_action(0, TABLE, TABLE + [0.03, 0.0, 0.0], rng=rng))  # put back where it was
    c = ObjectContainer("cup", "cup")
    c.add(replace(_action(0, TABLE, TABLE_2, rng=rng), start_area="LA1", end_area="LA2"))
    c.add(replace(_action(1, TABLE_2, HIGH_SHELF, rng=rng), start_area="LA2", end_area="LA3"))
    c.add(replace(_action(2, TABLE, TABLE_2, mode="push", rng=rng), start_area="LA1", end_area="LA2"))
    assert c.connections["LA1>LA2"]["level"] == 2 and c.connections["LA2>LA3"]["level"] == 0
    assert pred.mode_counts(c) == (1, 2)  # the trip to the shelf says nothing of pushes


def test_a_connection_recorded_before_level_was_kept_counts_every_action_as_pushable():
    rng = np.random.default_rng(2)
    c = ObjectContainer("cup", "cup")
    c.add(replace(_action(0, TABLE, HIGH_SHELF, rng=rng), start_area="LA1", end_area="LA3"))
    record = c.to_dict()
    record["connections"]["LA1>LA3"] = {"count": 4, "push": 1, "arbitrary": 0, "rotation": 0}
    old = ObjectContainer.from_dict(record)
    assert old.to_dict() == record  # loaded as stored
    assert level_count(old.connections["LA1>LA3"]) == 4 and pred.mode_counts(old) == (1, 4)
    assert old.connection_counts()[("LA1", "LA3")]["level"] == 4
    old.add(replace(_action(1, TABLE, HIGH_SHELF, rng=rng), start_area="LA1", end_area="LA3"))
    assert old.connections["LA1>LA3"] == {"count": 5, "push": 1, "arbitrary": 0, "rotation": 0, "level": 4}


def test_a_push_is_not_predicted_where_the_object_cannot_be_pushed():
    rng = np.random.default_rng(3)
    k = _scene()
    for i in range(10):
        a, b = (TABLE, HIGH_SHELF) if i % 2 == 0 else (HIGH_SHELF, TABLE)
        k.learn(_action(i, a, b, rng=rng))
    cup = k.container("cup")
    params = k.preset.surprise
    weights = pred.state_weights(cup, params)
    up = pred.push_probability(cup, None, weights, params, level=False)
    along = pred.push_probability(cup, None, weights, params, level=True)
    assert up == pytest.approx(0.5 / 11) and along > up  # ten lifts up to the shelf, none along the table


# ------------------------------------------------------------- own habit
def _kitchen(rng, cup_pushes: bool) -> SceneKnowledge:
    """Three jars pushed every fourth trip between two table places, and the cup on the same trips,
    never pushed (or pushed like the jars)."""
    names = ["jar0", "jar1", "jar2"]
    k = _scene(["cup", *names])
    i = 0
    for r in range(14):
        a, b = (TABLE, TABLE_2) if r % 2 == 0 else (TABLE_2, TABLE)
        for j, name in enumerate([*names, "cup"]):
            pushed = (r + j) % 4 == 0 and (name != "cup" or cup_pushes)
            k.learn(_action(i, a, b, obj=name, mode="push" if pushed else "lift", rng=rng))
            i += 1
    return k


def test_an_object_never_pushed_where_others_are_is_its_own_and_its_first_push_news():
    k = _kitchen(np.random.default_rng(4), cup_pushes=False)
    cup = k.container("cup")
    assert pred.mode_counts(cup) == (0, 14)
    scene = k.hypotheses._scene(k.containers)
    weights = pred.state_weights(cup, k.preset.surprise)
    alike = replace(k.preset.surprise, own_habit_weight=0.0)  # every object pushed like the others
    p_robust = pred.push_probability(cup, None, weights, k.preset.surprise, scene)
    p_alike = pred.push_probability(cup, None, weights, alike, scene)
    assert p_robust < 0.5 * p_alike
    assert -math.log2(p_robust) > 4.0 > -math.log2(p_alike)


def test_an_object_pushed_like_the_others_is_predicted_like_them():
    k = _kitchen(np.random.default_rng(5), cup_pushes=True)
    cup = k.container("cup")
    assert pred.mode_counts(cup)[0] >= 3
    scene = k.hypotheses._scene(k.containers)
    weights = pred.state_weights(cup, k.preset.surprise)
    alike = replace(k.preset.surprise, own_habit_weight=0.0)
    p_robust = pred.push_probability(cup, None, weights, k.preset.surprise, scene)
    p_alike = pred.push_probability(cup, None, weights, alike, scene)
    assert p_robust == pytest.approx(p_alike, rel=0.1) and p_robust > 0.15


def test_own_habit_weight_is_checked():
    with pytest.raises(Exception, match="own_habit_weight"):
        pred.SurpriseParams(own_habit_weight=1.0)


# ------------------------------------------------------------ path shapes
def _peaky_scene(rng, n: int = 24, arbitrary_factor: float = 1.6) -> SceneKnowledge:
    """Two objects, every third movement arbitrary and ``arbitrary_factor`` times as hard."""
    k = _scene(["cup", "jar"])
    for i in range(n):
        for name in ("cup", "jar"):
            a, b = (TABLE, HIGH_SHELF) if i % 2 == 0 else (HIGH_SHELF, TABLE)
            arbitrary = i % 3 == 2
            k.learn(_action(i, a, b, obj=name, path="arbitrary" if arbitrary else "constrained",
                            acc=arbitrary_factor if arbitrary else 1.0, spread=0.2, rng=rng))
    return k


def test_an_arbitrary_movement_is_expected_to_peak_higher_and_does_not_widen_a_carry():
    k = _peaky_scene(np.random.default_rng(6))
    scene = k.hypotheses._scene(k.containers)
    cup = k.container("cup")
    assert set(pred.path_groups(cup, "lift")) == {"constrained", "arbitrary"}
    offset = pred.path_offsets(scene, "lift")["arbitrary"]
    assert offset == pytest.approx(math.log(1.6), abs=0.15)
    carry = pred.peak_predictive(cup, k.preset.surprise, "lift", "constrained", scene)
    wild = pred.peak_predictive(cup, k.preset.surprise, "lift", "arbitrary", scene)
    mixed = pred.acceleration_predictive(cup, k.preset.surprise, "lift")
    assert wild.loc - carry.loc == pytest.approx(offset)
    assert abs(carry.loc) < 0.1 < mixed.loc  # the mode's mean is pulled up by the arbitrary ones
    assert carry.scale < 0.85 * mixed.scale


def test_a_run_of_arbitrary_movements_is_no_speed_up_but_a_run_of_fast_carries_is():
    rng = np.random.default_rng(7)
    k = _peaky_scene(rng, arbitrary_factor=2.0)
    wild = [k.learn(_action(100 + i, TABLE, HIGH_SHELF, path="arbitrary", acc=2.0, spread=0.0, rng=rng))
            for i in range(4)]
    assert not any(s.kind == "acceleration_change" for u in wild for s in u.surprises)
    # carries twice as hard in 1/sqrt(2) of the time (a faster transport is also a quicker one)
    fast = [k.learn(replace(r, t_end=r.t_start + 3.0 / math.sqrt(2.0)))
            for r in (_action(200 + i, TABLE, HIGH_SHELF, acc=2.0, spread=0.0, rng=rng) for i in range(4))]
    assert any(s.kind == "acceleration_change" for u in fast for s in u.surprises)


def test_path_moments_round_trip_and_an_older_record_keeps_its_peaks_in_the_mode():
    rng = np.random.default_rng(8)
    c = ObjectContainer("cup", "cup")
    for i in range(6):
        c.add(_action(i, TABLE, HIGH_SHELF, path="arbitrary" if i % 3 == 0 else "constrained", rng=rng))
    record = c.to_dict()
    assert ObjectContainer.from_dict(record).to_dict() == record
    assert sum(m[0] for m in pred.path_groups(c, "lift").values()) == 6
    old_record = {k: v for k, v in record.items() if k != "log_acceleration_by_path"}
    old = ObjectContainer.from_dict(old_record)
    groups = pred.path_groups(old, "lift")
    assert list(groups) == [None] and groups[None] == pytest.approx(c.log_acceleration_by_mode["lift"])
    old.add(_action(6, TABLE, HIGH_SHELF, rng=rng))  # the new action is known by its path
    groups = pred.path_groups(old, "lift")
    assert groups["constrained"][0] == 1 and groups[None][0] == pytest.approx(6)
    assert pred.RecentAction.from_dict({"mode": "lift", "x": 0.1, "mode_bits": 0.2}).path is None


# ------------------------------------------------------------ tilts in a scene
def _tilting_kitchen(rng, n: int = 10) -> SceneKnowledge:
    """Three jars tilted every third trip, and the cup on the same trips, never tilted."""
    names = ["jar0", "jar1", "jar2"]
    k = _scene(["cup", *names])
    i = 0
    for r in range(n):
        a, b = (TABLE, HIGH_SHELF) if r % 2 == 0 else (HIGH_SHELF, TABLE)
        for j, name in enumerate([*names, "cup"]):
            tilted = (r + j) % 3 == 0 and name != "cup"
            k.learn(replace(_action(i, a, b, obj=name, rng=rng), rotation=tilted))
            i += 1
    return k


def test_a_first_tilt_where_the_others_tilt_is_little_news_and_a_second_in_a_row_a_state_change():
    rng = np.random.default_rng(6)
    k = _tilting_kitchen(rng)
    cup = k.container("cup")
    assert cup.rotation_count == 0 and cup.n_actions == 10
    params = k.preset.surprise
    scene = k.hypotheses._scene(k.containers)
    weights = pred.state_weights(cup, params)
    alone = pred.rotation_probability(cup, weights, replace(params, own_rotation_weight=1.0), scene)
    robust = pred.rotation_probability(cup, weights, params, scene)
    assert robust > alone and -math.log2(alone) > params.rotation_bits > -math.log2(robust)
    a, b = (TABLE, HIGH_SHELF)
    first = k.learn(replace(_action(100, a, b, rng=rng), rotation=True))
    assert first.surprises == []
    second = k.learn(replace(_action(101, b, a, rng=rng), rotation=True))
    (s,) = second.surprises
    assert s.kind == "rotation_change" and s.score >= params.rotation_bits
    (h,) = second.hypotheses
    # opened by the run of two, so confirmed at once; named from the state before the run
    assert (h.kind, h.property, h.from_, h.to, h.status) == ("state_change", "rotation", "filled",
                                                             "empty", "confirmed")


def test_rotation_parameters_are_checked_and_older_recent_actions_load():
    with pytest.raises(Exception, match="own_rotation_weight"):
        pred.SurpriseParams(own_rotation_weight=0.0)
    with pytest.raises(Exception, match="rotation_run"):
        pred.SurpriseParams(rotation_run=3)
    r = pred.RecentAction.from_dict({"mode": "lift", "x": 0.1, "mode_bits": 0.2})
    assert not r.rotated and r.rotation_bits == 0.0
    r = pred.RecentAction("lift", 0.1, 0.2, "constrained", True, 4.5)
    assert pred.RecentAction.from_dict(r.to_dict()) == r


# ------------------------------------------------------------ durations
def _timed(i: int, rng: np.random.Generator, *, acc: float = 1.0, duration: float = 5.0,
           spread: float = 0.4, duration_spread: float = 0.25, rotation: bool = False,
           obj: str = "cup") -> ActionRecord:
    """A lifted trip between a table place and a high shelf, its peak and its time drawn log-normally."""
    a, b = (TABLE, HIGH_SHELF) if i % 2 == 0 else (HIGH_SHELF, TABLE)
    peak = acc * float(np.exp(rng.normal(0, spread)))
    t = duration * float(np.exp(rng.normal(0, duration_spread)))
    return ActionRecord(object=obj, class_name="cup", t_start=20.0 * i, t_end=20.0 * i + t, mode="lift",
                        path="constrained", rotation=rotation, max_acceleration=peak, pickup_speed=0.2,
                        start_position=tuple(map(float, a)), end_position=tuple(map(float, b)),
                        grasp="medium_wrap")


def test_people_s_variation_in_peak_and_time_is_no_faster_transport():
    """Sixty trips with people's spread of peaks (x1.5) and of times (x1.3): not one acceleration surprise."""
    rng = np.random.default_rng(31)
    k = _scene()
    updates = [k.learn(_timed(i, rng)) for i in range(60)]
    assert not any(s.kind == "acceleration_change" for u in updates for s in u.surprises)
    assert k.hypotheses.durations["cup"]["lift constrained upright"][0] == 60


def test_a_faster_transport_is_seen_in_its_times_too_but_one_hurried_trip_is_not():
    """x2.5 peaks in 1/sqrt(2.5) of the time, each about 2.3 of people's spreads in peak and 1.8 in
    time: the first such trip alone is no surprise, the second with it is, and its hypothesis is
    confirmed; the peaks alone (``use_duration`` off) see nothing in three trips. One hurried trip
    among ordinary ones confirms nothing."""
    def run(params=None):
        rng = np.random.default_rng(33)
        k = _scene(params=params)
        for i in range(16):
            k.learn(_timed(i, rng))
        return [k.learn(_timed(i, rng, acc=2.5, spread=0.0, duration=5.0 / math.sqrt(2.5), duration_spread=0.0))
                for i in range(16, 19)]

    fast = run()
    kinds = [[s.kind for s in u.surprises] for u in fast]
    assert "acceleration_change" not in kinds[0] and "acceleration_change" in kinds[1]
    hs = [h for u in fast for h in u.hypotheses if h.property == "acceleration"]
    assert hs and hs[-1].status == "confirmed" and (hs[-1].from_, hs[-1].to) == ("filled", "empty")
    blind = run(replace(get_preset("default").surprise, use_duration=False))
    assert not any(s.kind == "acceleration_change" for u in blind for s in u.surprises)
    rng = np.random.default_rng(33)
    k = _scene()
    for i in range(16):
        k.learn(_timed(i, rng))
    after = [k.learn(_timed(16, rng, acc=2.5, spread=0.0, duration=5.0 / math.sqrt(2.5), duration_spread=0.0))]
    after += [k.learn(_timed(i, rng)) for i in range(17, 22)]
    assert not any(h.status == "confirmed" for u in after for h in u.hypotheses)


def test_a_tilt_takes_longer_and_is_timed_apart():
    """Durations are kept per rotation: upright trips after slow tilted ones are not hurried."""
    rng = np.random.default_rng(34)
    k = _scene()
    for i in range(24):
        k.learn(_timed(i, rng, rotation=i % 3 == 0, duration=8.0 if i % 3 == 0 else 5.0))
    moments = k.hypotheses.durations["cup"]
    assert set(moments) == {"lift constrained upright", "lift constrained tilted"}
    assert math.exp(moments["lift constrained tilted"][1]) > 1.3 * math.exp(moments["lift constrained upright"][1])


def test_duration_state_round_trips_and_older_state_loads():
    rng = np.random.default_rng(35)
    k = _scene()
    for i in range(6):
        k.learn(_timed(i, rng))
    state = k.surprise_state()
    assert state["durations"]["cup"]["lift constrained upright"][0] == 6
    again = type(k.hypotheses).from_dict(state, k.preset.surprise)
    assert again.durations == k.hypotheses.durations and again.to_dict() == state
    old = {key: v for key, v in state.items() if key != "durations"}
    old["recent"] = {o: [{f: x for f, x in r.items() if f != "duration"} for r in rs]
                     for o, rs in state["recent"].items()}
    loaded = type(k.hypotheses).from_dict(old, k.preset.surprise)
    assert loaded.durations == {} and all(r.log_duration is None for r in loaded.recent["cup"])
    with pytest.raises(Exception, match="duration_correlation"):
        pred.SurpriseParams(duration_correlation=1.0)


# ------------------------------------------------------- robust moments
def _spreads(k: SceneKnowledge) -> tuple[float, float]:
    """The scales the next trip's peak and duration are judged by (ln units)."""
    h, p = k.hypotheses, k.preset.surprise
    peak = pred.peak_predictive(h.robust_view(k.containers["cup"]), p, "lift", "constrained",
                                h._scene(k.containers))
    duration = h.duration_expectation("cup").predictive("lift", "constrained", False, p)
    return peak.scale, duration.scale


def test_one_strongly_unusual_trip_does_not_widen_the_spread_that_hides_the_next():
    """A dawdle (2.4x the time: no surprise) is counted at most ``learn_clip`` scales out: the
    duration spread the next trips are judged by grows by under a fifth, not by 40 % or more as
    without the clip. The same for a knock's peak (x8, 6 of the predictive's scales, in the usual
    time) with ``peak_learn_clip`` 3 (off by default); the container counts the peak as it was."""
    def run(acc, duration, params=None):
        rng = np.random.default_rng(36)
        k = _scene(params=params)
        for i in range(20):
            k.learn(_timed(i, rng))
        before = _spreads(k)
        update = k.learn(_timed(20, rng, acc=acc, spread=0.0, duration=duration, duration_spread=0.0))
        assert not update.surprises
        return k, before, _spreads(k)

    plain_params = replace(get_preset("default").surprise, learn_clip=1e9)
    k, before, after = run(8.0, 5.0, replace(get_preset("default").surprise, peak_learn_clip=3.0))
    plain, plain_before, plain_after = run(8.0, 5.0, plain_params)
    assert before == pytest.approx(plain_before)
    assert after[0] < 1.2 * before[0] and plain_after[0] > 1.5 * plain_before[0]
    (mode, path, raw, counted), = k.hypotheses.clipped["cup"]
    assert (mode, path) == ("lift", "constrained") and raw == pytest.approx(math.log(8.0)) and counted < raw
    assert k.containers["cup"].log_acceleration == plain.containers["cup"].log_acceleration
    assert k.hypotheses.recent["cup"][-1].counted_x == pytest.approx(counted)
    assert "cup" not in run(8.0, 5.0)[0].hypotheses.clipped  # the peaks as they are, by default
    k, before, after = run(1.0, 12.0)
    _, plain_before, plain_after = run(1.0, 12.0, plain_params)
    assert after[1] < 1.2 * before[1] and plain_after[1] > 1.4 * plain_before[1]
    recent = k.hypotheses.recent["cup"][-1]
    assert recent.counted_d < recent.log_duration and recent.counted_peak is None


def test_ordinary_variation_still_learns_the_spread():
    """Sixty trips of people's spread (x1.5 peaks, x1.3 times): the robust spreads are the plain
    ones within a few per cent (a Normal sample rarely lies beyond three predictive scales)."""
    def run(params=None):
        rng = np.random.default_rng(37)
        k = _scene(params=params)
        for i in range(60):
            k.learn(_timed(i, rng))
        return k, _spreads(k)

    k, robust = run()
    _, plain = run(replace(get_preset("default").surprise, learn_clip=1e9))
    assert len(k.hypotheses.clipped.get("cup", [])) <= 2
    assert robust[0] == pytest.approx(plain[0], rel=0.05) and robust[1] == pytest.approx(plain[1], rel=0.05)
    assert robust[0] == pytest.approx(0.4, rel=0.3) and robust[1] == pytest.approx(0.25, rel=0.3)


def test_robust_state_round_trips_and_older_state_loads():
    rng = np.random.default_rng(36)
    k = _scene(params=replace(get_preset("default").surprise, peak_learn_clip=3.0))
    for i in range(20):
        k.learn(_timed(i, rng))
    k.learn(_timed(20, rng, acc=8.0, spread=0.0, duration=5.0, duration_spread=0.0))
    state = k.surprise_state()
    assert len(state["clipped"]["cup"]) == 1 and "counted_x" in state["recent"]["cup"][-1]
    again = type(k.hypotheses).from_dict(state, k.preset.surprise)
    assert again.clipped == k.hypotheses.clipped and again.recent == k.hypotheses.recent
    assert again.to_dict() == state
    old = {key: v for key, v in state.items() if key != "clipped"}
    old["recent"] = {o: [{f: x for f, x in r.items() if f not in ("counted_x", "counted_duration")} for r in rs]
                     for o, rs in state["recent"].items()}
    loaded = type(k.hypotheses).from_dict(old, k.preset.surprise)
    assert loaded.clipped == {} and all(r.counted_peak is None for r in loaded.recent["cup"])
    with pytest.raises(Exception, match="learn_clip"):
        pred.SurpriseParams(learn_clip=0.0)
    with pytest.raises(Exception, match="peak_learn_clip"):
        pred.SurpriseParams(peak_learn_clip=-1.0)


# ------------------------------------------------------- runs: what a run's evidence is worth
def _trip(i: int, path: str, peak: float, duration: float) -> ActionRecord:
    """A lifted trip from the table to the high shelf of the given path shape, peak (m/s^2) and time (s)."""
    return ActionRecord(object="cup", class_name="cup", t_start=20.0 * i, t_end=20.0 * i + duration, mode="lift",
                        path=path, rotation=False, max_acceleration=peak, pickup_speed=0.2,
                        start_position=tuple(map(float, TABLE)), end_position=tuple(map(float, HIGH_SHELF)),
                        grasp="medium_wrap")


def _hurried_pair(previous_path: str):
    """Eight constrained and eight arbitrary trips alike (peaks x1.35 either way, times x0.84 or x1.2),
    then a hurried trip of ``previous_path`` (2 m/s^2 in 3.5 s) and the action judged: a hurried
    constrained one. Returns the container, the duration moments, the recent action and the action."""
    from knowledge.maps.object_container import _welford

    c = ObjectContainer("cup", "cup")
    own: dict[str, pred.Moments] = {}

    def add(r: ActionRecord) -> None:
        c.add(r)
        key = pred.duration_key(r.mode, r.path, bool(r.rotation))
        own[key] = _welford(own.get(key, (0.0, 0.0, 0.0)), pred.log_duration(r))

    i = 0
    for path in ("constrained", "arbitrary"):
        for j in range(8):
            e = 0.3 if j % 2 else -0.3
            add(_trip(i, path, math.exp(e), 5.0 * math.exp(-0.6 * e)))
            i += 1
    before = _trip(i, previous_path, 2.0, 3.5)
    add(before)
    recent = [pred.RecentAction("lift", pred.log_peak(before), 0.1, previous_path, False, 0.1,
                                pred.log_duration(before))]
    return c, own, recent, _trip(i + 1, "constrained", 2.0, 3.5)


def _pair_score(previous_path: str, params: pred.SurpriseParams) -> pred.PropertyScore:
    c, own, recent, now = _hurried_pair(previous_path)
    return pred.acceleration_score(now, c, params, scene=[c], recent=recent,
                                   durations=pred.DurationExpectation(own, [own]))


def test_the_mean_errors_of_a_run_s_different_ways_of_moving_are_independent():
    """A run of a hurried arbitrary trip and a hurried constrained one: their durations are
    expected from two separate means (one per mode, path shape and rotation), whose errors are
    independent, so the sum's uncertainty is the two errors' added in variance, not their sum
    (which had counted them as one shared error: seed 703's faster cup, an arbitrary trip first,
    reached 6.4 bits over its first four changed trips, 6.8 so). Within one way of moving the
    error is shared, as before."""
    params = get_preset("default").surprise
    shared = replace(params, run_mean_by_key=False)
    mixed, mixed_shared = _pair_score("arbitrary", params), _pair_score("arbitrary", shared)
    assert mixed.expected.get("actions") == 2 and mixed.support == 2  # the pair is what is surprising
    assert mixed.score > mixed_shared.score + 0.15
    assert mixed.score >= params.acceleration_bits  # 7.2 bits, the shared error's 7.0
    same = _pair_score("constrained", params)
    assert same.score == pytest.approx(_pair_score("constrained", shared).score)


def test_nested_runs_tail_is_the_chance_that_any_run_reaches_the_deviate():
    """The runs of the last 1..R actions share their actions: under "nothing changed" the chance
    that any reaches a deviate is well below R times one run's (Bonferroni), about 2.9 times at
    7-9 bits for four runs (a seeded simulation of the partial sums agrees within a few per cent)."""
    rng = np.random.default_rng(41)
    sums = np.cumsum(rng.standard_normal((400_000, 4)), axis=1) / np.sqrt(np.arange(1, 5))
    for runs in (2, 3, 4):
        top = sums[:, :runs].max(axis=1)
        for z in (1.0, 2.0, 2.7):
            one = pred._normal_sf(z)
            tail = pred.nested_run_tail(z, runs)
            assert one < tail < runs * one
            assert tail == pytest.approx(float((top >= z).mean()), rel=0.04)
    p = 2.0 ** -8
    assert pred.run_multiplicity(p, 1) == p
    assert 2.8 < pred.run_multiplicity(p, 4) / p < 3.0
    assert 1.7 < pred.run_multiplicity(p, 2) / p < 1.85
    assert 0.4 < pred.run_multiplicity(0.4, 4) < 1.0 == pred.run_multiplicity(0.6, 4)  # at most certain


def test_a_run_s_score_is_corrected_for_the_nested_runs_looked_at():
    """With ``run_correction`` "nested" the score of the most surprising of R runs is ``-log2``
    of the nested runs' tail (:func:`run_multiplicity`), not of R times it (the default, Bonferroni);
    one action alone is as it is."""
    bonferroni = get_preset("default").surprise
    params = replace(bonferroni, run_correction="nested")
    assert bonferroni.run_correction == "bonferroni"  # measured on the tuning streams, not kept
    nested, bounded = _pair_score("arbitrary", params), _pair_score("arbitrary", bonferroni)
    p = 2.0 ** -bounded.score / 2  # two runs looked at: the action alone and the pair
    assert nested.score == pytest.approx(-math.log2(pred.run_multiplicity(p, 2)), abs=1e-9)
    assert nested.score - bounded.score == pytest.approx(1.0 - math.log2(pred.run_multiplicity(p, 2) / p))
    c, own, _, now = _hurried_pair("constrained")
    alone = [pred.acceleration_score(now, c, q, scene=[c], durations=pred.DurationExpectation(own, [own])).score
             for q in (params, bonferroni)]
    assert alone[0] == pytest.approx(alone[1])
    with pytest.raises(Exception, match="run_correction"):
        pred.SurpriseParams(run_correction="holm")
