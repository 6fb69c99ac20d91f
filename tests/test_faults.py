"""Faults while the Working Memory writes: a lost database connection, a full disk.

Whatever happens, the store stays as its last committed transaction left it, and
running the same command again resumes to the same knowledge as a clean replay.
A lost connection (a PostgreSQL restart, simulated by ``pg_terminate_backend``
on the memory's own backend) is ridden out by the memory's transaction helper,
which runs the transaction again with exponential backoff; a connection that
stays lost, and a full disk (SQLite ``max_page_count``; PostgreSQL ``disk_full``
raised by a trigger), end the command with one line and exit status 2.
"""

from __future__ import annotations

import json
import logging
import sqlite3
import time
from collections.abc import Callable, Iterator
from types import SimpleNamespace

import pytest
from sqlalchemy import event, text
from sqlalchemy.engine import Connection, Engine, make_url
from sqlalchemy.pool import Pool

import working_memory.store as store_module
from integration.cli import main
from knowledge.errors import ConfigurationError, KnowledgeError
from knowledge.records.scene import ObjectSpec, Scene
from tests.test_memory_cli import _action
from tests.test_replay import (  # noqa: F401 - tracking_logs is a fixture
    _comparable,
    _dump,
    consistency,
    show_json,
    tracking_logs,
)
from working_memory.engine import DatabaseFullError, DatabaseUnavailableError, StoreError
from working_memory.store import ObservedAction, WorkingMemory

psycopg = pytest.importorskip("psycopg")


@pytest.fixture(scope="module")
def two_logs(tracking_logs) -> dict:  # noqa: F811 - the fixture imported above
    """Two of the tracking protocol's logs (36 actions) and their scene file."""
    return {"paths": tracking_logs["paths"][:2], "scene": tracking_logs["scene"],
            "scene_name": tracking_logs["scene_name"]}


@pytest.fixture(scope="module")
def clean(two_logs, tmp_path_factory) -> dict:
    """A clean replay of :func:`two_logs` into SQLite: its comparable knowledge and size."""
    url = f"sqlite:///{tmp_path_factory.mktemp('clean') / 'clean.db'}"
    assert main(["replay", *two_logs["paths"], "--scene", two_logs["scene"], "--db", url,
                 "--json"]) == 0
    memory = WorkingMemory(url)
    try:
        n = memory.scene_info(two_logs["scene_name"])["actions"]
    finally:
        memory.close()
    return {"url": url, "actions": n}


def _replay(argv: list[str], capsys) -> tuple[int, list[dict], list[str]]:
    """Run the CLI in-process: exit status, the printed actions, the stderr lines."""
    code = main(argv)
    out, err = capsys.readouterr()
    actions = [line for line in (json.loads(x) for x in out.splitlines() if x.strip())
               if "t_start" in line]
    return code, actions, err.strip().splitlines()


def _knowledge(url: str, scene: str, capsys) -> dict:
    return _comparable(show_json(url, scene, capsys))


def _errors(err: list[str]) -> list[str]:
    return [line for line in err if ": error: " in line]


# ------------------------------------------------------------- PostgreSQL: lost connection


class _Terminator:
    """Terminates the PostgreSQL backend of the memory's connection when ``decide`` says so.

    Listens to every engine (the CLI makes its own) but acts only on connections to
    ``url``'s database; the termination runs on a separate psycopg connection and
    waits until the backend is gone, as after a server restart.
    """

    def __init__(self, url: str):
        parsed = make_url(url)
        self.database = parsed.database
        self.admin = psycopg.connect(parsed.set(drivername="postgresql")
                                     .render_as_string(hide_password=False), autocommit=True)
        self.killed = 0
        self.on_statement: Callable[[str], bool] = lambda statement: False
        self.on_commit: Callable[[], bool] = lambda: False

    def _terminate(self, conn: Connection) -> None:
        pid = conn.connection.dbapi_connection.info.backend_pid
        self.admin.execute("SELECT pg_terminate_backend(%s, 5000)", [pid])
        self.killed += 1

    def _statement(self, conn: Connection, cursor, statement: str, *args) -> None:
        if conn.engine.url.database == self.database and self.on_statement(statement):
            self._terminate(conn)

    def _commit(self, conn: Connection) -> None:
        if conn.engine.url.database == self.database and self.on_commit():
            self._terminate(conn)

    def __enter__(self) -> _Terminator:
        event.listen(Engine, "before_cursor_execute", self._statement)
        event.listen(Engine, "commit", self._commit)
        return self

    def __exit__(self, *exc) -> None:
        event.remove(Engine, "before_cursor_execute", self._statement)
        event.remove(Engine, "commit", self._commit)
        self.admin.close()


