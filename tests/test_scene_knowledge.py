"""Structural changes of Location Areas while learning: fusing and splitting, in memory and stored.

The action sequences are built so that the geometry forces the change (two
places drifting together; one area grown along a line whose points then gather
at both ends). Each test checks that no action is lost from the map (edge
counts add up), that the change is a revision of its own, and that the map
folded from the revisions equals the live map.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from knowledge.maps.export import to_node_link
from knowledge.maps.functionality_map import area_signatures, relabel_area
from knowledge.maps.scene_knowledge import SceneKnowledge
from knowledge.pipeline.presets import get_preset
from knowledge.records.action import ActionRecord
from knowledge.records.scene import Scene
from knowledge.trajectories.trajectory import Trajectory
from tests.test_online_areas import split_sequence
from working_memory.store import ObservedAction, WorkingMemory

FAR = np.array([2.0, 2.0, 0.8])


def drift_together(seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Actions between two places 0.3 m apart that drift towards each other."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(20):
        out.append((rng.normal([0.0, 0, 0.8], 0.01), rng.normal([0.3, 0, 0.8], 0.01)))
    for k in range(150):
        x = min(0.15, 0.002 * k)
        out.append((rng.normal([x, 0, 0.8], 0.01), rng.normal([0.3 - x, 0, 0.8], 0.01)))
    return out


def split_actions() -> list[tuple[np.ndarray, np.ndarray]]:
    """Actions from a far place to the points of :func:`split_sequence` (lifted to z = 0.8)."""
    return [(FAR, p + [0.0, 0.0, 0.8]) for p in split_sequence()]


def record(i: int, start, end, mode: str = "lift") -> ActionRecord:
    return ActionRecord(object=f"obj{i % 2}", class_name=None, t_start=float(i), t_end=i + 0.5,
                        mode=mode, path="constrained", rotation=bool(i % 3 == 0),
                        max_acceleration=1.0 + 0.01 * i, pickup_speed=0.1,
                        start_position=tuple(float(v) for v in start),
                        end_position=tuple(float(v) for v in end), grasp=None)


def observed(memory: WorkingMemory, pairs) -> list[ObservedAction]:
    """The actions of ``pairs`` as one synthetic recording of scene ``s``, ready to learn."""
    st = memory.add_recording("s", "f" * 64, source="synthetic", format="synthetic",
                              n_actions=len(pairs))
    items = []
    for i, (s, e) in enumerate(pairs):
        t = np.linspace(i, i + 0.5, 5)
        traj = Trajectory(t, np.linspace(s, e, 5), np.tile([0.0, 0, 0, 1], (5, 1)))
        items.append(ObservedAction(st.id, i, record(i, s, e), traj))
    return items


def learn_all(pairs) -> tuple[SceneKnowledge, list]:
    k = SceneKnowledge("s", get_preset("default"))
    updates = [k.learn(record(i, s, e)) for i, (s, e) in enumerate(pairs)]
    return k, updates


def edge_total(G) -> int:
    return sum(d["count"] for _, _, d in G.edges(data=True))


def test_relabel_area_merges_edges_exactly():
    k, _ = learn_all([(np.array([0, 0, 0.8]), np.array([1, 0, 0.8])),
                      (np.array([1, 0, 0.8]), np.array([0, 0, 0.8])),
                      (np.array([3, 0, 0.8]), np.array([1, 0, 0.8]))])
    G = k.graph
    assert sorted(G.nodes) == ["LA1", "LA2", "LA3"]
    before = edge_total(G)
    removed, changed = relabel_area(G, "LA3", "LA1")  # LA3 -> LA2 becomes LA1 -> LA2
    assert "LA3" not in G and edge_total(G) == before
    e = G.edges["LA1", "LA2", "obj0|None"]
    assert e["count"] == 2 and e["mode"]["lift"] == 2
    assert e["pickup_speed"]["n"] == 2 and e["relevance"]["mode"]["lift"] == 1.0
    assert ("LA3", "LA2", "obj0|None") in removed and ("LA1", "LA2", "obj0|None") in changed
    assert set(area_signatures(G)) == {"LA1", "LA2"}
    assert area_signatures(G, ["LA2"]) == {"LA2": area_signatures(G)["LA2"]}


def test_areas_drifting_together_fuse_without_losing_an_action():
    pairs = drift_together()
    k, updates = learn_all(pairs)
    fused = [ev for u in updates for ev in u.area_events if ev.kind == "fused"]
    assert fused
    assert len(k.areas.areas_) == 1 and list(k.graph.nodes) == [k.areas.areas_[0].id]
    assert edge_total(k.graph) + k.graph.graph["unassigned_actions"] == len(pairs)
    assert sum(k.actions_of(name) for name in k.containers) == len(pairs)
    retired = {ev.other for ev in fused}
    for u in updates:  # no action after its fusion names a retired area
        if u.area_events and any(ev.kind == "fused" for ev in u.area_events):
            assert u.record.start_area not in u.areas_retired
            assert u.record.end_area not in u.areas_retired
    assert not retired & set(k.graph.nodes)


def test_knowledge_round_trip_learns_on_identically():
    pairs = drift_together(1)
    half = len(pairs) // 2
    k, _ = learn_all(pairs[:half])
    copy = SceneKnowledge.from_state(
        "s", get_preset("default"), areas_state=k.areas.to_dict(),
        acceleration_state=k.acceleration.to_dict(),
        containers=[c.to_dict() for c in k.containers.values()],
        edges=[d for _, _, d in k.graph.edges(data=True)], n_actions=k.n_actions,
        unassigned_actions=k.graph.graph["unassigned_actions"], surprise_state=k.surprise_state())
    for i, (s, e) in enumerate(pairs[half:], start=half):
        a, b = k.learn(record(i, s, e)), copy.learn(record(i, s, e))
        assert a.record == b.record
    assert to_node_link(k.functionality_map()) == to_node_link(copy.functionality_map())


@pytest.mark.parametrize("pairs, kind", [(drift_together, "area_fused"), (split_actions, "area_split")])
def test_structural_changes_are_stored_revisions(db_url, pairs, kind):
    pairs = pairs()
    with WorkingMemory(db_url) as memory:
        memory.create_scene(Scene(name="s"))
        items = observed(memory, pairs)
        for i in range(0, len(items), 7):  # transactions of 7 actions, or of 1 then 6
            memory.learn("s", items[i:i + 7] if i % 2 else items[i:i + 1])
            if i % 2 == 0:
                memory.learn("s", items[i + 1:i + 7])
        revs = memory.revisions("s")
        assert kind in {r["kind"] for r in revs}
        assert [r["number"] for r in revs] == list(range(1, len(revs) + 1))
        live = memory.functionality_map("s")
        folded = memory.functionality_map("s", revision=len(revs))
        assert sorted(live.nodes) == sorted(folded.nodes)
        for n in live.nodes:
            np.testing.assert_allclose(live.nodes[n]["center"], folded.nodes[n]["center"])
        assert {(u, v, key): d["count"] for u, v, key, d in live.edges(keys=True, data=True)} == \
            {(u, v, key): d["count"] for u, v, key, d in folded.edges(keys=True, data=True)}
        assert edge_total(live) + live.graph["unassigned_actions"] == len(pairs)
        if kind == "area_fused":
            from sqlalchemy import select
            from sqlalchemy.orm import Session

            from working_memory.models import AreaRow

            with Session(memory.engine) as s:
                rows = {r.label: r for r in s.execute(select(AreaRow)).scalars()}
            retired = [r for r in rows.values() if not r.active]
            assert retired and all(r.merged_into in rows and rows[r.merged_into].active
                                   for r in retired)
            assert all(r.retired_revision > r.created_revision for r in retired)


def test_split_divides_the_connections_by_where_the_actions_ended():
    """With the earlier actions at hand, a split recounts the area's edges exactly."""
    k = SceneKnowledge("s", get_preset("default"))
    learned: list[ActionRecord] = []

    def history(areas):
        for i, a in enumerate(learned):
            if a.start_area in areas or a.end_area in areas:
                yield i, a

    split_seen = False
    for i, (s, e) in enumerate(split_actions()):
        u = k.learn(record(i, s, e), history=history)
        for ref, name, area in u.reassigned:
            learned[ref] = replace(learned[ref], **{name: area})
        learned.append(u.record)
        split_seen |= any(ev.kind == "split" for ev in u.area_events)
    assert split_seen
    # Every action is counted in the edge of the areas it is recorded in -- no more, no fewer.
    counts: dict = {}
    for a in learned:
        s, t = k.current_area(a.start_area), k.current_area(a.end_area)
        if s is not None and t is not None:
            key = (s, t, f"{a.object}|None")
            counts[key] = counts.get(key, 0) + 1
    assert counts == {(u, v, key): d["count"] for u, v, key, d in k.graph.edges(keys=True, data=True)}
    # ... and each end lies in the part it is counted in.
    parts = {a.id: a.center[0] for a in k.areas.areas_ if abs(a.center[1]) < 0.5}
    assert len(parts) == 2
    near_zero = min(parts, key=parts.get)
    for a in learned:
        x = a.end_position[0]
        if x < 0.05 or x > 0.25:
            assert k.current_area(a.end_area) == (near_zero if x < 0.05 else
                                                  max(parts, key=parts.get))


def test_split_in_the_store_rewrites_the_moved_actions(db_url):
    pairs = split_actions()
    with WorkingMemory(db_url) as memory:
        memory.create_scene(Scene(name="s"))
        items = observed(memory, pairs)
        for i in range(0, len(items), 10):
            memory.learn("s", items[i:i + 10])
        k = memory.knowledge("s")
        counts: dict = {}
        for a in memory.iter_actions("s"):
            s, t = k.current_area(a["start_area"]), k.current_area(a["end_area"])
            if s is not None and t is not None:
                key = (s, t, f"{a['object']}|None")
                counts[key] = counts.get(key, 0) + 1
        G = memory.functionality_map("s")
        assert counts == {(u, v, key): d["count"] for u, v, key, d in G.edges(keys=True, data=True)}
        assert len({v for _, v in G.edges()}) == 2  # the two parts both receive actions
