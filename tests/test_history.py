"""A scene's history in the Working Memory: surprises stored, hypotheses, streams, diff, revert.

Issue 9 ("surprises stored", "hypotheses", "revisions"), on SQLite and
PostgreSQL: schema migration 0003 from a 0002 database; the surprise rows,
hypothesis rows and ``hypothesis_confirmed`` revisions of learned actions;
open-ended recordings (the live monitor's streams); the causes of revisions;
``diff`` between two revisions and ``revert`` to one (its revert too), through
the API and the command line.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
import yaml
from sqlalchemy import create_engine, inspect, text
from sqlalchemy.exc import IntegrityError

from integration.cli import main
from integration.scene_file import load_scene
from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.records.action import ActionRecord
from knowledge.records.scene import ObjectSpec, Scene
from tests.test_memory_consistency import drifting_actions, observed
from tests.test_replay import _dump, tracking_logs  # noqa: F401 - tracking_logs is a fixture
from working_memory import (
    Base,
    StoreError,
    alembic_config,
    current_revision,
    head_revision,
    open_database,
)
from working_memory.store import ObservedAction, WorkingMemory

SHELF = np.array([0.0, 0.0, 0.75])
TABLE = np.array([0.6, 0.0, 0.75])
N_ACTIONS = 40


def cup_trip(j: int, rng: np.random.Generator, *, rotation: bool = False,
             mode: str = "lift") -> ActionRecord:
    """The ``j``-th trip of a cup between shelf and table (as in tests/test_surprise.py)."""
    a, b = (SHELF, TABLE) if j % 2 == 0 else (TABLE, SHELF)
    jitter = rng.normal(0, 0.01, 3) * [1, 1, 0]
    return ActionRecord(object="cup", class_name="cup", t_start=10.0 * j, t_end=10.0 * j + 3,
                        mode=mode, path="constrained", rotation=rotation,
                        max_acceleration=float(np.exp(rng.normal(0, 0.15))), pickup_speed=0.2,
                        start_position=tuple(map(float, a + jitter)),
                        end_position=tuple(map(float, b - jitter)), grasp="medium_wrap")


def mixed_actions(n: int = N_ACTIONS) -> list[ActionRecord]:
    """A cup's trips (upright, then tilted from its 12th, then pushed from its 17th) between
    drifting actions of two other objects, and of a third one, ``late``, from action 31 on."""
    rng = np.random.default_rng(7)
    drift = drifting_actions(5, n)
    out = []
    for i in range(n):
        j = i // 2
        rec = cup_trip(j, rng, rotation=j >= 12, mode="push" if j >= 17 else "lift") \
            if i % 2 == 0 else drift[i]
        if i % 2 and i >= 31:
            rec = replace(rec, object="late")
        out.append(replace(rec, t_start=10.0 * i, t_end=10.0 * i + 3.0))
    return out


SCENE = Scene(name="k", objects={"cup": ObjectSpec("cup", "handle")})


def learn_mixed(memory: WorkingMemory, scene: str = "k", digest: str = "0" * 64,
                actions: list[ActionRecord] | None = None, batch: int = 3) -> list:
    """Create ``scene`` and learn ``actions`` (default :func:`mixed_actions`) in batches."""
    memory.create_scene(replace(SCENE, name=scene))
    actions = mixed_actions() if actions is None else actions
    st = memory.add_recording(scene, digest, source=f"syn-{digest[:4]}", format="synthetic",
                              n_actions=len(actions))
    items = observed(actions, st.id)
    learned = []
    for i in range(0, len(items), batch):
        learned += memory.learn(scene, items[i:i + batch])
    return learned


def step_start(memory: WorkingMemory, scene: str, action_revision: int) -> int:
    """The first revision of the learning step whose action revision is ``action_revision``."""
    revs = memory.revisions(scene)
    action_id = revs[action_revision - 1]["action_id"]
    return min(r["number"] for r in revs if r["action_id"] == action_id)


def summary_view(G) -> dict:
    """A map's contract fields, comparable between a live map and one folded from revisions."""
    objects = {}
    for name, d in G.graph["objects"].items():
        objects[name] = {k: d[k] for k in ("class", "state", "max_acceleration", "allow_rotation",
                                           "acceleration_classes", "n_actions",
                                           "acceleration_limit", "rotation_fraction", "grasp",
                                           "evidence")}
    return {
        "nodes": {n: (list(d["center"]), d["radius"], d["count"]) for n, d in G.nodes(data=True)},
        "edges": {(u, v, k): (d["object"], d["grasp"], d["count"], d["mode"], d["path"],
                              d["rotation"], d["kind"], d["pickup_speed"])
                  for u, v, k, d in G.edges(keys=True, data=True)},
        "objects": objects, "actions": G.graph["actions"],
        "unassigned_actions": G.graph["unassigned_actions"],
    }


