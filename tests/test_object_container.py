"""Object Container: Table III counts, maximal acceleration, rotation, grasps, export."""

from __future__ import annotations

import json

import numpy as np
import pytest

from knowledge.action import ActionRecord
from knowledge.errors import ConfigurationError
from knowledge.object_container import ObjectContainer, build_containers


def act(acc_class, rotation, acc=1.0, obj="milk", cls="carton", grasp=None):
    return ActionRecord(obj, cls, 0.0, 1.0, "lift", "constrained", rotation, acc, 0.1,
                        (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), acceleration_class=acc_class, grasp=grasp)


def table_iii_milk():
    """The paper's Table III row for the milk: class 1: 3 / 3, class 2: 6 / 3, class 3: 3 / 0."""
    layout = [(1, False, 3), (1, True, 3), (2, False, 6), (2, True, 3), (3, False, 3)]
    return [act(c, r) for c, r, n in layout for _ in range(n)]


def test_acceleration_table_counts_table_iii_layout():
    oc = ObjectContainer.from_actions(table_iii_milk())
    np.testing.assert_array_equal(oc.acceleration_table(), [[3, 3], [6, 3], [3, 0]])
    assert oc.n_actions == 18
    assert oc.rotation_count == 6
    assert oc.rotation_fraction == pytest.approx(6 / 18)
    assert oc.allow_rotation is True  # 0.33 >= 0.25
    assert ObjectContainer.from_actions(table_iii_milk(), rotation_threshold=0.5).allow_rotation is False
    assert oc.class_name == "carton"
    assert oc.max_acceleration_class == 3


def test_maximal_acceleration_and_robust_quantile():
    accs = [0.5, 2.0, 1.0, 4.0, 3.0]
    oc = ObjectContainer("cup", acceleration_quantile=0.5)
    for a in accs:
        oc.add(act(1, False, acc=a, obj="cup"))
    assert oc.max_acceleration == 4.0
    assert oc.max_acceleration_robust == pytest.approx(2.0)  # median of the five
    oc9 = ObjectContainer.from_actions([act(1, False, acc=a, obj="cup") for a in accs])
    # 0.9 quantile, linear interpolation between sorted values 3.0 and 4.0 at 0.6
    assert oc9.max_acceleration_robust == pytest.approx(3.6)


def test_grasps_unclassified_and_growing_table():
    acts = [act(1, False, grasp="handle"), act(1, True, grasp="handle"),
            act(None, False, grasp="side"), act(4, True), act(2, False, grasp="side"),
            act(2, False, grasp="handle")]
    oc = ObjectContainer.from_actions(acts)
    assert dict(oc.grasps) == {"handle": 3, "side": 2}
    assert oc.grasp == "handle"
    assert oc.unclassified_acceleration == 1
    np.testing.assert_array_equal(oc.acceleration_table(), [[1, 1], [2, 0], [0, 0], [0, 1]])
    assert oc.n_acceleration_classes == 4


def test_empty_container_has_no_evidence():
    oc = ObjectContainer("vase")
    d = oc.to_dict()
    assert d["max_acceleration"] is None
    assert d["allow_rotation"] is None
    assert d["rotation_fraction"] is None
    assert d["acceleration_classes"] == [
        {"class": 1, "no_rotation": 0, "rotation": 0},
        {"class": 2, "no_rotation": 0, "rotation": 0},
        {"class": 3, "no_rotation": 0, "rotation": 0},
    ]


def test_to_dict_has_contract_keys_and_round_trips():
    oc = ObjectContainer.from_actions(table_iii_milk() + [act(None, False, grasp="top")],
                                      state="filled")
    d = oc.to_dict()
    for key in ("class", "state", "max_acceleration", "allow_rotation", "acceleration_classes"):
        assert key in d
    assert d["class"] == "carton" and d["state"] == "filled"
    assert d["acceleration_classes"][1] == {"class": 2, "no_rotation": 6, "rotation": 3}
    assert json.loads(json.dumps(d)) == d
    back = ObjectContainer.from_dict(json.loads(json.dumps(d)))
    assert back.to_dict() == d
    # the restored container keeps learning like the original
    back.add(act(3, True, acc=9.0))
    oc.add(act(3, True, acc=9.0))
    assert back.to_dict() == oc.to_dict()
    assert back.max_acceleration == 9.0


def test_from_dict_rejects_inconsistent_records():
    d = ObjectContainer.from_actions(table_iii_milk()).to_dict()
    bad = dict(d, n_actions=17)
    with pytest.raises(ConfigurationError, match="accelerations"):
        ObjectContainer.from_dict(bad)
    missing = {k: v for k, v in d.items() if k != "acceleration_classes"}
    with pytest.raises(ConfigurationError, match="acceleration_classes"):
        ObjectContainer.from_dict(missing)


def test_bad_actions_are_rejected_with_the_field_named():
    oc = ObjectContainer("milk", class_name="carton")
    with pytest.raises(ConfigurationError, match="'milk'"):
        oc.add(act(1, False, obj="cup"))
    with pytest.raises(ConfigurationError, match="class"):
        oc.add(act(1, False, cls="mug"))
    with pytest.raises(ConfigurationError, match="max_acceleration"):
        oc.add(act(1, False, acc=float("nan")))
    with pytest.raises(ConfigurationError, match="acceleration_class"):
        oc.add(act(0, False))
    with pytest.raises(ConfigurationError, match="rotation"):
        oc.add(act(1, "yes"))
    assert oc.n_actions == 0
    with pytest.raises(ConfigurationError, match="rotation_threshold"):
        ObjectContainer("x", rotation_threshold=1.5)


def test_build_containers_splits_by_object():
    acts = [act(1, False, obj="cup", cls="cup"), act(2, True, obj="milk"), act(1, True, obj="cup", cls="cup")]
    cs = build_containers(acts)
    assert list(cs) == ["cup", "milk"]
    assert cs["cup"].n_actions == 2 and cs["milk"].n_actions == 1
    np.testing.assert_array_equal(cs["cup"].acceleration_table(), [[1, 1], [0, 0], [0, 0]])
