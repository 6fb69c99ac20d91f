"""Drawing a Functionality Map like the paper's Fig. 5 (PNG, matplotlib Agg, no display).

What the picture shows
    The map seen from above: Location Areas are circles at the (x, y) of their
    centres (projected along world z), radius = the area's extent, named in
    the middle; the support surfaces of the scene (table, box on the table)
    are light rectangles under them, higher surfaces drawn over lower ones,
    each with its name. Axes are in metres, equal aspect, zoomed to the areas,
    the surfaces, the arrows and their labels.

Connections
    One arrow per Fig. 5 category present on an edge -- red = constrained
    trajectory, green = pushed object, magenta = arbitrary movement -- nested
    side by side, so two pushes among four lifts stay visible instead of being
    hidden behind the dominant colour. Line width grows with the category's
    number of actions. The two directions between two areas curve to opposite
    sides; self-loops are loops outside the circle, turned into the widest free
    angle around the area. Each edge has one label box holding, per category
    and in its colour, ``P`` (the connection relevance: share of the edge's
    actions in that category) and ``n`` (its number of actions).

Labels
    Placed along the outer side of their edge's outermost curve; candidate
    positions (along the curve, then further out) are tried in a fixed order
    and the first one whose box, measured with the Agg renderer, overlaps no
    area name, area circle, surface name or earlier label (and, if possible,
    no arrow and stays inside the axes) is kept. The axes grow until every
    label fits, and the placement is redone at the final scale, so the output
    is deterministic.

Panels
    One panel per *distinct* object map: objects whose edges carry the same
    areas and the same category counts share a panel titled with all their
    names and grasps (the paper's five tracked objects, all taken along the
    same protocol, make one panel; a map that differs gets its own). Telling
    objects apart inside one map would need a colour or a mark per object on
    top of the category colours, which is what makes Fig. 5 readable in the
    first place; grouping keeps one colour code. An object handled with several
    grasps keeps its grasp alternatives apart (its labels name the grasp), and
    groups only with objects having the same grasps. Areas an object never
    visits are drawn faded in its panel.

Uses ``matplotlib.figure.Figure`` with the Agg canvas directly, so pyplot's
global state and the user's backend are never touched.
"""

from __future__ import annotations

import logging
import math
import textwrap
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backend_bases import RendererBase
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.offsetbox import AnnotationBbox, TextArea, VPacker
from matplotlib.patches import Circle, FancyArrowPatch, Patch, Polygon
from matplotlib.path import Path as MplPath
from matplotlib.text import Text
from matplotlib.transforms import Bbox

from knowledge.errors import UnknownNameError
from knowledge.maps.functionality_map import KIND_COLORS, KINDS, object_names
from knowledge.records.scene import Surface

logger = logging.getLogger(__name__)

#: Legend text of the Fig. 5 categories.
KIND_LABELS = {"constrained": "constrained trajectory", "push": "pushed object",
               "arbitrary": "arbitrary movement"}
#: ``gid`` of the artists, for whoever inspects the Figure: edge labels are
#: ``"edge-label:LA1->LA2|<grasp>"``, arrows ``"LA1->LA2|<grasp>|<category>"``, surfaces
#: ``"surface:<name>"``, area circles ``"area:<id>"``; ``<grasp>`` is ``None`` unless the
#: panel's objects have several grasps.
EDGE_LABEL_GID = "edge-label"
AREA_LABEL_GID = "area-label"
SURFACE_LABEL_GID = "surface-label"

_AREA_FACE, _AREA_EDGE, _AREA_TEXT = "#dde6f0", "#1f3b5a", "#1f3b5a"
_FADED_FACE, _FADED_EDGE, _FADED_TEXT = "#f2f2f2", "#b4b4b4", "#9a9a9a"
_SURFACE_FACES = ("#f3eee3", "#e6dcc8", "#d9cbb0", "#ccbb98")
_SURFACE_EDGE, _SURFACE_TEXT = "#a89878", "#7a6a4a"
_LABEL_FONTSIZE = 8
_AREA_FONTSIZE = 9
#: Label offsets from their curve (pixels) and positions along it, in the order tried.
_OFFSETS_PX = (3.0, 10.0, 20.0, 34.0, 52.0, 76.0, 104.0, 136.0)
_ALONG = (0.5, 0.42, 0.58, 0.34, 0.66, 0.26, 0.74, 0.18, 0.82)
_ALONG_LOOP = (0.5, 0.36, 0.64, 0.22, 0.78)
_NAME_ANGLES = tuple(math.radians(a) for a in (45, 135, -45, -135, 90, -90, 0, 180))
_DOT_PX = 3.0  # an area drawn smaller than this (a single point) is a dot of this radius
_LEADER_PX = 20.0  # a label this far from its curve gets a leader line
_LOOP_PX = 40.0  # length of the innermost self-loop beyond the area, pixels
_LOOP_STEP_PX = 13.0
_MAX_FIT_ROUNDS = 5
_FRAME_PAD_PX = 4.0  # room kept between a label and the axes' frame


