"""Transfer in the Working Memory (issue 10): one transaction, one ``transferred`` revision.

On SQLite and PostgreSQL (``db_url``): a transfer writes the new scene whole
as revision 1 of kind ``transferred`` naming the source and its revision; a
refused match and a target already in memory leave every table as it was; the
most similar scene is found by geometry; a new scene's first replay seeds from
it (``transfer=False`` does not); a new object of a class the memory knows
elsewhere starts from the pooled class knowledge, from the Atlas where the
memory knows nothing of the class; a transferred scene can be reverted to its
seed.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from integration.demonstrations import continuous_log, continuous_log_scene
from integration.demonstrations.layouts import (
    LayoutChange,
    dissimilar_scene,
    moved_recording,
    moved_scene,
    renamed_objects,
)
from integration.readers.csv_log import write_csv_log
from integration.replay import replay
from knowledge.errors import ConfigurationError, TransferRefusedError
from knowledge.pipeline.presets import get_preset
from knowledge.records.scene import ObjectSpec
from knowledge.rotation.classifier import RotationClassifier
from knowledge.transfer.class_knowledge import class_prior, class_weight, pool_containers
from tests.test_replay import _dump
from working_memory.store import WorkingMemory
from working_memory.transfer import transfer_params

N_OBJECTS = 3
#: The similar kitchen: turned 30 degrees, 15 % larger, shifted 1.5 m.
CHANGE = LayoutChange(np.deg2rad(30.0), 1.15, np.array([1.5, -0.8, 0.05]))


@pytest.fixture(scope="module")
def model() -> RotationClassifier:
    return RotationClassifier.load_packaged("default")


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict:
    """A source kitchen's log and a log of the same layout moved, turned and scaled, objects renamed."""
    out = tmp_path_factory.mktemp("transfer_logs")
    scene = replace(continuous_log_scene(N_OBJECTS), name="kitchen-1")
    rec, _ = continuous_log(11, N_OBJECTS, 150.0)
    source = out / "kitchen-1.csv"
    write_csv_log(source, rec)
    rename = renamed_objects(scene)
    target_scene = moved_scene(scene, CHANGE, name="kitchen-2", rename=rename)
    other, _ = continuous_log(12, N_OBJECTS, 90.0)
    target = out / "kitchen-2.csv"
    write_csv_log(target, moved_recording(other, CHANGE, rename))
    return {"scene": scene, "source": str(source), "target_scene": target_scene,
            "target": str(target), "rename": rename,
            "dissimilar": dissimilar_scene(scene, name="elsewhere", seed=3, rename=rename)}


def learned_source(url: str, logs: dict, model: RotationClassifier) -> WorkingMemory:
    """A memory holding the source kitchen, learned from its log."""
    memory = WorkingMemory(url)
    replay([logs["source"]], logs["scene"], get_preset("default"), model, memory)
    return memory


def test_transfer_writes_the_new_scene_as_one_transferred_revision(db_url, logs, model):
    memory = learned_source(db_url, logs, model)
    try:
        source_head = memory.scene_info("kitchen-1")["revision"]
        result = memory.transfer("kitchen-1", logs["target_scene"])
        info = memory.scene_info("kitchen-2")
        assert info["revision"] == 1
        assert info["areas"] == len(result.areas) > 0
        assert info["actions"] == 0
        [rev] = memory.revisions("kitchen-2")
        assert rev["kind"] == "transferred"
        assert rev["cause"] == {"transferred_from": "kitchen-1", "revision": source_head}
        assert "kitchen-1" in rev["reason"] and f"revision {source_head}" in rev["reason"]
        # every target object has a container; none was registered by a revision of its own
        G = memory.functionality_map("kitchen-2")
        assert set(G.graph["objects"]) == set(logs["target_scene"].objects)
        assert G.number_of_nodes() == len(result.areas)
        assert G.number_of_edges() == result.edges_transferred
        # the map as of revision 1, folded from the change record, is the live map
        at_1 = memory.functionality_map("kitchen-2", revision=1)
        assert sorted(at_1.nodes) == sorted(G.nodes)
        assert {(u, v, k): d["count"] for u, v, k, d in at_1.edges(keys=True, data=True)} == \
            {(u, v, k): d["count"] for u, v, k, d in G.edges(keys=True, data=True)}
        # the knowledge the store rebuilds is the seeded one
        k = memory.knowledge("kitchen-2")
        assert sorted(a.id for a in k.areas.areas_) == sorted(a["area"] for a in result.areas)
        for a in result.areas:
            assert np.allclose(k.areas.area(a["area"]).center, a["center"])
        # the source is untouched
        assert memory.scene_info("kitchen-1")["revision"] == source_head
    finally:
        memory.close()


