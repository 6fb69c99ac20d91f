"""Revisions of a scene's knowledge: what one change wrote, and the map as of a revision.

Every change of a scene's knowledge (an action learned, an object registered,
a Location Area created, fused or split) is one revision. A revision records
the *after-state* of everything it touched, compactly:

``{"areas": {id: {"center", "radius", "count", "covariance"} | null},
"edges": [{"source", "target", "key", "object", "grasp", "count", "mode",
"path", "rotation", "kind", "pickup_speed"} | {"source", "target", "key",
"removed": true}], "objects": {name: summary}, "actions": n, "unassigned_actions": n}``

``null`` for an area means it no longer exists; so does ``null`` for an object
(a revert to a revision before its registration). Folding the change records of
revisions ``1..N`` in order over an empty map (:func:`map_as_of`) gives the
Functionality Map as it was right after revision ``N``; for the head revision
that equals the live map (the Working Memory's tests check it).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import networkx as nx

from knowledge.areas.geometry import LocationArea
from knowledge.maps.functionality_map import PROPERTIES, new_functionality_map, relevance_of
from knowledge.maps.object_container import ObjectContainer

#: Revision kinds.
REVISION_KINDS = ("scene_created", "object_registered", "area_created", "area_fused",
                  "area_split", "action", "hypothesis_confirmed", "reverted", "transferred")



def area_summary(area: LocationArea) -> dict[str, Any]:
    """The compact after-state of one Location Area."""
    return {
        "center": [float(v) for v in area.center],
        "radius": float(area.radius),
        "count": int(area.count),
        "covariance": [[float(v) for v in row] for row in area.covariance],
    }


def edge_summary(source: str, target: str, key: str, data: Mapping[str, Any]) -> dict[str, Any]:
    """The compact after-state of one map edge (counts and pick-up speed statistics)."""
    out = {"source": source, "target": target, "key": key, "object": data["object"],
           "grasp": data.get("grasp"), "count": int(data["count"])}
    for prop in PROPERTIES:
        out[prop] = {str(v): int(n) for v, n in data[prop].items()}
    out["pickup_speed"] = dict(data["pickup_speed"])
    return out


def object_summary(container: ObjectContainer) -> dict[str, Any]:
    """The contract's per-object fields of an Object Container (:meth:`ObjectContainer.summary`)."""
    return container.summary()


def apply_changes(G: nx.MultiDiGraph, changes: Mapping[str, Any]) -> None:
    """Apply one revision's change record to a map in place.

    Parameters
    ----------
    G : networkx.MultiDiGraph
        A map built by earlier :func:`apply_changes` calls.
    changes : mapping
        A revision's ``changes`` record (module docstring).
    """
    for area, state in dict(changes.get("areas", {})).items():
        if state is None:
            if area in G:
                G.remove_node(area)
            continue
        G.add_node(area, id=area, center=list(state["center"]), radius=float(state["radius"]),
                   count=int(state["count"]))
    for e in changes.get("edges", []):
        s, t, k = e["source"], e["target"], e["key"]
        if e.get("removed"):
            if G.has_edge(s, t, k):
                G.remove_edge(s, t, k)
            continue
        data = {name: v for name, v in e.items() if name != "key"}
        data["relevance"] = relevance_of(e)
        if G.has_edge(s, t, k):
            G.edges[s, t, k].update(data)
        else:
            G.add_edge(s, t, k, **data)
    objects = G.graph.setdefault("objects", {})
    for name, summary in dict(changes.get("objects", {})).items():
        if summary is None:  # no longer in the scene (a revert to before its registration)
            objects.pop(name, None)
        else:
            objects[name] = dict(summary)
    for name in ("actions", "unassigned_actions"):
        if name in changes:
            G.graph[name] = int(changes[name])


def map_as_of(scene: str, revisions: Iterable[tuple[int, Mapping[str, Any]]]) -> nx.MultiDiGraph:
    """The Functionality Map right after the last of ``revisions``.

    Parameters
    ----------
    scene : str
    revisions : iterable of (number, changes)
        The scene's revisions ``1..N`` in increasing order.

    Returns
    -------
    networkx.MultiDiGraph
        Graph attribute ``revision`` is ``N`` (0 with no revision); ``objects``
        holds the per-object summaries of :func:`object_summary`.
    """
    G = new_functionality_map(scene, revision=0)
    for number, changes in revisions:
        apply_changes(G, changes)
        G.graph["revision"] = int(number)
    return G