@dataclass(frozen=True)
class DrawnEdge:
    """One connection as drawn in a panel.

    Attributes
    ----------
    source, target : str
        Location Area ids.
    grasp : str or None
        The grasp alternative when the panel's objects use several (named in
        the label), else ``None``.
    counts : tuple of (str, int)
        ``(category, actions)`` of every Fig. 5 category present, in ``KINDS`` order.
    """

    source: str
    target: str
    grasp: str | None
    counts: tuple[tuple[str, int], ...]

    @property
    def total(self) -> int:
        """Actions on the edge."""
        return sum(n for _, n in self.counts)

    def label_lines(self) -> list[tuple[str, str]]:
        """``(text, colour)`` of the label's lines: the grasp, then ``P=... n=...`` per category."""
        lines = [(f"[{self.grasp}]", "#333333")] if self.grasp is not None else []
        lines += [(f"P={n / self.total:.2f}  n={n}", KIND_COLORS[k]) for k, n in self.counts]
        return lines


@dataclass(frozen=True)
class ObjectMap:
    """The objects drawn in one panel and their common map.

    Attributes
    ----------
    objects : tuple of str
        Sorted object names.
    grasps : dict of str to tuple
        Each object's grasps (``None`` for an unknown grasp), sorted.
    edges : tuple of DrawnEdge
        Sorted by source, target, grasp.
    """

    objects: tuple[str, ...]
    grasps: Mapping[str, tuple[str | None, ...]]
    edges: tuple[DrawnEdge, ...]

    @property
    def actions(self) -> int:
        """Actions of each one of the objects."""
        return sum(e.total for e in self.edges)

    def title(self, width: int = 64) -> str:
        """Object names with their grasps (wrapped), then the number of actions."""
        parts = []
        for o in self.objects:
            known = [g for g in self.grasps[o] if g is not None]
            parts.append(f"{o} ({', '.join(known)})" if known else o)
        # wrap between objects only
        head = textwrap.fill(", ".join(p.replace(" ", "\u00a0") for p in parts), width,
                             break_on_hyphens=False, break_long_words=False).replace("\u00a0", " ")
        if not self.edges:
            return f"{head}\nno connections"
        n = self.actions
        each = " each" if len(self.objects) > 1 else ""
        return f"{head}\n{n} action{'s' if n != 1 else ''}{each}"


def _grasp_key(g: str | None) -> tuple[int, str]:
    return (g is None, "" if g is None else str(g))


def object_maps(G: nx.MultiDiGraph, object: str | None = None) -> list[ObjectMap]:
    """Group the map's objects by identical maps: one :class:`ObjectMap` per panel.

    Two objects share a panel when their edges join the same areas with the
    same counts of each Fig. 5 category; an object's grasp is ignored while it
    has one grasp and kept (per edge) when it has several.

    Parameters
    ----------
    G : networkx.MultiDiGraph
        A Functionality Map.
    object : str, optional
        Only this object (one map, possibly without edges).

    Returns
    -------
    list of ObjectMap
        Ordered by the first object name; objects without connections are left
        out unless asked for by ``object``. Empty when no object has an edge.
    """
    per_object: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for _, _, d in G.edges(data=True):
        per_object[d["object"]].append(d)
    names = [object] if object is not None else sorted(per_object)
    groups: dict[tuple, list[str]] = {}
    grasps: dict[str, tuple[str | None, ...]] = {}
    containers = G.graph.get("objects", {})
    for name in names:
        edges = per_object.get(name, [])
        gs = sorted({d.get("grasp") for d in edges}, key=_grasp_key)
        if not gs:
            gs = [containers.get(name, {}).get("grasp")]
        grasps[name] = tuple(gs)
        several = len(gs) > 1
        signature = tuple(sorted(
            ((str(d["source"]), str(d["target"]), d.get("grasp") if several else None,
              tuple((k, int(d["kind"].get(k, 0))) for k in KINDS if int(d["kind"].get(k, 0)) > 0))
             for d in edges),
            key=lambda s: (s[0], s[1], _grasp_key(s[2]), s[3])))
        groups.setdefault((tuple(g for g in gs if several), signature), []).append(name)
    out = []
    for (_, signature), members in groups.items():
        edges = tuple(DrawnEdge(u, v, g, counts) for u, v, g, counts in signature if counts)
        out.append(ObjectMap(tuple(sorted(members)), {m: grasps[m] for m in members}, edges))
    return sorted(out, key=lambda m: m.objects)