def test_refused_transfer_and_existing_target_leave_the_store_as_before(db_url, logs, model):
    memory = learned_source(db_url, logs, model)
    try:
        before = _dump(db_url)
        with pytest.raises(TransferRefusedError):
            memory.transfer("kitchen-1", logs["dissimilar"])
        assert _dump(db_url) == before
        with pytest.raises(ConfigurationError, match="already in the Working Memory"):
            memory.transfer("kitchen-1", logs["scene"])  # the source itself: it exists
        assert _dump(db_url) == before
        memory.transfer("kitchen-1", logs["target_scene"])
        after = _dump(db_url)
        with pytest.raises(ConfigurationError, match="'kitchen-2' is already"):
            memory.transfer("kitchen-1", logs["target_scene"])
        assert _dump(db_url) == after
        assert "elsewhere" not in memory.scene_names()
    finally:
        memory.close()


def test_most_similar_scene_by_geometry(db_url, logs, model):
    """The similar kitchen matches the source above the threshold; another layout does not win."""
    memory = learned_source(db_url, logs, model)
    try:
        memory.create_scene(replace(logs["dissimilar"], name="odd-kitchen",
                                    objects={}))  # another layout in memory
        name, match = memory.most_similar_scene(logs["target_scene"])
        assert name == "kitchen-1"
        threshold = transfer_params("default").min_match_score
        assert match.score >= threshold
        _, far = memory.most_similar_scene(replace(logs["dissimilar"], name="third"))
        assert far.score >= 0.0
    finally:
        memory.close()


def test_a_memory_without_other_scenes_offers_none(tmp_path, logs):
    with WorkingMemory(f"sqlite:///{tmp_path / 'empty.db'}") as memory:
        assert memory.most_similar_scene(logs["target_scene"]) is None
        memory.create_scene(logs["target_scene"])
        assert memory.most_similar_scene(logs["target_scene"]) is None  # itself does not count


def test_first_replay_of_a_new_similar_scene_seeds_it_and_no_transfer_does_not(db_url, logs, model):
    memory = learned_source(db_url, logs, model)
    try:
        found = []
        summary = replay([logs["target"]], logs["target_scene"], get_preset("default"), model,
                         memory, on_transfer=found.append)
        assert summary.transfer is not None and summary.transfer.transferred
        assert [f.source for f in found] == ["kitchen-1"]
        revs = memory.revisions("kitchen-2")
        assert revs[0]["kind"] == "transferred"
        assert all(r["kind"] != "object_registered" for r in revs)  # the seed holds the objects
        # its first action was judged against the transferred map: it starts in a known area
        first = summary.learned[0].record
        assert first.start_area in {a["area"] for a in summary.transfer.result.areas}

        plain = replace(logs["target_scene"], name="kitchen-3")
        found = []
        summary = replay([logs["target"]], plain, get_preset("default"), model, memory,
                         transfer=False, on_transfer=found.append)
        assert summary.transfer is None and found == []
        assert [r["kind"] for r in memory.revisions("kitchen-3")][0] == "object_registered"
        # the second replay of a seeded scene does not look again
        summary = replay([logs["target"]], logs["target_scene"], get_preset("default"), model,
                         memory)
        assert summary.transfer is None
    finally:
        memory.close()


def test_transferred_scene_reverts_to_its_seed(db_url, logs, model):
    memory = learned_source(db_url, logs, model)
    try:
        memory.transfer("kitchen-1", logs["target_scene"])
        seeded = memory.functionality_map("kitchen-2")
        replay([logs["target"]], logs["target_scene"], get_preset("default"), model, memory)
        assert memory.scene_info("kitchen-2")["actions"] > 0
        head = memory.revert("kitchen-2", to=1)
        assert memory.revisions("kitchen-2")[-1]["number"] == head
        G = memory.functionality_map("kitchen-2")
        assert sorted(G.nodes) == sorted(seeded.nodes)
        assert G.graph["objects"] == seeded.graph["objects"]
        assert G.graph["actions"] == 0
    finally:
        memory.close()


