"""The planner's query API (issue 11, section 1) and ``knowledge query``, on SQLite and PostgreSQL.

Memories are built as ``knowledge demo`` builds them (the tracking protocol's
logs replayed) and from a small synthetic lab whose box is pushed to the
counter and lifted onto the shelf. The answers must agree with the learned
knowledge; ``from_position`` resolves to its area, ``to_area`` narrows the
edge; objects without evidence are answered from their class; unknown names
fail; another writer's new revision is picked up; the CLI prints the API's answer.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time

import numpy as np
import pytest

from integration.cli import main
from integration.cli.analysis_commands import write_protocol_recordings
from integration.experiment import PROTOCOLS, protocol_scene
from integration.replay import replay
from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.pipeline.presets import get_preset
from knowledge.records.action import ActionRecord
from knowledge.records.scene import ObjectSpec, Scene
from knowledge.rotation.classifier import RotationClassifier
from knowledge.trajectories.trajectory import Trajectory
from working_memory.query import QueryService
from working_memory.store import ObservedAction, WorkingMemory

#: The synthetic lab's places (m, world frame).
PLACES = {"table": (0.0, 0.0, 0.8), "counter": (0.8, 0.0, 0.8), "shelf": (0.0, 0.8, 1.1)}
#: The box's actions: pushed table -> counter gently, lifted table -> shelf harder (the first
#: shelf visit opens a hypothesis of a new place, refuted by the two pushes after it: the box
#: stays in its default state, so its container is the class knowledge of boxes elsewhere).
_P, _P2, _L = ("table", "counter", "push", 0.6), ("table", "counter", "push", 0.7), \
    ("table", "shelf", "lift", 3.0)
PATTERN = [_P, _L, _P, _P2, _L, _P2, _L, _P, _P2]
LAB = Scene(name="lab", objects={"box-1": ObjectSpec("box", "side"),
                                 "cup-1": ObjectSpec("cup", "handle")})


def _action(i: int, obj: str, start: str, end: str, mode: str, acc: float,
            class_name: str = "box") -> tuple[ActionRecord, Trajectory]:
    rng = np.random.default_rng(i)
    s = np.array(PLACES[start]) + rng.normal(0, 0.01, 3) * [1, 1, 0]
    e = np.array(PLACES[end]) + rng.normal(0, 0.01, 3) * [1, 1, 0]
    rec = ActionRecord(object=obj, class_name=class_name, t_start=10.0 * i, t_end=10.0 * i + 2.0,
                       mode=mode, path="constrained", rotation=False, max_acceleration=acc,
                       pickup_speed=0.1 if mode == "lift" else 0.05, start_position=tuple(s),
                       end_position=tuple(e), grasp="side")
    t = np.linspace(rec.t_start, rec.t_end, 20)
    return rec, Trajectory(t, np.linspace(s, e, 20), np.tile([0.0, 0.0, 0.0, 1.0], (20, 1)))


def learn_box(memory: WorkingMemory, scene: str = "lab", obj: str = "box-1",
              pattern=PATTERN, digest: str = "a" * 64, first: int = 0) -> None:
    st = memory.add_recording(scene, digest, source="synthetic", format="synthetic",
                              n_actions=len(pattern))
    memory.learn(scene, [ObservedAction(st.id, i, *_action(first + i, obj, *p))
                         for i, p in enumerate(pattern)])


@pytest.fixture
def lab(db_url) -> str:
    """A memory holding the synthetic lab, its box learned; the URL."""
    with WorkingMemory(db_url) as memory:
        memory.create_scene(LAB)
        learn_box(memory)
    return db_url


@pytest.fixture(scope="module")
def demo_logs(tmp_path_factory) -> dict:
    """The tracking protocol (seed 0) as CSV logs, and a SQLite memory they were replayed into."""
    out = tmp_path_factory.mktemp("query_demo")
    protocol = PROTOCOLS["tracking"](0)
    scene = protocol_scene(protocol)
    paths = [str(p) for p in write_protocol_recordings(protocol, out)]
    db = out / "demo.db"
    model = RotationClassifier.load_packaged("default")
    with WorkingMemory(f"sqlite:///{db}") as memory:
        replay(paths, scene, get_preset("default"), model, memory)
    return {"paths": paths, "scene": scene, "db": db, "model": model}


@pytest.fixture
def demo(db_url, demo_logs, tmp_path) -> str:
    """A memory the demo's logs were replayed into (a copy of the module's on SQLite); the URL."""
    if db_url.startswith("sqlite"):
        target = tmp_path / "demo-copy.db"
        shutil.copy(demo_logs["db"], target)
        return f"sqlite:///{target}"
    with WorkingMemory(db_url) as memory:
        replay(demo_logs["paths"], demo_logs["scene"], get_preset("default"), demo_logs["model"],
               memory)
    return db_url


def _order_agrees(probabilities: dict[str, float], counts: dict[str, int]) -> bool:
    """More actions to an area never means a smaller probability; equal counts, equal probability."""
    for a in counts:
        for b in counts:
            if counts[a] > counts[b] and not probabilities[a] > probabilities[b]:
                return False
            if counts[a] == counts[b] and probabilities[a] != pytest.approx(probabilities[b]):
                return False
    return True


def test_demo_answers_agree_with_the_learned_knowledge(demo):
    with WorkingMemory(demo) as memory:
        k = memory.knowledge("tracking-lab")
        head = memory.scene_info("tracking-lab")["revision"]
        areas = [a.id for a in k.areas.areas_]
        for name, c in k.containers.items():
            for start in areas:
                a = memory.query("tracking-lab", name, from_area=start)
                assert a.revision == head and a.from_area == start
                assert a.evidence == c.n_actions - c.transferred_actions > 0
                assert a.provenance == "observed" and a.state == c.state
                assert a.max_acceleration == pytest.approx(c.acceleration_limit)
                assert a.allow_rotation == c.allow_rotation
                assert 0.5 <= a.mode_probability <= 1.0 and 0.0 <= a.rotation_probability <= 1.0
                p = {t.area: t.probability for t in a.targets}
                assert sorted(p) == sorted(areas)
                assert 0.0 < sum(p.values()) <= 1.0
                assert [t.probability for t in a.targets] == sorted(p.values(), reverse=True)
                counts = {t: 0 for t in areas}
                for (s, t), conn in c.connection_counts(k.current_area).items():
                    if s == start:
                        counts[t] += conn["count"]
                assert _order_agrees(p, counts)
                for t in a.targets:
                    assert np.allclose(t.center, k.areas.area(t.area).center)
                json.dumps(a.to_json_dict(), allow_nan=False)
        # the tracking protocol lifts every object (a quarter of LA1 -> LA3 is pushed)
        assert memory.query("tracking-lab", "milk", from_area="LA1", to_area="LA3").mode == "lift"


def test_pushed_edge_gives_push_and_to_area_narrows_the_edge(lab):
    with WorkingMemory(lab) as memory:
        k = memory.knowledge("lab")
        table, counter, shelf = (k.areas.assign(np.array(PLACES[p])) for p in ("table", "counter",
                                                                                "shelf"))
        assert len({table, counter, shelf}) == 3
        pushed = memory.query("lab", "box-1", from_area=table, to_area=counter)
        lifted = memory.query("lab", "box-1", from_area=table, to_area=shelf)
        assert pushed.mode == "push" and pushed.mode_probability > 0.8
        assert lifted.mode == "lift"
        assert (pushed.edge_evidence, lifted.edge_evidence) == (6, 3)
        # the gentle pushes give a lower limit than the lifts, each by the container's rule
        c = k.container("box-1")
        w, prior = c.prior.weight, c.prior.max_acceleration
        assert pushed.max_acceleration == pytest.approx(
            (w * prior + 6 * np.quantile([0.6] * 3 + [0.7] * 3, 0.9)) / (w + 6))
        assert c.state == "empty"
        assert lifted.max_acceleration == pytest.approx((w * prior + 3 * 3.0) / (w + 3))
        assert pushed.max_acceleration < lifted.max_acceleration
        assert pushed.pickup_speed_limit == pytest.approx(0.05)
        assert lifted.pickup_speed_limit == pytest.approx(0.1)
        # from the table: the counter (6 actions) before the shelf (3), then the table itself
        anywhere = memory.query("lab", "box-1", from_area=table)
        assert [t.area for t in anywhere.targets] == [counter, shelf, table]
        assert sum(t.probability for t in anywhere.targets) <= 1.0
        assert anywhere.to_area is None and anywhere.edge_evidence is None
        assert anywhere.max_acceleration == pytest.approx(c.acceleration_limit)
        # the answer is immutable
        with pytest.raises(dataclasses.FrozenInstanceError):
            anywhere.mode = "push"  # type: ignore[misc]


def test_a_target_on_another_support_is_a_lift_whatever_the_habit_on_one_level(db_url):
    """Only level actions say how often an object is pushed: a shelf is reached by lifting."""
    with WorkingMemory(db_url) as memory:
        memory.create_scene(LAB)
        pushes = [("table", "counter", "push", 0.6), ("counter", "table", "push", 0.6)] * 4
        learn_box(memory, pattern=pushes)  # the box only ever pushed, on one level
        st = memory.add_recording("lab", "b" * 64, source="synthetic", format="synthetic",
                                  n_actions=3)
        memory.learn("lab", [ObservedAction(st.id, i, *_action(
            100 + i, "cup-1", "table", "shelf", "lift", 2.0, class_name="cup"))
            for i in range(3)])  # the cup makes the shelf an area
        k = memory.knowledge("lab")
        table, counter, shelf = (k.areas.assign(np.array(PLACES[p])) for p in ("table", "counter",
                                                                                "shelf"))
        assert len({table, counter, shelf}) == 3
        level = memory.query("lab", "box-1", from_area=table, to_area=counter)
        assert level.mode == "push" and level.mode_probability > 0.8
        # never taken to the shelf: its pushes say nothing of a trip up
        up = memory.query("lab", "box-1", from_area=table, to_area=shelf)
        assert up.mode == "lift" and up.edge_evidence == 0
        # "to the counter from anywhere": over the starts it came from, all on its level
        assert memory.query("lab", "box-1", to_area=counter).mode == "push"


def test_from_position_resolves_to_its_area(lab):
    with WorkingMemory(lab) as memory:
        for place in PLACES:
            area = memory.knowledge("lab").areas.assign(np.array(PLACES[place]))
            near = np.array(PLACES[place]) + [0.005, -0.004, 0.0]
            by_position = memory.query("lab", "box-1", from_position=near)
            assert by_position.from_area == area
            assert by_position == memory.query("lab", "box-1", from_area=area)
        with pytest.raises(ConfigurationError, match="lies in no Location Area"):
            memory.query("lab", "box-1", from_position=[3.0, 3.0, 0.0])
        with pytest.raises(ConfigurationError, match="3 finite numbers"):
            memory.query("lab", "box-1", from_position=[0.0, 0.0])
        with pytest.raises(ConfigurationError, match="not both"):
            memory.query("lab", "box-1", from_area="LA1", from_position=PLACES["table"])


def test_object_without_evidence_is_answered_from_class_knowledge_else_the_atlas(lab):
    with WorkingMemory(lab) as memory:
        # the cup has never been handled and no scene knows cups: the Atlas
        cup = memory.query("lab", "cup-1", from_area="LA1")
        atlas = memory.atlas.registration_prior("cup", "handle")
        assert (cup.evidence, cup.provenance) == (0, "atlas")
        assert cup.max_acceleration == pytest.approx(atlas.max_acceleration)
        assert cup.allow_rotation == atlas.allow_rotation and cup.mode == atlas.mode == "lift"
        assert cup.approach_vector == pytest.approx(atlas.approach_vector)
        assert cup.pickup_speed_limit is None
        # a box in a second scene: the box-1 of the lab is class knowledge there
        memory.create_scene(Scene(name="kitchen", objects={"box-9": ObjectSpec("box", "side")}))
        learn_box(memory, "kitchen", "box-9", pattern=[], digest="b" * 64)
        box = memory.query("kitchen", "box-9")
        prior, evidence = memory.class_prior("box", "side", scene="kitchen")
        assert evidence is not None and evidence.objects == (("lab", "box-1"),)
        assert (box.evidence, box.provenance) == (0, "class")
        assert box.max_acceleration == pytest.approx(prior.max_acceleration)
        assert box.max_acceleration != pytest.approx(
            memory.atlas.registration_prior("box", "side").max_acceleration)
        assert box.allow_rotation == prior.allow_rotation
        assert box.targets == ()  # the new scene has no Location Area yet


def test_unknown_names_fail_in_one_line(lab):
    with WorkingMemory(lab) as memory:
        for call, pattern in (
                (lambda: memory.query("nowhere", "box-1"), "no scene 'nowhere'"),
                (lambda: memory.query("lab", "box-7"), "no object 'box-7'; known: box-1, cup-1"),
                (lambda: memory.query("lab", "box-1", from_area="LA9"), "no Location Area 'LA9'"),
                (lambda: memory.query("lab", "box-1", to_area="LA9"), "no Location Area 'LA9'")):
            with pytest.raises(UnknownNameError, match=pattern) as info:
                call()
            assert "\n" not in str(info.value)
        with pytest.raises(ConfigurationError, match="max_age_s"):
            QueryService(memory, max_age_s=-1)


def test_another_writers_new_revision_is_picked_up(lab):
    with WorkingMemory(lab) as planner, WorkingMemory(lab) as writer:
        before = planner.query("lab", "box-1", from_area="LA1")
        stale = QueryService(planner, max_age_s=3600.0)
        fresh = QueryService(planner, max_age_s=0.0)
        assert stale.query("lab", "box-1", from_area="LA1") == before
        assert planner.query("lab", "box-1", from_area="LA1") is before  # served warm
        learn_box(writer, pattern=[("table", "shelf", "lift", 3.0)] * 2, digest="c" * 64,
                  first=100)
        head = writer.scene_info("lab")["revision"]
        assert head > before.revision
        # held for an hour: still the old revision; checked at every call: the new one
        assert stale.query("lab", "box-1", from_area="LA1").revision == before.revision
        after = fresh.query("lab", "box-1", from_area="LA1")
        assert after.revision == head and after.evidence == before.evidence + 2
        # the default (0.1 s): within a few checks
        deadline = time.monotonic() + 5.0
        while planner.query("lab", "box-1", from_area="LA1").revision != head:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert planner.query("lab", "box-1", from_area="LA1") == after
        # a write through the same memory is seen at once
        learn_box(planner, pattern=[("table", "counter", "push", 0.6)], digest="d" * 64, first=200)
        assert planner.query("lab", "box-1").revision == planner.scene_info("lab")["revision"]


def _cli(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_prints_the_same_answer_as_the_api(lab, capsys):
    with WorkingMemory(lab) as memory:
        table = memory.knowledge("lab").areas.assign(np.array(PLACES["table"]))
        api = memory.query("lab", "box-1", from_area=table, to_area="LA2").to_json_dict()
        api_cup = memory.query("lab", "cup-1").to_json_dict()
    code, out, err = _cli(["query", "box-1", "--scene", "lab", "--from", table, "--to", "LA2",
                           "--json", "--db", lab], capsys)
    assert code == 0, err
    assert [json.loads(line) for line in out.splitlines()] == [api]
    x, y, z = PLACES["table"]
    code, out, _ = _cli(["query", "box-1", "--scene", "lab", "--from-position", f"{x},{y},{z}",
                         "--to", "LA2", "--json", "--db", lab], capsys)
    assert code == 0 and json.loads(out) == api
    code, out, _ = _cli(["query", "cup-1", "--scene", "lab", "--json", "--db", lab], capsys)
    assert code == 0 and json.loads(out) == api_cup
    code, out, err = _cli(["query", "box-1", "--scene", "lab", "--from", table, "--to", "LA2",
                           "--db", lab], capsys)
    assert code == 0, err
    assert f"box-1 in lab (revision {api['revision']}), from {table} to LA2" in out
    assert f"push (p {api['mode_probability']:.3f})" in out
    assert f"{api['max_acceleration']:.3f} m/s²" in out
    for t in api["targets"]:
        assert f"{t['probability']:.3f}" in out
    for argv, reason in ((["box-7", "--scene", "lab"], "no object 'box-7'"),
                         (["box-1", "--scene", "nowhere"], "no scene 'nowhere'"),
                         (["box-1", "--scene", "lab", "--from", "LA9"], "no Location Area 'LA9'"),
                         (["box-1", "--scene", "lab", "--from-position", "1,2"], "X,Y,Z"),
                         (["box-1", "--scene", "lab", "--from-position", "3,3,0"],
                          "lies in no Location Area"),
                         (["box-1", "--scene", "lab", "--from", "LA1", "--from-position", "0,0,0.8"],
                          "not both")):
        code, out, err = _cli(["query", *argv, "--db", lab], capsys)
        assert code == 2 and out == ""
        assert len(err.strip().splitlines()) == 1 and reason in err, err


def test_answers_are_the_same_from_a_fresh_memory_and_a_warm_one(demo, lab):
    """The statement compiled once per dialect and the class records held between calls change no answer."""
    import working_memory.query as query_module

    def answers(url: str, scene: str) -> list[dict]:
        with WorkingMemory(url) as memory:
            k = memory.knowledge(scene)
            areas = [None, *(a.id for a in k.areas.areas_)]
            return [memory.query(scene, name, from_area=a, to_area=t).to_json_dict()
                    for name in sorted(k.containers) for a in areas for t in areas]

    for url, scene in ((demo, "tracking-lab"), (lab, "lab")):
        warm = answers(url, scene)
        query_module._COMPILED.clear()  # as in a process that never read a scene
        assert answers(url, scene) == warm
        assert json.loads(json.dumps(warm, allow_nan=False)) == warm


def test_class_knowledge_held_between_calls_picks_up_another_writers_evidence(lab):
    with WorkingMemory(lab) as planner, WorkingMemory(lab) as writer:
        planner.create_scene(Scene(name="kitchen", objects={"box-9": ObjectSpec("box", "side")}))
        _, before = planner.class_prior("box", "side", scene="kitchen")
        held = planner._class_records["box"]
        assert planner.class_prior("box", "side", scene="kitchen")[1] == before
        assert planner._class_records["box"] is held  # not read again
        assert before is not None and before.objects == (("lab", "box-1"),)
        # another writer: more box actions in the lab, then a box in a scene of its own
        learn_box(writer, pattern=[("table", "counter", "push", 0.6)] * 3, digest="e" * 64,
                  first=300)
        _, more = planner.class_prior("box", "side", scene="kitchen")
        assert more.n_actions == before.n_actions + 3
        writer.create_scene(Scene(name="garage", objects={"box-2": ObjectSpec("box", "side")}))
        learn_box(writer, "garage", "box-2", pattern=PATTERN[:4], digest="f" * 64, first=400)
        prior, pooled = planner.class_prior("box", "side", scene="kitchen")
        assert pooled.objects == (("garage", "box-2"), ("lab", "box-1"))
        assert pooled.n_actions == more.n_actions + 4
        # the same as pooled afresh, without the held records
        with WorkingMemory(lab) as fresh:
            assert fresh.class_prior("box", "side", scene="kitchen") == (prior, pooled)
        # the kitchen's box, answered from its class: a new reader sees the garage's box too
        with WorkingMemory(lab) as reader:
            box = reader.query("kitchen", "box-9")
        assert (box.provenance, box.evidence) == ("class", 0)
        assert box.max_acceleration == pytest.approx(prior.max_acceleration)


def test_the_database_cuts_only_what_a_query_does_not_read(demo):
    """The scene's read leaves out the split windows and the surprise state, nothing else."""
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    from working_memory import models
    from working_memory.query import _UNREAD_AREA_FIELDS, _query_state, _read_scene

    with WorkingMemory(demo) as memory, Session(memory.engine) as s:
        rows = _read_scene(s, "tracking-lab")
        scene = s.execute(select(models.Scene).where(models.Scene.name == "tracking-lab")
                          ).scalar_one()
        stored = {r.id: r.data for r in s.execute(select(models.AreaRow).where(
            models.AreaRow.scene_id == scene.id, models.AreaRow.active.is_(True))).scalars()}
        state = dict(scene.state)
    (scene_row,) = [r for r in rows if r[0] == "s"]
    assert scene_row[5] == _query_state(state)
    assert scene_row[5]["params"] == state["areas"]["params"]
    assert scene_row[5]["held"] == state["surprise"]["held"]
    assert {k for k in state if k not in ("areas", "aliases")}  # there was more to leave out
    areas = {r[1]: r[5] for r in rows if r[0] == "a"}
    assert sorted(areas) == sorted(stored) and len(areas) >= 2
    for i, record in stored.items():
        assert any(k in record for k in _UNREAD_AREA_FIELDS)
        assert areas[i] == {k: v for k, v in record.items() if k not in _UNREAD_AREA_FIELDS}


def test_records_decode_as_the_standard_library_does_with_its_nan():
    """The C parser's answer equals json.loads's, and what it refuses goes to json.loads."""
    from working_memory.query import _loads

    rng = np.random.default_rng(3)
    record = {"center": rng.normal(size=3).tolist(), "count": 12, "tiny": 5e-324,
              "name": "LA1 ✓", "nested": [{"p": float(x)} for x in rng.lognormal(size=20)]}
    text = json.dumps(record)
    assert _loads(text) == json.loads(text) == record
    assert _loads(text.encode()) == record
    nan = _loads('{"limit": NaN, "top": Infinity}')  # what json.dumps writes for them
    assert np.isnan(nan["limit"]) and nan["top"] == float("inf")
    for n in (2**63 - 1, -2**63, 2**64 - 1):  # the integers a record could hold, exactly
        assert _loads(f'{{"n": {n}}}')["n"] == n