def _surface_of(item: Mapping[str, Any] | Surface) -> Surface | None:
    """A :class:`Surface` from a dict ``{name, center, normal, size}`` or a Surface; ``None`` if unbounded."""
    if isinstance(item, Surface):
        s = item
    else:
        size = item.get("size")
        s = Surface(str(item.get("name", "surface")), np.asarray(item.get("center"), float),
                    np.asarray(item.get("normal", (0.0, 0.0, 1.0)), float),
                    np.asarray(size if size is not None else (np.inf, np.inf), float))
    if not np.isfinite(s.size).all():
        logger.info("surface %r is unbounded: not drawn", s.name)
        return None
    return s


def _surface_outline(s: Surface) -> np.ndarray:
    """Corners of a surface seen from above (x, y), shape (4, 2)."""
    u, v = s.in_plane_axes()
    hw, hd = s.size / 2
    corners = [s.center + a * hw * u + b * hd * v for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return np.array(corners)[:, :2]


# --------------------------------------------------------------------------- geometry


def _quad_points(p0: np.ndarray, c: np.ndarray, p1: np.ndarray, t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, float)[:, None]
    return (1 - t) ** 2 * p0 + 2 * t * (1 - t) * c + t ** 2 * p1


def _cubic_points(p: Sequence[np.ndarray], t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, float)[:, None]
    return ((1 - t) ** 3 * p[0] + 3 * t * (1 - t) ** 2 * p[1] + 3 * t ** 2 * (1 - t) * p[2]
            + t ** 3 * p[3])


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(*v))
    return v / n if n > 1e-12 else np.array([0.0, 1.0])


def _arc(pu: np.ndarray, pv: np.ndarray, ru: float, rv: float, rad: float) -> tuple[np.ndarray, ...]:
    """Quadratic Bezier ``(start, control, end)`` from circle ``u`` to circle ``v``, bending right by ``rad``."""
    d = pv - pu
    c0 = (pu + pv) / 2 + rad * np.array([d[1], -d[0]])
    a = pu + ru * _unit(c0 - pu)
    b = pv + rv * _unit(c0 - pv)
    dd = b - a
    c = (a + b) / 2 + rad * np.array([dd[1], -dd[0]])
    return a, c, b


def _loop(pc: np.ndarray, r: float, theta: float, length: float) -> list[np.ndarray]:
    """Cubic Bezier control points of a self-loop leaving the circle towards ``theta``."""
    alpha, spread = math.radians(24), math.radians(10)

    def e(angle: float) -> np.ndarray:
        return np.array([math.cos(angle), math.sin(angle)])

    return [pc + r * e(theta + alpha), pc + (r + length) * e(theta + alpha + spread),
            pc + (r + length) * e(theta - alpha - spread), pc + r * e(theta - alpha)]


def _loop_direction(node: str, pos: Mapping[str, np.ndarray], neighbours: Iterable[str],
                    near: float) -> float:
    """Angle of the widest gap between the directions to ``node``'s neighbours and nearby areas."""
    pc = pos[node]
    others = set(neighbours) | {n for n, p in pos.items() if float(np.hypot(*(p - pc))) < near}
    others.discard(node)
    angles = sorted(math.atan2(*(pos[o] - pc)[::-1]) for o in others
                    if float(np.hypot(*(pos[o] - pc))) > 1e-9)
    if not angles:
        centroid = np.mean(np.array(list(pos.values())), axis=0)
        away = pc - centroid
        return math.atan2(away[1], away[0]) if np.hypot(*away) > 1e-9 else math.pi / 2
    gaps = [((angles[(i + 1) % len(angles)] - a) % (2 * math.pi) or 2 * math.pi, a)
            for i, a in enumerate(angles)]
    width, start = max(gaps, key=lambda g: (round(g[0], 9), -g[1]))
    return start + width / 2


# --------------------------------------------------------------------------- boxes


def _rect_hits_circle(box: Bbox, centre: np.ndarray, r: float) -> bool:
    nx_ = min(max(centre[0], box.x0), box.x1)
    ny_ = min(max(centre[1], box.y0), box.y1)
    return (centre[0] - nx_) ** 2 + (centre[1] - ny_) ** 2 < r * r


def _overlap(a: Bbox, b: Bbox) -> float:
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return w * h if w > 0 and h > 0 else 0.0


def _moved(box: Bbox, centre: np.ndarray) -> Bbox:
    w, h = box.width, box.height
    return Bbox.from_bounds(centre[0] - w / 2, centre[1] - h / 2, w, h)


