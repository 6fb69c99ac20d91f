"""Fig.-5-style drawing of a Functionality Map: what the picture shows, measured on the Figure."""

from __future__ import annotations

import itertools

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.offsetbox import AnnotationBbox
from matplotlib.patches import FancyArrowPatch, Polygon
from matplotlib.path import Path as MplPath
from matplotlib.text import Text

from integration.drawing import (
    AREA_LABEL_GID,
    EDGE_LABEL_GID,
    draw_functionality_map,
    functionality_map_figure,
    object_maps,
)
from knowledge.areas.batch import LocationArea
from knowledge.errors import UnknownNameError
from knowledge.maps.functionality_map import (
    KIND_COLORS,
    build_functionality_map,
    new_functionality_map,
)
from knowledge.records.action import ActionRecord

AREAS = [
    LocationArea("LA1", np.array([0.0, 0.0, 0.75]), 0.03, np.eye(3) * 1e-4, 8),
    LocationArea("LA2", np.array([0.6, 0.0, 0.80]), 0.02, np.eye(3) * 1e-4, 9),
    LocationArea("LA3", np.array([0.3, 0.5, 0.75]), 0.05, np.eye(3) * 1e-4, 2),
]
TABLE = {"name": "table", "center": [0.3, 0.2, 0.70], "normal": [0, 0, 1], "size": [1.4, 1.0]}
BOX = {"name": "box", "center": [0.6, 0.0, 0.78], "normal": [0, 0, 1], "size": [0.3, 0.2]}


def act(s, e, obj="cup", mode="lift", path="constrained", grasp=None):
    return ActionRecord(obj, None, 0.0, 1.0, mode, path, False, 1.0, 0.1,
                        (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), start_area=s, end_area=e, grasp=grasp)


def cup_like(obj, grasp=None):
    """LA1 -> LA2: 4 lifts and 2 pushes; back once; a push LA2 -> LA3; an arbitrary self-loop on LA3."""
    return ([act("LA1", "LA2", obj, grasp=grasp)] * 4
            + [act("LA1", "LA2", obj, mode="push", grasp=grasp)] * 2
            + [act("LA2", "LA1", obj, grasp=grasp), act("LA2", "LA3", obj, mode="push", grasp=grasp),
               act("LA3", "LA3", obj, path="arbitrary", grasp=grasp)])


@pytest.fixture()
def fmap():
    """cup and mug (another grasp) share one map; milk has its own."""
    acts = cup_like("cup", "handle") + cup_like("mug", "power") + [act("LA1", "LA3", "milk")]
    G = build_functionality_map("kitchen-1", AREAS, acts)
    G.graph["surfaces"] = [TABLE, BOX]
    return G


def panels(fig):
    return [ax for ax in fig.axes if ax.get_title()]


def arrows(ax):
    return {p.get_gid(): p for p in ax.patches if isinstance(p, FancyArrowPatch)}


def edge_labels(ax):
    return {a.get_gid(): a for a in ax.artists
            if isinstance(a, AnnotationBbox) and a.get_gid().startswith(EDGE_LABEL_GID)}


def label_lines(label):
    return [t.get_text() for t in label.findobj(Text) if t.get_text()]


def curve(patch):
    """Vertices of an arrow's drawn path (body and head) in data coordinates."""
    path = patch.get_path()
    return path.vertices[path.codes != MplPath.CLOSEPOLY]


def panel_of(fig, name):
    (ax,) = [ax for ax in panels(fig) if name in ax.get_title()]
    return ax


def test_objects_with_identical_maps_share_one_panel_titled_with_names_and_grasps(fmap):
    fig = functionality_map_figure(fmap)
    titles = [ax.get_title() for ax in panels(fig)]
    assert len(titles) == len(object_maps(fmap)) == 2
    shared = panel_of(fig, "cup").get_title()
    assert "mug" in shared and "handle" in shared and "power" in shared
    assert "9 actions each" in shared
    assert "cup" not in panel_of(fig, "milk").get_title()
    # a different count makes a different map
    acts = cup_like("cup") + cup_like("mug")[1:]
    assert len(panels(functionality_map_figure(build_functionality_map("k", AREAS, acts)))) == 2