def plain_json(x):
    return json.loads(json.dumps(x))


def containers_of(memory: WorkingMemory, scene: str) -> dict:
    return {n: c.to_dict() for n, c in memory.knowledge(scene).containers.items()}


@pytest.fixture
def memory(db_url):
    with WorkingMemory(db_url) as m:
        yield m


# ------------------------------------------------------------------ migration


def _insert_0002_rows(url: str) -> None:
    engine = create_engine(url)
    try:
        with engine.begin() as c:
            c.execute(text("INSERT INTO scenes (name) VALUES ('old')"))
            sid = c.execute(text("SELECT id FROM scenes WHERE name = 'old'")).scalar_one()
            c.execute(text("INSERT INTO objects (scene_id, name) VALUES (:s, 'cup')"), {"s": sid})
            oid = c.execute(text("SELECT id FROM objects")).scalar_one()
            c.execute(text("INSERT INTO recordings (scene_id, digest) VALUES (:s, 'ab')"), {"s": sid})
            rid = c.execute(text("SELECT id FROM recordings")).scalar_one()
            c.execute(text('INSERT INTO actions (scene_id, recording_id, object_id, "index", revision) '
                           "VALUES (:s, :r, :o, 0, 1)"), {"s": sid, "r": rid, "o": oid})
            aid = c.execute(text("SELECT id FROM actions")).scalar_one()
            c.execute(text("INSERT INTO surprises (scene_id, action_id, revision, kind, score) "
                           "VALUES (:s, :a, 1, 'mode_change', 4.5)"), {"s": sid, "a": aid})
    finally:
        engine.dispose()


def test_migration_0003_upgrades_a_0002_database_keeping_its_rows(db_url):
    from alembic import command
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    engine = open_database(db_url)
    try:
        command.downgrade(alembic_config(engine), "0002")
        assert current_revision(engine) == "0002"
        assert "hypotheses" not in inspect(engine).get_table_names()
        _insert_0002_rows(db_url)
        with pytest.raises(StoreError, match="knowledge db upgrade"):
            open_database(db_url, upgrade=False)
    finally:
        engine.dispose()

    engine = open_database(db_url)  # upgrades (to the head: 0003, then 0004's robot base)
    try:
        assert current_revision(engine) == head_revision()
        with engine.connect() as c:
            # the models are what the migrations make, on this database
            assert compare_metadata(MigrationContext.configure(c), Base.metadata) == []
            assert c.execute(text("SELECT kind, score, object, hypothesis FROM surprises")).one() \
                == ("mode_change", 4.5, None, None)
            assert c.execute(text("SELECT active FROM actions")).scalar_one() in (True, 1)
            assert c.execute(text("SELECT active FROM objects")).scalar_one() in (True, 1)
        with engine.begin() as c:
            sid = c.execute(text("SELECT id FROM scenes")).scalar_one()
            insert = text("INSERT INTO hypotheses (scene_id, hid, object, kind, status) "
                          "VALUES (:s, 'H1', 'cup', 'state_change', 'open')")
            c.execute(insert, {"s": sid})
        with pytest.raises(IntegrityError), engine.begin() as c:
            c.execute(insert, {"s": sid})  # (scene_id, hid) is unique
        with engine.begin() as c:  # deleting the scene deletes its hypotheses
            c.execute(text("DELETE FROM surprises"))
            c.execute(text("DELETE FROM actions"))
            c.execute(text("DELETE FROM scenes"))
            assert c.execute(text("SELECT count(*) FROM hypotheses")).scalar_one() == 0
        command.downgrade(alembic_config(engine), "0002")
        assert "hypotheses" not in inspect(engine).get_table_names()
        assert {c["name"] for c in inspect(engine).get_columns("surprises")} >= {"kind", "details"}
        assert "object" not in {c["name"] for c in inspect(engine).get_columns("surprises")}
    finally:
        engine.dispose()