def _nth(n: int, match: Callable[[], bool] | None = None) -> Callable[..., bool]:
    """A predicate true exactly once: on its ``n``-th call (counting matching calls only)."""
    calls = [0]

    def decide(statement: str = "") -> bool:
        if match is not None and not match(statement):
            return False
        calls[0] += 1
        return calls[0] == n

    return decide


def _is_action_insert(statement: str) -> bool:
    return statement.lstrip().upper().startswith("INSERT INTO ACTIONS")


@pytest.mark.slow
@pytest.mark.parametrize("where", ["statement", "commit"])
def test_replay_rides_out_a_lost_connection(where, fresh_postgres_url, two_logs, clean, capsys):
    """The backend dies mid-transaction (at an INSERT, or just before COMMIT): retried, complete."""
    url = fresh_postgres_url
    argv = ["replay", *two_logs["paths"], "--scene", two_logs["scene"], "--db", url, "--json"]
    with _Terminator(url) as terminator:
        if where == "statement":
            terminator.on_statement = _nth(6, _is_action_insert)  # inside the 6th action's write
        else:
            terminator.on_commit = _nth(12)  # the 12th commit: some action's transaction
        code, actions, err = _replay(argv, capsys)
    assert terminator.killed == 1
    assert code == 0, err
    warnings = [line for line in err if "warning" in line]
    assert len(warnings) == 1 and "database connection was lost" in warnings[0], err
    assert "trying again in 0.2 s (attempt 2 of 5)" in warnings[0]
    # Every action was learned exactly once: printed once, stored once, the same knowledge.
    assert len(actions) == clean["actions"]
    assert consistency(url, two_logs["scene_name"])["actions"] == clean["actions"]
    assert _knowledge(url, two_logs["scene_name"], capsys) \
        == _knowledge(clean["url"], two_logs["scene_name"], capsys)


@pytest.mark.slow
def test_a_connection_that_stays_lost_ends_replay_with_one_line(fresh_postgres_url, two_logs,
                                                                clean, capsys, monkeypatch):
    """From the 6th action on, every attempt dies: 5 tries with doubling pauses, then one line."""
    url = fresh_postgres_url
    sleeps: list[float] = []
    monkeypatch.setattr(store_module, "time",
                        SimpleNamespace(monotonic=time.monotonic, sleep=sleeps.append))
    argv = ["replay", *two_logs["paths"], "--scene", two_logs["scene"], "--db", url, "--json"]
    before: list[dict] = []
    seen = [0]

    def doomed(statement: str) -> bool:
        if not _is_action_insert(statement):
            return False
        seen[0] += 1
        if seen[0] == 6:
            before.append(_dump(url))  # the store as the 5th action's commit left it
        return seen[0] >= 6

    with _Terminator(url) as terminator:
        terminator.on_statement = doomed
        code, actions, err = _replay(argv, capsys)
    assert code == 2
    assert terminator.killed == 5
    assert sleeps == [0.2, 0.4, 0.8, 1.6]
    (error,) = _errors(err)
    assert error.startswith("knowledge replay: error: the connection to the database ")
    assert "was lost 5 times in a row" in error and "terminating connection" in error
    assert "nothing of the interrupted transaction was written" in error
    assert error.endswith("run the same command again to resume")
    assert len([line for line in err if "warning" in line]) == 4
    # The store is exactly as after the last committed action.
    assert len(actions) == 5
    assert _dump(url) == before[0]
    assert consistency(url, two_logs["scene_name"])["actions"] == 5
    # The server is back: the same command resumes to the clean replay's knowledge.
    code, resumed, err = _replay(argv, capsys)
    assert code == 0, err
    assert len(resumed) == clean["actions"] - 5
    assert _knowledge(url, two_logs["scene_name"], capsys) \
        == _knowledge(clean["url"], two_logs["scene_name"], capsys)


