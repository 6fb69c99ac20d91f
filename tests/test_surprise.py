"""The expectation before an action, surprise events, and hypotheses (knowledge/surprise)."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from scipy import special, stats

from atlas import default_atlas
from knowledge.errors import ConfigurationError
from knowledge.maps.scene_knowledge import SceneKnowledge
from knowledge.pipeline.learning import register_object
from knowledge.pipeline.presets import get_preset
from knowledge.records.action import ActionRecord
from knowledge.statistics import log_beta, regularized_beta, student_t_sf
from knowledge.surprise.predictive import (
    SurpriseParams,
    acceleration_predictive,
    mode_counts,
    push_probability,
    state_weights,
)

SHELF = np.array([0.0, 0.0, 0.75])
TABLE = np.array([0.6, 0.0, 0.75])
FLOOR = np.array([1.5, 1.2, 0.0])


def _action(i: int, start, end, *, obj="cup", rotation=False, mode="lift", acc=1.0,
            rng: np.random.Generator, spread: float = 0.15, duration: float = 3.0,
            duration_spread: float = 0.0) -> ActionRecord:
    """One trip; ``duration_spread`` > 0 draws its duration log-normally (after the rest)."""
    jitter = rng.normal(0, 0.01, 3) * [1, 1, 0]
    peak = acc * float(np.exp(rng.normal(0, spread)))
    if duration_spread > 0:
        duration *= float(np.exp(rng.normal(0, duration_spread)))
    return ActionRecord(object=obj, class_name="cup", t_start=10.0 * i, t_end=10.0 * i + duration,
                        mode=mode, path="constrained", rotation=rotation,
                        max_acceleration=peak, pickup_speed=0.2,
                        start_position=tuple(map(float, start + jitter)),
                        end_position=tuple(map(float, end - jitter)), grasp="medium_wrap")


def _scene(params: SurpriseParams | None = None) -> SceneKnowledge:
    preset = get_preset("default")
    if params is not None:
        preset = preset.with_changes(surprise=params)
    k = SceneKnowledge("kitchen", preset)
    register_object(k, "cup", "cup", "handle", default_atlas().registration_prior)
    return k


def _warm(k: SceneKnowledge, n: int, rng) -> list:
    """``n`` upright, gentle trips of the cup between shelf and table."""
    updates = []
    for i in range(n):
        a, b = (SHELF, TABLE) if i % 2 == 0 else (TABLE, SHELF)
        updates.append(k.learn(_action(i, a, b, rng=rng)))
    return updates


def _trip(k, i, rng, **kw):
    a, b = (SHELF, TABLE) if i % 2 == 0 else (TABLE, SHELF)
    return k.learn(_action(i, a, b, rng=rng, **kw))


# ----------------------------------------------------------------- statistics
@pytest.mark.parametrize("t,dof", [(0.0, 2.0), (0.7, 3.0), (2.5, 12.0), (-1.3, 5.0), (9.0, 40.0),
                                   (25.0, 2.5)])
def test_student_t_tail_matches_scipy(t, dof):
    assert student_t_sf(t, dof) == pytest.approx(stats.t.sf(t, dof), rel=1e-9, abs=1e-300)


@pytest.mark.parametrize("a,b,x", [(0.5, 0.5, 0.3), (2.0, 3.0, 0.9), (0.15, 12.85, 0.01),
                                   (30.0, 2.0, 0.95)])
def test_incomplete_beta_matches_scipy(a, b, x):
    assert regularized_beta(a, b, x) == pytest.approx(special.betainc(a, b, x), rel=1e-9)
    assert log_beta(a, b) == pytest.approx(special.betaln(a, b), rel=1e-12)


def test_acceleration_predictive_narrows_with_evidence():
    k = _scene()
    rng = np.random.default_rng(0)
    _warm(k, 2, rng)
    wide = acceleration_predictive(k.container("cup"), k.preset.surprise)
    _warm(k, 20, rng)
    narrow = acceleration_predictive(k.container("cup"), k.preset.surprise)
    assert narrow.scale < wide.scale and narrow.dof > wide.dof
    # centred on the observed peaks (about 1 m/s^2, ln = 0)
    assert abs(narrow.loc) < 0.15


def test_parameters_are_checked():
    with pytest.raises(ConfigurationError, match="rotation_bits"):
        SurpriseParams(rotation_bits=0.0)
    with pytest.raises(ConfigurationError, match="confirm_support"):
        SurpriseParams(confirm_support=4, confirm_window=3)


# ------------------------------------------------------------------- surprises
def test_ordinary_trips_raise_no_surprise():
    rng = np.random.default_rng(1)
    k = _scene()
    updates = _warm(k, 40, rng)
    assert [u.surprises for u in updates] == [[]] * 40
    assert not k.hypotheses.open


def test_thin_evidence_gives_no_surprise():
    """Two upright trips say little: a tilt on the third is not a surprise yet."""
    rng = np.random.default_rng(2)
    k = _scene()
    _warm(k, 2, rng)
    u = _trip(k, 2, rng, rotation=True)
    assert u.surprises == []


def test_a_cup_always_upright_then_tilted_supports_filled_to_empty():
    rng = np.random.default_rng(3)
    k = _scene()
    _warm(k, 12, rng)
    assert k.container("cup").state == "empty"  # the Atlas default state of a cup
    first = _trip(k, 12, rng, rotation=True)
    kinds = [s.kind for s in first.surprises]
    assert kinds == ["rotation_change"]
    s = first.surprises[0]
    assert s.score >= k.preset.surprise.rotation_bits
    assert s.expected["true"] < 0.05 and s.observed is True
    (h,) = first.hypotheses
    # the evidence (never tilted) is explained by "filled", the tilt by "empty"
    assert (h.kind, h.property, h.from_, h.to, h.status) == ("state_change", "rotation", "filled",
                                                             "empty", "open")
    assert s.hypothesis == h.id
    assert k.container("cup").n_actions == 12  # held by the hypothesis meanwhile
    second = _trip(k, 13, rng, rotation=True)
    (h2,) = second.hypotheses
    assert h2.id == h.id and h2.status == "confirmed"
    cup = k.container("cup")
    assert cup.state == "empty" and cup.n_actions == 2 and cup.rotation_count == 2
    assert cup.prior is not None and cup.prior.state == "empty" and cup.prior.allow_rotation
    kept = k.hypotheses.kept["cup"]["filled"]
    assert kept.n_actions == 12 and kept.rotation_count == 0
    assert k.actions_of("cup") == 14


def test_a_one_off_is_refuted_and_counted_where_it_belongs():
    rng = np.random.default_rng(4)
    k = _scene()
    _warm(k, 12, rng)
    opened = _trip(k, 12, rng, rotation=True)
    assert opened.hypotheses[0].status == "open"
    assert _trip(k, 13, rng).hypotheses == []  # one against: two supports still possible
    last = _trip(k, 14, rng)
    (h,) = last.hypotheses
    assert h.status == "refuted" and (h.support, h.against) == (1, 2)
    cup = k.container("cup")
    assert cup.n_actions == 15 and cup.rotation_count == 1 and cup.state == "empty"
    assert "cup" not in k.hypotheses.kept


def test_returning_to_a_state_returns_to_its_knowledge():
    """An empty cup may be carried upright: only a low threshold makes upright-again news."""
    rng = np.random.default_rng(5)
    k = _scene(SurpriseParams(rotation_bits=3.0))
    _warm(k, 12, rng)
    for i in range(12, 24):  # now tilted every time: confirmed at the second
        _trip(k, i, rng, rotation=True)
    assert k.container("cup").state == "empty"
    back = [_trip(k, i, rng) for i in range(24, 30)]  # upright again
    confirmed = [h for u in back for h in u.hypotheses if h.status == "confirmed"]
    assert [(h.from_, h.to) for h in confirmed] == [("empty", "filled")]
    cup = k.container("cup")
    assert cup.state == "filled"
    # the filled knowledge came back (12 upright trips), with the new upright trips on top
    assert cup.n_actions > 12 and cup.rotation_count == 0
    assert k.hypotheses.kept["cup"]["empty"].n_actions >= 10


def test_a_cup_on_the_floor_is_an_unknown_area_and_a_new_usual_target():
    rng = np.random.default_rng(6)
    k = _scene()
    _warm(k, 12, rng)
    u = k.learn(_action(12, SHELF, FLOOR, rng=rng))
    assert [s.kind for s in u.surprises] == ["unknown_area"]
    s = u.surprises[0]
    assert s.expected["new"] < 0.1 and s.score >= k.preset.surprise.unknown_area_bits
    (h,) = u.hypotheses
    floor = u.record.end_area
    assert (h.kind, h.to) == ("function_change", floor)
    assert h.from_ == "LA2"  # from the shelf it always went to the table
    k.learn(_action(13, FLOOR, SHELF, rng=rng))  # leaving the new place: neutral
    u = k.learn(_action(14, SHELF, FLOOR, rng=rng))
    (h,) = u.hypotheses
    assert h.status == "confirmed"
    assert k.container("cup").state == f"empty, target {floor}"


def test_a_nudge_at_the_new_place_is_no_second_trip_there_and_not_one_of_the_window():
    """On the floor the cup is nudged (floor to floor), then leaves and comes back: the nudge is
    not one of the three actions (the leaving is, neutral), the return confirms."""
    rng = np.random.default_rng(6)
    k = _scene()
    _warm(k, 12, rng)
    u = k.learn(_action(12, SHELF, FLOOR, rng=rng))
    (h,) = u.hypotheses
    nudge = k.learn(_action(13, FLOOR, FLOOR + [0.05, 0.0, 0.0], mode="push", rng=rng))
    assert nudge.hypotheses == []  # neither confirmed nor refuted
    assert k.hypotheses.open["cup"].seen == 1 and k.hypotheses.open["cup"].support == 1
    assert k.learn(_action(14, FLOOR, SHELF, rng=rng)).hypotheses == []
    (done,) = k.learn(_action(15, SHELF, FLOOR, rng=rng)).hypotheses
    assert (done.id, done.status, done.support) == (h.id, "confirmed", 2)


def test_pushed_instead_of_lifted_is_a_handling_change_for_a_cup():
    rng = np.random.default_rng(7)
    k = _scene()
    _warm(k, 12, rng)
    u = _trip(k, 12, rng, mode="push")
    assert [s.kind for s in u.surprises] == ["mode_change"]
    (h,) = u.hypotheses
    assert (h.kind, h.from_, h.to) == ("handling_change", "lift", "push")  # no cup state is pushed


def test_much_faster_supports_the_state_with_the_higher_limit():
    """Four times the usual peak in half the time: a much faster transport, a cup that is empty now
    (seen within three such trips)."""
    rng = np.random.default_rng(8)
    k = _scene()
    for i in range(15):
        _trip(k, i, rng, duration_spread=0.25)
    updates = [_trip(k, i, rng, acc=4.0, duration=1.5) for i in range(15, 18)]
    s = next(s for u in updates for s in u.surprises if s.kind == "acceleration_change")
    assert s.expected["median"] < 1.5 and s.expected["p95"] < s.observed
    hs = [h for u in updates for h in u.hypotheses]
    assert (hs[0].kind, hs[0].property, hs[0].from_, hs[0].to) == ("state_change", "acceleration", "filled",
                                                                  "empty")
    assert hs[-1].status == "confirmed" and hs[-1].id == hs[0].id


TABLE_2 = np.array([0.6, 0.5, 0.75])
HIGH_SHELF = np.array([0.0, 0.0, 1.1])


def _kitchen(rng, n_others: int = 3, n_rounds: int = 12, push_every=(4, 4, 4),
             cycle=((HIGH_SHELF, TABLE), (TABLE, HIGH_SHELF), (HIGH_SHELF, TABLE_2), (TABLE_2, HIGH_SHELF))
             ) -> SceneKnowledge:
    """The cup, lifted along ``cycle`` (by default to and from a shelf above the table, where it
    cannot be pushed), and ``n_others`` objects that people push now and then between two table
    places."""
    k = _scene()
    names = [f"jar{j}" for j in range(n_others)]
    for name in names:
        register_object(k, name, "cup", "handle", default_atlas().registration_prior)
    i = 0
    for r in range(n_rounds):
        for j, name in enumerate(names):
            a, b = (TABLE, TABLE_2) if r % 2 == 0 else (TABLE_2, TABLE)
            mode = "push" if (r + j) % push_every[j] == 0 else "lift"
            k.learn(_action(i, a, b, obj=name, mode=mode, rng=rng))
            i += 1
        k.learn(_action(i, *cycle[r % len(cycle)], rng=rng))
        i += 1
    return k


def test_a_first_push_where_people_push_is_no_surprise():
    """The scene's other objects are pushed a quarter of the time: the cup's first push is ordinary.

    The cup was only ever lifted to and from a shelf above the table, where it could not have
    been pushed: its twelve lifts say nothing of how often it is pushed on the table."""
    rng = np.random.default_rng(11)
    k = _kitchen(rng)
    cup = k.container("cup")
    assert cup.n_actions == 12 and mode_counts(cup) == (0, 0)
    params = k.preset.surprise
    weights = state_weights(cup, params)
    p_scene = push_probability(cup, None, weights, params, scene=list(k.containers.values()))
    p_alone = push_probability(cup, None, weights, params)
    assert p_scene > 3 * p_alone and -math.log2(p_scene) < 3.0
    u = k.learn(_action(1000, TABLE, TABLE_2, mode="push", rng=rng))  # a connection the cup never used
    assert u.surprises == []


def test_pushed_again_and_again_is_a_surprise_where_people_push():
    """A run of pushes of an object always lifted there is news where objects are pushed unlike each other."""
    rng = np.random.default_rng(12)
    k = _kitchen(rng, push_every=(2, 3, 6), cycle=((SHELF, TABLE), (TABLE, TABLE_2), (TABLE_2, SHELF)))
    updates = []
    for i in range(3):
        a, b = (TABLE, TABLE_2) if i % 2 == 0 else (TABLE_2, TABLE)
        updates.append(k.learn(_action(1000 + i, a, b, mode="push", rng=rng)))
        if updates[-1].hypotheses and updates[-1].hypotheses[-1].status == "confirmed":
            break
    assert updates[0].surprises == []
    s = next(s for s in updates[-1].surprises if s.kind == "mode_change")
    h = updates[-1].hypotheses[-1]
    assert (h.property, h.to, h.status) == ("mode", "push", "confirmed") and h.support >= 2
    assert s.hypothesis == h.id and len(updates) <= 3


def _peaks(k: SceneKnowledge, n: int, rng, start: int = 0, acc: float = 1.0, spread: float = 0.4,
           duration: float = 3.0, duration_spread: float = 0.25) -> list:
    return [_trip(k, i, rng, acc=acc, spread=spread, duration=duration, duration_spread=duration_spread)
            for i in range(start, start + n)]


def test_a_sustained_speed_up_is_a_surprise_within_three_actions():
    """Twice the peak in 1/sqrt(2) of the time is under two of people's spreads in peak and in
    duration: too little alone, plenty over two or three actions."""
    rng = np.random.default_rng(13)
    k = _scene()
    assert not any(u.surprises for u in _peaks(k, 20, rng))
    hurried = {"acc": 2.0, "spread": 0.0, "duration": 3.0 / math.sqrt(2.0), "duration_spread": 0.0}
    faster = _peaks(k, 3, rng, start=20, **hurried)
    one = SurpriseParams(sequence_actions=1)  # the same actions judged one by one
    k1 = _scene(one)
    _peaks(k1, 20, np.random.default_rng(13))
    alone = _peaks(k1, 3, rng, start=20, **hurried)
    assert not any(s.kind == "acceleration_change" for u in alone for s in u.surprises)
    kinds = [[s.kind for s in u.surprises] for u in faster]
    assert any("acceleration_change" in ks for ks in kinds)
    s = next(s for u in faster for s in u.surprises if s.kind == "acceleration_change")
    assert s.expected["actions"] >= 2 and s.score >= k.preset.surprise.acceleration_bits
    statuses = [h.status for u in faster for h in u.hypotheses if h.property == "acceleration"]
    assert "confirmed" in statuses


def test_one_extreme_peak_among_ordinary_ones_confirms_nothing():
    """A hurried grab (16 times the usual peak in a quarter of the time) is a surprise (past the Bonferroni
    factor of the four runs looked at), but the next ordinary actions refute what it suggested;
    a knock (the same peak in the usual time) is no faster transport at all."""
    rng = np.random.default_rng(14)
    k = _scene()
    _peaks(k, 20, rng)
    peak = _trip(k, 20, rng, acc=16.0, spread=0.0, duration=0.75)
    assert "acceleration_change" in [s.kind for s in peak.surprises]
    after = _peaks(k, 6, rng, start=21)
    hypotheses = [h for u in [peak, *after] for h in u.hypotheses]
    assert hypotheses and all(h.status != "confirmed" for h in hypotheses)
    assert hypotheses[-1].status == "refuted"
    # nor does the peak make the next ordinary actions look faster
    assert not any(s.kind == "acceleration_change" for u in after for s in u.surprises)
    knock = _trip(k, 27, rng, acc=16.0, spread=0.0, duration=3.0)
    assert "acceleration_change" not in [s.kind for s in knock.surprises]


def test_surprise_state_round_trips_and_learning_goes_on_identically():
    rng = np.random.default_rng(9)
    actions = [_action(i, *((SHELF, TABLE) if i % 2 == 0 else (TABLE, SHELF)), rng=rng,
                       rotation=i >= 12) for i in range(16)]
    whole = _scene()
    lines_whole = [whole.learn(a).record.to_json_dict() for a in actions]
    first = _scene()
    lines = [first.learn(a).record.to_json_dict() for a in actions[:13]]  # a hypothesis is open
    assert first.hypotheses.open
    resumed = SceneKnowledge.from_state(
        "kitchen", first.preset, areas_state=first.areas.to_dict(),
        acceleration_state=first.acceleration.to_dict(),
        containers=[c.to_dict() for c in first.containers.values()],
        edges=[d for _, _, d in first.graph.edges(data=True)], n_actions=first.n_actions,
        aliases=first.aliases, surprise_state=first.surprise_state())
    lines += [resumed.learn(a).record.to_json_dict() for a in actions[13:]]
    assert lines == lines_whole
    assert resumed.surprise_state() == whole.surprise_state()
    assert any(h["status"] == "confirmed" for line in lines for h in line["hypotheses"])


def test_disabled_surprise_judges_nothing():
    rng = np.random.default_rng(10)
    k = _scene(SurpriseParams(enabled=False))
    _warm(k, 12, rng)
    u = _trip(k, 12, rng, rotation=True)
    assert u.surprises == [] and u.hypotheses == []
    assert k.container("cup").n_actions == 13
    # the Atlas prior (empty: rotation allowed) counts 3 pseudo-actions with rotation
    assert math.isclose(k.container("cup").rotation_fraction, (1 + 3) / (13 + 3))


# ------------------------------------------- whole streams without a grasp column
@cache
def _learned_motion_stream(seed: int, kind: str | None):
    """A benchmark stream without grasp column or hands, learned as ``knowledge analyze`` learns it."""
    from integration.demonstrations.changes import changed_log, draw_change
    from knowledge.pipeline.analysis import learn_features
    from knowledge.pipeline.extraction import extract_features_batch
    from knowledge.rotation.classifier import RotationClassifier
    from knowledge.segmentation import segment_recording

    preset = get_preset("default")
    log = changed_log(seed, draw_change(seed, kind) if kind else None, "no-grasp")
    feats = extract_features_batch(segment_recording(log.recording, log.scene, preset.segmentation),
                                   preset, log.scene)
    features = [sorted(feats, key=lambda f: (f.segment.t_start, f.object))]
    analysis = learn_features(features, preset, RotationClassifier.load_packaged(preset.rotation_model),
                              log.scene, priors=default_atlas().registration_prior)
    return log, [r.to_json_dict() for r in analysis.records]


def test_motion_only_actions_held_still_in_mid_air_raise_no_unknown_area():
    """Tool rests (held still in mid-air 0.8-3 s) are one action each, not two ending between places."""
    from integration.demonstrations.change_scoring import false_surprises

    log, lines = _learned_motion_stream(100, None)
    rests = [a for a in log.actions if "tool-rest" in a.events]
    assert len(rests) >= 10
    one = [a for a in rests if sum(d["object"] == a.object and d["t_start"] < a.t_end
                                   and d["t_end"] > a.t_start for d in lines) == 1]
    assert len(one) >= 0.9 * len(rests)
    fs = false_surprises(lines, log.actions)
    assert fs.n_actions >= 40
    assert fs.by_kind["unknown_area"] == 0 and fs.per_100 < 1.0


def test_motion_only_the_cup_on_the_floor_is_still_an_unknown_area_at_the_very_action():
    from integration.demonstrations.change_scoring import score_change

    log, lines = _learned_motion_stream(100, "new_place")
    d = score_change(lines, log.actions, log.truth)
    assert d.detected and d.delay == 0