# ----------------------------------------------------- surprises, hypotheses


def test_surprises_and_hypotheses_are_stored_with_their_revisions(db_url):
    rng = np.random.default_rng(3)
    trips = [cup_trip(j, rng, rotation=j >= 12) for j in range(16)]
    with WorkingMemory(db_url) as first, WorkingMemory(db_url) as second:
        first.create_scene(SCENE)
        st = first.add_recording("k", "c" * 64, source="cup", format="synthetic", n_actions=16)
        items = observed(trips, st.id)
        learned = first.learn("k", items[:13])  # ... the 13th is the first tilt
        opening = learned[12].record
        assert [s["kind"] for s in opening.surprises] == ["rotation_change"]
        assert opening.surprises[0]["hypothesis"] == "H1"
        (h,) = opening.hypotheses
        assert (h["id"], h["status"], h["from"], h["to"], h["revision"]) == \
            ("H1", "open", "filled", "empty", opening.revision)
        # Another process (its own knowledge, read from the store) learns the confirming action.
        (confirming,) = (a.record for a in second.learn("k", items[13:14]))
        (h,) = confirming.hypotheses
        assert h["status"] == "confirmed" and h["revision"] == confirming.revision + 1
        second.learn("k", items[14:])

        revs = first.revisions("k")
        confirmed = revs[confirming.revision]  # the revision right after the action's
        assert confirmed["kind"] == "hypothesis_confirmed"
        assert confirmed["reason"] == (f"hypothesis H1 confirmed: 'cup' filled -> empty (rotation), "
                                       f"opened at revision {opening.revision}")
        assert confirmed["cause"] == {"object": "cup", "t_start": 130.0, "hypothesis": "H1"}
        assert confirmed["action_id"] == revs[confirming.revision - 1]["action_id"]
        assert set(confirmed["changes"]["objects"]) == {"cup"}
        assert revs[opening.revision - 1]["cause"] == {"object": "cup", "t_start": 120.0}
        assert revs[0]["cause"] == {"object": "cup"} and revs[0]["kind"] == "object_registered"

        stored = first.surprises("k")
        # the confirming tilt is expected a little already (the held first one counts): it
        # supports H1 without being a surprise of its own
        assert [(s["t_start"], s["kind"], s["hypothesis"], s["revision"]) for s in stored] == \
            [(120.0, "rotation_change", "H1", opening.revision)]
        assert stored[0]["object"] == "cup" and stored[0]["observed"] is True
        assert stored[0]["expected"]["true"] < 0.05
        assert stored[0]["score"] == pytest.approx(opening.surprises[0]["score"], abs=1e-3)
        assert first.surprises("k", object="cup") == stored
        with pytest.raises(UnknownNameError, match="no object 'mug'; known: cup"):
            first.surprises("k", object="mug")
        assert first.hypotheses("k") == [{
            "id": "H1", "object": "cup", "kind": "state_change", "from": "filled", "to": "empty",
            "status": "confirmed", "revision": confirming.revision + 1, "property": "rotation",
            "support": 2, "against": 0, "opened_revision": opening.revision}]
        # the hypotheses' state went through the store: a fresh load learns on identically
        assert plain_json(first.knowledge("k").surprise_state()) == \
            plain_json(second._cache["k"].knowledge.surprise_state())