def test_an_object_with_several_grasps_keeps_them_apart():
    acts = cup_like("cup", "handle") + [act("LA1", "LA2", "cup", grasp="side")]
    (omap,) = object_maps(build_functionality_map("k", AREAS, acts))
    assert {(e.source, e.target, e.grasp) for e in omap.edges} >= {
        ("LA1", "LA2", "handle"), ("LA1", "LA2", "side")}
    fig = functionality_map_figure(build_functionality_map("k", AREAS, acts))
    labels = edge_labels(panels(fig)[0])
    assert "[side]" in label_lines(labels[f"{EDGE_LABEL_GID}:LA1->LA2|side"])
    # two connections LA1 -> LA2 (handle: constrained + push; side: constrained) -> three arrows
    assert len([g for g in arrows(panels(fig)[0]) if g.startswith("LA1->LA2|")]) == 3


def test_every_category_on_an_edge_has_an_arrow_of_its_colour_and_width_by_count(fmap):
    ax = panel_of(functionality_map_figure(fmap), "cup")
    drawn = arrows(ax)
    expected = {f"{u}->{v}|None|{k}"
                for u, v, d in fmap.edges(data=True) if d["object"] == "cup"
                for k, n in d["kind"].items() if n}
    assert set(drawn) == expected  # the 2 pushes among 4 lifts LA1 -> LA2 are there
    for gid, patch in drawn.items():
        assert patch.get_edgecolor() == pytest.approx(to_rgba(KIND_COLORS[gid.rsplit("|", 1)[1]]))
    assert (drawn["LA1->LA2|None|constrained"].get_linewidth()
            > drawn["LA1->LA2|None|push"].get_linewidth())


def test_labels_give_each_category_its_relevance_and_count(fmap):
    labels = edge_labels(panel_of(functionality_map_figure(fmap), "cup"))
    assert label_lines(labels[f"{EDGE_LABEL_GID}:LA1->LA2|None"]) == ["P=0.67  n=4", "P=0.33  n=2"]
    assert label_lines(labels[f"{EDGE_LABEL_GID}:LA3->LA3|None"]) == ["P=1.00  n=1"]


def test_both_directions_curve_to_opposite_sides_and_the_self_loop_leaves_its_area(fmap):
    drawn = arrows(panel_of(functionality_map_figure(fmap), "cup"))

    def side(gid):  # sign of the path's bulge relative to the line LA1 -> LA2 (y = 0)
        y = curve(drawn[gid])[:, 1]
        return np.sign(y[np.argmax(np.abs(y))])

    assert side("LA1->LA2|None|constrained") == -side("LA2->LA1|None|constrained")
    loop = curve(drawn["LA3->LA3|None|arbitrary"])
    dist = np.hypot(*(loop - AREAS[2].center[:2]).T)
    assert dist[0] >= AREAS[2].radius - 1e-9  # it starts on the area's border ...
    assert dist.max() > 2 * dist[0]  # ... goes out, and comes back with its head
    assert dist[-4:].min() < 1.5 * dist[0]


def crowded_map():
    """Five close areas, both directions between neighbours, loops, mixed categories."""
    xy = [(0.0, 0.0), (0.25, 0.05), (0.1, 0.3), (0.4, 0.3), (0.3, -0.2)]
    areas = [LocationArea(f"LA{i + 1}", np.array([x, y, 0.75]), 0.04, np.eye(3) * 1e-4, 4)
             for i, (x, y) in enumerate(xy)]
    acts = []
    for i, j in itertools.permutations(range(5), 2):
        if abs(i - j) == 1 or {i, j} == {0, 4}:
            acts += [act(f"LA{i + 1}", f"LA{j + 1}")] * (1 + (i + j) % 3)
            if (i + j) % 2:
                acts.append(act(f"LA{i + 1}", f"LA{j + 1}", mode="push"))
    acts += [act("LA1", "LA1", path="arbitrary"), act("LA3", "LA3", path="arbitrary")]
    return build_functionality_map("crowded", areas, acts)


@pytest.mark.parametrize("make", [crowded_map, lambda: build_functionality_map(
    "k", AREAS, cup_like("cup") + [act("LA1", "LA3", "milk")])], ids=["crowded", "fixture"])
def test_label_boxes_overlap_neither_each_other_nor_area_names(make):
    fig = functionality_map_figure(make(), surfaces=[TABLE])
    renderer = fig.canvas.get_renderer()
    assert sum(len(edge_labels(ax)) for ax in panels(fig)) >= 5
    for ax in panels(fig):
        labels = [a.get_window_extent(renderer) for a in edge_labels(ax).values()]
        names = [t.get_window_extent(renderer) for t in ax.texts if t.get_gid() == AREA_LABEL_GID]
        for a, b in itertools.combinations(labels, 2):
            assert not a.overlaps(b)
        for a in labels:
            assert not any(a.overlaps(n) for n in names)
            # and inside the axes
            frame = ax.get_window_extent(renderer)
            assert frame.x0 <= a.x0 and a.x1 <= frame.x1 and frame.y0 <= a.y0 and a.y1 <= frame.y1


