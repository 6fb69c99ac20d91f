"""Fig.-5-style drawing of a Functionality Map to PNG."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest

from integration.drawing import draw_functionality_map
from knowledge.areas.batch import LocationArea
from knowledge.errors import UnknownNameError
from knowledge.maps.functionality_map import build_functionality_map, new_functionality_map
from knowledge.records.action import ActionRecord

AREAS = [
    LocationArea("LA1", np.array([0.0, 0.0, 0.75]), 0.03, np.eye(3) * 1e-4, 8),
    LocationArea("LA2", np.array([0.6, 0.0, 0.80]), 0.02, np.eye(3) * 1e-4, 9),
    LocationArea("LA3", np.array([0.3, 0.5, 0.75]), 0.05, np.eye(3) * 1e-4, 2),
]


def act(s, e, obj="cup", mode="lift", path="constrained"):
    return ActionRecord(obj, None, 0.0, 1.0, mode, path, False, 1.0, 0.1,
                        (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), start_area=s, end_area=e)


@pytest.fixture()
def fmap():
    acts = [act("LA1", "LA2")] * 5 + [act("LA1", "LA2", path="arbitrary"), act("LA2", "LA1"),
            act("LA2", "LA3", mode="push"), act("LA3", "LA3", path="arbitrary"),
            act("LA1", "LA3", obj="milk")]
    return build_functionality_map("kitchen-1", AREAS, acts)


def read_png(path):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return mpimg.imread(path)


def test_writes_a_non_blank_png_with_one_panel_per_object(fmap, tmp_path):
    out = draw_functionality_map(fmap, tmp_path / "all.png", title="test")
    img = read_png(out)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    rgb = img[..., :3].reshape(-1, 3)
    assert len(np.unique(rgb, axis=0)) > 10  # not all one colour
    one = read_png(draw_functionality_map(fmap, tmp_path / "cup.png", object="cup"))
    # two objects side by side make a wider picture than one object
    assert img.shape[1] > one.shape[1]


def _count(rgb, color):
    return int((np.abs(rgb - np.asarray(color)).max(axis=-1) < 0.08).sum())


def test_edge_colours_follow_the_dominant_property(fmap, tmp_path):
    green, magenta = (0.0, 0.5, 0.0), (1.0, 0.0, 1.0)  # pushed, arbitrary
    milk = read_png(draw_functionality_map(fmap, tmp_path / "milk.png", object="milk"))[..., :3]
    cup = read_png(draw_functionality_map(fmap, tmp_path / "cup.png", object="cup"))[..., :3]
    # both pictures carry the same legend; only the cup has a pushed and an arbitrary connection
    assert _count(cup, green) > _count(milk, green) + 100
    assert _count(cup, magenta) > _count(milk, magenta) + 100


def test_empty_map_and_unknown_object(tmp_path):
    G = new_functionality_map("empty", AREAS)
    img = read_png(draw_functionality_map(G, tmp_path / "empty.png"))
    assert img[..., :3].std() > 0
    with pytest.raises(UnknownNameError, match="vase"):
        draw_functionality_map(G, tmp_path / "x.png", object="vase")
