"""Functionality Map: edges, counts, connection relevance, queries and exports."""

from __future__ import annotations

import json
import math

import networkx as nx
import numpy as np
import pytest

from knowledge.areas.batch import LocationArea
from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.maps.export import from_node_link, to_dot, to_node_link, write_graphml
from knowledge.maps.functionality_map import (
    add_action,
    build_functionality_map,
    connection_kind,
    edge_relevance,
    new_functionality_map,
    pickup_speed_limit,
    property_counts,
    targets,
)
from knowledge.maps.object_container import ObjectContainer
from knowledge.records.action import ActionRecord

AREAS = [
    LocationArea("LA1", np.array([0.0, 0.0, 0.75]), 0.03, np.eye(3) * 1e-4, 8),
    LocationArea("LA2", np.array([0.6, 0.0, 0.80]), 0.02, np.eye(3) * 1e-4, 9),
    LocationArea("LA3", np.array([0.3, 0.5, 0.75]), 0.05, np.eye(3) * 1e-4, 2),
]


def act(s, e, *, obj="cup", grasp="handle", mode="lift", path="constrained", rot=False,
        speed=0.1, acc=1.0, acc_class=1):
    return ActionRecord(obj, "cup" if obj == "cup" else None, 0.0, 1.0, mode, path, rot, acc, speed,
                        (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), start_area=s, end_area=e,
                        acceleration_class=acc_class, grasp=grasp)


def hand_made():
    return [
        # cup by the handle LA1 -> LA2: 5 actions, 1 arbitrary, 2 with rotation
        act("LA1", "LA2", speed=0.1),
        act("LA1", "LA2", speed=0.2, rot=True),
        act("LA1", "LA2", speed=0.3, path="arbitrary"),
        act("LA1", "LA2", speed=0.4, rot=True),
        act("LA1", "LA2", speed=0.5),
        # cup from the side on the same connection: a separate edge
        act("LA1", "LA2", grasp="side", speed=0.25),
        # cup pushed back LA2 -> LA1 twice, an arbitrary movement in place at LA2
        act("LA2", "LA1", grasp=None, mode="push", speed=0.05),
        act("LA2", "LA1", grasp=None, mode="push", speed=0.07),
        act("LA2", "LA2", grasp=None, path="arbitrary", speed=0.3),
        # milk to LA3, and one milk action ending nowhere known
        act("LA1", "LA3", obj="milk", grasp=None, speed=0.15, acc=2.5, acc_class=3),
        act("LA3", None, obj="milk", grasp=None, speed=0.15),
    ]


@pytest.fixture()
def fmap():
    return build_functionality_map("kitchen-1", AREAS, hand_made())


def test_nodes_and_graph_attributes(fmap):
    assert sorted(fmap.nodes) == ["LA1", "LA2", "LA3"]
    assert fmap.nodes["LA2"] == {"id": "LA2", "center": [0.6, 0.0, 0.8], "radius": 0.02, "count": 9}
    g = fmap.graph
    assert g["scene"] == "kitchen-1" and g["revision"] is None
    assert g["actions"] == 11
    assert g["unassigned_actions"] == 1
    assert sorted(g["objects"]) == ["cup", "milk"]
    assert g["objects"]["cup"]["class"] == "cup"
    assert g["objects"]["milk"]["n_actions"] == 2
    assert g["objects"]["milk"]["max_acceleration"] == 2.5


def test_edges_counts_and_relevance(fmap):
    assert fmap.number_of_edges() == 5
    assert sorted(fmap.edges(keys=True)) == [
        ("LA1", "LA2", "cup|handle"), ("LA1", "LA2", "cup|side"), ("LA1", "LA3", "milk|None"),
        ("LA2", "LA1", "cup|None"), ("LA2", "LA2", "cup|None"),
    ]
    e = fmap.edges["LA1", "LA2", "cup|handle"]
    assert (e["source"], e["target"], e["object"], e["grasp"], e["count"]) == \
        ("LA1", "LA2", "cup", "handle", 5)
    assert e["mode"] == {"lift": 5, "push": 0}
    assert e["path"] == {"constrained": 4, "arbitrary": 1}
    assert e["rotation"] == {"true": 2, "false": 3}
    assert e["relevance"]["path"] == {"constrained": 0.8, "arbitrary": 0.2}
    assert e["relevance"]["rotation"] == {"true": 0.4, "false": 0.6}
    assert e["relevance"]["mode"] == {"lift": 1.0, "push": 0.0}
    ps = e["pickup_speed"]
    assert ps["n"] == 5 and ps["max"] == 0.5 and ps["min"] == 0.1
    assert ps["mean"] == pytest.approx(0.3)
    assert ps["std"] == pytest.approx(math.sqrt(0.02))  # population std of 0.1 .. 0.5
    push = fmap.edges["LA2", "LA1", "cup|None"]
    assert push["mode"] == {"lift": 0, "push": 2} and push["grasp"] is None
    assert connection_kind(push) == ("push", 1.0)
    assert connection_kind(e) == ("constrained", 0.8)
    loop = fmap.edges["LA2", "LA2", "cup|None"]
    assert connection_kind(loop) == ("arbitrary", 1.0)


