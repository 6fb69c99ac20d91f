"""Pytest plugin: database URLs for Working Memory tests (SQLite and PostgreSQL).

PostgreSQL tests run against the server named by ``$KNOWLEDGE_TEST_POSTGRES``
(``postgresql+psycopg://USER@HOST:PORT/DB``; ``.ci/run`` sets it). Without it
they are skipped; with it set but the server unreachable they fail, so CI never
skips them silently. Each test gets a database of its own, dropped afterwards.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

POSTGRES_ENV = "KNOWLEDGE_TEST_POSTGRES"


@pytest.fixture(scope="session")
def postgres_server_url() -> str:
    """URL of the PostgreSQL server for tests (``$KNOWLEDGE_TEST_POSTGRES``)."""
    url = os.environ.get(POSTGRES_ENV, "").strip()
    if not url:
        pytest.skip(
            f"PostgreSQL tests need {POSTGRES_ENV}=postgresql+psycopg://USER@HOST:PORT/DB "
            "(as .ci/run sets); skipped"
        )
    parsed = make_url(url)
    if parsed.drivername in ("postgresql", "postgres"):
        parsed = parsed.set(drivername="postgresql+psycopg")
    masked = parsed.render_as_string(hide_password=True)
    engine = create_engine(parsed, connect_args={"connect_timeout": 5})
    problem = None
    try:
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
    except Exception as exc:  # any failure: CI must not pass without these tests
        problem = str(exc).strip().splitlines()[0]
    finally:
        engine.dispose()
    if problem is not None:
        pytest.fail(f"{POSTGRES_ENV} is set but the server at {masked} is unreachable: {problem}",
                    pytrace=False)
    return parsed.render_as_string(hide_password=False)


@pytest.fixture
def fresh_postgres_url(postgres_server_url: str) -> Iterator[str]:
    """URL of a new, empty PostgreSQL database, dropped after the test (even on failure)."""
    server = make_url(postgres_server_url)
    name = f"knowledge_test_{os.getpid()}_{secrets.token_hex(4)}"
    admin = create_engine(server, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
        try:
            yield server.set(database=name).render_as_string(hide_password=False)
        finally:
            with admin.connect() as conn:
                conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    finally:
        admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"], ids=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path) -> str:
    """URL of an empty database: a SQLite file in ``tmp_path``, or a fresh PostgreSQL database."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'memory.db'}"
    return request.getfixturevalue("fresh_postgres_url")