def test_a_new_cup_in_a_new_scene_starts_from_the_memory_cup_knowledge(db_url, logs, model):
    memory = learned_source(db_url, logs, model)
    try:
        source = memory.functionality_map("kitchen-1").graph["objects"]
        cups = {n: d for n, d in source.items() if d["class"] == "cup"}
        assert cups and all(d["n_actions"] > 0 for d in cups.values())
        n = sum(d["n_actions"] for d in cups.values())
        grasp = next(iter(cups.values()))["grasp"]
        # a new scene without transfer, and a new cup in it
        memory.create_scene(replace(logs["dissimilar"], name="office",
                                    objects={"mug-9": ObjectSpec("cup", grasp)}))
        c = memory.knowledge("office").container("mug-9")
        params = transfer_params("default")
        assert c.prior is not None
        assert c.prior.weight == pytest.approx(class_weight(n, params.evidence_discount,
                                                            params.max_pseudo_actions))
        expected = np.average([d["max_acceleration_robust"] for d in cups.values()],
                              weights=[d["n_actions"] for d in cups.values()])
        assert c.prior.max_acceleration == pytest.approx(expected)
        atlas = memory.atlas.registration_prior("cup", grasp)
        assert c.prior.max_acceleration != pytest.approx(atlas.max_acceleration)
        [reg] = [r for r in memory.revisions("office") if r["kind"] == "object_registered"]
        assert "pooled from" in reg["reason"] and "kitchen-1" in reg["reason"]
        assert reg["changes"]["registered"]["prior"]["weight"] == c.prior.weight
        # a class the memory has not seen: the Atlas
        memory.create_scene(replace(logs["dissimilar"], name="study",
                                    objects={"jug": ObjectSpec("bottle", None)}))
        jug = memory.knowledge("study").container("jug")
        assert jug.prior == memory.atlas.registration_prior("bottle", None)
    finally:
        memory.close()


def test_show_names_each_containers_provenance(db_url, logs, model):
    memory = learned_source(db_url, logs, model)
    try:
        memory.transfer("kitchen-1", logs["target_scene"])
        objects = memory.functionality_map("kitchen-2").graph["objects"]
        assert {d["provenance"] for d in objects.values()} <= {"transferred", "class"}
        assert "transferred" in {d["provenance"] for d in objects.values()}
        home = memory.functionality_map("kitchen-1").graph["objects"]
        assert {d["provenance"] for d in home.values()} == {"atlas"}  # registered from the file
        memory.create_scene(replace(logs["dissimilar"], name="study",
                                    objects={"jug": ObjectSpec("bottle", None),
                                             "mug": ObjectSpec("cup", None)}))
        study = memory.functionality_map("study").graph["objects"]
        assert study["jug"]["provenance"] == "atlas"
        assert study["mug"]["provenance"] == "class"
        # a revert keeps the provenance the registration recorded
        head = memory.scene_info("study")["revision"]
        memory.register_objects(replace(logs["dissimilar"], name="study",
                                        objects={"cup-x": ObjectSpec("cup", None)}))
        memory.revert("study", to=head)
        assert memory.functionality_map("study").graph["objects"]["mug"]["provenance"] == "class"
    finally:
        memory.close()


# ----------------------------------------------------------- the pooling (pure)


def _record(name: str, cls: str, n: int, rot: int, robust: float, state: str = "default",
            grasps: dict | None = None, modes: dict | None = None) -> dict:
    return {"object": name, "class": cls, "state": state, "n_actions": n, "rotation_count": rot,
            "max_acceleration_robust": robust, "rotation_threshold": 0.25,
            "grasps": grasps or {}, "log_acceleration_by_mode":
                {m: [k, 0.0, 0.0] for m, k in (modes or {"lift": n}).items()}}


def test_pooling_weighs_by_actions_and_discounts_like_transferred_evidence():
    ev = pool_containers([("a", _record("c1", "cup", 10, 0, 1.0, grasps={"handle": 10})),
                          ("b", _record("c2", "cup", 30, 12, 2.0, grasps={"side": 30},
                                        modes={"lift": 5, "push": 25})),
                          ("b", _record("x", "cup", 0, 0, 9.0)),  # no evidence: left out
                          ("c", {**_record("t", "cup", 8, 8, 9.0), "transferred_actions": 8}),
                          ("b", _record("v", "vase", 5, 0, 0.5))])
    cup = ev[("cup", "default")]
    assert cup.n_actions == 40 and cup.scenes == ("a", "b")  # transferred evidence is not new
    half = pool_containers([("a", {**_record("t", "cup", 10, 4, 1.0), "transferred_actions": 5})])
    assert half[("cup", "default")].n_actions == 5
    assert half[("cup", "default")].rotation_fraction == pytest.approx(0.4)
    assert cup.max_acceleration == pytest.approx((10 * 1.0 + 30 * 2.0) / 40)
    assert cup.rotation_fraction == pytest.approx(12 / 40)
    prior, used = class_prior(ev, "cup", None, discount=0.5, max_weight=30)
    assert used is cup
    assert prior.weight == pytest.approx(20.0)  # 0.5 * 40
    assert prior.allow_rotation is True  # 0.3 >= 0.25
    assert prior.mode == "push" and prior.grasp == "side"
    capped, _ = class_prior(ev, "cup", None, discount=1.0, max_weight=30)
    assert capped.weight == 30.0
    named, _ = class_prior(ev, "cup", None, grasp="handle")
    assert named.grasp == "handle"
    assert class_prior(ev, "bottle", None) == (None, None)
