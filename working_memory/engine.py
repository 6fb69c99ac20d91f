"""Database engines and schema migrations of the Working Memory.

The Working Memory lives in one relational database: a SQLite file for one robot
(the default, ``sqlite:///knowledge.db``) or a PostgreSQL database shared by a
fleet. :func:`open_database` is the one way in: it resolves the URL, makes a
configured engine and brings the schema to the version this software knows
(Alembic migrations shipped in ``working_memory/migrations``), refusing databases
that are newer or that belong to someone else.

Transactions
------------
On SQLite every transaction starts with ``BEGIN IMMEDIATE``: it takes the write
lock up front, so concurrent writers queue (up to ``busy_timeout_s``) instead of
deadlocking on a lock upgrade, and every commit is durable (``synchronous=FULL``,
WAL journal). On PostgreSQL writers of one scene serialise on its row with
:func:`lock_scene`.
"""

from __future__ import annotations

import logging
import os
import re
import time
from pathlib import Path
from typing import Any

from alembic import command
from alembic.config import Config
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Connection, Engine, column, create_engine, event, inspect, select, table
from sqlalchemy import exc as sa_exc
from sqlalchemy import text as sql_text
from sqlalchemy.engine import URL, ExceptionContext, make_url
from sqlalchemy.orm import Session

from knowledge.errors import KnowledgeError

__all__ = [
    "DEFAULT_URL",
    "ENV_VAR",
    "StoreError",
    "alembic_config",
    "current_revision",
    "head_revision",
    "lock_scene",
    "make_engine",
    "open_database",
    "resolve_url",
    "upgrade_database",
]

logger = logging.getLogger(__name__)

DEFAULT_URL = "sqlite:///knowledge.db"
"""Database used when neither an argument nor ``$KNOWLEDGE_DB`` names one."""

ENV_VAR = "KNOWLEDGE_DB"
"""Environment variable holding the default database URL."""

SCRIPT_LOCATION = "working_memory:migrations"
"""Alembic script location in package-resource form (works from an installed wheel)."""

#: Key of the PostgreSQL transaction-level advisory lock taken while a schema is
#: checked or migrated (``b"wmschema"`` as a signed 64-bit integer).
ADVISORY_LOCK_KEY = int.from_bytes(b"wmschema", "big", signed=True)

_VERSION_TABLE = "alembic_version"


class StoreError(KnowledgeError, RuntimeError):
    """The Working Memory database cannot be used as asked.

    Raised for an unreachable server, a missing folder for a SQLite file, a schema
    newer than this software, a database that belongs to another application, a
    schema that needs an upgrade, and writes that would break the store's rules
    (revisions are append-only). The message names the database URL with its
    password masked and says what to do.
    """


# --------------------------------------------------------------------------- URLs


def resolve_url(url: str | None) -> str:
    """Choose the database URL.

    Parameters
    ----------
    url : str or None
        Explicit URL (``--db``); when ``None`` or empty, ``$KNOWLEDGE_DB``, else
        :data:`DEFAULT_URL`.

    Returns
    -------
    str
        The URL. A PostgreSQL URL without a driver (``postgresql://`` or
        ``postgres://``) gets the psycopg 3 driver: ``postgresql+psycopg://``.
    """
    chosen = url or os.environ.get(ENV_VAR) or DEFAULT_URL
    chosen = chosen.strip()
    chosen = re.sub(r"^postgres(ql)?://", "postgresql+psycopg://", chosen)
    return re.sub(r"^postgres\+", "postgresql+", chosen)


def _mask(url: str | URL) -> str:
    """``url`` with its password replaced by ``***``."""
    if isinstance(url, URL):
        return url.render_as_string(hide_password=True)
    try:
        return make_url(url).render_as_string(hide_password=True)
    except sa_exc.ArgumentError:
        return re.sub(r"(://[^:/@]*:)[^@]*@", r"\1***@", url)


def _parse(url: str) -> URL:
    try:
        return make_url(url)
    except sa_exc.ArgumentError as exc:
        raise StoreError(
            f"{_mask(url)!r} is not a database URL; give e.g. sqlite:///knowledge.db or "
            "postgresql://USER@HOST:5432/DB (--db or $KNOWLEDGE_DB)"
        ) from exc


def _sqlite_file(url: URL) -> str | None:
    """Path of a SQLite database file, ``None`` for an in-memory database."""
    database = url.database or ""
    if database in ("", ":memory:") or url.query.get("mode") == "memory":
        return None
    if database.startswith("file:"):
        path = database[len("file:"):].split("?", 1)[0]
        return path or None
    return database