# --------------------------------------------------------------------- streams


def test_an_open_ended_recording_completes_when_finished(memory):
    memory.create_scene(Scene(name="live"))
    st = memory.add_recording("live", "stream-1", source="monitor", format="live")
    assert (st.n_actions, st.actions_done, st.complete) == (None, 0, False)
    assert memory.add_recording("live", "stream-1", source="monitor", format="live") == st
    items = observed(drifting_actions(1, 5), st.id)
    memory.learn("live", items[:3])
    assert memory.recording("live", "stream-1").complete is False
    assert [a.skipped for a in memory.learn("live", items[:4])] == [True, True, True, False]
    with pytest.raises(ConfigurationError, match="n_actions 3 given, but 4 of its actions"):
        memory.finish_recording("live", st.id, 3)
    with pytest.raises(UnknownNameError, match="no recording with id 999"):
        memory.finish_recording("live", 999, 4)
    done = memory.finish_recording("live", st.id, 4)
    assert (done.n_actions, done.actions_done, done.complete) == (4, 4, True)
    assert memory.finish_recording("live", st.id, 4) == done
    with pytest.raises(ConfigurationError, match="n_actions 5 given, but it holds 4"):
        memory.finish_recording("live", st.id, 5)
    with pytest.raises(StoreError, match="the recording holds 4 actions"):
        memory.learn("live", items[4:5])
    assert memory.scene_info("live")["actions"] == 4
    # a stream said to be longer than learned so far stays incomplete until the rest comes
    st2 = memory.add_recording("live", "stream-2", source="monitor", format="live")
    more = observed(drifting_actions(2, 3), st2.id)
    memory.learn("live", more[:1])
    assert memory.finish_recording("live", st2.id, 3).complete is False
    memory.learn("live", more[1:])
    assert memory.recording("live", "stream-2").complete is True


# ------------------------------------------------------------------- reverting


