"""The Functionality Map: Location Areas and the directed connections between them.

Paper Sections II-B and II-C-2, Fig. 3 and 5. One ``networkx.MultiDiGraph``
per scene; the graph holds all the data and the functions here read and update
it (so it can be stored, exported and reloaded as plain node-link JSON).

Nodes
    Location Area ids (``"LA1"``) with attributes ``id``, ``center`` [x, y, z]
    (m, world frame), ``radius`` (m) and ``count`` (start/end points).
Edges
    ``start_area -> end_area`` (self-loops allowed: an arbitrary movement may
    end where it started), one per object and grasp alternative, key
    ``f"{object}|{grasp}"`` (``grasp`` ``None`` gives ``"cup-7|None"``). Edge
    attributes:

    * ``source``, ``target``, ``object``, ``grasp``, ``count`` (actions);
    * counts of each value of each connection property: ``mode``
      ``{"lift": n, "push": n}``, ``path`` ``{"constrained": n, "arbitrary": n}``,
      ``rotation`` ``{"true": n, "false": n}``, and ``kind``
      ``{"constrained": n, "push": n, "arbitrary": n}`` -- the paper's Fig. 5
      legend, one value per action: ``push`` when pushed, else ``arbitrary``
      when the path is arbitrary, else ``constrained``;
    * ``relevance``: the paper's connection relevance, count of a value divided
      by the edge's ``count``, as ``{"mode": {"lift": p, ...}, "path": ...,
      "rotation": ..., "kind": ...}``;
    * ``pickup_speed``: ``{"n", "mean", "std", "min", "max", "m2"}`` of the
      actions' pick-up speeds, m/s (population ``std``; ``m2`` is the sum of
      squared deviations, m^2/s^2, kept for exact incremental updates).
Graph attributes
    ``scene``, ``revision`` (``None`` until the Working Memory numbers it),
    ``actions`` (actions learned from, assigned or not), ``unassigned_actions``
    (actions whose start or end is in no area: not edges), ``objects`` (object
    name -> :meth:`ObjectContainer.to_dict`).
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import networkx as nx
import numpy as np

from knowledge.areas.geometry import LocationArea
from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.formatting import plain
from knowledge.maps.object_container import ObjectContainer
from knowledge.records.action import MODES, PATHS, ActionRecord

logger = logging.getLogger(__name__)

#: Values of the ``rotation`` property as stored (JSON object keys are strings).
ROTATIONS = ("true", "false")
#: The Fig. 5 categories of a connection, in tie-break order.
KINDS = ("constrained", "push", "arbitrary")
#: Colours of the Fig. 5 legend (red = constrained trajectory, green = pushed, magenta = arbitrary).
KIND_COLORS = {"constrained": "red", "push": "green", "arbitrary": "magenta"}
#: The counted connection properties and their values.
PROPERTIES: dict[str, tuple[str, ...]] = {
    "mode": MODES, "path": PATHS, "rotation": ROTATIONS, "kind": KINDS,
}


def edge_key(object: str, grasp: str | None) -> str:
    """Key of the edge of ``object`` handled with ``grasp``: ``f"{object}|{grasp}"``."""
    return f"{object}|{grasp}"


def action_kind(action: ActionRecord) -> str:
    """Fig. 5 category of one action: ``"push"``, else ``"arbitrary"``, else ``"constrained"``."""
    if action.mode == "push":
        return "push"
    return "arbitrary" if action.path == "arbitrary" else "constrained"


def _where(action: ActionRecord) -> str:
    return action.describe()


def check_action(action: ActionRecord) -> None:
    """Raise :class:`ConfigurationError` naming the field when a connection property is malformed."""
    if action.mode not in MODES:
        raise ConfigurationError(
            f"{_where(action)}: field 'mode' expected one of {MODES}, got {action.mode!r}"
        )
    if action.path not in PATHS:
        raise ConfigurationError(
            f"{_where(action)}: field 'path' expected one of {PATHS}, got {action.path!r}"
        )
    if not isinstance(action.rotation, (bool, np.bool_)):
        raise ConfigurationError(
            f"{_where(action)}: field 'rotation' expected true or false, got {plain(action.rotation)}"
        )
    v = action.pickup_speed
    if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) \
            or not math.isfinite(float(v)) or float(v) < 0:
        raise ConfigurationError(
            f"{_where(action)}: field 'pickup_speed' expected a finite number >= 0 m/s, got {plain(v)}"
        )


# ------------------------------------------------------------------- building
def new_functionality_map(scene_name: str, areas: Sequence[LocationArea] = (),
                          *, revision: int | None = None) -> nx.MultiDiGraph:
    """An empty map of a scene with the given Location Areas as nodes."""
    G = nx.MultiDiGraph(scene=scene_name, revision=revision, actions=0,
                        unassigned_actions=0, objects={})
    for a in areas:
        add_area(G, a)
    return G


def map_from_state(scene_name: str, areas: Iterable[LocationArea],
                   edges: Iterable[Mapping[str, Any]], *, n_actions: int = 0,
                   unassigned_actions: int = 0) -> nx.MultiDiGraph:
    """A map rebuilt from stored parts: the active areas and the edge records.

    Parameters
    ----------
    scene_name : str
    areas : iterable of LocationArea
        The active areas, in id order.
    edges : iterable of mapping
        Edge attribute records (with ``source``, ``target``, ``object``, ``grasp``).
    n_actions, unassigned_actions : int
        The graph's action counters.
    """
    G = new_functionality_map(scene_name, list(areas))
    for d in edges:
        d = dict(d)
        G.add_edge(d["source"], d["target"], edge_key(d["object"], d.get("grasp")), **d)
    G.graph["actions"] = int(n_actions)
    G.graph["unassigned_actions"] = int(unassigned_actions)
    return G


def with_map_attributes(G: nx.MultiDiGraph, scene_name: str, revision: int | None,
                        containers: Iterable[ObjectContainer]) -> nx.MultiDiGraph:
    """Fill in the contract's graph attributes ``scene``, ``revision`` and ``objects``; returns ``G``.

    ``objects`` maps each object name to its container's :meth:`ObjectContainer.to_dict`.
    """
    G.graph["scene"] = scene_name
    G.graph["revision"] = revision
    G.graph["objects"] = {c.object: c.to_dict() for c in containers}
    return G


def add_area(G: nx.MultiDiGraph, area: LocationArea) -> None:
    """Add a Location Area as a node, or replace the attributes of the node with its id."""
    G.add_node(area.id, id=area.id, center=[float(v) for v in area.center],
               radius=float(area.radius), count=int(area.count))


def build_functionality_map(
    scene_name: str,
    areas: Sequence[LocationArea],
    actions: Iterable[ActionRecord],
    containers: Mapping[str, ObjectContainer] | None = None,
    *,
    revision: int | None = None,
) -> nx.MultiDiGraph:
    """The Functionality Map of a scene from its Location Areas and actions.

    Parameters
    ----------
    scene_name : str
    areas : sequence of LocationArea
        The nodes. Every ``start_area`` / ``end_area`` of an action must be one of them.
    actions : iterable of ActionRecord
        Actions with ``start_area`` / ``end_area`` set; those with either ``None``
        are counted in ``unassigned_actions`` and are not edges.
    containers : mapping of str to ObjectContainer, optional
        The Object Containers to store under ``objects``. They are taken as they
        are (already holding the actions). When ``None``, containers are built
        from ``actions`` (the result then equals :func:`add_action` one by one).
    revision : int, optional
        Stored as the graph attribute ``revision``.

    Returns
    -------
    networkx.MultiDiGraph

    Raises
    ------
    UnknownNameError
        An action names an area that is not among ``areas``.
    ConfigurationError
        An action with a malformed property.
    """
    G = new_functionality_map(scene_name, areas, revision=revision)
    if containers is not None:
        G.graph["objects"] = {str(name): c.to_dict() for name, c in containers.items()}
    for a in actions:
        if containers is None:
            add_action(G, a)
        else:
            count_connection(G, a)
    logger.debug("Functionality Map %s: %d areas, %d edges, %d actions",
                 scene_name, G.number_of_nodes(), G.number_of_edges(), G.graph["actions"])
    return G


def _new_edge(source: str, target: str, object: str, grasp: str | None) -> dict[str, Any]:
    return {
        "source": source, "target": target, "object": object, "grasp": grasp, "count": 0,
        **{prop: dict.fromkeys(values, 0) for prop, values in PROPERTIES.items()},
        "relevance": {prop: dict.fromkeys(values, 0.0) for prop, values in PROPERTIES.items()},
        "pickup_speed": {"n": 0, "mean": 0.0, "std": 0.0, "min": None, "max": None, "m2": 0.0},
    }


def count_connection(G: nx.MultiDiGraph, action: ActionRecord) -> tuple[str, str, str] | None:
    """Count one action in its edge (and in ``actions`` / ``unassigned_actions``).

    Unlike :func:`add_action` it leaves the Object Containers alone (the caller
    keeps them, e.g. the Working Memory).

    Returns
    -------
    tuple of (source, target, key) or None
        The edge counted, ``None`` when the start or end is in no area.
    """
    check_action(action)
    s, t = action.start_area, action.end_area
    for end, name in ((s, "start_area"), (t, "end_area")):
        if end is not None and end not in G:
            raise UnknownNameError(
                f"{_where(action)}: field {name!r} is {end!r}, which is no Location Area of "
                f"scene {G.graph.get('scene')!r} (known: {', '.join(map(str, G.nodes)) or 'none'})"
            )
    G.graph["actions"] = int(G.graph.get("actions", 0)) + 1
    if s is None or t is None:
        G.graph["unassigned_actions"] = int(G.graph.get("unassigned_actions", 0)) + 1
        return None
    return count_in_edge(G, action)


def count_in_edge(G: nx.MultiDiGraph, action: ActionRecord) -> tuple[str, str, str]:
    """Add one action to the counts and statistics of its edge (created when new).

    Unlike :func:`count_connection` it leaves the graph's action counters alone:
    for recounting edges from actions already counted (e.g. after a Location
    Area split). ``start_area`` and ``end_area`` must be set and be nodes.

    Returns
    -------
    tuple of (source, target, key)
    """
    s, t = action.start_area, action.end_area
    key = edge_key(action.object, action.grasp)
    if not G.has_edge(s, t, key):
        G.add_edge(s, t, key, **_new_edge(s, t, action.object, action.grasp))
    e = G.edges[s, t, key]
    e["count"] += 1
    e["mode"][action.mode] += 1
    e["path"][action.path] += 1
    e["rotation"]["true" if action.rotation else "false"] += 1
    e["kind"][action_kind(action)] += 1
    e["relevance"] = relevance_of(e)
    ps = e["pickup_speed"]  # Welford's update
    x = float(action.pickup_speed)
    ps["n"] += 1
    delta = x - ps["mean"]
    ps["mean"] += delta / ps["n"]
    ps["m2"] += delta * (x - ps["mean"])
    ps["std"] = math.sqrt(max(ps["m2"], 0.0) / ps["n"])
    ps["min"] = x if ps["min"] is None else min(ps["min"], x)
    ps["max"] = x if ps["max"] is None else max(ps["max"], x)
    return s, t, key



def relevance_of(edge: Mapping[str, Any]) -> dict[str, dict[str, float]]:
    """The paper's connection relevance of one edge: each value's count over the edge's ``count``.

    Returns ``{"mode": {"lift": p, "push": p}, "path": ..., "rotation": ..., "kind": ...}``
    (all 0 for an edge without actions).
    """
    n = edge["count"]
    return {prop: {v: (edge[prop].get(v, 0) / n if n else 0.0) for v in values}
            for prop, values in PROPERTIES.items()}


def _merge_edge_data(a: dict[str, Any], b: Mapping[str, Any]) -> None:
    """Add edge ``b``'s counts and pick-up speed statistics into edge ``a`` (in place)."""
    a["count"] += int(b["count"])
    for prop in PROPERTIES:
        for v in a[prop]:
            a[prop][v] += int(b[prop].get(v, 0))
    a["relevance"] = relevance_of(a)
    pa, pb = a["pickup_speed"], b["pickup_speed"]
    na, nb = pa["n"], pb["n"]
    if nb:
        if not na:
            a["pickup_speed"] = dict(pb)
        else:  # Chan et al.'s parallel update of mean and sum of squared deviations
            n_all = na + nb
            delta = pb["mean"] - pa["mean"]
            pa["mean"] += delta * nb / n_all
            pa["m2"] += pb["m2"] + delta * delta * na * nb / n_all
            pa["n"] = n_all
            pa["std"] = math.sqrt(max(pa["m2"], 0.0) / n_all)
            pa["min"] = min(pa["min"], pb["min"])
            pa["max"] = max(pa["max"], pb["max"])