def _first_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).strip().splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


# ------------------------------------------------------------------------ engines


#: Execution option of an engine or connection that only reads: on SQLite its
#: transactions begin deferred instead of taking the write lock
#: (``engine.execution_options(**{READ_ONLY_OPTION: True})``, see :func:`reading`).
READ_ONLY_OPTION = "knowledge_read_only"


def database_exists(url: str | None) -> bool:
    """Whether the database exists: for a SQLite file, whether the file does.

    Server databases (PostgreSQL) are taken to exist; connecting tells.
    """
    u = make_url(resolve_url(url))
    if u.get_backend_name() != "sqlite" or u.database in (None, "", ":memory:"):
        return True
    return Path(u.database).exists()


def reading(engine: Engine) -> Engine:
    """The same engine (same pool) for sessions that only read.

    On SQLite, their transactions begin with a plain ``BEGIN``: a WAL reader
    sees the last committed state and never waits for a writer. Elsewhere it
    changes nothing.
    """
    return engine.execution_options(**{READ_ONLY_OPTION: True})


def make_engine(url: str, *, busy_timeout_s: float = 30.0) -> Engine:
    """Make a configured SQLAlchemy engine (no schema check; see :func:`open_database`).

    Parameters
    ----------
    url : str
        SQLAlchemy database URL (resolve it first with :func:`resolve_url`).
    busy_timeout_s : float, optional
        SQLite: how long a transaction waits for another process's write lock
        before failing with :class:`StoreError`.

    Returns
    -------
    sqlalchemy.Engine
        For SQLite: foreign keys on, WAL journal (file databases), ``synchronous=FULL``,
        a busy timeout, and every transaction begun with ``BEGIN IMMEDIATE``.
        For PostgreSQL: pooled connections checked before use (``pool_pre_ping``).
        On either, a failure to connect raises :class:`StoreError` naming the URL.

    Raises
    ------
    StoreError
        The URL is malformed, a SQLite file's folder does not exist, or the
        database driver is not installed.
    """
    parsed = _parse(url)
    masked = _mask(parsed)
    backend = parsed.get_backend_name()
    try:
        if backend == "sqlite":
            engine = _make_sqlite_engine(parsed, busy_timeout_s=busy_timeout_s)
        elif backend == "postgresql":
            engine = create_engine(parsed, pool_pre_ping=True)
        else:
            logger.warning("database %s: only SQLite and PostgreSQL are tested", masked)
            engine = create_engine(parsed)
    except (ImportError, sa_exc.NoSuchModuleError) as exc:
        hint = " (pip install 'psycopg[binary]')" if backend == "postgresql" else ""
        raise StoreError(
            f"cannot use database {masked}: its driver is not installed{hint}: {_first_line(exc)}"
        ) from exc
    _install_error_translation(engine, masked, busy_timeout_s)
    return engine


def _make_sqlite_engine(url: URL, *, busy_timeout_s: float) -> Engine:
    path = _sqlite_file(url)
    if path is not None:
        folder = Path(path).parent
        if not folder.is_dir():
            raise StoreError(
                f"cannot open SQLite database {path!r} ({url.render_as_string(hide_password=True)}): "
                f"folder {str(folder)!r} does not exist; create it or give another path "
                f"(--db or ${ENV_VAR})"
            )
    engine = create_engine(url, connect_args={"timeout": busy_timeout_s})
    busy_ms = max(0, int(round(busy_timeout_s * 1000)))
    is_file = path is not None

    @event.listens_for(engine, "connect")
    def _configure_sqlite(dbapi_connection: Any, connection_record: Any) -> None:
        # SQLAlchemy emits BEGIN itself (below); the driver must not (Python 3.11's
        # sqlite3 has no ``autocommit`` attribute, so isolation_level it is).
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        try:
            cursor.execute(f"PRAGMA busy_timeout = {busy_ms}")
            if is_file:
                mode = cursor.execute("PRAGMA journal_mode = WAL").fetchone()
                if mode is None or str(mode[0]).lower() != "wal":
                    logger.warning("SQLite database %s: journal_mode is %s, not wal", path, mode)
            cursor.execute("PRAGMA foreign_keys = ON")
            cursor.execute("PRAGMA synchronous = FULL")
        finally:
            cursor.close()

    @event.listens_for(engine, "begin")
    def _begin_immediate(conn: Connection) -> None:
        # Take the write lock up front: no lock-upgrade deadlock between writers. A reading
        # connection (READ_ONLY option) begins deferred: in WAL mode it never waits for writers.
        if conn.get_execution_options().get(READ_ONLY_OPTION):
            conn.exec_driver_sql("BEGIN")
        else:
            conn.exec_driver_sql("BEGIN IMMEDIATE")

    return engine