def test_reads_and_single_transactions_are_retried(fresh_postgres_url, caplog):
    """The Python API: a read survives a dead connection; one attempt only re-raises it at once."""
    url = fresh_postgres_url
    scene = Scene(name="s", objects={"cup-7": ObjectSpec("cup", "handle")})
    with WorkingMemory(url, retry_delay_s=0.01) as memory, _Terminator(url) as terminator:
        memory.create_scene(scene)
        terminator.on_statement = _nth(1, lambda st: "count(" in st.lower())
        caplog.set_level(logging.WARNING, logger="working_memory.store")
        assert memory.scene_info("s")["objects"] == 1
        assert terminator.killed == 1
        assert any("connection was lost" in r.getMessage() for r in caplog.records)

        status = memory.add_recording("s", "a" * 64, source="x", format="synthetic", n_actions=2)
        items = [ObservedAction(status.id, i, *_action(i, "cup-7", False, 1.0)) for i in range(2)]
        once = WorkingMemory(engine=memory.engine, connection_attempts=1)
        terminator.on_statement = _nth(1, _is_action_insert)
        before = _dump(url)
        with pytest.raises(DatabaseUnavailableError) as err:
            once.learn("s", items)
        message = str(err.value)
        assert "was lost (terminating connection" in message and "times" not in message
        assert "nothing of the interrupted transaction was written" in message
        assert isinstance(err.value, StoreError) and isinstance(err.value, KnowledgeError)
        assert _dump(url) == before
        assert [a.skipped for a in memory.learn("s", items)] == [False, False]  # the next try works
    assert consistency(url, "s")["actions"] == 2


def test_a_server_restart_is_ridden_out(fresh_postgres_url, caplog):
    """The connection drops, then the server refuses connections for a while (it is restarting)."""
    url = fresh_postgres_url
    scene = Scene(name="s", objects={"cup-7": ObjectSpec("cup", "handle")})
    with WorkingMemory(url, retry_delay_s=0.01) as memory, _Terminator(url) as terminator:
        memory.create_scene(scene)
        status = memory.add_recording("s", "d" * 64, source="x", format="synthetic", n_actions=3)
        refusals = [0]

        @event.listens_for(memory.engine, "do_connect")
        def _restarting(dialect, record, cargs, cparams):
            if terminator.killed and refusals[0] < 2:  # down for two connection attempts
                refusals[0] += 1
                raise psycopg.OperationalError("connection refused: is the server running?")

        terminator.on_statement = _nth(1, _is_action_insert)
        caplog.set_level(logging.WARNING, logger="working_memory.store")
        learned = memory.learn("s", [ObservedAction(status.id, i, *_action(i, "cup-7", False, 1.0))
                                     for i in range(3)])
        assert [a.skipped for a in learned] == [False] * 3
        assert terminator.killed == 1 and refusals[0] == 2
        reasons = [r.getMessage() for r in caplog.records]
        assert len(reasons) == 3
        assert "terminating connection" in reasons[0] and "connection refused" in reasons[1]
    assert consistency(url, "s")["actions"] == 3


def test_retry_parameters_are_checked(tmp_path):
    url = f"sqlite:///{tmp_path / 'm.db'}"
    with pytest.raises(ConfigurationError, match="connection_attempts"):
        WorkingMemory(url, connection_attempts=0)
    with pytest.raises(ConfigurationError, match="retry_delay_s"):
        WorkingMemory(url, retry_delay_s=-1)
    assert not (tmp_path / "m.db").exists()  # refused before the database is opened


# ----------------------------------------------------------------------------- full disk


@pytest.fixture
def page_limit() -> Iterator[Callable[[int | None], None]]:
    """``limit(n)``: every SQLite connection opened from now on may grow its file to ``n`` pages.

    ``limit(None)`` lifts it (for connections opened afterwards): the disk has room again.
    """
    pages: list[int | None] = [None]

    def on_connect(dbapi_connection, record) -> None:
        if pages[0] is not None and isinstance(dbapi_connection, sqlite3.Connection):
            dbapi_connection.execute(f"PRAGMA max_page_count = {pages[0]}")

    event.listen(Pool, "connect", on_connect)
    try:
        yield lambda n: pages.__setitem__(0, n)
    finally:
        event.remove(Pool, "connect", on_connect)


def _pages(path) -> int:
    with sqlite3.connect(path) as c:
        return int(c.execute("PRAGMA page_count").fetchone()[0])