def relabel_area(G: nx.MultiDiGraph, old: str, new: str) -> tuple[list[tuple[str, str, str]],
                                                                   list[tuple[str, str, str]]]:
    """Fold Location Area ``old`` into ``new``: its edges are merged into ``new``'s.

    An edge ``old -> X`` becomes ``new -> X`` (added to an existing ``new -> X``
    edge of the same object and grasp, counts and statistics combined exactly);
    likewise for incoming edges and self-loops. The node ``old`` is removed; the
    node ``new`` must exist and keeps its attributes (the caller sets the fused
    area's centre).

    Returns
    -------
    removed : list of (source, target, key)
        Edges that no longer exist.
    changed : list of (source, target, key)
        Edges created or updated.

    Raises
    ------
    UnknownNameError
        ``old`` or ``new`` is no node of ``G``.
    """
    for name in (old, new):
        if name not in G:
            raise UnknownNameError(f"no Location Area {name!r} in the map of scene {G.graph.get('scene')!r}")
    moved = [(u, v, k, dict(d)) for u, v, k, d in G.edges(keys=True, data=True) if old in (u, v)]
    removed, changed = [], []
    for u, v, k, d in moved:
        G.remove_edge(u, v, k)
        removed.append((u, v, k))
        nu, nv = (new if u == old else u), (new if v == old else v)
        if G.has_edge(nu, nv, k):
            _merge_edge_data(G.edges[nu, nv, k], d)
        else:
            d = copy.deepcopy(d)
            d["source"], d["target"] = nu, nv
            G.add_edge(nu, nv, k, **d)
        changed.append((nu, nv, k))
    G.remove_node(old)
    removed = [e for e in removed if e not in changed]
    return removed, sorted(set(changed))


