"""Randomised consistency of the Working Memory under drifting places and mixed batch sizes.

Seeded streams of actions between six places that drift (so Location Areas
are created, move, fuse and split), learned by two ``WorkingMemory`` objects in
turn (so each one's cached knowledge goes stale and must be reloaded) in
batches of 1 to 6 actions. After every batch, and for every past revision,
the invariants that tie the store together must hold:

* the writer's cached knowledge equals a fresh load from the database;
* the edges equal a recount of the stored action rows (each counted in the
  areas it is recorded in, through the fusion aliases);
* edge counts plus unassigned actions equal the number of actions, at every
  revision of the history;
* the map folded from the revisions equals the live map at each head.
"""

from __future__ import annotations

import random
from collections import Counter

import numpy as np
import pytest

from knowledge.records.action import ActionRecord
from knowledge.records.scene import Scene
from knowledge.trajectories.trajectory import Trajectory
from working_memory.store import ObservedAction, WorkingMemory


def drifting_actions(seed: int, n: int) -> list[ActionRecord]:
    rng = np.random.default_rng(seed)
    places = [np.array([x, y, 0.8]) for x, y in rng.uniform(0, 0.8, size=(6, 2))]
    out = []
    for i in range(n):
        a, b = rng.choice(len(places), 2)
        start = places[a] + rng.normal(0, 0.03, 3) * [1, 1, 0]
        end = places[b] + rng.normal(0, 0.03, 3) * [1, 1, 0]
        for p in places:
            p += rng.normal(0, 0.004, 3) * [1, 1, 0]
        out.append(ActionRecord(
            object=f"obj{rng.integers(3)}", class_name=None, t_start=float(i), t_end=i + 0.5,
            mode=("lift", "push")[rng.integers(2)], path=("constrained", "arbitrary")[rng.integers(2)],
            rotation=bool(i % 3 == 0), max_acceleration=1.0 + 0.01 * (i % 50), pickup_speed=0.1,
            start_position=tuple(float(v) for v in start), end_position=tuple(float(v) for v in end),
            grasp=None))
    return out


def observed(actions: list[ActionRecord], recording_id: int) -> list[ObservedAction]:
    """The actions as a recording's observed actions, each with a straight 5-sample trajectory."""
    items = []
    for i, a in enumerate(actions):
        t = np.linspace(i, i + 0.5, 5)
        traj = Trajectory(t, np.linspace(a.start_position, a.end_position, 5),
                          np.tile([0.0, 0, 0, 1], (5, 1)))
        items.append(ObservedAction(recording_id, i, a, traj))
    return items


def edges_of(G) -> dict:
    return {(u, v, k): (d["count"], tuple(sorted(d["mode"].items())), tuple(sorted(d["path"].items())))
            for u, v, k, d in G.edges(keys=True, data=True)}


def check_head(memory: WorkingMemory, writer: WorkingMemory) -> dict:
    fresh = memory.knowledge("s")
    G = fresh.functionality_map()
    cached = writer._cache.get("s")  # the writer's own copy, kept between its transactions
    if cached is not None:
        assert edges_of(cached.knowledge.functionality_map()) == edges_of(G)
        assert sorted(cached.knowledge.graph.nodes) == sorted(G.nodes)
    recount = Counter()
    for a in memory.iter_actions("s"):
        s, t = fresh.current_area(a["start_area"]), fresh.current_area(a["end_area"])
        if s is not None and t is not None:
            recount[(s, t, f"{a['object']}|None")] += 1
    assert recount == Counter({e: c for e, (c, _, _) in edges_of(G).items()})
    assert sum(recount.values()) + G.graph["unassigned_actions"] == fresh.n_actions
    head = memory.scene_info("s")["revision"]
    folded = memory.functionality_map("s", revision=head)
    assert edges_of(folded) == edges_of(G) and sorted(folded.nodes) == sorted(G.nodes)
    return {"head": head, "edges": edges_of(G), "nodes": sorted(G.nodes)}


@pytest.mark.parametrize("seed", [3, 5, 6])
def test_random_streams_keep_the_store_consistent(db_url, seed):
    n = 160
    actions = drifting_actions(seed, n)
    memories = [WorkingMemory(db_url), WorkingMemory(db_url)]
    try:
        memories[0].create_scene(Scene(name="s"))
        st = memories[1].add_recording("s", f"{seed:064x}", source="synthetic", format="synthetic",
                                       n_actions=n)
        items = observed(actions, st.id)
        rng = random.Random(seed)
        heads = {}
        i = 0
        while i < n:
            b = rng.randint(1, 6)
            writer = memories[rng.randint(0, 1)]
            writer.learn("s", items[i:i + b])
            i += b
            state = check_head(memories[0], writer)
            heads[state["head"]] = state
        revisions = memories[0].revisions("s")
        kinds = Counter(r["kind"] for r in revisions)
        assert kinds["action"] == n and kinds["area_fused"] >= 1  # the stream did restructure
        for r in revisions:  # every past state is whole, not only the heads
            G = memories[0].functionality_map("s", revision=r["number"])
            total = sum(d["count"] for _, _, d in G.edges(data=True))
            assert total + G.graph.get("unassigned_actions", 0) == G.graph.get("actions", 0), r
            if r["number"] in heads:
                assert edges_of(G) == heads[r["number"]]["edges"]
                assert sorted(G.nodes) == heads[r["number"]]["nodes"]
    finally:
        for m in memories:
            m.close()
