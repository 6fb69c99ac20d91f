"""Alembic environment of the Working Memory.

Run by :mod:`working_memory.engine` (``open_database``, ``upgrade_database``), which
passes the connection through ``config.attributes["connection"]``, or by the
``alembic`` command with ``working_memory/migrations/alembic.ini`` for developers,
which opens ``sqlalchemy.url`` of the ini file or else ``$KNOWLEDGE_DB``.

SQLite cannot alter most constraints in place, so migrations are rendered in batch
mode (copy-and-move tables); the naming convention of
:data:`working_memory.models.NAMING_CONVENTION` gives batch mode constraint names.
"""

from __future__ import annotations

import logging
from logging.config import fileConfig

from alembic import context
from sqlalchemy import Connection, Engine

from working_memory.engine import make_engine, resolve_url
from working_memory.models import Base

logger = logging.getLogger("working_memory.migrations")

config = context.config
target_metadata = Base.metadata

if config.config_file_name is not None and "connection" not in config.attributes:
    # Run by the ``alembic`` command: log as its ini file says.
    fileConfig(config.config_file_name, disable_existing_loggers=False)


def _configured_url() -> str:
    return resolve_url(config.get_main_option("sqlalchemy.url") or None)


def run_migrations_offline() -> None:
    """Emit the migration SQL to the output instead of running it (``alembic upgrade --sql``)."""
    connectable = config.attributes.get("connection")
    options: dict[str, object]
    if connectable is not None:
        options = {"dialect_name": connectable.engine.dialect.name}
    else:
        options = {"url": _configured_url()}
    context.configure(
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=True,
        compare_type=True,
        dialect_opts={"paramstyle": "named"},
        **options,
    )
    with context.begin_transaction():
        context.run_migrations()


def _run_on(connection: Connection) -> None:
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        render_as_batch=True,
        compare_type=True,
    )
    # Inside a transaction the caller opened, this adds none and commits nothing.
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    """Run the migrations on the given connection (or a new engine's)."""
    connectable = config.attributes.get("connection")
    if isinstance(connectable, Connection):
        _run_on(connectable)
        return
    engine = connectable if isinstance(connectable, Engine) else make_engine(_configured_url())
    try:
        with engine.begin() as connection:
            _run_on(connection)
    finally:
        if connectable is None:
            engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