@pytest.mark.slow
def test_a_full_disk_ends_replay_with_one_line_and_a_rerun_resumes(two_logs, clean, tmp_path,
                                                                   capsys, page_limit):
    path = tmp_path / "m.db"
    url = f"sqlite:///{path}"
    assert main(["db", "upgrade", "--db", url]) == 0
    capsys.readouterr()
    page_limit(_pages(path) + 40)  # room for some of the actions, not for all of them
    argv = ["replay", *two_logs["paths"], "--scene", two_logs["scene"], "--db", url, "--json"]
    code, learned, err = _replay(argv, capsys)
    assert code == 2
    assert err == _errors(err) and len(err) == 1, err  # one line, no traceback, no warning
    assert err[0].startswith(f"knowledge replay: error: the disk of the database {url} is full "
                             f"(database or disk is full)")
    assert "nothing of the interrupted transaction was written" in err[0]
    assert err[0].endswith("free space and run the same command again to resume")
    assert 0 < len(learned) < clean["actions"]
    counts = consistency(url, two_logs["scene_name"])  # intact: every committed action, no other
    assert counts["actions"] == len(learned)
    page_limit(None)  # space freed
    code, resumed, err = _replay(argv, capsys)
    assert code == 0, err
    assert len(learned) + len(resumed) == clean["actions"]
    assert _knowledge(url, two_logs["scene_name"], capsys) \
        == _knowledge(clean["url"], two_logs["scene_name"], capsys)


def test_a_full_disk_leaves_the_store_exactly_as_before(tmp_path, page_limit):
    path = tmp_path / "m.db"
    url = f"sqlite:///{path}"
    scene = Scene(name="s", objects={"cup-7": ObjectSpec("cup", "handle")})
    with WorkingMemory(url) as memory:
        memory.create_scene(scene)
        status = memory.add_recording("s", "b" * 64, source="x", format="synthetic", n_actions=40)
        items = [ObservedAction(status.id, i, *_action(i, "cup-7", i % 2 == 0, 1.0 + i / 10))
                 for i in range(40)]
        memory.learn("s", items[:3])
    before = _dump(url)
    page_limit(_pages(path))  # not one page more
    with WorkingMemory(url) as memory:
        with pytest.raises(DatabaseFullError) as err:
            memory.learn("s", items[3:])
        assert "is full (database or disk is full)" in str(err.value)
        assert _dump(url) == before
    page_limit(None)
    with WorkingMemory(url) as memory:
        learned = memory.learn("s", items[3:])
    assert [a.skipped for a in learned] == [False] * 37
    assert consistency(url, "s")["actions"] == 40


def test_postgresql_disk_full_is_one_line_and_writes_nothing(fresh_postgres_url):
    """PostgreSQL's ``disk_full`` (53100, "could not extend file"), raised here by a trigger."""
    url = fresh_postgres_url
    scene = Scene(name="s", objects={"cup-7": ObjectSpec("cup", "handle")})
    with WorkingMemory(url) as memory:
        memory.create_scene(scene)
        status = memory.add_recording("s", "c" * 64, source="x", format="synthetic", n_actions=4)
        items = [ObservedAction(status.id, i, *_action(i, "cup-7", False, 1.0)) for i in range(4)]
        memory.learn("s", items[:2])
        with memory.engine.begin() as c:
            c.execute(text("""
                CREATE FUNCTION full_disk() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN
                  RAISE EXCEPTION 'could not extend file "base/16384/16400": No space left on device'
                    USING ERRCODE = 'disk_full';
                END $$"""))
            c.execute(text("CREATE TRIGGER full_disk BEFORE INSERT ON actions "
                           "FOR EACH ROW EXECUTE FUNCTION full_disk()"))
        before = _dump(url)
        with pytest.raises(DatabaseFullError) as err:
            memory.learn("s", items[2:])
        message = str(err.value)
        assert "is full (could not extend file" in message and "\n" not in message
        assert "free space and run the same command again to resume" in message
        assert _dump(url) == before
        with memory.engine.begin() as c:
            c.execute(text("DROP TRIGGER full_disk ON actions"))
        assert [a.skipped for a in memory.learn("s", items[2:])] == [False, False]
    assert consistency(url, "s")["actions"] == 4