@dataclass
class _Obstacles:
    """What a label must not cover (display coordinates)."""

    boxes: list[Bbox]
    circles: list[tuple[np.ndarray, float]]
    points: np.ndarray  # arrow samples: covered only when nothing better is free
    frame: Bbox

    def score(self, box: Bbox) -> tuple[int, int, int]:
        """``(hard hits, outside the axes, arrow points covered)``: lower is better."""
        grown = box.padded(3.0)
        hard = sum(_overlap(grown, b) > 0 for b in self.boxes)
        hard += sum(_rect_hits_circle(grown, c, r) for c, r in self.circles)
        room = box.padded(_FRAME_PAD_PX)
        outside = int(room.x0 < self.frame.x0 or room.y0 < self.frame.y0
                      or room.x1 > self.frame.x1 or room.y1 > self.frame.y1)
        pts = self.points
        covered = int(((pts[:, 0] > box.x0) & (pts[:, 0] < box.x1)
                       & (pts[:, 1] > box.y0) & (pts[:, 1] < box.y1)).sum()) if len(pts) else 0
        return hard, outside, covered


def _best(box: Bbox, centres: Sequence[np.ndarray], obstacles: _Obstacles) -> int:
    """Index of the first candidate centre with the best score (candidates come in preference order)."""
    best, best_score = 0, None
    for i, c in enumerate(centres):
        s = obstacles.score(_moved(box, c))
        if s == (0, 0, 0):
            return i
        if best_score is None or s < best_score:
            best, best_score = i, s
    if best_score is not None and best_score[0]:
        logger.debug("no free place for a label: it covers %d other label(s) or area(s)",
                     best_score[0])
    return best


def _outward_centre(p: np.ndarray, n: np.ndarray, box: Bbox, gap: float) -> np.ndarray:
    """Centre of ``box`` put ``gap`` pixels from point ``p`` in direction ``n``."""
    half = abs(n[0]) * box.width / 2 + abs(n[1]) * box.height / 2
    return p + n * (gap + half)


# --------------------------------------------------------------------------- one panel


@dataclass
class _Arrow:
    edge: DrawnEdge
    kind: str
    count: int
    points: np.ndarray  # control points, data coordinates
    cubic: bool


