"""Reading and writing a Functionality Map: node-link JSON, GraphML, DOT.

Formats apart from the model (as networkx keeps ``readwrite`` apart from its
algorithms): the map itself and its algorithms are in
:mod:`knowledge.maps.functionality_map`; the picture is drawn by
``integration.drawing``.

* :func:`to_node_link` / :func:`from_node_link`: networkx node-link JSON with an
  ``edges`` key, JSON-safe (:func:`jsonable`);
* :func:`to_graphml_graph` / :func:`write_graphml`: GraphML needs scalar
  attributes, so nested ones are flattened (:func:`flatten_attributes`);
* :func:`to_dot`: Graphviz text coloured like the paper's Fig. 5.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping
from os import PathLike
from typing import Any

import networkx as nx
import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.maps.functionality_map import KIND_COLORS, connection_kind


def jsonable(x: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays, tuples and non-string keys converted."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x)
    return x


def to_node_link(G: nx.MultiDiGraph) -> dict[str, Any]:
    """Node-link JSON data of the map (``networkx.node_link_data(G, edges="edges")``).

    JSON-safe (only dict, list, str, int, float, bool, None) and detached from ``G``.
    """
    return jsonable(nx.node_link_data(G, edges="edges"))


def from_node_link(data: Mapping[str, Any]) -> nx.MultiDiGraph:
    """The map from :func:`to_node_link` data (e.g. ``json.load`` of ``show --format json``).

    Raises
    ------
    ConfigurationError
        The data is not node-link data of a directed multigraph map.
    """
    if not isinstance(data, Mapping) or not isinstance(data.get("nodes"), list) \
            or not isinstance(data.get("edges"), list):
        raise ConfigurationError(
            "Functionality Map data: expected node-link JSON with lists 'nodes' and 'edges'"
        )
    data = copy.deepcopy(dict(data))
    data["directed"] = True
    data["multigraph"] = True
    try:
        G = nx.node_link_graph(data, directed=True, multigraph=True, edges="edges")
    except (KeyError, TypeError) as exc:
        raise ConfigurationError(f"Functionality Map data: malformed node or edge ({exc})") from None
    if not isinstance(G, nx.MultiDiGraph):
        raise ConfigurationError("Functionality Map data: expected a directed multigraph")
    for n, d in G.nodes(data=True):  # node_link_graph drops the attributes named like its keys
        d["id"] = n
    for i, (u, v, _, d) in enumerate(G.edges(keys=True, data=True)):
        d["source"], d["target"] = u, v
        for name in ("object", "count", "kind"):
            if name not in d:
                raise ConfigurationError(f"Functionality Map data: edge {i} ({u} -> {v}) has no {name!r}")
    for name, default in (("actions", 0), ("unassigned_actions", 0), ("revision", None)):
        G.graph.setdefault(name, default)
    G.graph.setdefault("objects", {})
    return G


def flatten_attributes(attrs: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Scalar attributes for GraphML: nested dicts become ``parent_child`` keys.

    Lists become JSON strings, ``None`` values are left out (absent = null),
    numpy scalars become Python ones. ``{"mode": {"lift": 3}}`` -> ``{"mode_lift": 3}``.
    """
    out: dict[str, Any] = {}
    for k, v in attrs.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten_attributes(v, prefix=f"{name}_"))
        elif v is None:
            continue
        elif isinstance(v, (list, tuple, np.ndarray)):
            out[name] = json.dumps(jsonable(v))
        else:
            out[name] = jsonable(v)
    return out


def to_graphml_graph(G: nx.MultiDiGraph) -> nx.MultiDiGraph:
    """A copy of the map with flattened scalar attributes (see :func:`flatten_attributes`)."""
    H = nx.MultiDiGraph(**flatten_attributes(G.graph))
    for n, d in G.nodes(data=True):
        H.add_node(n, **flatten_attributes(d))
    for u, v, k, d in G.edges(keys=True, data=True):
        H.add_edge(u, v, k, **flatten_attributes(d))
    return H


def write_graphml(G: nx.MultiDiGraph, path: str | PathLike) -> None:
    """Write the map as GraphML (attributes flattened; read back with ``nx.read_graphml``)."""
    nx.write_graphml(to_graphml_graph(G), path)


def _dot_str(s: Any) -> str:
    """A DOT double-quoted string; ``\\n`` in the result are DOT line breaks."""
    text = str(s).replace("\\", "\\\\").replace('"', '\\"')
    return '"' + text.replace("\n", "\\n") + '"'


def to_dot(G: nx.MultiDiGraph) -> str:
    """The map as Graphviz DOT text (render with ``dot -Tpng``).

    Nodes are labelled with their id, centre (m) and point count; edges with
    object, grasp, action count, the dominant Fig. 5 category with its
    relevance ``P`` and the counts of each property value, and coloured as in
    Fig. 5 (red = constrained, green = pushed, magenta = arbitrary).
    """
    scene = G.graph.get("scene", "scene")
    title = f"Functionality Map {scene} ({G.graph.get('actions', 0)} actions)"
    lines = [
        f"digraph {_dot_str(scene)} {{",
        f"  label={_dot_str(title)};",
        "  labelloc=t;",
        '  node [shape=circle, fontname="Helvetica"];',
        '  edge [fontname="Helvetica", fontsize=10];',
    ]
    for n, d in G.nodes(data=True):
        c = d.get("center") or [math.nan] * 3
        label = f"{n}\n({c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f}) m\nn={d.get('count', 0)}"
        lines.append(f"  {_dot_str(n)} [label={_dot_str(label)}];")
    for u, v, k, d in G.edges(keys=True, data=True):
        kind, p = connection_kind(d)
        grasp = "" if d.get("grasp") is None else f" [{d['grasp']}]"
        label = "\n".join([
            f"{d['object']}{grasp}: n={d['count']}",
            f"{kind} P={p:.2f}",
            "lift {lift} / push {push}".format(**d["mode"]),
            "constrained {constrained} / arbitrary {arbitrary}".format(**d["path"]),
            "rotation {true} / {n}".format(n=d["count"], **d["rotation"]),
        ])
        color = KIND_COLORS[kind]
        lines.append(
            f"  {_dot_str(u)} -> {_dot_str(v)} [id={_dot_str(k)}, label={_dot_str(label)}, "
            f"color={color}, fontcolor={color}];"
        )
    lines.append("}")
    return "\n".join(lines) + "\n"
