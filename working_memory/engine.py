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

A connection only switches a SQLite file to WAL at its first write transaction,
so reading a file (``knowledge show``, ``knowledge db current``) or refusing it
(not a SQLite database, a SQLite database of another application) leaves it
byte-identical.

Faults
------
Database errors that a user can act on become :class:`StoreError` subclasses
with a one-line message: :class:`DatabaseUnavailableError` (the server cannot be
reached or the connection dropped: worth trying again, which
:class:`working_memory.store.WorkingMemory` does by itself) and
:class:`DatabaseFullError` (the disk is full). Neither leaves a half-written
transaction behind.
"""

from __future__ import annotations

import logging
import os
import re
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sqlalchemy import Connection, Engine, column, create_engine, event, inspect, select, table
from sqlalchemy import exc as sa_exc
from sqlalchemy import text as sql_text
from sqlalchemy.engine import URL, ExceptionContext, make_url
from sqlalchemy.orm import Session

from knowledge.errors import KnowledgeError

if TYPE_CHECKING:  # alembic is imported where a migration runs: opening a current memory needs none
    from alembic.config import Config
    from alembic.script import ScriptDirectory

__all__ = [
    "DEFAULT_URL",
    "ENV_VAR",
    "DatabaseFullError",
    "DatabaseUnavailableError",
    "StoreError",
    "alembic_config",
    "current_revision",
    "head_revision",
    "is_connection_lost",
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


class DatabaseUnavailableError(StoreError):
    """The database server cannot be reached, or the connection to it was lost.

    A transient fault (a server restart, a network outage): the same work may
    succeed when tried again. The transaction that was running is rolled back
    by the server, unless the connection was lost while it committed, in which
    case it was written whole or not at all (``at_commit`` is ``True``).

    Parameters
    ----------
    message : str
        The one-line message.
    reason : str, optional
        The driver's own first line (default: ``message``).
    at_commit : bool, optional
        The connection was lost while the transaction committed.
    """

    def __init__(self, message: str, *, reason: str | None = None, at_commit: bool = False):
        super().__init__(message)
        self.reason = reason if reason is not None else message
        self.at_commit = at_commit


class DatabaseFullError(StoreError):
    """The database's disk is full (SQLite "database or disk is full", PostgreSQL ``DiskFull``).

    The transaction that ran out of space is rolled back: nothing of it is written.
    """


# --------------------------------------------------------------------------- URLs


def resolve_url(url: str | None) -> str:
    """Choose the database URL.

    Parameters
    ----------
    url : str or None
        Explicit URL (``--db``); when ``None`` or empty, ``$KNOWLEDGE_DB``, else
        :data:`DEFAULT_URL`. A filesystem path (anything without ``://``, e.g.
        ``knowledge.db`` or ``~/robot/memory.db``) names a SQLite file: ``~`` is
        expanded, a relative path is relative to the working directory.

    Returns
    -------
    str
        The URL. A path becomes ``sqlite:///PATH``. A PostgreSQL URL without a
        driver (``postgresql://`` or ``postgres://``) gets the psycopg 3 driver:
        ``postgresql+psycopg://``.

    Examples
    --------
    >>> resolve_url("knowledge.db")
    'sqlite:///knowledge.db'
    >>> resolve_url("/var/lib/robot/memory.db")
    'sqlite:////var/lib/robot/memory.db'
    >>> resolve_url("postgres://fleet@db/memory")
    'postgresql+psycopg://fleet@db/memory'
    """
    chosen = url or os.environ.get(ENV_VAR) or DEFAULT_URL
    chosen = chosen.strip()
    if "://" not in chosen:  # a path, as people type it
        return "sqlite:///" + os.path.expanduser(chosen)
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
    """Whether the database exists: for a SQLite file, whether the file does and is not empty.

    An empty file is an empty SQLite database: nothing has been learned there.
    Server databases (PostgreSQL) are taken to exist; connecting tells.
    """
    u = _parse(resolve_url(url))
    if u.get_backend_name() != "sqlite":
        return True
    path = _sqlite_file(u)
    if path is None:
        return True
    try:
        return Path(path).stat().st_size > 0
    except OSError:  # missing (or unreadable: opening it tells)
        return Path(path).exists()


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


#: The first 16 bytes of every SQLite 3 database file.
_SQLITE_MAGIC = b"SQLite format 3\x00"

#: ``Connection.info`` key: this DBAPI connection has put its file in WAL mode.
_WAL_DONE = "knowledge_wal_done"


def _not_sqlite(path: str, reason: str | None = None) -> StoreError:
    detail = f" ({reason})" if reason else ""
    return StoreError(
        f"{path}: is not a SQLite database (or is encrypted or corrupt){detail}; it was left "
        f"as it is; give another --db (or ${ENV_VAR})"
    )


def _check_sqlite_file(path: str) -> None:
    """Refuse a path that cannot be a SQLite database, before any connection touches it.

    A missing or empty file is a new database. Anything else must start with
    the SQLite header: a random, encrypted or truncated file is refused here,
    byte-identical, instead of failing later as an internal error.
    """
    p = Path(path)
    if p.is_dir():
        raise StoreError(f"{path}: is a folder, not a SQLite database file; give a file path "
                         f"(--db or ${ENV_VAR})")
    try:
        with p.open("rb") as f:
            header = f.read(len(_SQLITE_MAGIC))
    except FileNotFoundError:
        return
    except OSError as exc:
        raise StoreError(f"{path}: cannot read the SQLite database: {exc.strerror or exc}; check "
                         f"its permissions or give another --db (or ${ENV_VAR})") from exc
    if header and header != _SQLITE_MAGIC:
        raise _not_sqlite(path)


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
        _check_sqlite_file(path)
    engine = create_engine(url, connect_args={"timeout": busy_timeout_s})
    busy_ms = max(0, int(round(busy_timeout_s * 1000)))
    is_file = path is not None

    @event.listens_for(engine, "connect")
    def _configure_sqlite(dbapi_connection: Any, connection_record: Any) -> None:
        # SQLAlchemy emits BEGIN itself (below); the driver must not (Python 3.11's
        # sqlite3 has no ``autocommit`` attribute, so isolation_level it is). Nothing
        # here writes to the file: WAL is switched on by the first write transaction.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        try:
            cursor.execute(f"PRAGMA busy_timeout = {busy_ms}")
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
            return
        if is_file and not conn.info.get(_WAL_DONE):
            # Persistent, so a no-op once the file is in WAL mode; outside any transaction.
            mode = conn.exec_driver_sql("PRAGMA journal_mode = WAL").scalar()
            if mode is None or str(mode).lower() != "wal":
                logger.warning("SQLite database %s: journal_mode is %s, not wal", path, mode)
            conn.info[_WAL_DONE] = True
        conn.exec_driver_sql("BEGIN IMMEDIATE")

    return engine


#: PostgreSQL SQLSTATEs of a lost or refused connection, besides class 08
#: (admin_shutdown, crash_shutdown, cannot_connect_now: a server shutting down or restarting).
_PG_CONNECTION_STATES = frozenset({"57P01", "57P02", "57P03"})

#: PostgreSQL SQLSTATE disk_full ("could not extend file ...: No space left on device").
_PG_DISK_FULL = "53100"


def _sqlstate(exc: BaseException) -> str:
    return str(getattr(exc, "sqlstate", None) or getattr(exc, "pgcode", None) or "")


def is_connection_lost(exc: BaseException) -> bool:
    """Whether a driver exception means the connection is gone (or the server refuses new ones).

    Parameters
    ----------
    exc : BaseException
        A DBAPI exception, or the SQLAlchemy ``DBAPIError`` wrapping one.

    Returns
    -------
    bool
        SQLAlchemy flagged it as a disconnect (``connection_invalidated``), or
        it carries a PostgreSQL SQLSTATE of class 08 (connection exception),
        ``57P01`` admin_shutdown, ``57P02`` crash_shutdown or ``57P03``
        cannot_connect_now.
    """
    if isinstance(exc, sa_exc.DBAPIError):
        if exc.connection_invalidated:
            return True
        exc = exc.orig
    state = _sqlstate(exc)
    return state.startswith("08") or state in _PG_CONNECTION_STATES


def _is_disk_full(backend: str, exc: BaseException) -> bool:
    if backend == "sqlite":
        return getattr(exc, "sqlite_errorname", "") == "SQLITE_FULL" \
            or "database or disk is full" in str(exc)
    return _sqlstate(exc) == _PG_DISK_FULL


def _install_error_translation(engine: Engine, masked: str, busy_timeout_s: float) -> None:
    """Turn the database errors a user can act on into :class:`StoreError` (one line each).

    Connection failures and lost connections, a full disk, a file that is not
    a SQLite database and an SQLite lock timeout. The connection is still
    invalidated by SQLAlchemy when the error was a disconnect.
    """
    backend = engine.dialect.name
    sqlite_path = _sqlite_file(engine.url) if backend == "sqlite" else None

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
        if backend == "sqlite" and getattr(original, "sqlite_errorname", "") in (
                "SQLITE_NOTADB", "SQLITE_CORRUPT"):
            raise _not_sqlite(sqlite_path or masked, reason) from original
        if _is_disk_full(backend, original):
            raise DatabaseFullError(
                f"the disk of the database {masked} is full ({reason}); nothing of the "
                f"interrupted transaction was written; free space and run the same command "
                f"again to resume"
            ) from original
        if ctx.connection is None and isinstance(
            ctx.sqlalchemy_exception, (sa_exc.OperationalError, sa_exc.InterfaceError)
        ):
            if backend == "sqlite":
                raise StoreError(
                    f"cannot open the database at {masked}: {reason}; check that the file is a "
                    f"readable and writable SQLite database (--db or ${ENV_VAR})"
                ) from original
            raise DatabaseUnavailableError(
                f"cannot connect to the database at {masked}: {reason}; check that the server is "
                f"running and reachable and that the user and database exist, or give another "
                f"URL (--db or ${ENV_VAR})",
                reason=reason,
            ) from original
        if backend != "sqlite" and (ctx.is_disconnect or is_connection_lost(original)):
            ctx.is_disconnect = True  # the connection is dead: SQLAlchemy invalidates it
            at_commit = ctx.statement is None and ctx.execution_context is None
            written = ("it was lost while committing: the transaction was written whole or not at "
                       "all" if at_commit else "nothing of the interrupted transaction was written")
            raise DatabaseUnavailableError(
                f"the connection to the database {masked} was lost ({reason}); {written}; run the "
                f"same command again to resume",
                reason=reason, at_commit=at_commit,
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
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", SCRIPT_LOCATION)
    config.set_main_option("path_separator", "os")
    if engine_or_connection is not None:
        config.attributes["connection"] = engine_or_connection
    return config


def _script_directory() -> ScriptDirectory:
    from alembic.script import ScriptDirectory

    return ScriptDirectory.from_config(alembic_config())


#: The newest schema revision this software ships (``working_memory/migrations/versions/``).
#: Written out so that opening a memory that is up to date needs no Alembic import;
#: a test holds it against the migration scripts' head.
HEAD_REVISION = "0004"


def head_revision() -> str:
    """Alembic revision id of the newest schema this software knows (:data:`HEAD_REVISION`).

    Returns
    -------
    str
    """
    return HEAD_REVISION


def current_revision(engine: Engine | Connection) -> str | None:
    """Alembic revision id a database is at.

    Parameters
    ----------
    engine : sqlalchemy.Engine or sqlalchemy.Connection
        An engine is only read through (:func:`reading`): nothing is written or
        locked, and a SQLite file that does not exist is not created.

    Returns
    -------
    str or None
        ``None`` for an empty database (or one with only an empty version table).

    Raises
    ------
    StoreError
        The database belongs to another application (tables but no Alembic
        revision), or is not a SQLite database.
    """
    if isinstance(engine, Connection):
        return _schema_revision(engine)
    if engine.dialect.name == "sqlite":
        path = _sqlite_file(engine.url)
        if path is not None and not Path(path).exists():
            return None
    with reading(engine).connect() as conn, conn.begin():
        return _schema_revision(conn)


def _schema_revision(conn: Connection) -> str | None:
    """The revision of the database ``conn`` is on; refuses a database that is not ours."""
    tables = set(inspect(conn).get_table_names())
    current: str | None = None
    if _VERSION_TABLE in tables:
        versions = conn.execute(select(column("version_num")).select_from(
            table(_VERSION_TABLE))).scalars().all()
        if len(versions) > 1:
            raise StoreError(f"database {_mask(conn.engine.url)}: several schema heads "
                             f"({', '.join(map(str, versions))}); run `knowledge db upgrade`")
        current = str(versions[0]) if versions else None
    others = sorted(tables - {_VERSION_TABLE})
    if current is None and others:
        shown = ", ".join(others[:10]) + (", ..." if len(others) > 10 else "")
        raise StoreError(
            f"database {_mask(conn.engine.url)} is not a Working Memory: it has tables ({shown}) "
            f"but no Alembic revision of ours; it was left as it is; give an empty or Working "
            f"Memory database (--db or ${ENV_VAR})"
        )
    return current


def _check_schema(conn: Connection, *, upgrade: bool) -> str | None:
    """The database's revision; refuses one this software cannot use.

    That is another application's database, a schema newer than this software,
    and (unless ``upgrade``) one older than the head.
    """
    masked = _mask(conn.engine.url)
    head = HEAD_REVISION
    current = _schema_revision(conn)
    if current == head:
        return current
    script = _script_directory()
    if current is not None and current not in {rev.revision for rev in script.walk_revisions()}:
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
    return current


def _bring_to_head(engine: Engine, *, upgrade: bool) -> tuple[str | None, str]:
    """Check the schema of ``engine``'s database and upgrade it in one transaction.

    A first look only reads (no lock, nothing written): a database at the head
    is ready, and one that cannot be used (another application's, a newer
    schema, an upgrade not allowed) is refused untouched. Only an upgrade takes
    the write lock, checks again and migrates.
    """
    masked = _mask(engine.url)
    head = head_revision()
    with reading(engine).connect() as conn, conn.begin():
        current = _check_schema(conn, upgrade=upgrade)
    if current == head:
        return current, head
    with engine.connect() as conn, conn.begin():
        if conn.dialect.name == "postgresql":
            # Two processes opening a new database at once must not both create it.
            conn.execute(sql_text("SELECT pg_advisory_xact_lock(:key)"), {"key": ADVISORY_LOCK_KEY})
        current = _check_schema(conn, upgrade=upgrade)  # another process may have upgraded it
        if current == head:
            return current, head
        logger.info(
            "database %s: upgrading schema from %s to %s",
            masked, current or "nothing (new database)", head,
        )
        from alembic import command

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
