"""The Working Memory's other faces: Atlas registration, ``knowledge atlas``, ``knowledge db``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from atlas import load_atlas
from integration.cli import main
from knowledge.records.action import ActionRecord
from knowledge.records.scene import ObjectSpec, Scene
from knowledge.trajectories.trajectory import Trajectory
from working_memory.engine import head_revision
from working_memory.store import ObservedAction, WorkingMemory


def _action(i: int, obj: str, rotation: bool, acc: float) -> tuple[ActionRecord, Trajectory]:
    start, end = np.array([0.0, 0.0, 0.8]), np.array([0.5, 0.0, 0.8])
    rec = ActionRecord(object=obj, class_name="cup", t_start=10.0 * i, t_end=10.0 * i + 2.0,
                       mode="lift", path="constrained", rotation=rotation, max_acceleration=acc,
                       pickup_speed=0.1, start_position=tuple(start), end_position=tuple(end),
                       grasp="handle")
    t = np.linspace(rec.t_start, rec.t_end, 20)
    traj = Trajectory(t, np.linspace(start, end, 20), np.tile([0.0, 0.0, 0.0, 1.0], (20, 1)))
    return rec, traj


def test_scene_objects_are_answered_from_the_atlas_until_observations_take_over(db_url):
    atlas = load_atlas()
    prior = atlas["cup"].prior()
    assert prior.weight > 0
    scene = Scene(name="kitchen", objects={"cup-7": ObjectSpec("cup", "handle")})
    with WorkingMemory(db_url, atlas=atlas) as memory:
        memory.create_scene(scene)
        k = memory.knowledge("kitchen")
        c = k.container("cup-7")
        assert c.evidence == 0
        assert c.class_name == "cup" and c.state == prior.state
        assert c.allow_rotation == prior.allow_rotation
        assert c.acceleration_limit == pytest.approx(prior.max_acceleration)
        revs = memory.revisions("kitchen")
        assert [r["kind"] for r in revs] == ["object_registered"]
        assert "Atlas class 'cup'" in revs[0]["reason"]
        # Creating the scene again registers nothing twice.
        memory.create_scene(scene)
        assert len(memory.revisions("kitchen")) == 1

        # Observations that contradict the prior: gentle, always the opposite rotation habit.
        status = memory.add_recording("kitchen", "d" * 64, source="synthetic", format="synthetic",
                                      n_actions=30)
        gentle = prior.max_acceleration / 4
        items = [ObservedAction(status.id, i, *_action(i, "cup-7", not prior.allow_rotation, gentle))
                 for i in range(30)]
        limits = []
        for i in range(0, 30, 5):
            memory.learn("kitchen", items[i:i + 5])
            limits.append(memory.knowledge("kitchen").container("cup-7").acceleration_limit)
        c = memory.knowledge("kitchen").container("cup-7")
        assert c.evidence == 30
        assert c.allow_rotation == (not prior.allow_rotation)  # the evidence has taken over
        assert all(b < a for a, b in zip(limits, limits[1:]))  # moving towards the observations
        assert gentle < limits[-1] < gentle + 0.2 * (prior.max_acceleration - gentle)


def test_object_of_unknown_class_is_learned_without_priors(tmp_path):
    with WorkingMemory(f"sqlite:///{tmp_path / 'm.db'}") as memory:
        memory.create_scene(Scene(name="s"))
        st = memory.add_recording("s", "e" * 64, source="x", format="synthetic", n_actions=1)
        rec, traj = _action(0, "thing", True, 2.0)
        memory.learn("s", [ObservedAction(st.id, 0, ActionRecord(**{**rec.__dict__,
                                                                     "class_name": None}), traj)])
        c = memory.knowledge("s").container("thing")
        assert c.prior is None and c.evidence == 1 and c.allow_rotation is True


def test_atlas_check_cli(tmp_path, capsys):
    good = tmp_path / "good.yaml"
    good.write_text("classes:\n  my_cup:\n    parent: cup\n    mass_kg: [0.2, 0.3]\n", encoding="utf-8")
    assert main(["atlas", "check", str(good)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("ok: ")

    bad = tmp_path / "bad.yaml"
    bad.write_text("classes:\n  heavy_cup:\n    parent: cup\n    mass_kg: [0.2, 300]\n"
                   "    colour: red\n", encoding="utf-8")
    assert main(["atlas", "check", str(bad)]) == 2
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2  # both problems, one line each
    assert any(line.startswith(f"{bad}:4:") and "heavy_cup.mass_kg" in line for line in lines)
    assert any("colour" in line and f"{bad}:5:" in line for line in lines)

    assert main(["atlas", "check", str(bad), "--json"]) == 2
    errors = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert {e["line"] for e in errors} == {4, 5}

    assert main(["atlas", "list", "--json"]) == 0
    names = {json.loads(line)["name"] for line in capsys.readouterr().out.splitlines()}
    assert {"cup", "spoon", "vase", "milk_carton"} <= names


def test_bad_user_atlas_fails_replay_before_anything_is_written(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "atlas"
    folder.mkdir()
    (folder / "mine.yaml").write_text("classes:\n  my_mug:\n    parent: cup\n    mass_kg: [0.3, 300]\n",
                                      encoding="utf-8")
    monkeypatch.setenv("KNOWLEDGE_ATLAS_PATH", str(folder))
    scene = tmp_path / "scene.yaml"
    scene.write_text("scene: s\n", encoding="utf-8")
    log = tmp_path / "log.csv"
    log.write_text("t,object,x,y,z,qx,qy,qz,qw\n0,a,0,0,0,0,0,0,1\n", encoding="utf-8")
    db = tmp_path / "m.db"
    code = main(["replay", str(log), "--scene", str(scene), "--db", f"sqlite:///{db}"])
    err = capsys.readouterr().err
    assert code == 2
    assert "mine.yaml" in err and "my_mug.mass_kg" in err and len(err.strip().splitlines()) == 1
    assert not db.exists() or _scene_count(f"sqlite:///{db}") == 0


def _scene_count(url: str) -> int:
    from sqlalchemy import create_engine, func, inspect, select

    from working_memory.models import Scene as SceneRow

    engine = create_engine(url)
    try:
        if "scenes" not in inspect(engine).get_table_names():
            return 0
        with engine.connect() as c:
            return int(c.scalar(select(func.count()).select_from(SceneRow)))
    finally:
        engine.dispose()


def test_db_commands_and_default_url(tmp_path, capsys, monkeypatch):
    url = f"sqlite:///{tmp_path / 'fresh.db'}"
    assert main(["db", "current", "--db", url, "--json"]) == 0
    head = head_revision()
    assert head == "0004"  # shipped: 0001 initial, 0002 action area indexes, 0003 surprises etc.,
    # 0004 a scene's robot base
    assert json.loads(capsys.readouterr().out) == {"current": None, "head": head}
    assert main(["db", "upgrade", "--db", url, "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"before": None, "after": head}
    assert main(["db", "current", "--db", url, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["current"] == head
    # Without --db: $KNOWLEDGE_DB, else ./knowledge.db
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("KNOWLEDGE_DB", url)
    assert main(["show", "nothing"]) == 2
    assert "no scene 'nothing'" in capsys.readouterr().err
    assert not Path("knowledge.db").exists()
    monkeypatch.delenv("KNOWLEDGE_DB")
    assert main(["show", "nothing"]) == 2  # reading a memory that is not there creates none
    err = capsys.readouterr().err
    assert "no Working Memory at sqlite:///knowledge.db" in err and len(err.splitlines()) == 1
    assert not Path("knowledge.db").exists()
    log = tmp_path / "bad.csv"
    log.write_text("t,object,x,y,z,qx,qy,qz,qw\n", encoding="utf-8")
    scene = tmp_path / "scene.yaml"
    scene.write_text("scene: s\n", encoding="utf-8")
    assert main(["replay", str(log), "--scene", str(scene)]) == 2  # bad input: no memory made
    assert "bad.csv" in capsys.readouterr().err
    assert not Path("knowledge.db").exists()


def test_a_memory_made_by_an_older_schema_is_upgraded_with_its_knowledge(db_url, capsys):
    """A database at migration 0001 holding knowledge: refused without upgrade, upgraded intact."""
    from alembic import command
    from sqlalchemy import inspect

    from working_memory.engine import (
        StoreError,
        alembic_config,
        current_revision,
        make_engine,
        open_database,
        resolve_url,
    )

    with WorkingMemory(db_url) as memory:  # some knowledge...
        memory.create_scene(Scene(name="old", objects={"cup-7": ObjectSpec("cup", "handle")}))
        st = memory.add_recording("old", "c" * 64, source="x", format="synthetic", n_actions=3)
        memory.learn("old", [ObservedAction(st.id, i, *_action(i, "cup-7", False, 1.0))
                             for i in range(3)])
        before = memory.functionality_map("old")
    engine = make_engine(resolve_url(db_url))
    with engine.begin() as c:  # ...in the schema an older release created (its columns only)
        command.downgrade(alembic_config(c), "0001")
    assert current_revision(engine) == "0001"
    engine.dispose()

    with pytest.raises(StoreError, match="knowledge db upgrade"):
        open_database(db_url, upgrade=False)
    assert main(["show", "old", "--db", db_url, "--format", "json"]) == 0  # opening upgrades it
    after = json.loads(capsys.readouterr().out)
    assert after["graph"]["actions"] == 3 == before.graph["actions"]
    assert after["graph"]["revision"] == before.graph["revision"]
    engine = make_engine(resolve_url(db_url))
    try:
        assert current_revision(engine) == head_revision()
        names = {ix["name"] for ix in inspect(engine).get_indexes("actions")}
        assert {"ix_actions_scene_id_start_area", "ix_actions_scene_id_end_area"} <= names
    finally:
        engine.dispose()


def test_readers_do_not_wait_for_a_writer_on_sqlite(tmp_path):
    """While another connection holds the write lock, the memory still answers reads."""
    from sqlalchemy import text

    from working_memory.engine import StoreError, make_engine

    url = f"sqlite:///{tmp_path / 'm.db'}"
    with WorkingMemory(url) as memory:
        memory.create_scene(Scene(name="s", objects={"cup-7": ObjectSpec("cup", "handle")}))
    impatient = make_engine(url, busy_timeout_s=0.2)
    holder = make_engine(url)
    try:
        with holder.connect() as c:
            tx = c.begin()  # BEGIN IMMEDIATE: a writer in the middle of a long batch
            c.execute(text("UPDATE scenes SET n_actions = n_actions"))
            memory = WorkingMemory(engine=impatient)
            assert memory.scene_info("s")["objects"] == 1
            assert memory.functionality_map("s").graph["objects"]["cup-7"]["class"] == "cup"
            with pytest.raises(StoreError, match="lock"):  # a write must wait, and gives up
                memory.create_scene(Scene(name="t"))
            tx.rollback()
    finally:
        impatient.dispose()
        holder.dispose()


# ------------------------------------------------------------- what --db may name


def _replay_inputs(folder: Path) -> tuple[str, str]:
    """A tiny, valid recording (one still object: no action) and its scene file."""
    log = folder / "log.csv"
    log.write_text("t,object,x,y,z,qx,qy,qz,qw\n0,a,0,0,0,0,0,0,1\n0.1,a,0,0,0,0,0,0,1\n"
                   "0.2,a,0,0,0,0,0,0,1\n", encoding="utf-8")
    scene = folder / "scene.yaml"
    scene.write_text("scene: s\n", encoding="utf-8")
    return str(log), str(scene)


def _db_command(command: str, db: str, folder: Path) -> list[str]:
    log, scene = _replay_inputs(folder)
    return {"replay": ["replay", log, "--scene", scene, "--db", db],
            "show": ["show", "s", "--db", db],
            "db current": ["db", "current", "--db", db],
            "db upgrade": ["db", "upgrade", "--db", db]}[command]


DB_COMMANDS = ["replay", "show", "db current", "db upgrade"]


def _one_error_line(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"knowledge {command}: error: "), err
    assert "internal error" not in lines[0] and "Traceback" not in err
    return lines[0]


def test_db_given_as_a_plain_path(tmp_path, capsys, monkeypatch):
    """``--db knowledge.db`` (relative to the working directory) and ``--db ~/x.db`` are SQLite files."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["show", "x", "--db", "some.db"]) == 2  # nothing there: refused, nothing made
    assert "no Working Memory at sqlite:///some.db" in _one_error_line(capsys.readouterr().err, "show")
    assert not (work / "some.db").exists()
    assert main(["db", "upgrade", "--db", "some.db", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"before": None, "after": head_revision()}
    assert (work / "some.db").stat().st_size > 0
    assert main(["show", "x", "--db", "some.db"]) == 2
    assert "no scene 'x'" in _one_error_line(capsys.readouterr().err, "show")
    log, scene = _replay_inputs(tmp_path)
    assert main(["replay", log, "--scene", scene, "--db", "some.db", "--json"]) == 0
    capsys.readouterr()
    assert main(["show", "s", "--db", "some.db", "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["graph"]["scene"] == "s"

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    (tmp_path / "home").mkdir()
    assert main(["db", "upgrade", "--db", "~/robot.db"]) == 0
    assert capsys.readouterr().out.startswith("before: None, after: ")
    assert (tmp_path / "home" / "robot.db").exists() and not (work / "~").exists()
    assert main(["db", "current", "--db", "~/robot.db", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["current"] == head_revision()


def _side_files(path: Path) -> list[str]:
    return sorted(p.name for p in path.parent.iterdir() if p.name.startswith(path.name + "-"))


@pytest.mark.parametrize("command", DB_COMMANDS)
@pytest.mark.parametrize("kind", ["random", "damaged"])
def test_a_file_that_is_no_sqlite_database_is_refused_untouched(kind, command, tmp_path, capsys):
    """Random bytes, or a SQLite header followed by garbage: one line, exit 2, the file as it was."""
    db = tmp_path / "x.db"
    rng = np.random.default_rng(7)
    noise = rng.integers(0, 256, 5000, dtype=np.uint8).tobytes()
    db.write_bytes(noise if kind == "random" else b"SQLite format 3\x00" + noise)
    content = db.read_bytes()
    for given in (str(db), f"sqlite:///{db}"):
        assert main(_db_command(command, given, tmp_path)) == 2
        line = _one_error_line(capsys.readouterr().err, command)
        assert f"{db}: is not a SQLite database (or is encrypted or corrupt)" in line
        assert "give another --db" in line
        assert db.read_bytes() == content
        assert _side_files(db) == []


@pytest.mark.parametrize("command", DB_COMMANDS)
def test_a_sqlite_database_of_another_application_is_refused_untouched(command, tmp_path, capsys):
    import sqlite3

    db = tmp_path / "crm.db"
    with sqlite3.connect(db) as c:
        c.execute("CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT)")
        c.execute("INSERT INTO customers (name) VALUES ('Ada')")
    c.close()
    content = db.read_bytes()
    assert main(_db_command(command, str(db), tmp_path)) == 2
    line = _one_error_line(capsys.readouterr().err, command)
    assert "is not a Working Memory" in line and "customers" in line
    assert "give an empty or Working Memory database" in line
    assert db.read_bytes() == content  # not even switched to WAL
    assert _side_files(db) == []


def test_an_empty_file_is_an_empty_memory(tmp_path, capsys):
    """An empty file is an empty SQLite database: nothing to show, and it stays empty until written."""
    db = tmp_path / "empty.db"
    db.write_bytes(b"")
    assert main(["show", "s", "--db", str(db)]) == 2
    assert "no Working Memory at" in _one_error_line(capsys.readouterr().err, "show")
    assert main(["db", "current", "--db", str(db), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"current": None, "head": head_revision()}
    assert db.read_bytes() == b"" and _side_files(db) == []
    log, scene = _replay_inputs(tmp_path)
    assert main(["replay", log, "--scene", scene, "--db", str(db), "--json"]) == 0
    capsys.readouterr()
    assert main(["db", "current", "--db", str(db), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["current"] == head_revision()
    assert main(["show", "s", "--db", str(db), "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["graph"]["scene"] == "s"


def test_the_map_names_the_scene_surfaces(db_url, capsys):
    """``surfaces`` graph attribute, now and as of a revision; an unbounded extent is null."""
    from knowledge.records.scene import Surface

    scene = Scene(name="kitchen", objects={"cup-7": ObjectSpec("cup", "handle")}, surfaces=(
        Surface("table", [0.0, 0.0, 0.75], [0.0, 0.0, 1.0], [1.6, 1.0]),
        Surface("floor", [0.0, 0.0, 0.0], [0.0, 0.0, 1.0])))  # unbounded: size inf
    expected = [{"name": "table", "center": [0.0, 0.0, 0.75], "normal": [0.0, 0.0, 1.0],
                 "size": [1.6, 1.0]},
                {"name": "floor", "center": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0],
                 "size": [None, None]}]
    with WorkingMemory(db_url) as memory:
        memory.create_scene(scene)
        assert memory.functionality_map("kitchen").graph["surfaces"] == expected
        assert memory.functionality_map("kitchen", revision=0).graph["surfaces"] == expected
    assert main(["show", "kitchen", "--db", db_url, "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["graph"]["surfaces"] == expected