def test_revert_rebuilds_the_knowledge_of_a_revision_and_is_itself_revertable(db_url, tmp_path):
    with WorkingMemory(db_url) as memory, WorkingMemory(db_url) as other:
        learned = learn_mixed(memory)
        kinds = Counter(r["kind"] for r in memory.revisions("k"))
        assert kinds["hypothesis_confirmed"] >= 2 and kinds["area_created"] >= 3
        head = memory.scene_info("k")["revision"]
        head_map = summary_view(memory.functionality_map("k"))
        assert summary_view(memory.functionality_map("k", revision=head)) == head_map
        head_containers = containers_of(memory, "k")
        head_hypotheses = memory.hypotheses("k")
        n_keep = 25  # actions 0..24: the cup's first tilt opened a hypothesis, not confirmed yet
        target = step_start(memory, "k", learned[n_keep].record.revision) - 1
        at_target = summary_view(memory.functionality_map("k", revision=target))
        assert at_target["actions"] == n_keep and "late" in head_map["objects"]
        other.learn("k", [])  # another process holds the head's knowledge in its cache

        new = memory.revert("k", to=target)
        assert new == head + 1 == memory.scene_info("k")["revision"]
        assert memory.revert("k", to=target) == new  # done already: a retry writes nothing
        assert memory.scene_info("k")["revision"] == new
        assert summary_view(memory.functionality_map("k")) == at_target
        assert summary_view(memory.functionality_map("k", revision=new)) == at_target
        assert "late" not in memory.functionality_map("k").graph["objects"]
        assert memory.scene_info("k")["objects"] == len(at_target["objects"]) == \
            len(head_map["objects"]) - 1  # all but late
        last = memory.revisions("k", since=head)
        assert [(r["kind"], r["cause"]) for r in last] == [("reverted", {"reverted_to": target})]
        assert last[0]["changes"]["reverted_to"] == target
        assert [a["t_start"] for a in memory.iter_actions("k")] == [10.0 * i for i in range(n_keep)]
        assert len(list(memory.iter_actions("k", reverted=True))) == N_ACTIONS
        # the hypotheses as of the target (compared with a fresh scene's below): some still open
        assert any(h["status"] == "open" for h in memory.hypotheses("k"))
        assert len(memory.hypotheses("k")) < len(head_hypotheses)

        # the same first actions learned into a fresh scene give the same knowledge
        with WorkingMemory(f"sqlite:///{tmp_path / 'fresh.db'}") as fresh:
            learn_mixed(fresh, actions=mixed_actions()[:n_keep])
            assert containers_of(memory, "k") == containers_of(fresh, "k")
            assert summary_view(fresh.functionality_map("k")) == at_target
            assert memory.hypotheses("k") == fresh.hypotheses("k")
            assert plain_json(memory.knowledge("k").surprise_state()) == \
                plain_json(fresh.knowledge("k").surprise_state())

        # Learning goes on from there: the rest again (another recording) gives the old head,
        # through the other process, whose cached knowledge the revert made stale.
        st = other.add_recording("k", "1" * 64, source="again", format="synthetic",
                                 n_actions=N_ACTIONS - n_keep)
        again = other.learn("k", observed(mixed_actions()[n_keep:], st.id))
        assert summary_view(memory.functionality_map("k")) == head_map
        assert containers_of(memory, "k") == head_containers
        assert [(h["id"], h["status"]) for h in memory.hypotheses("k")] == \
            [(h["id"], h["status"]) for h in head_hypotheses]
        assert [s["kind"] for a in again for s in a.record.surprises] == \
            [s["kind"] for a in learned[n_keep:] for s in a.record.surprises]

        # Revert the revert's target again, then revert that revert: the head of before.
        back = memory.revert("k", to=head)
        assert summary_view(memory.functionality_map("k")) == head_map
        assert containers_of(memory, "k") == head_containers
        assert memory.hypotheses("k") == head_hypotheses
        twice = memory.revert("k", to=new)  # a revert's own revision is a state too
        assert summary_view(memory.functionality_map("k")) == at_target
        assert memory.revert("k", to=back) == twice + 1
        assert summary_view(memory.functionality_map("k")) == head_map
        assert memory.diff("k", head, twice + 1)["objects"] == []


def test_after_a_revert_a_split_looks_back_only_on_the_actions_of_the_knowledge(db_url):
    """An area splits at action 47; reverted to action 30, the rest learned again splits alike."""
    from tests.test_scene_knowledge import observed as split_observed
    from tests.test_scene_knowledge import split_actions

    with WorkingMemory(db_url) as memory:
        memory.create_scene(Scene(name="s"))
        items = split_observed(memory, split_actions())
        learned = []
        for i in range(0, len(items), 10):
            learned += memory.learn("s", items[i:i + 10])
        assert Counter(r["kind"] for r in memory.revisions("s"))["area_split"] == 1
        head_map = summary_view(memory.functionality_map("s"))
        target = step_start(memory, "s", learned[31].record.revision) - 1
        memory.revert("s", to=target)
        st = memory.add_recording("s", "e" * 64, source="again", format="synthetic",
                                  n_actions=len(items) - 31)
        rest = [replace(item, recording_id=st.id, index=j) for j, item in enumerate(items[31:])]
        for i in range(0, len(rest), 10):
            memory.learn("s", rest[i:i + 10])
        assert summary_view(memory.functionality_map("s")) == head_map
        assert len(list(memory.iter_actions("s"))) == len(items)


