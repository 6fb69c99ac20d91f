"""Working Memory: the persistent store of a scene's explored knowledge.

Everything the robot learns in a scene -- its objects and their Object Containers,
the recordings replayed, the actions found in them with their trajectories, the
Location Areas, the Functionality Map edges, the surprises and the hypotheses they
opened -- is kept in one relational database, with an append-only log of
revisions (``docs/revisions.md``: their kinds, ``diff`` and ``revert``). A single robot uses a
SQLite file (default ``sqlite:///knowledge.db``, or ``$KNOWLEDGE_DB``); a fleet
shares a PostgreSQL database (``postgresql://USER@HOST:5432/DB``).

Opening a database
------------------
:func:`open_database` resolves the URL, configures the engine and creates or
upgrades the schema (Alembic migrations shipped with the package), refusing a
database that is newer than this software or that belongs to another
application; every such problem is a :class:`StoreError` naming the URL (password
masked) and what to do. ``knowledge db upgrade`` calls :func:`upgrade_database`.
A filesystem path (``knowledge.db``, ``~/robot/memory.db``) is taken for a SQLite
file; a file that is not a SQLite database, or a SQLite database of another
application, is refused and left byte-identical.

Faults
------
A lost connection or an unreachable server is a :class:`DatabaseUnavailableError`
(:class:`working_memory.store.WorkingMemory` retries its transactions on it
before giving up), a full disk a :class:`DatabaseFullError`; both are
:class:`StoreError` with a one-line message saying what to do, and neither leaves
a half-written transaction.

Transactions
------------
Work in one ORM session and transaction; it commits at the end of the block and
rolls back (leaving no rows) when an exception leaves it::

    from sqlalchemy.orm import Session
    from working_memory import Scene, lock_scene, open_database

    engine = open_database("sqlite:///knowledge.db")
    with Session(engine) as session, session.begin():
        scene = Scene(name="kitchen-1", gravity=[0.0, 0.0, -9.81])
        session.add(scene)
        session.flush()
        lock_scene(session, scene.id)  # writers of one scene queue on PostgreSQL
        ...

On SQLite every transaction begins with ``BEGIN IMMEDIATE`` (writers queue for
up to 30 s instead of deadlocking) and every commit is durable; sessions on
:func:`reading` (the same engine with the :data:`READ_ONLY_OPTION`) begin
deferred and never wait for a writer.

Storage rules
-------------
Nothing is pickled: structured values are JSON columns, trajectories are
little-endian float arrays (:func:`encode_trajectory`, :func:`decode_trajectory`).
:class:`Revision` rows are append-only: updating or deleting one through the ORM
raises :class:`StoreError`.
"""

from working_memory.engine import (
    DEFAULT_URL,
    ENV_VAR,
    READ_ONLY_OPTION,
    DatabaseFullError,
    DatabaseUnavailableError,
    StoreError,
    alembic_config,
    current_revision,
    head_revision,
    lock_scene,
    make_engine,
    open_database,
    reading,
    resolve_url,
    upgrade_database,
)
from working_memory.models import (
    NAMING_CONVENTION,
    Action,
    AreaRow,
    Base,
    EdgeRow,
    HypothesisRow,
    Recording,
    Revision,
    Scene,
    SceneObject,
    Surface,
    SurpriseRow,
    decode_trajectory,
    encode_trajectory,
)

__all__ = [
    "DEFAULT_URL",
    "ENV_VAR",
    "NAMING_CONVENTION",
    "READ_ONLY_OPTION",
    "Action",
    "AreaRow",
    "Base",
    "DatabaseFullError",
    "DatabaseUnavailableError",
    "EdgeRow",
    "HypothesisRow",
    "Recording",
    "Revision",
    "Scene",
    "SceneObject",
    "StoreError",
    "SurpriseRow",
    "Surface",
    "alembic_config",
    "current_revision",
    "decode_trajectory",
    "encode_trajectory",
    "head_revision",
    "lock_scene",
    "make_engine",
    "open_database",
    "reading",
    "resolve_url",
    "upgrade_database",
]