class _Panel:
    """One axes: surfaces, areas, arrows and labels of one :class:`ObjectMap`."""

    def __init__(self, ax: Axes, omap: ObjectMap | None, pos: dict[str, np.ndarray],
                 radius: dict[str, float], surfaces: Sequence[Surface], max_count: int):
        self.ax, self.pos, self.radius = ax, pos, radius
        self.edges = omap.edges if omap is not None else ()
        self.max_count = max_count
        used = {n for e in self.edges for n in (e.source, e.target)}
        self.surface_labels: list[Text] = []
        self.surface_outlines = []
        for i, s in enumerate(sorted(surfaces, key=lambda s: (float(s.center[2]), s.name))):
            outline = _surface_outline(s)
            ax.add_patch(Polygon(outline, closed=True, facecolor=_SURFACE_FACES[min(i, 3)],
                                 edgecolor=_SURFACE_EDGE, linewidth=1.0, zorder=1,
                                 gid=f"surface:{s.name}"))
            self.surface_outlines.append(outline)
            self.surface_labels.append(ax.text(
                *outline.mean(axis=0), s.name, ha="center", va="center", fontsize=8,
                fontstyle="italic", color=_SURFACE_TEXT, zorder=1.5, gid=SURFACE_LABEL_GID,
                in_layout=False))
        self.area_labels: dict[str, Text] = {}
        self.circles: dict[str, Circle] = {}
        self.faded = {n: bool(self.edges) and n not in used for n in pos}
        for n in sorted(pos, key=lambda n: (-radius[n], n)):  # smaller areas on top
            faded = self.faded[n]
            self.circles[n] = ax.add_patch(Circle(
                pos[n], radius[n], facecolor=_FADED_FACE if faded else _AREA_FACE,
                edgecolor=_FADED_EDGE if faded else _AREA_EDGE, linewidth=1.0 if faded else 1.5,
                alpha=0.95, zorder=2, gid=f"area:{n}"))
            self.area_labels[n] = ax.text(
                *pos[n], str(n), ha="center", va="center", fontsize=_AREA_FONTSIZE,
                fontweight="bold", color=_FADED_TEXT if faded else _AREA_TEXT, zorder=5,
                gid=AREA_LABEL_GID, in_layout=False)
        self.arrow_patches: list[Any] = []  # arrows and leader lines, redrawn by each layout
        self.arrows: list[_Arrow] = []
        self.labels = {e: self._edge_label(e) for e in self.edges}
        self._label_size: dict[DrawnEdge, Bbox] = {}
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(True, color="#ececec", linewidth=0.8)
        ax.set_axisbelow(True)

    def _edge_label(self, e: DrawnEdge) -> AnnotationBbox:
        """The label box of an edge (placed by :meth:`layout`)."""
        rows = [TextArea(text, textprops={"color": color, "fontsize": _LABEL_FONTSIZE})
                for text, color in e.label_lines()]
        label = AnnotationBbox(
            VPacker(children=rows, align="center", pad=0, sep=1), self.pos[e.source],
            xycoords="data", box_alignment=(0.5, 0.5), frameon=True, pad=0.25, zorder=6,
            bboxprops={"boxstyle": "round,pad=0.25", "facecolor": "white",
                       "edgecolor": "#c8c8c8", "linewidth": 0.6, "alpha": 0.92})
        label.set_gid(f"{EDGE_LABEL_GID}:{e.source}->{e.target}|{e.grasp}")
        label.set_in_layout(False)
        self.ax.add_artist(label)
        return label

    # ---- extents

    def static_extent(self) -> np.ndarray:
        """``[[xmin, ymin], [xmax, ymax]]`` of the area circles and surfaces, metres."""
        pts = [p + s * self.radius[n] for n, p in self.pos.items() for s in (-1, 1)]
        pts += [xy for o in self.surface_outlines for xy in o]
        if not pts:
            return np.array([[-0.5, -0.5], [0.5, 0.5]])
        pts = np.array(pts)
        return np.array([pts.min(axis=0), pts.max(axis=0)])

    # ---- one layout round at the current limits

    def _metres_per_pixel(self) -> float:
        t = self.ax.transData
        return 1.0 / float(t.transform((1.0, 0.0))[0] - t.transform((0.0, 0.0))[0])

    def layout(self, renderer: RendererBase) -> np.ndarray:
        """Draw arrows and place labels at the current limits; return the extent all needs (m)."""
        for arrow in self.arrow_patches:
            arrow.remove()
        self.arrow_patches, self.arrows = [], []
        self.ax.apply_aspect()
        mpp = self._metres_per_pixel()
        clear, small = {}, []
        for n, t in self.area_labels.items():
            t.set_position(self.pos[n])
            bb = t.get_window_extent(renderer)
            if self.radius[n] / mpp >= 0.5 * math.hypot(bb.width, bb.height):
                clear[n] = self.radius[n]  # the name fits inside
                self.circles[n].set_radius(self.radius[n])
            else:  # smaller than its name (or a point): a dot at least, named beside it
                small.append(n)
                self.circles[n].set_radius(max(self.radius[n], _DOT_PX * mpp))
                clear[n] = self.circles[n].get_radius() + 2.0 * mpp
        self._build_arrows(clear, mpp)
        obstacles = self._obstacles(renderer, skip=small)
        boxes = self._place_small_area_names(renderer, small, obstacles)
        boxes += self._place_surface_labels(renderer, obstacles)
        boxes += self._place_edge_labels(renderer, obstacles)
        need = [self.static_extent()]
        for arrow in self.arrows:
            pts = self._curve(arrow, np.linspace(0, 1, 25))
            need.append(np.array([pts.min(axis=0), pts.max(axis=0)]))
        inv = self.ax.transData.inverted()
        for bb in boxes:
            bb = bb.padded(_FRAME_PAD_PX)
            need.append(inv.transform([[bb.x0, bb.y0], [bb.x1, bb.y1]]))
        need = np.array(need)
        return np.array([need[:, 0].min(axis=0), need[:, 1].max(axis=0)])

    def _curve(self, a: _Arrow, t: np.ndarray) -> np.ndarray:
        return _cubic_points(a.points, t) if a.cubic else _quad_points(*a.points, t)

    def _build_arrows(self, clear: dict[str, float], mpp: float) -> None:
        pos = self.pos
        neighbours: dict[str, set[str]] = defaultdict(set)
        for e in self.edges:
            neighbours[e.source].add(e.target)
            neighbours[e.target].add(e.source)
        span = float(np.max(np.ptp(self.static_extent(), axis=0)))
        level: dict[tuple[str, str], int] = defaultdict(int)
        for e in self.edges:
            for kind, count in e.counts:
                j = level[(e.source, e.target)]
                level[(e.source, e.target)] += 1
                if e.source == e.target:
                    theta = _loop_direction(e.source, pos, neighbours[e.source], 0.25 * span)
                    r = clear[e.source]
                    pts = _loop(pos[e.source], r, theta,
                                (_LOOP_PX + _LOOP_STEP_PX * j) * mpp + 0.6 * r)
                    arrow = _Arrow(e, kind, count, np.array(pts), True)
                    codes = [MplPath.MOVETO] + [MplPath.CURVE4] * 3
                else:
                    pts = _arc(pos[e.source], pos[e.target], clear[e.source], clear[e.target],
                               0.13 + 0.09 * j)
                    arrow = _Arrow(e, kind, count, np.array(pts), False)
                    codes = [MplPath.MOVETO] + [MplPath.CURVE3] * 2
                width = 1.0 + 3.0 * count / self.max_count
                patch = FancyArrowPatch(
                    path=MplPath(arrow.points, codes), arrowstyle="-|>",
                    mutation_scale=9 + 2.2 * width, color=KIND_COLORS[kind], linewidth=width,
                    zorder=3, gid=f"{e.source}->{e.target}|{e.grasp}|{kind}")
                self.ax.add_patch(patch)
                self.arrow_patches.append(patch)
                self.arrows.append(arrow)

    def _obstacles(self, renderer: RendererBase, skip: Iterable[str] = ()) -> _Obstacles:
        """Area names (but ``skip``'s) and circles, arrows and the frame at the current limits."""
        t = self.ax.transData
        mpp = self._metres_per_pixel()
        circles = [(t.transform(self.pos[n]), self.circles[n].get_radius() / mpp)
                   for n in sorted(self.pos)]
        skip = set(skip)
        names = [a.get_window_extent(renderer) for n, a in self.area_labels.items()
                 if n not in skip]
        samples = [t.transform(self._curve(a, np.linspace(0.05, 0.95, 24))) for a in self.arrows]
        points = np.concatenate(samples) if samples else np.zeros((0, 2))
        return _Obstacles(names, circles, points, self.ax.get_window_extent(renderer))

    def _place_small_area_names(self, renderer: RendererBase, small: Sequence[str],
                                obstacles: _Obstacles) -> list[Bbox]:
        """Name each area too small to hold its name next to it, off arrows and labels."""
        t = self.ax.transData
        mpp = self._metres_per_pixel()
        placed = []
        for n in small:
            label = self.area_labels[n]
            box = label.get_window_extent(renderer)
            c = t.transform(self.pos[n])
            r = self.circles[n].get_radius() / mpp
            dirs = [np.array([math.cos(a), math.sin(a)]) for a in _NAME_ANGLES]
            candidates = [_outward_centre(c + d * r, d, box, gap) for gap in (3.0, 9.0) for d in dirs]
            best = candidates[_best(box, candidates, obstacles)]
            label.set_position(t.inverted().transform(best))
            placed.append(_moved(box, best))
            obstacles.boxes = [*obstacles.boxes, placed[-1]]
        return placed

    def _place_surface_labels(self, renderer: RendererBase, obstacles: _Obstacles) -> list[Bbox]:
        """Put each surface's name in a free corner (inside, else just outside); return the boxes."""
        t = self.ax.transData
        free = _Obstacles(obstacles.boxes, obstacles.circles, np.zeros((0, 2)), obstacles.frame)
        placed = []
        for label, outline in zip(self.surface_labels, self.surface_outlines, strict=True):
            label.set_position(outline.mean(axis=0))
            box = label.get_window_extent(renderer)
            corners = t.transform(outline)
            lo, hi = corners.min(axis=0), corners.max(axis=0)
            w, h, pad = box.width / 2, box.height / 2, 4.0
            inside = [np.array([lo[0] + w + pad, hi[1] - h - pad]),
                      np.array([hi[0] - w - pad, hi[1] - h - pad]),
                      np.array([lo[0] + w + pad, lo[1] + h + pad]),
                      np.array([hi[0] - w - pad, lo[1] + h + pad])]
            outside = [np.array([lo[0] + w, hi[1] + h + 2]), np.array([lo[0] + w, lo[1] - h - 2])]
            candidates = inside + outside
            best = candidates[_best(box, candidates, free)]
            label.set_position(t.inverted().transform(best))
            placed.append(_moved(box, best))
            free.boxes = [*free.boxes, placed[-1]]
        obstacles.boxes = [*obstacles.boxes, *placed]
        return placed

    def _label_candidates(self, a: _Arrow, box: Bbox) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
        """``(box centre, curve point, outward unit normal, gap)`` in preference order (display)."""
        t = self.ax.transData
        if a.cubic:
            centre = t.transform(self.pos[a.edge.source])
            pts = t.transform(self._curve(a, np.array(_ALONG_LOOP)))
            normals = [_unit(p - centre) for p in pts]
        else:
            p0, c, p1 = t.transform(a.points)
            side = _unit(c - (p0 + p1) / 2)
            ts = np.array(_ALONG)
            pts = _quad_points(p0, c, p1, ts)
            tangents = 2 * (1 - ts)[:, None] * (c - p0) + 2 * ts[:, None] * (p1 - c)
            normals = []
            for tan in tangents:
                n = _unit(np.array([-tan[1], tan[0]]))
                normals.append(n if n @ side >= 0 else -n)
        out = [(_outward_centre(p, n, box, gap), p, n, gap)
               for gap in _OFFSETS_PX for p, n in zip(pts, normals, strict=True)]
        # last resort: the inner side (where the other direction's arrows run)
        return out + [(_outward_centre(p, -n, box, gap), p, -n, gap)
                      for gap in _OFFSETS_PX for p, n in zip(pts, normals, strict=True)]

    def _place_edge_labels(self, renderer: RendererBase, obstacles: _Obstacles) -> list[Bbox]:
        """Put each edge's label at its first free candidate; return the boxes."""
        outermost: dict[DrawnEdge, _Arrow] = {}
        for a in self.arrows:  # arrows come innermost first
            outermost[a.edge] = a
        inv = self.ax.transData.inverted()
        placed = []
        for e in self.edges:
            label = self.labels[e]
            if e not in self._label_size:
                bb = label.get_window_extent(renderer)
                self._label_size[e] = Bbox.from_bounds(0.0, 0.0, bb.width, bb.height)
            box = self._label_size[e]
            candidates = self._label_candidates(outermost[e], box)
            best, p, n, gap = candidates[_best(box, [c[0] for c in candidates], obstacles)]
            label.xy = label.xybox = tuple(inv.transform(best))
            if gap >= _LEADER_PX:  # far from its curve: a thin line tells which curve it is
                ends = inv.transform([p, p + n * gap])
                leader = Line2D(ends[:, 0], ends[:, 1], color="#8a8a8a", linewidth=0.7,
                                zorder=5.5, gid="leader")
                self.ax.add_line(leader)
                self.arrow_patches.append(leader)
            placed.append(_moved(box, best))
            obstacles.boxes = [*obstacles.boxes, placed[-1]]
        return placed


