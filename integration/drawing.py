"""Drawing a Functionality Map like the paper's Fig. 5 (PNG, matplotlib Agg, no display).

Location Areas are circles at the (x, y) of their centres (the map seen from
above: projected along world z on the table plane) labelled with their ids;
connections are curved arrows (self-loops as loops outside the circle),
coloured by their dominant Fig. 5 category -- red = constrained trajectory,
green = pushed object, magenta = arbitrary movement -- and labelled with that
category's connection relevance ``P`` and the number of actions. One panel per
object unless one object is asked for.

Uses ``matplotlib.figure.Figure`` with the Agg canvas directly, so pyplot's
global state and the user's backend are never touched.
"""

from __future__ import annotations

import logging
import math
from collections import defaultdict
from os import PathLike
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, FancyArrowPatch

from knowledge.errors import UnknownNameError
from knowledge.maps.functionality_map import KIND_COLORS, connection_kind, object_names

logger = logging.getLogger(__name__)

#: Legend text of the Fig. 5 categories.
KIND_LABELS = {"constrained": "constrained trajectory", "push": "pushed object",
               "arbitrary": "arbitrary movement"}


def _positions(G: nx.MultiDiGraph) -> dict[Any, np.ndarray]:
    pos = {}
    for n, d in G.nodes(data=True):
        c = d.get("center")
        pos[n] = np.array([float(c[0]), float(c[1])]) if c is not None else np.zeros(2)
    return pos


def _draw_panel(ax, G: nx.MultiDiGraph, object: str | None, pos: dict[Any, np.ndarray],
                node_r: dict[Any, float], scale: float) -> None:
    """Nodes and the edges of ``object`` (all edges when ``None``) on one axes."""
    xy = np.array(list(pos.values())) if pos else np.zeros((1, 2))
    centroid = xy.mean(axis=0)
    for n in G.nodes:
        ax.add_patch(Circle(pos[n], node_r[n], facecolor="#dde6f0", edgecolor="#1f3b5a",
                            linewidth=1.5, zorder=2))
        ax.text(*pos[n], str(n), ha="center", va="center", fontsize=9, fontweight="bold",
                color="#1f3b5a", zorder=5)
    sel = [(u, v, k, d) for u, v, k, d in G.edges(keys=True, data=True)
           if object is None or d["object"] == object]
    grasps = {d.get("grasp") for *_, d in sel}
    max_count = max((int(d["count"]) for *_, d in sel), default=1)
    groups: dict[tuple, list] = defaultdict(list)
    for u, v, k, d in sel:
        groups[(u, v)].append((k, d))
    for (u, v), members in groups.items():
        for i, (_k, d) in enumerate(members):
            kind, p = connection_kind(d)
            color = KIND_COLORS[kind]
            width = 1.0 + 2.5 * int(d["count"]) / max_count
            label = f"P={p:.2f} (n={d['count']})"
            if object is None:
                label = f"{d['object']}: {label}"
            if d.get("grasp") is not None and (len(grasps) > 1 or object is None):
                label += f"\n[{d['grasp']}]"
            if u == v:
                a, b, rad, apex = _loop_geometry(pos[u], node_r[u], centroid, i)
            else:
                a, b, rad, apex = _arc_geometry(pos[u], pos[v], node_r[u], node_r[v], i)
            ax.add_patch(FancyArrowPatch(
                a, b, connectionstyle=f"arc3,rad={rad}", arrowstyle="-|>",
                mutation_scale=14, color=color, linewidth=width, zorder=3,
                shrinkA=0, shrinkB=0))
            ax.text(*apex, label, ha="center", va="center", fontsize=8, color=color, zorder=6,
                    bbox={"boxstyle": "round,pad=0.15", "facecolor": "white",
                          "edgecolor": "none", "alpha": 0.8})
    ax.set_aspect("equal")
    pad = 0.6 * scale + max(node_r.values(), default=0.05) * 2.5
    lo = xy.min(axis=0) - pad
    hi = xy.max(axis=0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, color="#eeeeee", zorder=0)