def test_queries(fmap):
    assert targets(fmap, "cup", "LA1") == [("LA2", 1.0)]
    got = targets(fmap, "cup", "LA2")
    assert [a for a, _ in got] == ["LA1", "LA2"]
    assert [p for _, p in got] == pytest.approx([2 / 3, 1 / 3])
    assert targets(fmap, "cup", "LA3") == []
    assert targets(fmap, "cup", "LA1", grasp="side") == [("LA2", 1.0)]
    assert property_counts(fmap, "cup", "mode", from_area="LA1") == {"lift": 6, "push": 0}
    rel = edge_relevance(fmap, "cup", from_area="LA1", to_area="LA2")
    assert rel["path"]["arbitrary"] == pytest.approx(1 / 6)
    assert pickup_speed_limit(fmap, "cup", "LA1") == 0.5
    assert pickup_speed_limit(fmap, "cup", "LA2") == 0.3
    assert pickup_speed_limit(fmap, "vase") is None
    with pytest.raises(UnknownNameError):
        property_counts(fmap, "cup", "colour")


def test_incremental_equals_from_scratch(fmap):
    G = new_functionality_map("kitchen-1", AREAS)
    for a in hand_made():
        add_action(G, a)
    assert to_node_link(G) == to_node_link(fmap)


def test_given_containers_are_stored_as_they_are():
    oc = ObjectContainer("cup", class_name="cup", state="filled")
    G = build_functionality_map("s", AREAS, hand_made()[:2], {"cup": oc})
    assert G.graph["objects"] == {"cup": oc.to_dict()}
    assert G.number_of_edges() == 1


def test_bad_actions_leave_the_graph_unchanged(fmap):
    before = to_node_link(fmap)
    with pytest.raises(UnknownNameError, match="LA9"):
        add_action(fmap, act("LA1", "LA9"))
    with pytest.raises(ConfigurationError, match="mode"):
        add_action(fmap, act("LA1", "LA2", mode="throw"))
    with pytest.raises(ConfigurationError, match="pickup_speed"):
        add_action(fmap, act("LA1", "LA2", speed=-1.0))
    assert to_node_link(fmap) == before


def test_node_link_json_round_trip(fmap):
    data = to_node_link(fmap)
    text = json.dumps(data)  # JSON-safe
    back = from_node_link(json.loads(text))
    assert isinstance(back, nx.MultiDiGraph)
    assert to_node_link(back) == data
    # contract fields survive the round trip
    e = back.edges["LA1", "LA2", "cup|handle"]
    assert e["source"] == "LA1" and e["target"] == "LA2" and e["count"] == 5
    assert back.nodes["LA1"]["id"] == "LA1"
    edge_json = next(d for d in data["edges"] if d["key"] == "cup|handle")
    assert edge_json["mode"] == {"lift": 5, "push": 0}
    # learning continues on the reloaded map as on the original
    add_action(back, act("LA1", "LA2"))
    add_action(fmap, act("LA1", "LA2"))
    assert to_node_link(back) == to_node_link(fmap)
    with pytest.raises(ConfigurationError):
        from_node_link({"nodes": []})


def test_graphml_reads_back_with_flattened_scalars(fmap, tmp_path):
    path = tmp_path / "map.graphml"
    write_graphml(fmap, path)
    H = nx.read_graphml(path)
    assert sorted(H.nodes) == ["LA1", "LA2", "LA3"]
    assert json.loads(H.nodes["LA2"]["center"]) == [0.6, 0.0, 0.8]
    assert H.nodes["LA2"]["radius"] == pytest.approx(0.02)
    e = H.edges["LA1", "LA2", "cup|handle"]
    assert e["mode_lift"] == 5 and e["mode_push"] == 0
    assert e["path_arbitrary"] == 1
    assert e["rotation_true"] == 2
    assert e["relevance_path_constrained"] == pytest.approx(0.8)
    assert e["pickup_speed_max"] == pytest.approx(0.5)
    assert e["object"] == "cup" and e["grasp"] == "handle"
    assert "grasp" not in H.edges["LA2", "LA1", "cup|None"]  # None is left out
    assert H.graph["scene"] == "kitchen-1"
    assert H.graph["objects_milk_max_acceleration"] == pytest.approx(2.5)


def test_dot_contains_every_edge(fmap):
    dot = to_dot(fmap)
    assert dot.startswith('digraph "kitchen-1" {')
    assert dot.rstrip().endswith("}")
    for u, v, k in fmap.edges(keys=True):
        lines = [ln for ln in dot.splitlines() if f'"{u}" -> "{v}" [id="{k}"' in ln]
        assert len(lines) == 1
    loop = next(ln for ln in dot.splitlines() if '"LA2" -> "LA2"' in ln)
    assert "color=magenta" in loop and "arbitrary P=1.00" in loop
    push = next(ln for ln in dot.splitlines() if '"LA2" -> "LA1"' in ln)
    assert "color=green" in push


def test_dot_escapes_quotes_in_names():
    G = build_functionality_map('the "big" kitchen', AREAS, [act("LA1", "LA2", obj='a"b', grasp=None)])
    dot = to_dot(G)
    assert 'digraph "the \\"big\\" kitchen" {' in dot
    assert '[id="a\\"b|None"' in dot