def _match_box(ax: Axes, want: np.ndarray) -> np.ndarray:
    """``want`` widened about its centre to the shape of the axes box (equal aspect, no warning)."""
    box = ax.get_position(original=True)
    fw, fh = ax.figure.get_size_inches()
    box_ratio = (box.height * fh) / (box.width * fw)
    size = want[1] - want[0]
    centre = want.mean(axis=0)
    if size[1] / size[0] < box_ratio:
        size[1] = size[0] * box_ratio
    else:
        size[0] = size[1] / box_ratio
    return np.array([centre - size / 2, centre + size / 2])


def _fit(panels: list[_Panel], renderer: RendererBase) -> None:
    """Grow every panel's limits until its arrows and labels fit, placing labels at the final scale."""
    for p in panels:
        lo, hi = p.static_extent()
        margin = 0.06 * float(max(hi - lo)) + 0.02
        want = np.array([lo - margin, hi + margin])
        for _ in range(_MAX_FIT_ROUNDS):
            want = _match_box(p.ax, want)
            p.ax.set_xlim(want[0, 0], want[1, 0])
            p.ax.set_ylim(want[0, 1], want[1, 1])
            need = p.layout(renderer)
            x0, x1 = p.ax.get_xlim()
            y0, y1 = p.ax.get_ylim()
            if (need[0] >= (x0, y0)).all() and (need[1] <= (x1, y1)).all():
                break
            want = np.array([np.minimum(want[0], need[0]), np.maximum(want[1], need[1])])
        else:
            logger.debug("labels of a panel still reach past its axes after %d rounds",
                         _MAX_FIT_ROUNDS)


