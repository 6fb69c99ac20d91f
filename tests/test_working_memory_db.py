"""Working Memory database layer: schema, migrations, constraints, engines (SQLite and PostgreSQL)."""

from __future__ import annotations

import logging
import multiprocessing
import queue as queue_module
import time

import numpy as np
import pytest
from sqlalchemy import create_engine, func, insert, inspect, select, text
from sqlalchemy.exc import IntegrityError, OperationalError
from sqlalchemy.orm import Session

from knowledge.errors import KnowledgeError
from working_memory import (
    Action,
    AreaRow,
    Base,
    EdgeRow,
    Recording,
    Revision,
    Scene,
    SceneObject,
    StoreError,
    Surface,
    SurpriseRow,
    alembic_config,
    current_revision,
    decode_trajectory,
    encode_trajectory,
    head_revision,
    lock_scene,
    make_engine,
    open_database,
    resolve_url,
    upgrade_database,
)

SCHEMA_TABLES = set(Base.metadata.tables) | {"alembic_version"}


@pytest.fixture
def engine(db_url):
    """An opened (schema at head) Working Memory on each database."""
    eng = open_database(db_url)
    yield eng
    eng.dispose()


def _tables(url: str) -> set[str]:
    eng = create_engine(url)
    try:
        with eng.connect() as conn:
            return set(inspect(conn).get_table_names())
    finally:
        eng.dispose()


def _count(engine, model) -> int:
    with Session(engine) as session:
        return session.scalar(select(func.count()).select_from(model))


