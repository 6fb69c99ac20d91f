"""Object Container: Table III counts, maximal acceleration, rotation, grasps, export."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from knowledge.errors import ConfigurationError
from knowledge.maps.handling_prior import HandlingPrior
from knowledge.maps.object_container import ObjectContainer, build_containers
from knowledge.records.action import ActionRecord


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


# ------------------------------------------------------------------ bounded sketch, Atlas priors
def test_accelerations_are_kept_in_a_bounded_sketch():
    rng = np.random.default_rng(0)
    accs = rng.lognormal(0.0, 0.6, size=3000)
    oc = ObjectContainer("cup")
    for a in accs:
        oc.add(act(1, False, acc=float(a), obj="cup"))
    assert oc.acceleration_sketch.count == 3000
    assert oc.max_acceleration == accs.max()  # exact
    assert oc.max_acceleration_robust == pytest.approx(np.quantile(accs, 0.9), rel=0.01)
    d = oc.to_dict()
    assert "accelerations" not in d and d["acceleration_sketch"]["count"] == 3000
    assert d["acceleration_sketch"]["values"] is None  # beyond the exact buffer
    assert len(json.dumps(d)) < 40_000
    back = ObjectContainer.from_dict(json.loads(json.dumps(d)))
    assert back.to_dict() == d
    small = ObjectContainer.from_actions([act(1, False, acc=a, obj="cup") for a in (1.0, 2.0)])
    assert small.to_dict()["acceleration_sketch"]["values"] == [1.0, 2.0]


def test_old_records_with_an_accelerations_list_are_converted():
    d = ObjectContainer.from_actions(table_iii_milk()).to_dict()
    old = {k: v for k, v in d.items() if k not in ("acceleration_sketch", "prior",
                                                   "acceleration_limit", "evidence")}
    old["accelerations"] = [1.0] * 18
    back = ObjectContainer.from_dict(old)
    assert back.to_dict() == d
    with pytest.raises(ConfigurationError, match="accelerations"):
        ObjectContainer.from_dict(dict(old, accelerations=[1.0] * 17))
    with pytest.raises(ConfigurationError, match="accelerations"):
        ObjectContainer.from_dict(dict(old, accelerations=[1.0] * 17 + [-1.0]))


def cup_prior(**changes):
    fields = dict(class_name="cup", state="filled", max_acceleration=2.0, allow_rotation=True,
                  grasp="handle", weight=3.0)
    fields.update(changes)
    return HandlingPrior(**fields)


def test_first_query_is_answered_from_the_prior():
    oc = ObjectContainer("cup-7").set_prior(cup_prior())
    assert oc.class_name == "cup" and oc.state == "filled"
    assert oc.evidence == 0
    assert oc.max_acceleration == 2.0 and oc.acceleration_limit == 2.0
    assert oc.allow_rotation is True and oc.rotation_fraction == 1.0
    assert oc.grasp == "handle"
    assert oc.max_acceleration_robust is None
    no_rot = ObjectContainer("cup-8").set_prior(cup_prior(allow_rotation=False, weight=0.0))
    assert no_rot.allow_rotation is False and no_rot.rotation_fraction == 0.0
    assert ObjectContainer("vase").acceleration_limit is None  # no prior, no evidence


def test_evidence_takes_over_from_the_prior():
    oc = ObjectContainer("cup-7").set_prior(cup_prior())
    acts = [act(1, False, acc=0.5, obj="cup-7", cls="cup", grasp="side") for _ in range(20)]
    limits = []
    for a in acts:
        oc.add(a)
        limits.append(oc.acceleration_limit)
    assert oc.evidence == 20
    assert oc.rotation_fraction == pytest.approx(3 / 23)
    assert oc.allow_rotation is False  # 3 / 23 < 0.25: no longer allowed
    assert oc.max_acceleration == 0.5  # the largest observed, exact
    assert limits[0] == pytest.approx((3 * 2.0 + 1 * 0.5) / 4)
    assert limits[-1] == pytest.approx((3 * 2.0 + 20 * 0.5) / 23)
    assert all(b < a for a, b in zip(limits, limits[1:]))  # moves from the prior towards the data
    assert oc.grasp == "side"
    d = oc.to_dict()
    assert d["prior"] == cup_prior().to_dict()
    assert d["acceleration_limit"] == pytest.approx(limits[-1]) and d["evidence"] == 20
    back = ObjectContainer.from_dict(json.loads(json.dumps(d)))
    assert back.prior == cup_prior()
    assert back.to_dict() == d


def test_without_prior_nothing_changes_and_bad_priors_are_rejected():
    oc = ObjectContainer.from_actions(table_iii_milk())
    d = oc.to_dict()
    assert d["prior"] is None and d["evidence"] == 18
    assert d["acceleration_limit"] == d["max_acceleration_robust"]
    assert d["rotation_fraction"] == pytest.approx(6 / 18)
    with pytest.raises(ConfigurationError, match="class"):
        oc.set_prior(cup_prior())  # a carton is not a cup
    with pytest.raises(ConfigurationError, match="state"):
        ObjectContainer("cup-1", state="empty").set_prior(cup_prior())
    with pytest.raises(ConfigurationError, match="HandlingPrior"):
        ObjectContainer("cup-1").set_prior({"class": "cup"})


def test_set_prior_changes_the_container_in_place():
    oc = ObjectContainer("cup-7")
    assert oc.set_prior(cup_prior()) is oc  # no copy: the container itself now has the prior
    assert oc.prior == cup_prior() and oc.class_name == "cup" and oc.state == "filled"
    oc.set_prior(cup_prior(max_acceleration=1.0))  # a second prior replaces the first
    assert oc.max_acceleration == 1.0
    assert not hasattr(ObjectContainer, "with_prior")


def test_object_container_and_area_record_import_no_scikit_learn():
    # what the map and the store's summaries need of them stays light (start-up of `knowledge show`)
    code = ("import sys, knowledge.maps.object_container, knowledge.areas.geometry; "
            "print(sorted(m for m in ('sklearn', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr or out.stdout


def test_messages_show_numbers_plainly():
    """A numpy value in an action is named as a person writes it, not as np.float64(...)."""
    import re

    from knowledge.formatting import plain
    from knowledge.maps.scene_knowledge import SceneKnowledge
    from knowledge.pipeline.presets import get_preset

    assert plain(np.float64(6.32)) == "6.32" and plain(np.int64(3)) == "3"
    assert plain(np.array([0.5, np.nan])) == "[0.5, nan]" and plain("cup") == "'cup'"
    bad = ActionRecord(object="cup", class_name=None, t_start=np.float64(6.32), t_end=7.0,
                       mode="lift", path="constrained", rotation=False,
                       max_acceleration=np.float64(-1.5), pickup_speed=0.1,
                       start_position=(0.0, 0.0, 0.0), end_position=(1.0, 0.0, 0.0))
    with pytest.raises(ConfigurationError) as err:
        ObjectContainer("cup").add(bad)
    assert "at t=6.32 s" in str(err.value) and "got -1.5" in str(err.value)
    bad_point = replace(bad, max_acceleration=1.0, end_position=(np.float64(1.0), np.nan, 0.0))
    with pytest.raises(ConfigurationError) as err:
        SceneKnowledge("s", get_preset("default")).learn(bad_point)
    assert not re.search(r"np\.\w+\(", str(err.value)), str(err.value)
    assert "got [1.0, nan, 0.0]" in str(err.value)