def test_axes_are_metres_seen_from_above_and_contain_every_area_and_surface(fmap):
    for ax in panels(functionality_map_figure(fmap)):
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        assert ax.get_aspect() == 1.0
        assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
        for a in AREAS:
            assert x0 <= a.center[0] - a.radius and a.center[0] + a.radius <= x1
            assert y0 <= a.center[1] - a.radius and a.center[1] + a.radius <= y1
        for s in (TABLE, BOX):
            (cx, cy, _), (w, d) = s["center"], s["size"]
            assert x0 <= cx - w / 2 and cx + w / 2 <= x1 and y0 <= cy - d / 2 and cy + d / 2 <= y1
        # zoomed: the table (1.4 x 1.0 m) fills a good part of the view
        assert (x1 - x0) < 2.2 and (y1 - y0) < 2.0


def test_without_surfaces_the_view_is_zoomed_to_the_areas():
    G = build_functionality_map("k", AREAS, cup_like("cup"))
    (ax,) = panels(functionality_map_figure(G))
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert not [p for p in ax.patches if isinstance(p, Polygon)]
    # the areas span 0.65 x 0.57 m: the view is not the quarter-filled picture of old
    assert max(x1 - x0, y1 - y0) < 1.6


def test_surfaces_are_drawn_stacked_with_their_names(fmap):
    ax = panel_of(functionality_map_figure(fmap), "cup")
    polys = [p for p in ax.patches if isinstance(p, Polygon)]
    assert [p.get_gid() for p in polys] == ["surface:table", "surface:box"]  # box over the table
    table = polys[0].get_xy()
    assert table[:, 0].min() == pytest.approx(-0.4) and table[:, 1].max() == pytest.approx(0.7)
    names = sorted(t.get_text() for t in ax.texts if t.get_gid() == "surface-label")
    assert names == ["box", "table"]
    # the argument wins over the graph; an unbounded surface is not drawn
    floor = {"name": "floor", "center": [0, 0, 0], "normal": [0, 0, 1], "size": [np.inf, np.inf]}
    ax = panel_of(functionality_map_figure(fmap, surfaces=[BOX, floor]), "cup")
    assert [p.get_gid() for p in ax.patches if isinstance(p, Polygon)] == ["surface:box"]


def test_the_legend_explains_colours_p_n_and_circles(fmap):
    (legend,) = functionality_map_figure(fmap).legends
    texts = " | ".join(t.get_text() for t in legend.get_texts())
    for words in ("constrained trajectory", "pushed object", "arbitrary movement",
                  "Location Area (circle radius", "support surface"):
        assert words in texts
    title = legend.get_title().get_text()
    assert "P = connection relevance" in title and "n = number" in title
    G = build_functionality_map("k", AREAS, cup_like("cup"))
    (legend,) = functionality_map_figure(G).legends
    assert "support surface" not in " ".join(t.get_text() for t in legend.get_texts())


def read_png(path):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return mpimg.imread(path)


def test_writes_the_same_png_every_time_and_one_object_on_request(fmap, tmp_path):
    a = draw_functionality_map(fmap, tmp_path / "a.png", title="test")
    b = draw_functionality_map(fmap, tmp_path / "b.png", title="test")
    assert a.read_bytes() == b.read_bytes()
    img = read_png(a)
    assert len(np.unique(img[..., :3].reshape(-1, 3), axis=0)) > 10
    one = functionality_map_figure(fmap, object="milk")
    assert [ax.get_title().splitlines()[0] for ax in panels(one)] == ["milk"]
    assert set(arrows(panels(one)[0])) == {"LA1->LA3|None|constrained"}


def test_empty_map_and_unknown_object(tmp_path):
    G = new_functionality_map("empty", AREAS)
    img = read_png(draw_functionality_map(G, tmp_path / "empty.png"))
    assert img[..., :3].std() > 0
    assert [ax.get_title() for ax in panels(functionality_map_figure(G))] == ["no connections"]
    with pytest.raises(UnknownNameError, match="vase"):
        draw_functionality_map(G, tmp_path / "x.png", object="vase")