def _arc_geometry(pu, pv, ru, rv, i: int):
    """Start, end, arc3 curvature and label point of the i-th edge u -> v (u != v)."""
    rad = 0.2 + 0.3 * i
    d = pv - pu
    dist = float(np.hypot(*d)) or 1e-9
    u = d / dist
    # Leave and enter the circles turned towards the side the arc bends to.
    tilt = math.atan(rad)
    rot = np.array([[math.cos(tilt), -math.sin(tilt)], [math.sin(tilt), math.cos(tilt)]])
    out_a = rot.T @ u
    out_b = rot @ (-u)
    a = pu + ru * out_a
    b = pv + rv * out_b
    dd = b - a
    mid = (a + b) / 2 + 0.5 * rad * np.array([dd[1], -dd[0]])
    return a, b, rad, mid


def _loop_geometry(pc, r, centroid, i: int):
    """Start, end, arc3 curvature and label point of the i-th self-loop on a node."""
    away = pc - centroid
    theta = math.atan2(away[1], away[0]) if np.hypot(*away) > 1e-9 else math.pi / 2
    theta += i * math.radians(50)
    alpha = math.radians(40)
    a = pc + r * np.array([math.cos(theta + alpha), math.sin(theta + alpha)])
    b = pc + r * np.array([math.cos(theta - alpha), math.sin(theta - alpha)])
    d = b - a
    normal = np.array([d[1], -d[0]])
    outward = np.array([math.cos(theta), math.sin(theta)])
    f = 3.2 if normal @ outward > 0 else -3.2
    apex = (a + b) / 2 + 0.5 * f * normal
    label = apex + outward * 0.5 * r
    return a, b, f, label


def draw_functionality_map(G: nx.MultiDiGraph, path: str | PathLike, *, object: str | None = None,
                           title: str | None = None, dpi: int = 110) -> Path:
    """Draw a Functionality Map to a PNG file in the style of the paper's Fig. 5.

    Parameters
    ----------
    G : networkx.MultiDiGraph
        A map from :mod:`knowledge.maps.functionality_map`.
    path : str or PathLike
        Output PNG file.
    object : str, optional
        Draw only this object's connections; default: one panel per object.
    title : str, optional
        Figure title (default: the scene's name).
    dpi : int
        Resolution.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    UnknownNameError
        ``object`` is not in the map.
    """
    path = Path(path)
    names = object_names(G)
    if object is not None:
        if object not in names:
            raise UnknownNameError(
                f"object {object!r} is not in the Functionality Map of scene "
                f"{G.graph.get('scene')!r} (known: {', '.join(names) or 'none'})"
            )
        panels: list[str | None] = [object]
    else:
        panels = [n for n in names if any(d["object"] == n for *_, d in G.edges(data=True))]
        panels = panels or [None]
    pos = _positions(G)
    xy = np.array(list(pos.values())) if pos else np.zeros((1, 2))
    span = float(np.max(np.ptp(xy, axis=0))) if len(xy) > 1 else 0.0
    scale = max(span, 0.3)
    node_r = {n: max(float(d.get("radius") or 0.0), 0.09 * scale) for n, d in G.nodes(data=True)}
    ncols = min(len(panels), 3)
    nrows = math.ceil(len(panels) / ncols)
    fig = Figure(figsize=(max(5.2 * ncols, 7.0), 4.8 * nrows + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    objects = G.graph.get("objects", {})
    for i, obj in enumerate(panels):
        ax = fig.add_subplot(nrows, ncols, i + 1)
        _draw_panel(ax, G, obj, pos, node_r, scale)
        if obj is None:
            ax.set_title("no connections" if G.number_of_edges() == 0 else "all objects")
        else:
            info = objects.get(obj, {})
            n = sum(int(d["count"]) for *_, d in G.edges(data=True) if d["object"] == obj)
            cls = info.get("class")
            ax.set_title(f"{obj}" + (f" ({cls})" if cls else "") + f", {n} actions")
    handles = [Line2D([0], [0], color=KIND_COLORS[k], linewidth=2.5, label=KIND_LABELS[k])
               for k in ("constrained", "push", "arbitrary")]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, frameon=False)
    fig.suptitle(title if title is not None else f"Functionality Map: {G.graph.get('scene', '')}")
    fig.savefig(path, dpi=dpi, format="png")
    logger.info("drew the Functionality Map of %s to %s", G.graph.get("scene"), path)
    return path