def _scene_graph(session: Session, name: str = "kitchen-1") -> dict[str, int]:
    """One scene with one row in every child table; returns the ids."""
    scene = Scene(name=name, gravity=[0.0, 0.0, -9.81], state={"areas": {"next": 4}})
    session.add(scene)
    session.flush()
    obj = SceneObject(scene_id=scene.id, name="cup", class_name="cup", grasp="handle")
    rec = Recording(scene_id=scene.id, digest="a" * 64, source="log.csv", format="csv")
    session.add_all([obj, rec, Surface(scene_id=scene.id, name="table", center=[0, 0, 0.7])])
    session.flush()
    t_bytes, pose_bytes = encode_trajectory(
        np.linspace(0.0, 1.0, 5), np.zeros((5, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (5, 1))
    )
    action = Action(
        scene_id=scene.id, recording_id=rec.id, object_id=obj.id, index=0, revision=1,
        mode="lift", path="arbitrary", rotation=False, n_samples=5,
        trajectory_t=t_bytes, trajectory_pose=pose_bytes,
    )
    session.add(action)
    session.flush()
    session.add_all([
        Revision(scene_id=scene.id, number=1, kind="action", action_id=action.id),
        SurpriseRow(scene_id=scene.id, action_id=action.id, revision=1, kind="mode", score=0.9),
        AreaRow(scene_id=scene.id, label="LA1", center=[0, 0, 0.7], created_revision=1),
        EdgeRow(scene_id=scene.id, source="LA1", target="LA2", key="cup|handle", object="cup",
                grasp="handle", count=1, mode_lift=1),
    ])
    session.flush()
    return {"scene": scene.id, "object": obj.id, "recording": rec.id, "action": action.id}


# ------------------------------------------------------------------- schema


def test_open_creates_schema_once_then_is_a_no_op(db_url, caplog):
    caplog.set_level(logging.INFO, logger="working_memory.engine")
    assert _tables(db_url) == set()

    engine = open_database(db_url)
    try:
        assert _tables(db_url) == SCHEMA_TABLES
        assert current_revision(engine) == head_revision()
        assert any("upgrading schema" in r.getMessage() for r in caplog.records)

        caplog.clear()
        again = open_database(db_url)
        again.dispose()
        assert not any("upgrading" in r.getMessage() for r in caplog.records)
        with engine.connect() as conn:
            versions = conn.execute(text("SELECT version_num FROM alembic_version")).all()
        assert [v[0] for v in versions] == [head_revision()]
    finally:
        engine.dispose()


def test_server_defaults_of_the_migration(engine):
    # Core inserts bypass the ORM's Python defaults: the migration's server defaults fill in.
    with engine.begin() as conn:
        scene_id = conn.execute(
            insert(Scene.__table__).values(name="raw").returning(Scene.__table__.c.id)
        ).scalar_one()
        conn.execute(insert(Recording.__table__).values(scene_id=scene_id, digest="d" * 64))
        conn.execute(insert(AreaRow.__table__).values(scene_id=scene_id, label="LA1"))
    with Session(engine) as session:
        scene = session.get(Scene, scene_id)
        assert (scene.preset, scene.revision, scene.n_actions, scene.state) == ("default", 0, 0, {})
        assert scene.created_at is not None and scene.updated_at is not None
        assert scene.gravity is None
        recording = session.scalars(select(Recording)).one()
        assert recording.complete is False and recording.actions_done == 0
        assert session.scalars(select(AreaRow)).one().active is True


def test_sqlite_pragmas_on_a_new_connection(tmp_path):
    url = f"sqlite:///{tmp_path / 'memory.db'}"
    engine = open_database(url)
    engine.dispose()
    engine = make_engine(url, busy_timeout_s=2.5)
    try:
        with engine.connect() as conn:
            pragma = {
                name: conn.exec_driver_sql(f"PRAGMA {name}").scalar()
                for name in ("journal_mode", "foreign_keys", "busy_timeout", "synchronous")
            }
        assert pragma == {"journal_mode": "wal", "foreign_keys": 1, "busy_timeout": 2500,
                          "synchronous": 2}
    finally:
        engine.dispose()


def test_in_memory_sqlite_database():
    engine = open_database("sqlite://")
    try:
        with Session(engine) as session, session.begin():
            _scene_graph(session)
        assert _count(engine, Action) == 1
        assert current_revision(engine) == head_revision()
    finally:
        engine.dispose()


def test_sqlite_transactions_take_the_write_lock_up_front(tmp_path):
    url = f"sqlite:///{tmp_path / 'memory.db'}"
    open_database(url).dispose()
    first = make_engine(url)
    second = make_engine(url, busy_timeout_s=0.2)
    try:
        with first.connect() as holder, holder.begin():
            holder.execute(select(Scene.id)).all()  # a read, yet the lock is taken at BEGIN
            with pytest.raises(StoreError, match="locked by another writer"):
                with second.connect() as other, other.begin():
                    pass
    finally:
        first.dispose()
        second.dispose()


# -------------------------------------------------------------- constraints


def test_foreign_keys_are_enforced(engine):
    with Session(engine) as session, session.begin():
        ids = _scene_graph(session)
    with pytest.raises(IntegrityError):
        with Session(engine) as session, session.begin():
            session.add(Action(scene_id=ids["scene"], recording_id=ids["recording"],
                               object_id=ids["object"] + 1000, index=1, revision=2))
    assert _count(engine, Action) == 1


def test_deleting_a_scene_cascades(engine):
    with Session(engine) as session, session.begin():
        _scene_graph(session, "kitchen-1")
        _scene_graph(session, "kitchen-2")
    with Session(engine) as session, session.begin():
        session.delete(session.scalars(select(Scene).where(Scene.name == "kitchen-1")).one())
    children = [Surface, SceneObject, Recording, Action, AreaRow, EdgeRow, Revision, SurpriseRow]
    assert {model.__tablename__: _count(engine, model) for model in children} == {
        model.__tablename__: 1 for model in children
    }
    with Session(engine) as session:
        assert session.scalars(select(Scene.name)).all() == ["kitchen-2"]


def test_duplicate_recording_digest_is_rejected(engine):
    with Session(engine) as session, session.begin():
        one, two = Scene(name="one"), Scene(name="two")
        session.add_all([one, two])
        session.flush()
        session.add(Recording(scene_id=one.id, digest="f" * 64))
        session.add(Recording(scene_id=two.id, digest="f" * 64))  # other scene: allowed
        scene_id = one.id
    with pytest.raises(IntegrityError):
        with Session(engine) as session, session.begin():
            session.add(Recording(scene_id=scene_id, digest="f" * 64, source="again.csv"))
    assert _count(engine, Recording) == 2


def test_revisions_are_append_only(engine):
    with Session(engine) as session, session.begin():
        scene = Scene(name="s")
        session.add(scene)
        session.flush()
        session.add(Revision(scene_id=scene.id, number=1, kind="area_created",
                             reason="first", changes={"area": "LA1"}))
    with Session(engine) as session, session.begin():
        revision = session.scalars(select(Revision)).one()
        revision.reason = revision.reason  # dirty without a net change: nothing to refuse
    with pytest.raises(StoreError, match="append-only"):
        with Session(engine) as session, session.begin():
            session.scalars(select(Revision)).one().reason = "rewritten"
    with pytest.raises(StoreError, match="append-only"):
        with Session(engine) as session, session.begin():
            session.delete(session.scalars(select(Revision)).one())
    with Session(engine) as session:
        revision = session.scalars(select(Revision)).one()
        assert (revision.number, revision.kind, revision.reason, revision.changes) == (
            1, "area_created", "first", {"area": "LA1"})


def test_a_failed_transaction_leaves_no_rows(engine):
    with pytest.raises(RuntimeError, match="learning failed"):
        with Session(engine) as session, session.begin():
            _scene_graph(session)
            raise RuntimeError("learning failed")
    for model in (Scene, SceneObject, Recording, Action, Revision, EdgeRow):
        assert _count(engine, model) == 0


def test_lock_scene(engine):
    with Session(engine) as session, session.begin():
        scene = Scene(name="s")
        session.add(scene)
        session.flush()
        scene_id = scene.id
    with Session(engine) as session, session.begin():
        assert lock_scene(session, scene_id) is True
        assert lock_scene(session, scene_id + 1) is False
        if engine.dialect.name == "postgresql":
            # A second writer of the same scene waits for the first one's commit.
            with Session(engine) as other, other.begin():
                other.execute(text("SET LOCAL lock_timeout = '200ms'"))
                with pytest.raises(OperationalError, match="lock"):
                    lock_scene(other, scene_id)


# ------------------------------------------------------------- trajectories


def test_trajectory_round_trip(engine, rng):
    t = 1000.0 + np.cumsum(rng.uniform(0.01, 0.03, 200))
    position = rng.normal(size=(200, 3))
    orientation = rng.normal(size=(200, 4))
    orientation /= np.linalg.norm(orientation, axis=1, keepdims=True)
    t_bytes, pose_bytes = encode_trajectory(t, position, orientation)
    assert (len(t_bytes), len(pose_bytes)) == (200 * 8, 200 * 28)

    with Session(engine) as session, session.begin():
        ids = _scene_graph(session)
        session.get(Action, ids["action"]).trajectory_t = t_bytes
        session.get(Action, ids["action"]).trajectory_pose = pose_bytes
    with Session(engine) as session:
        action = session.get(Action, ids["action"])
        t2, position2, orientation2 = decode_trajectory(action.trajectory_t, action.trajectory_pose)
    np.testing.assert_array_equal(t2, t)  # float64: exact
    np.testing.assert_allclose(position2, position, rtol=0, atol=1e-6 * np.abs(position).max())
    np.testing.assert_allclose(orientation2, orientation, rtol=0, atol=1e-7)
    assert not np.array_equal(position2, position)  # float32 on disk
    assert position2.shape == (200, 3) and orientation2.shape == (200, 4)
    position2[0, 0] = 5.0  # fresh, writable arrays


def test_trajectory_length_mismatch():
    t = np.arange(4.0)
    with pytest.raises(ValueError, match=r"shape \(4, 3\)"):
        encode_trajectory(t, np.zeros((3, 3)), np.zeros((4, 4)))
    with pytest.raises(ValueError, match=r"shape \(4, 4\)"):
        encode_trajectory(t, np.zeros((4, 3)), np.zeros((4, 3)))
    t_bytes, pose_bytes = encode_trajectory(t, np.zeros((4, 3)), np.zeros((4, 4)))
    with pytest.raises(ValueError, match="4 sample times but 3 poses"):
        decode_trajectory(t_bytes, pose_bytes[:-28])
    with pytest.raises(ValueError, match="whole number"):
        decode_trajectory(t_bytes[:-1], pose_bytes)


# ------------------------------------------------------------ schema versions


def test_a_newer_schema_is_refused(engine, db_url):
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = 'ffff0042'"))
    with pytest.raises(StoreError) as err:
        open_database(db_url)
    message = str(err.value)
    assert f"schema revision ffff0042 is newer than this software knows (head {head_revision()})" in message
    assert "upgrade manipulation-knowledge" in message


def test_a_foreign_database_is_refused_and_left_alone(db_url):
    other = create_engine(db_url)
    with other.begin() as conn:
        conn.execute(text("CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT)"))
    other.dispose()
    with pytest.raises(StoreError, match=r"not a Working Memory.*customers"):
        open_database(db_url)
    assert _tables(db_url) == {"customers"}


def test_upgrade_false_refuses_an_empty_database(db_url):
    with pytest.raises(StoreError) as err:
        open_database(db_url, upgrade=False)
    assert f"run `knowledge db upgrade --db {resolve_url(db_url)}`" in str(err.value)
    assert _tables(db_url) == set()


def test_an_older_database_is_upgraded(engine, db_url):
    from alembic import command

    command.downgrade(alembic_config(engine), "base")  # the schema before revision 0001
    assert current_revision(engine) is None
    assert _tables(db_url) == {"alembic_version"}
    with pytest.raises(StoreError, match="knowledge db upgrade"):
        open_database(db_url, upgrade=False)

    assert upgrade_database(db_url) == (None, head_revision())
    assert upgrade_database(db_url) == (head_revision(), head_revision())
    reopened = open_database(db_url, upgrade=False)
    reopened.dispose()
    assert _tables(db_url) == SCHEMA_TABLES


def _open_in_process(url, barrier, results) -> None:
    """Worker: open ``url`` at the same moment as its sibling; report whether it created it."""
    messages: list[str] = []

    class _Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            messages.append(record.getMessage())

    log = logging.getLogger("working_memory.engine")
    log.setLevel(logging.INFO)
    log.addHandler(_Collect())
    try:
        barrier.wait(timeout=60)
        engine = open_database(url)
        engine.dispose()
        results.put(("ok", any("upgrading schema" in m for m in messages)))
    except BaseException as exc:
        results.put(("error", repr(exc)))


def test_two_processes_open_a_new_database_at_once(db_url):
    ctx = multiprocessing.get_context("spawn")
    barrier = ctx.Barrier(2)
    results = ctx.Queue()
    workers = [ctx.Process(target=_open_in_process, args=(db_url, barrier, results))
               for _ in range(2)]
    for worker in workers:
        worker.start()
    try:
        outcomes = [results.get(timeout=120) for _ in workers]
    except queue_module.Empty:
        pytest.fail("a worker did not report within 120 s")
    finally:
        for worker in workers:
            worker.join(timeout=30)
    assert [status for status, _ in outcomes] == ["ok", "ok"], outcomes
    assert sorted(created for _, created in outcomes) == [False, True]
    assert _tables(db_url) == SCHEMA_TABLES


# ---------------------------------------------------------------- engines


def test_sqlite_file_in_a_missing_folder(tmp_path):
    path = tmp_path / "no" / "such" / "memory.db"
    with pytest.raises(StoreError) as err:
        open_database(f"sqlite:///{path}")
    assert str(path) in str(err.value) and "does not exist" in str(err.value)
    assert isinstance(err.value, KnowledgeError) and isinstance(err.value, RuntimeError)
    assert not path.parent.exists()


def test_unreachable_postgres_names_the_masked_url():
    with pytest.raises(StoreError) as err:
        open_database("postgresql://robot:s3cret@127.0.0.1:1/memory")
    message = str(err.value)
    assert "postgresql+psycopg://robot:***@127.0.0.1:1/memory" in message
    assert "s3cret" not in message
    assert "cannot connect" in message


def test_resolve_url(monkeypatch):
    monkeypatch.delenv("KNOWLEDGE_DB", raising=False)
    assert resolve_url(None) == "sqlite:///knowledge.db"
    monkeypatch.setenv("KNOWLEDGE_DB", "postgres://fleet@db.local/memory")
    assert resolve_url(None) == "postgresql+psycopg://fleet@db.local/memory"
    assert resolve_url("postgresql://a@b/c") == "postgresql+psycopg://a@b/c"
    assert resolve_url("postgresql+psycopg2://a@b/c") == "postgresql+psycopg2://a@b/c"
    assert resolve_url("sqlite:///x.db") == "sqlite:///x.db"
    assert resolve_url("sqlite://") == "sqlite://"


def test_resolve_url_takes_a_path_for_a_sqlite_file(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    assert resolve_url("knowledge.db") == "sqlite:///knowledge.db"
    assert resolve_url(" data/memory.db ") == "sqlite:///data/memory.db"
    assert resolve_url("/var/lib/robot/memory.db") == "sqlite:////var/lib/robot/memory.db"
    assert resolve_url("~/memory.db") == f"sqlite:///{tmp_path}/memory.db"
    monkeypatch.setenv("KNOWLEDGE_DB", "robot.db")
    assert resolve_url(None) == "sqlite:///robot.db"


def test_a_relative_path_is_a_file_in_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    engine = open_database("memory.db")
    try:
        assert current_revision(engine) == head_revision()
    finally:
        engine.dispose()
    assert (tmp_path / "memory.db").stat().st_size > 0
    with pytest.raises(StoreError, match="does not exist"):
        open_database("no/such/folder/memory.db")


@pytest.mark.parametrize("content", [b"\x00\x01not a database" * 100,
                                     b"SQLite format 3\x00" + b"\xff" * 5000])
def test_a_file_that_is_no_sqlite_database_is_refused_and_left_alone(tmp_path, content):
    path = tmp_path / "x.db"
    path.write_bytes(content)
    for call in (lambda: open_database(str(path)), lambda: upgrade_database(str(path)),
                 lambda: current_revision(make_engine(resolve_url(str(path))))):
        with pytest.raises(StoreError) as err:
            call()
        assert str(err.value).startswith(f"{path}: is not a SQLite database")
        assert "\n" not in str(err.value)
    assert path.read_bytes() == content
    with pytest.raises(StoreError, match="is a folder"):
        open_database(str(tmp_path))


def test_reading_a_sqlite_file_changes_nothing_in_it(tmp_path):
    """A missing file is not created, an empty one stays empty, a foreign one stays as it is."""
    from working_memory.engine import database_exists

    missing = tmp_path / "missing.db"
    engine = make_engine(resolve_url(str(missing)))
    try:
        assert current_revision(engine) is None
    finally:
        engine.dispose()
    assert not missing.exists() and not database_exists(str(missing))

    empty = tmp_path / "empty.db"
    empty.write_bytes(b"")
    assert not database_exists(str(empty))  # nothing learned there
    engine = make_engine(resolve_url(str(empty)))
    try:
        assert current_revision(engine) is None
    finally:
        engine.dispose()
    assert empty.read_bytes() == b""

    foreign = tmp_path / "foreign.db"
    other = create_engine(f"sqlite:///{foreign}")
    with other.begin() as conn:
        conn.execute(text("CREATE TABLE customers (id INTEGER PRIMARY KEY)"))
    other.dispose()
    content = foreign.read_bytes()
    engine = make_engine(resolve_url(str(foreign)))
    try:
        with pytest.raises(StoreError, match="not a Working Memory.*customers"):
            current_revision(engine)
    finally:
        engine.dispose()
    for upgrade in (True, False):
        with pytest.raises(StoreError, match="not a Working Memory"):
            open_database(str(foreign), upgrade=upgrade)
    assert foreign.read_bytes() == content  # still in its own journal mode: no WAL switch
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.db", "foreign.db"]


def test_opening_a_current_sqlite_memory_does_not_wait_for_a_writer(tmp_path):
    """The schema check only reads: a reader opens the memory while a writer holds the lock."""
    url = f"sqlite:///{tmp_path / 'memory.db'}"
    open_database(url).dispose()
    holder = make_engine(url)
    try:
        with holder.connect() as conn, conn.begin():
            conn.execute(text("UPDATE scenes SET n_actions = n_actions"))
            started = time.monotonic()
            open_database(url).dispose()
            assert time.monotonic() - started < 5
    finally:
        holder.dispose()


def test_which_driver_errors_are_a_lost_connection():
    import psycopg.errors as pg

    from working_memory.engine import is_connection_lost

    for lost in (pg.AdminShutdown("x"), pg.CrashShutdown("x"), pg.CannotConnectNow("x"),
                 pg.ConnectionFailure("x")):
        assert is_connection_lost(lost), lost
    for other in (pg.DiskFull("x"), pg.LockNotAvailable("x"), pg.UniqueViolation("x"),
                  ValueError("x")):
        assert not is_connection_lost(other), other
    wrapped = OperationalError("SELECT 1", {}, pg.OperationalError("gone"),
                               connection_invalidated=True)
    assert is_connection_lost(wrapped)
    assert not is_connection_lost(OperationalError("SELECT 1", {}, pg.LockNotAvailable("x")))



def test_head_revision_constant_is_the_migrations_head():
    """Opening a current memory skips Alembic: the written-out head must be the scripts' head."""
    from alembic.script import ScriptDirectory

    from working_memory.engine import HEAD_REVISION

    script = ScriptDirectory.from_config(alembic_config())
    assert script.get_current_head() == HEAD_REVISION == head_revision()