def test_a_failed_revert_leaves_the_store_untouched(db_url):
    with WorkingMemory(db_url) as memory:
        learned = learn_mixed(memory)
        head = memory.scene_info("k")["revision"]
        confirming = next(a.record for a in learned
                          if any(h["status"] == "confirmed" for h in a.record.hypotheses))
        before = _dump(db_url)
        for bad, message in ((0, rf"revision 0: give a revision in 1\.\.{head - 1}"),
                             (head, rf"revision {head}: give a revision in 1\.\.{head - 1}"),
                             (head + 5, "the head is"),
                             (confirming.revision, "in the middle of the learning step")):
            with pytest.raises(ConfigurationError, match=message):
                memory.revert("k", to=bad)
        with pytest.raises(UnknownNameError, match="no scene 'kitchen'"):
            memory.revert("kitchen", to=1)
        assert _dump(db_url) == before
        # the mid-step message names revisions that are valid targets
        with pytest.raises(ConfigurationError) as err:
            memory.revert("k", to=confirming.revision)
        after = int(str(err.value).rsplit(" or ", 1)[1].split()[0])
        assert memory.revert("k", to=after) == head + 1


def test_diff_between_revisions(memory):
    learned = learn_mixed(memory)
    head = memory.scene_info("k")["revision"]
    a = learned[9].record.revision
    b = head
    d = memory.diff("k", a, b)
    Ga, Gb = memory.functionality_map("k", revision=a), memory.functionality_map("k", revision=b)
    assert (d["scene"], d["from"], d["to"]) == ("k", a, b)
    assert d["actions"] == {"before": 10, "after": N_ACTIONS}
    assert [x["id"] for x in d["areas"]["added"]] == sorted(set(Gb.nodes) - set(Ga.nodes))
    assert [x["id"] for x in d["areas"]["removed"]] == sorted(set(Ga.nodes) - set(Gb.nodes))
    for x in d["areas"]["moved"]:
        assert x["shift_m"] == pytest.approx(math.dist(Ga.nodes[x["id"]]["center"],
                                                       Gb.nodes[x["id"]]["center"]))
        assert x["count"] == {"before": Ga.nodes[x["id"]]["count"],
                              "after": Gb.nodes[x["id"]]["count"]}
    assert {(e["source"], e["target"], e["key"]) for e in d["edges"]["added"]} == \
        set(Gb.edges(keys=True)) - set(Ga.edges(keys=True))
    for e in d["edges"]["changed"]:
        key = (e["source"], e["target"], e["key"])
        assert e["count"] == {"before": Ga.edges[key]["count"], "after": Gb.edges[key]["count"]}
    late = next(o for o in d["objects"] if o["object"] == "late")
    assert late["state"] == {"before": None, "after": "default"}
    assert late["fields"]["n_actions"] == {"before": None, "after": 5}
    cup = next(o for o in d["objects"] if o["object"] == "cup")
    assert cup["fields"]["n_actions"]["before"] == 5  # the cup's first five trips
    # backwards is the same change the other way; a revision against itself is no change
    back = memory.diff("k", b, a)
    assert back["areas"]["added"] == d["areas"]["removed"]
    assert back["edges"]["removed"] == d["edges"]["added"]
    same = memory.diff("k", a, a)
    assert same["objects"] == [] and not any(same["areas"].values()) \
        and not any(same["edges"].values())
    with pytest.raises(ConfigurationError, match=rf"revision B = {head + 1} is outside 0\.\.{head}"):
        memory.diff("k", 0, head + 1)


# ------------------------------------------------------------- command line