def area_signatures(G: nx.MultiDiGraph, areas: Iterable[str] | None = None) -> dict[str, frozenset]:
    """Connection properties each Location Area takes part in (for fusing).

    The map-side counterpart of :func:`knowledge.areas.batch.connection_signature`:
    per area the set of ``(object, direction, mode, path)`` with ``direction``
    ``"out"`` for edges leaving the area and ``"in"`` for edges entering it, and
    ``mode`` / ``path`` the majority over those edges' counts (ties: ``lift``
    before ``push``, ``constrained`` before ``arbitrary``). Areas without edges
    are absent. ``areas`` restricts the result (and the work) to those areas.
    """
    tallies: dict[tuple[str, str, str], tuple[dict[str, int], dict[str, int]]] = {}
    if areas is None:
        selected = G.edges(data=True)
    else:
        wanted = {a for a in areas if a in G}
        selected = {(u, v, k): d for a in wanted for u, v, k, d in
                    (*G.out_edges(a, keys=True, data=True), *G.in_edges(a, keys=True, data=True))}
        selected = [(u, v, d) for (u, v, _), d in selected.items()]
    for u, v, d in selected:
        for area, direction in ((u, "out"), (v, "in")):
            if areas is not None and area not in wanted:
                continue
            modes, paths = tallies.setdefault((area, d["object"], direction),
                                              (dict.fromkeys(MODES, 0), dict.fromkeys(PATHS, 0)))
            for m in MODES:
                modes[m] += int(d["mode"].get(m, 0))
            for p in PATHS:
                paths[p] += int(d["path"].get(p, 0))
    sig: dict[str, set] = {}
    for (area, obj, direction), (modes, paths) in tallies.items():
        mode = max(MODES, key=lambda m: (modes[m], -MODES.index(m)))
        path = max(PATHS, key=lambda p: (paths[p], -PATHS.index(p)))
        sig.setdefault(area, set()).add((obj, direction, mode, path))
    return {a: frozenset(s) for a, s in sorted(sig.items())}