def _install_error_translation(engine: Engine, masked: str, busy_timeout_s: float) -> None:
    """Turn connection failures (and an SQLite lock timeout) into :class:`StoreError`."""
    backend = engine.dialect.name

    @event.listens_for(engine, "handle_error")
    def _translate(ctx: ExceptionContext) -> None:
        if ctx.is_pre_ping:
            return  # the pool reconnects by itself
        original = ctx.original_exception
        if not isinstance(ctx.sqlalchemy_exception, sa_exc.DBAPIError):
            return
        reason = _first_line(original)
        if backend == "sqlite" and "database is locked" in reason:
            raise StoreError(
                f"SQLite database {masked} is locked by another writer (waited up to "
                f"{busy_timeout_s:g} s); retry, or use PostgreSQL for many concurrent writers"
            ) from original
        if ctx.connection is None and isinstance(
            ctx.sqlalchemy_exception, (sa_exc.OperationalError, sa_exc.InterfaceError)
        ):
            if backend == "sqlite":
                what = "check that the file is a readable and writable SQLite database"
            else:
                what = (
                    "check that the server is running and reachable and that the user and "
                    "database exist, or give another URL"
                )
            raise StoreError(
                f"cannot connect to the database at {masked}: {reason}; {what} "
                f"(--db or ${ENV_VAR})"
            ) from original


def lock_scene(session: Session, scene_id: int) -> bool:
    """Serialise writers of one scene for the rest of the session's transaction.

    On PostgreSQL this is ``SELECT ... FOR UPDATE`` of the scene's row: a second
    writer of the same scene waits until the first commits. On SQLite the row is
    only read (``BEGIN IMMEDIATE`` already serialises all writers).

    Parameters
    ----------
    session : sqlalchemy.orm.Session
        Session inside a transaction (``with Session(engine) as s, s.begin():``).
    scene_id : int
        ``scenes.id`` of the scene.

    Returns
    -------
    bool
        Whether the scene exists.
    """
    scenes = table("scenes", column("id"))
    query = select(scenes.c.id).where(scenes.c.id == scene_id)
    if session.get_bind().dialect.name == "postgresql":
        query = query.with_for_update()
    return session.execute(query).first() is not None


# --------------------------------------------------------------------- migrations


def alembic_config(engine_or_connection: Engine | Connection | None = None) -> Config:
    """Alembic configuration of the Working Memory, built in code (no ``alembic.ini``).

    Parameters
    ----------
    engine_or_connection : sqlalchemy.Engine or sqlalchemy.Connection, optional
        Database the migration commands act on, passed to ``env.py`` through
        ``config.attributes["connection"]``. A connection already inside a
        transaction is used as is (nothing is committed); an engine is used in a
        transaction of its own. Without one, ``env.py`` opens ``$KNOWLEDGE_DB``.

    Returns
    -------
    alembic.config.Config
        With ``script_location = "working_memory:migrations"``.
    """
    config = Config()
    config.set_main_option("script_location", SCRIPT_LOCATION)
    config.set_main_option("path_separator", "os")
    if engine_or_connection is not None:
        config.attributes["connection"] = engine_or_connection
    return config


def _script_directory() -> ScriptDirectory:
    return ScriptDirectory.from_config(alembic_config())


def head_revision() -> str:
    """Alembic revision id of the newest schema this software knows.

    Returns
    -------
    str
    """
    head = _script_directory().get_current_head()
    if head is None:  # pragma: no cover - the package ships its migrations
        raise StoreError("the Working Memory migrations are missing from this installation")
    return head