def run(argv, capsys) -> tuple[int, list[dict], str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    lines = [json.loads(line) for line in out.splitlines() if line.strip()] if "--json" in argv \
        else []
    return code, lines, out, err


def test_history_commands(db_url, capsys, tmp_path):
    with WorkingMemory(db_url) as memory:
        learned = learn_mixed(memory)
        head = memory.scene_info("k")["revision"]
        target = step_start(memory, "k", learned[20].record.revision) - 1
        at_target = summary_view(memory.functionality_map("k", revision=target))
        surprises = memory.surprises("k")

    code, lines, _, err = run(["surprises", "k", "--db", db_url, "--json"], capsys)
    assert code == 0, err
    assert lines == surprises and len(lines) >= 4
    code, _, out, _ = run(["surprises", "k", "--object", "cup", "--db", db_url], capsys)
    cup = [s for s in surprises if s["object"] == "cup"]
    assert out.splitlines()[0] == f"scene k: {len(cup)} surprises of 'cup'"
    assert out.splitlines()[1].split() == ["revision", "object", "t_start", "[s]", "kind",
                                          "score", "[bits]", "observed", "hypothesis"]
    assert len(out.splitlines()) == 3 + len(cup)

    code, lines, _, _ = run(["revisions", "k", "--since", str(head - 3), "--db", db_url, "--json"],
                            capsys)
    assert [r["number"] for r in lines] == [head - 2, head - 1, head]
    assert all(set(r) == {"number", "kind", "cause", "reason"} for r in lines)
    code, _, out, _ = run(["revisions", "k", "--db", db_url], capsys)
    rows = out.splitlines()[3:]
    assert len(rows) == head
    confirmed = next(r for r in rows if "hypothesis_confirmed" in r)
    assert confirmed.split()[2].startswith("H")  # the cause: the hypothesis and its action

    code, lines, _, err = run(["revert", "k", "--to", str(target), "--db", db_url, "--json"],
                              capsys)
    assert code == 0, err
    assert lines == [{"scene": "k", "revision": head + 1, "reverted_to": target, "actions": 20}]
    code, lines, _, _ = run(["diff", "k", str(target), str(head + 1), "--db", db_url, "--json"],
                            capsys)
    (d,) = lines
    assert d["objects"] == [] and not any(d["areas"].values()) and not any(d["edges"].values())
    code, _, out, _ = run(["diff", "k", "0", str(head + 1), "--db", db_url], capsys)
    assert out.splitlines()[0] == f"scene k: revision 0 -> {head + 1}: actions 0 -> 20, " \
                                  f"unassigned actions 0 -> 0"
    assert f"Location Areas: {len(at_target['nodes'])} added, 0 removed, 0 moved" in out
    code, _, out, _ = run(["revert", "k", "--to", str(head), "--db", db_url], capsys)
    assert out.startswith(f"scene k: reverted to revision {head} as revision {head + 2} "
                          f"({N_ACTIONS} actions, ")
    with WorkingMemory(db_url) as memory:
        assert memory.functionality_map("k").graph["actions"] == N_ACTIONS

    before = _dump(db_url)
    for argv, message in (
            (["revert", "k", "--to", "0"], "cannot revert to revision 0"),
            (["revert", "nope", "--to", "3"], "no scene 'nope'"),
            (["diff", "k", "1", "9999"], "revision B = 9999 is outside"),
            (["revisions", "k", "--since", "-1"], "argument --since: expected a revision number >= 0"),
            (["surprises", "k", "--object", "mug"], "no object 'mug'")):
        code, _, out, err = run([*argv, "--db", db_url], capsys)
        assert code == 2 and out == ""
        assert len(err.splitlines()) == 1 and message in err, err
    assert _dump(db_url) == before
    missing = tmp_path / "missing.db"
    code, _, _, err = run(["revisions", "k", "--db", str(missing)], capsys)
    assert code == 2 and "no Working Memory" in err and not missing.exists()


def _show(url: str, capsys, *extra: str) -> dict:
    code, lines, _, err = run(["show", "k", "--db", url, "--format", "json", "--json", *extra],
                              capsys)
    assert code == 0, err
    return lines[0]


def _contract(data: dict) -> dict:
    """A ``show --format json`` map's contract fields (the live map has full container records)."""
    objects = {n: {k: o[k] for k in ("class", "state", "max_acceleration", "allow_rotation",
                                     "acceleration_classes", "n_actions")}
               for n, o in data["graph"]["objects"].items()}
    nodes = {n["id"]: (n["center"], n["radius"], n["count"]) for n in data["nodes"]}
    edges = {(e["source"], e["target"], e["key"]): (e["count"], e["mode"], e["path"], e["rotation"])
             for e in data["edges"]}
    return {"objects": objects, "nodes": nodes, "edges": edges,
            "actions": data["graph"]["actions"]}


def test_revert_of_replayed_recordings_from_the_command_line(
        db_url, tracking_logs, capsys, tmp_path):  # noqa: F811 - the fixture imported above
    """Two of the tracking protocol's logs (36 actions) replayed, then reverted to action 20."""
    logs = tracking_logs
    scene_file = tmp_path / "scene.yaml"
    spec = yaml.safe_load(open(logs["scene"], encoding="utf-8"))
    scene_file.write_text(yaml.safe_dump({**spec, "scene": "k"}), encoding="utf-8")
    code, learned, _, err = run(["replay", *logs["paths"][:2], "--scene", str(scene_file),
                                 "--db", db_url, "--json"], capsys)
    assert code == 0, err
    n_keep = 20
    with WorkingMemory(db_url) as memory:
        target = step_start(memory, "k", learned[n_keep]["revision"]) - 1
        head = memory.scene_info("k")["revision"]
        first = list(memory.iter_actions("k", trajectories=True))[:n_keep]
    live_head = _contract(_show(db_url, capsys))
    at_target = _contract(_show(db_url, capsys, "--revision", str(target)))
    assert at_target["actions"] == n_keep

    code, lines, _, err = run(["revert", "k", "--to", str(target), "--db", db_url, "--json"],
                              capsys)
    assert code == 0, err
    assert lines[0]["revision"] == head + 1
    assert _contract(_show(db_url, capsys)) == at_target
    # the same first actions learned into a fresh scene: the same Object Containers (in a memory
    # of its own: in this one the new scene's objects would start from the class knowledge of k)
    with WorkingMemory(db_url) as memory, \
            WorkingMemory(f"sqlite:///{tmp_path / 'fresh.db'}") as other:
        other.create_scene(replace(load_scene(str(scene_file)), name="fresh"))
        st = other.add_recording("fresh", "f" * 64, source="first", format="synthetic",
                                 n_actions=n_keep)
        other.learn("fresh", [ObservedAction(st.id, i, _record(a), a["trajectory"])
                              for i, a in enumerate(first)])
        assert containers_of(memory, "k") == containers_of(other, "fresh")
    # replaying the same logs again adds nothing (their progress stays), reverting back restores
    code, lines, _, _ = run(["replay", *logs["paths"][:2], "--scene", str(scene_file), "--db",
                             db_url, "--json"], capsys)
    assert [line["status"] for line in lines] == ["already_in_memory"] * 2
    code, lines, _, _ = run(["revert", "k", "--to", str(head), "--db", db_url, "--json"], capsys)
    assert code == 0 and lines[0]["revision"] == head + 2
    assert _contract(_show(db_url, capsys)) == live_head


def _record(a: dict) -> ActionRecord:
    """An action of ``iter_actions`` as an observed action's record (areas assigned again)."""
    return ActionRecord(object=a["object"], class_name=a["class"], t_start=a["t_start"],
                        t_end=a["t_end"], mode=a["mode"], path=a["path"], rotation=a["rotation"],
                        max_acceleration=a["max_acceleration"], pickup_speed=a["pickup_speed"],
                        start_position=tuple(a["start_position"]),
                        end_position=tuple(a["end_position"]), grasp=a["grasp"])