def add_action(G: nx.MultiDiGraph, action: ActionRecord) -> nx.MultiDiGraph:
    """Learn one more action: update its edge and its object's container in place.

    Applying :func:`add_action` to every action of a list on an empty map gives
    the same graph as :func:`build_functionality_map` without ``containers``.

    Returns
    -------
    G
        The same graph, for chaining.

    Raises
    ------
    UnknownNameError, ConfigurationError
        As :func:`build_functionality_map`; the graph is left unchanged.
    """
    objects = G.graph.setdefault("objects", {})
    if action.object in objects:
        container = ObjectContainer.from_dict(objects[action.object])
    else:
        container = ObjectContainer(action.object)
    container.add(action)  # validates the object-centric fields first
    count_connection(G, action)
    objects[action.object] = container.to_dict()
    return G


# -------------------------------------------------------------------- queries
def _select(G: nx.MultiDiGraph, object: str | None = None, source: str | None = None,
            target: str | None = None, grasp: Any = ...) -> list[dict[str, Any]]:
    out = []
    for u, v, d in G.edges(data=True):
        if object is not None and d["object"] != object:
            continue
        if source is not None and u != source:
            continue
        if target is not None and v != target:
            continue
        if grasp is not ... and d["grasp"] != grasp:
            continue
        out.append(d)
    return out