def _legend(fig: Figure, with_surfaces: bool, with_faded: bool, max_count: int,
            ncols: int) -> None:
    handles = [Line2D([0], [0], color=KIND_COLORS[k], linewidth=2.5, label=KIND_LABELS[k])
               for k in KINDS]
    handles.append(Line2D([0], [0], color="#777777", linewidth=4.0,
                          label=f"thicker = more actions (thickest: n={max_count})"))
    handles.append(Line2D([0], [0], marker="o", markersize=13, linestyle="none",
                          markerfacecolor=_AREA_FACE, markeredgecolor=_AREA_EDGE,
                          label="Location Area (circle radius = the area's extent)"))
    if with_faded:
        handles.append(Line2D([0], [0], marker="o", markersize=13, linestyle="none",
                              markerfacecolor=_FADED_FACE, markeredgecolor=_FADED_EDGE,
                              label="an area the panel's objects never used"))
    if with_surfaces:
        handles.append(Patch(facecolor=_SURFACE_FACES[0], edgecolor=_SURFACE_EDGE,
                             label="support surface (seen from above)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=ncols, frameon=False,
               fontsize=9, title_fontsize=9, alignment="center",
               title="labels, one line per arrow colour:\n"
                     "P = connection relevance (share of the edge's actions in that category), "
                     "n = number of those actions")


def functionality_map_figure(G: nx.MultiDiGraph, *, object: str | None = None,
                             title: str | None = None,
                             surfaces: Sequence[Mapping[str, Any] | Surface] | None = None,
                             dpi: int = 110) -> Figure:
    """Lay out a Functionality Map in the style of the paper's Fig. 5 on an Agg Figure.

    Parameters
    ----------
    G : networkx.MultiDiGraph
        A map from :mod:`knowledge.maps.functionality_map`.
    object : str, optional
        Draw only this object's connections; default: one panel per distinct object map.
    title : str, optional
        Figure title (default: ``"Functionality Map: <scene>"``).
    surfaces : sequence of dict or Surface, optional
        Support surfaces ``{"name", "center": [x, y, z], "normal": [nx, ny, nz],
        "size": [w, d]}`` to draw under the areas; default ``G.graph["surfaces"]``
        when present, else none. Unbounded surfaces are left out.
    dpi : int
        Resolution the labels are placed for (and the PNG is written at).

    Returns
    -------
    matplotlib.figure.Figure
        Laid out and frozen (no layout engine): its artists' window extents are final.

    Raises
    ------
    UnknownNameError
        ``object`` is not in the map.
    """
    if object is not None and object not in object_names(G):
        names = object_names(G)
        raise UnknownNameError(
            f"object {object!r} is not in the Functionality Map of scene "
            f"{G.graph.get('scene')!r} (known: {', '.join(names) or 'none'})"
        )
    maps: list[ObjectMap | None] = list(object_maps(G, object)) or [None]
    raw = surfaces if surfaces is not None else (G.graph.get("surfaces") or ())
    surfs = [s for s in (_surface_of(item) for item in raw) if s is not None]
    pos, radius = {}, {}
    for n, d in G.nodes(data=True):
        c = d.get("center")
        pos[str(n)] = np.array([float(c[0]), float(c[1])]) if c is not None else np.zeros(2)
        radius[str(n)] = max(float(d.get("radius") or 0.0), 0.0)
    max_count = max((n for m in maps if m for e in m.edges for _, n in e.counts), default=1)

    # the panel's shape follows the map's
    probe = [p + s * radius[n] for n, p in pos.items() for s in (-1, 1)]
    probe += [xy for s in surfs for xy in _surface_outline(s)]
    ext = np.ptp(np.array(probe), axis=0) if probe else np.array([1.0, 1.0])
    aspect = float(np.clip((ext[1] + 0.1) / (ext[0] + 0.1), 0.5, 1.2))
    ncols = 1 if len(maps) == 1 else 2 if len(maps) in (2, 4) else 3
    nrows = math.ceil(len(maps) / ncols)
    panel_w = 7.0 if len(maps) == 1 else 5.8
    fig = Figure(figsize=(ncols * (panel_w + 0.8), nrows * (panel_w * aspect + 1.2) + 1.6),
                 dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    panels = []
    for i, omap in enumerate(maps):
        ax = fig.add_subplot(nrows, ncols, i + 1)
        panels.append(_Panel(ax, omap, pos, radius, surfs, max_count))
        if omap is None:
            ax.set_title("no connections" if G.number_of_edges() == 0 else "all objects",
                         fontsize=10)
        else:
            ax.set_title(omap.title(), fontsize=10)
    _legend(fig, bool(surfs), any(any(p.faded.values()) for p in panels), max_count,
            2 if ncols == 1 else 3)
    fig.suptitle(title if title is not None else f"Functionality Map: {G.graph.get('scene', '')}")
    # Constrained layout places the axes for the tick labels of the fitted limits, then is
    # frozen so the labels' pixels stay where they were measured; the labels are placed again.
    renderer = fig.canvas.get_renderer()
    fig.get_layout_engine().execute(fig)
    _fit(panels, renderer)
    for p in panels:  # the new box may widen the limits: quietly (they are fitted again below)
        p.ax.set_autoscale_on(True)
    fig.get_layout_engine().execute(fig)
    fig.set_layout_engine("none")
    _fit(panels, renderer)
    return fig


def draw_functionality_map(G: nx.MultiDiGraph, path: str | PathLike, *, object: str | None = None,
                           title: str | None = None,
                           surfaces: Sequence[Mapping[str, Any] | Surface] | None = None,
                           dpi: int = 110) -> Path:
    """Draw a Functionality Map to a PNG file in the style of the paper's Fig. 5.

    Parameters
    ----------
    G : networkx.MultiDiGraph
        A map from :mod:`knowledge.maps.functionality_map`.
    path : str or PathLike
        Output PNG file.
    object : str, optional
        Draw only this object's connections; default: one panel per distinct object map.
    title : str, optional
        Figure title (default: the scene's name).
    surfaces : sequence of dict or Surface, optional
        Support surfaces to draw (default: ``G.graph["surfaces"]``, if any); see
        :func:`functionality_map_figure`.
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
    fig = functionality_map_figure(G, object=object, title=title, surfaces=surfaces, dpi=dpi)
    fig.savefig(path, dpi=dpi, format="png")
    logger.info("drew the Functionality Map of %s to %s", G.graph.get("scene"), path)
    return path
