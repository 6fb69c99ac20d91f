"""The pipeline as a library, end to end, against the generator's ground truth.

segment_recording -> extract_features / analyze_segments (packaged ``default``
rotation model) on continuous multi-object logs segmented three ways: by the
log's grasp flag, by tracked hands, and by the objects' own motion. Then the
project's acceptance goal: the paper's leave-one-out experiment on both
generated protocols (slow).

Expected values come from the generator (true actions, places, hold episodes)
or from the acceptance targets, never from the code under test.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass

import numpy as np
import pytest

from integration.demonstrations import (
    KITCHEN_RIG,
    GroundTruthAction,
    continuous_log,
    continuous_log_scene,
    tracking_protocol,
    vision_protocol,
)
from integration.experiment import labelled_actions
from knowledge.pipeline.analysis import Analysis, analyze_segments
from knowledge.pipeline.evaluation import leave_one_out
from knowledge.pipeline.extraction import extract_features
from knowledge.pipeline.presets import get_preset
from knowledge.records.action import ActionRecord
from knowledge.rotation.classifier import RotationClassifier
from knowledge.segmentation import segment_recording

SEEDS = (0, 1)
N_OBJECTS = 4
DURATION_S = 180.0
METHODS = ("grasped", "hands", "motion", "hands-rig")
#: ``hands-rig``: segmented by hands on a real rig's log (hand markers 12-30 cm off,
#: hand-overs, tool rests, dropouts: integration.demonstrations.rig.KITCHEN_RIG).
#: Share of the true actions whose property / Location Area must come out right.
MAJORITY = 0.9

@dataclass
class Log:
    """One generated log run through the pipeline."""

    seed: int
    truth: list[GroundTruthAction]
    holds: list[tuple[str, float, float]]  # (object, t_start, t_end) of held-in-place episodes
    analysis: Analysis

    @property
    def records(self) -> list[ActionRecord]:
        """With the areas of the final map (a later fusion renames an area learned early)."""
        return self.analysis.records_now()


def _holds(seed: int, truth, rig=None) -> list[tuple[str, float, float]]:
    """Held-in-place episodes: runs of the grasp flag that are no true action."""
    rec, _ = continuous_log(seed, N_OBJECTS, DURATION_S, with_grasp_flag=True, rig=rig)
    out = []
    for name, body in rec.bodies.items():
        flag = np.concatenate([[0], body.grasped.astype(int), [0]])
        starts = np.flatnonzero(np.diff(flag) == 1)
        stops = np.flatnonzero(np.diff(flag) == -1) - 1
        for i0, i1 in zip(starts, stops):
            t0, t1 = body.trajectory.t[i0], body.trajectory.t[i1]
            if not any(a.object == name and a.t_start < t1 and a.t_end > t0 for a in truth):
                out.append((name, float(t0), float(t1)))
    return out


@pytest.fixture(scope="module")
def model():
    return RotationClassifier.load_packaged("default")


@pytest.fixture(scope="module", params=METHODS)
def logs(request, model) -> list[Log]:
    """The logs of every seed, segmented by one method."""
    method = request.param
    rig = KITCHEN_RIG if method == "hands-rig" else None
    method = "hands" if rig is not None else method
    preset = get_preset("default")
    out = []
    for seed in SEEDS:
        rec, truth = continuous_log(seed, N_OBJECTS, DURATION_S,
                                    with_grasp_flag=method == "grasped",
                                    with_hands=method == "hands", rig=rig)
        scene = continuous_log_scene(N_OBJECTS, with_hands=method == "hands")
        segments = segment_recording(rec, scene, preset.segmentation)
        assert {s.method for s in segments} == {method}
        analysis = analyze_segments(segments, preset, model, scene)
        out.append(Log(seed, truth, _holds(seed, truth, rig), analysis))
    return out


def _overlap(a_start, a_end, b_start, b_end) -> float:
    return min(a_end, b_end) - max(a_start, b_start)


def _found(log: Log, gt: GroundTruthAction) -> list[ActionRecord]:
    return [r for r in log.records if r.object == gt.object
            and _overlap(r.t_start, r.t_end, gt.t_start, gt.t_end) > 0]


def _best(log: Log, gt: GroundTruthAction) -> ActionRecord | None:
    found = _found(log, gt)
    return max(found, key=lambda r: _overlap(r.t_start, r.t_end, gt.t_start, gt.t_end),
               default=None)


def _pairs(logs: list[Log]):
    for log in logs:
        for gt in log.truth:
            r = _best(log, gt)
            if r is not None:
                yield gt, r


def _method(request) -> str:
    method = request.node.callspec.params["logs"]
    return "hands" if method == "hands-rig" else method


# --------------------------------------------------------------------------- segmentation
def test_every_true_action_is_found(logs, request):
    method = _method(request)
    slack = 0.1 if method == "grasped" else 0.5
    for log in logs:
        assert len(log.truth) >= 20
        for gt in log.truth:
            r = _best(log, gt)
            assert r is not None, f"seed {log.seed}: {gt} not found"
            if method == "grasped":  # grasp and release, as the flag says
                assert r.t_start == pytest.approx(gt.t_start, abs=slack)
                assert r.t_end == pytest.approx(gt.t_end, abs=slack)
            else:  # from when the object starts moving to when it stops: inside the grasp
                assert gt.t_start - slack <= r.t_start and r.t_end <= gt.t_end + slack


@pytest.mark.parametrize("logs", [
    "grasped",
    "hands",
    "motion",
    "hands-rig",
], indirect=True)
def test_every_true_action_is_found_once_and_whole(logs):
    for log in logs:
        for gt in log.truth:
            found = _found(log, gt)
            assert len(found) == 1, f"seed {log.seed}: {gt} found as {len(found)} actions"
            covered = _overlap(found[0].t_start, found[0].t_end, gt.t_start, gt.t_end)
            assert covered >= 0.5 * (gt.t_end - gt.t_start)


def test_only_true_actions_are_found(logs):
    """Every found action is mostly inside a true one; held-in-place episodes are not actions."""
    for log in logs:
        for r in log.records:
            inside = max((_overlap(r.t_start, r.t_end, gt.t_start, gt.t_end)
                          for gt in log.truth if gt.object == r.object), default=0.0)
            assert inside >= 0.5 * (r.t_end - r.t_start), f"seed {log.seed}: {r} is no true action"


def test_held_in_place_episodes_are_not_actions(logs):
    holds = [h for log in logs for h in log.holds]
    assert holds, "the generated logs must hold some objects in place"
    for log in logs:
        for obj, t0, t1 in log.holds:
            hit = [r for r in log.records if r.object == obj and _overlap(r.t_start, r.t_end, t0, t1) > 0.2]
            assert not hit, f"seed {log.seed}: holding {obj} {t0:.2f}..{t1:.2f} s found as {hit}"


# --------------------------------------------------------------------------- properties
@pytest.mark.parametrize("prop", ["mode", "path", "rotation"])
def test_properties_agree_with_the_truth(logs, prop):
    pairs = list(_pairs(logs))
    assert len(pairs) >= 40
    agree = [getattr(gt, prop) == getattr(r, prop) for gt, r in pairs]
    rate = float(np.mean(agree))
    assert rate >= MAJORITY, f"{prop}: {rate:.3f} of {len(pairs)} agree"
    # each value the truth has must be found at least once (not a constant answer)
    for value in {getattr(gt, prop) for gt, _ in pairs}:
        assert any(getattr(r, prop) == value and getattr(gt, prop) == value for gt, r in pairs)


def test_arbitrary_movements_between_two_places_are_arbitrary():
    """Issue 8.2: an arbitrary movement that ends at another place is arbitrary (the ``wander``
    test), and the constrained movements of the same logs stay constrained."""
    preset = get_preset("default")
    hits, false = [], []
    for seed in range(4):
        rec, truth = continuous_log(seed, N_OBJECTS, DURATION_S)
        scene = continuous_log_scene(N_OBJECTS)
        segments = segment_recording(rec, scene, preset.segmentation)
        for gt in truth:
            (seg,) = [s for s in segments if s.object == gt.object
                      and _overlap(s.t_start, s.t_end, gt.t_start, gt.t_end) > 0]
            arbitrary = extract_features(seg, preset, scene).path.path == "arbitrary"
            if gt.path == "constrained":
                false.append(arbitrary)
            elif gt.start_place != gt.end_place:
                hits.append(arbitrary)
    assert len(hits) >= 5 and len(false) >= 80
    assert np.mean(hits) >= 0.95, f"{sum(hits)} of {len(hits)} found"
    assert np.mean(false) <= 0.03, f"{sum(false)} of {len(false)} constrained called arbitrary"


# --------------------------------------------------------------------------- knowledge
def test_location_areas_follow_the_true_places(logs):
    for log in logs:
        by_place: dict[str, list] = defaultdict(list)
        for gt in log.truth:
            r = _best(log, gt)
            by_place[gt.start_place].append(r.start_area)
            by_place[gt.end_place].append(r.end_area)
        majority = {place: Counter(areas).most_common(1)[0] for place, areas in by_place.items()}
        agree = sum(n for _, n in majority.values())
        total = sum(len(v) for v in by_place.values())
        assert agree >= MAJORITY * total, f"seed {log.seed}: {agree}/{total} {dict(by_place)}"
        assert all(area is not None for area, _ in majority.values())
        # distinct places (>= 0.4 m apart) are distinct areas
        areas = [area for area, _ in majority.values()]
        assert len(set(areas)) == len(areas), majority


def test_functionality_map_counts_every_assigned_action(logs):
    for log in logs:
        g = log.analysis.graph
        both = [r for r in log.records if r.start_area is not None and r.end_area is not None]
        assert len(both) >= MAJORITY * len(log.records)
        assert sum(d["count"] for _, _, d in g.edges(data=True)) == len(both)
        per_edge = Counter((r.object, r.start_area, r.end_area) for r in both)
        got = Counter()
        for u, v, d in g.edges(data=True):
            got[(d["object"], u, v)] += d["count"]
        assert got == per_edge
        assert {r.start_area for r in both} | {r.end_area for r in both} <= set(g.nodes)


def test_object_containers_per_object(logs):
    scene = continuous_log_scene(N_OBJECTS)
    for log in logs:
        containers = log.analysis.containers
        counts = Counter(r.object for r in log.records)
        assert set(containers) == {gt.object for gt in log.truth} == set(counts)
        for name, c in containers.items():
            d = c.to_dict()
            assert d["class"] == scene.objects[name].class_name
            # every action counted once: in the container of its state, another state's, or
            # held by an open hypothesis
            assert log.analysis.knowledge.actions_of(name) == counts[name] >= d["n_actions"]
            assert d["max_acceleration"] > 0


# --------------------------------------------------------------------------- acceptance
@pytest.mark.slow
@pytest.mark.parametrize("protocol", [tracking_protocol, vision_protocol],
                         ids=["tracking", "vision"])
def test_acceptance_leave_one_out(protocol):
    preset = get_preset("default")
    p = protocol(0)
    result = leave_one_out(labelled_actions(p, preset), preset, p.name)
    scores = result.scores
    n = len(p.demonstrations)
    assert scores["rotation"].n == n
    figures = {k: round(s.accuracy, 3) for k, s in scores.items()}
    for prop in ("rotation", "pushed", "arbitrary"):
        assert scores[prop].accuracy >= 0.97, figures
    assert scores["location_area"].n == 2 * n
    assert scores["location_area"].accuracy >= 0.99, figures