def edges(G: nx.MultiDiGraph, object: str | None = None, *, source: str | None = None,
          target: str | None = None) -> list[dict[str, Any]]:
    """Edge attribute dicts (live, do not modify) matching the filters, in graph order."""
    return _select(G, object, source, target)


def object_names(G: nx.MultiDiGraph) -> list[str]:
    """Objects the map knows (with a container or an edge), sorted."""
    names = set(G.graph.get("objects", {}))
    names.update(d["object"] for _, _, d in G.edges(data=True))
    return sorted(names)


def targets(G: nx.MultiDiGraph, object: str, from_area: str,
            grasp: Any = ...) -> list[tuple[str, float]]:
    """Where ``object`` went from ``from_area``, with empirical probabilities.

    Parameters
    ----------
    G : networkx.MultiDiGraph
    object : str
    from_area : str
        Location Area id.
    grasp : str or None, optional
        Only this grasp alternative (default: all).

    Returns
    -------
    list of (str, float)
        ``(area, count / total)`` sorted by decreasing probability, then id;
        empty when the object never left ``from_area``.
    """
    counts: dict[str, int] = {}
    for d in _select(G, object, from_area, grasp=grasp):
        counts[d["target"]] = counts.get(d["target"], 0) + int(d["count"])
    total = sum(counts.values())
    if not total:
        return []
    return sorted(((a, n / total) for a, n in counts.items()), key=lambda x: (-x[1], x[0]))


def property_counts(G: nx.MultiDiGraph, object: str, prop: str, *, from_area: str | None = None,
                    to_area: str | None = None, grasp: Any = ...) -> dict[str, int]:
    """Counts of each value of a connection property, summed over the matching edges.

    Parameters
    ----------
    prop : {"mode", "path", "rotation", "kind"}

    Raises
    ------
    UnknownNameError
        ``prop`` is not a connection property.
    """
    if prop not in PROPERTIES:
        raise UnknownNameError(f"no connection property {prop!r}; known: {', '.join(PROPERTIES)}")
    counts = dict.fromkeys(PROPERTIES[prop], 0)
    for d in _select(G, object, from_area, to_area, grasp):
        for v in counts:
            counts[v] += int(d[prop][v])
    return counts


def edge_relevance(G: nx.MultiDiGraph, object: str, *, from_area: str | None = None,
                   to_area: str | None = None, grasp: Any = ...) -> dict[str, dict[str, float]]:
    """Connection relevance of every property value over the matching edges.

    Returns
    -------
    dict
        ``{"mode": {"lift": p, "push": p}, "path": ..., "rotation": ..., "kind": ...}``,
        each value's count over the matching actions divided by their number;
        all zeros when no action matches.
    """
    out = {}
    for prop in PROPERTIES:
        c = property_counts(G, object, prop, from_area=from_area, to_area=to_area, grasp=grasp)
        n = sum(c.values())
        out[prop] = {v: (k / n if n else 0.0) for v, k in c.items()}
    return out


def connection_kind(edge: Mapping[str, Any]) -> tuple[str, float]:
    """The dominant Fig. 5 category of an edge and its connection relevance.

    Parameters
    ----------
    edge : mapping
        Edge attributes (as stored in the graph or in node-link JSON).

    Returns
    -------
    (str, float)
        ``("constrained" | "push" | "arbitrary", P)``; ties go to the earlier
        of ``KINDS``.
    """
    counts = edge["kind"]
    kind = max(KINDS, key=lambda k: (int(counts.get(k, 0)), -KINDS.index(k)))
    n = int(edge["count"])
    return kind, (int(counts.get(kind, 0)) / n if n else 0.0)


def pickup_speed_limit(G: nx.MultiDiGraph, object: str, from_area: str | None = None,
                       grasp: Any = ...) -> float | None:
    """Largest pick-up speed observed for ``object`` (from ``from_area``), m/s; ``None`` if none."""
    vals = [d["pickup_speed"]["max"] for d in _select(G, object, from_area, grasp=grasp)
            if d["pickup_speed"]["max"] is not None]
    return max(vals) if vals else None