def current_revision(engine: Engine | Connection) -> str | None:
    """Alembic revision id a database is at.

    Parameters
    ----------
    engine : sqlalchemy.Engine or sqlalchemy.Connection

    Returns
    -------
    str or None
        ``None`` for a database without (our) schema.
    """
    if isinstance(engine, Connection):
        return MigrationContext.configure(engine).get_current_revision()
    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def _bring_to_head(engine: Engine, *, upgrade: bool) -> tuple[str | None, str]:
    """Check the schema of ``engine``'s database and upgrade it in one transaction."""
    masked = _mask(engine.url)
    script = _script_directory()
    head = script.get_current_head()
    known = {rev.revision for rev in script.walk_revisions()}
    with engine.connect() as conn, conn.begin():
        if conn.dialect.name == "postgresql":
            # Two processes opening a new database at once must not both create it.
            conn.execute(sql_text("SELECT pg_advisory_xact_lock(:key)"), {"key": ADVISORY_LOCK_KEY})
        tables = set(inspect(conn).get_table_names())
        others = sorted(tables - {_VERSION_TABLE})
        current: str | None = None
        if _VERSION_TABLE in tables:
            current = MigrationContext.configure(conn).get_current_revision()
        if current is None and others:
            shown = ", ".join(others[:10]) + (", ..." if len(others) > 10 else "")
            raise StoreError(
                f"database {masked} is not a Working Memory: it has tables ({shown}) but no "
                f"Alembic revision of ours; give an empty or Working Memory database (--db or "
                f"${ENV_VAR})"
            )
        if current == head:
            return current, head
        if current is not None and current not in known:
            raise StoreError(
                f"database {masked}: schema revision {current} is newer than this software "
                f"knows (head {head}); upgrade manipulation-knowledge"
            )
        if not upgrade:
            found = f"revision {current}" if current else "no schema"
            raise StoreError(
                f"database {masked} has {found}, this software needs revision {head}; "
                f"run `knowledge db upgrade --db {masked}`"
            )
        logger.info(
            "database %s: upgrading schema from %s to %s",
            masked, current or "nothing (new database)", head,
        )
        command.upgrade(alembic_config(conn), "head")
    return current, head


def open_database(url: str | None = None, *, upgrade: bool = True) -> Engine:
    """Open the Working Memory database, creating or upgrading its schema.

    Parameters
    ----------
    url : str, optional
        Database URL; see :func:`resolve_url` for the default.
    upgrade : bool, optional
        Upgrade a database at an older schema revision (and create the schema of
        an empty one). When ``False`` such a database raises :class:`StoreError`.

    Returns
    -------
    sqlalchemy.Engine
        Engine of a database at :func:`head_revision`.

    Raises
    ------
    StoreError
        The database cannot be reached; it is newer than this software; it
        belongs to another application (tables but no Alembic revision); or it
        needs an upgrade and ``upgrade`` is ``False``.

    Notes
    -----
    The check and the migration run in one transaction: on PostgreSQL under a
    transaction-level advisory lock, on SQLite under ``BEGIN IMMEDIATE``, so
    processes opening a new database at the same moment create the schema once.
    """
    resolved = resolve_url(url)
    for attempt in range(_OPEN_ATTEMPTS):
        engine = make_engine(resolved)
        try:
            _bring_to_head(engine, upgrade=upgrade)
            return engine
        except (StoreError, sa_exc.OperationalError) as exc:
            engine.dispose()
            # A brand-new SQLite file that several processes open at once can report
            # "database is locked" without waiting (while one of them switches it to WAL);
            # the schema check is idempotent, so try again after a short, jittered pause.
            if engine.dialect.name != "sqlite" or "locked" not in str(exc) \
                    or attempt == _OPEN_ATTEMPTS - 1:
                raise
            delay = 0.05 * (2 ** attempt) * (1.0 + (os.getpid() % 11) / 11)  # jitter by process
            logger.info("SQLite database %s was locked while opening; retrying in %.2f s",
                        resolved, delay)
            time.sleep(delay)
        except BaseException:
            engine.dispose()
            raise
    raise AssertionError("unreachable")  # pragma: no cover


#: How often :func:`open_database` tries a SQLite database that reports itself locked.
_OPEN_ATTEMPTS = 5


def upgrade_database(url: str | None = None) -> tuple[str | None, str]:
    """Upgrade a database to :func:`head_revision` (the ``knowledge db upgrade`` command).

    Parameters
    ----------
    url : str, optional
        Database URL; see :func:`resolve_url` for the default.

    Returns
    -------
    before : str or None
        Revision found (``None`` for an empty database).
    after : str
        Revision now (the head).

    Raises
    ------
    StoreError
        As :func:`open_database`.
    """
    engine = make_engine(resolve_url(url))
    try:
        return _bring_to_head(engine, upgrade=True)
    finally:
        engine.dispose()
