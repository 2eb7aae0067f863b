"""Alembic environment: URL from the alembic config (``--url``) or Settings; SQLite batch mode."""

from __future__ import annotations

import contextlib

from alembic import context

import app.db.lab_models  # noqa: F401  (lab mode's tables, issue 24)
import app.db.models  # noqa: F401  (registers the core tables)
from app.db.base import Base
from app.db.engine import is_sqlite, make_engine

with contextlib.suppress(ImportError):  # the admin engineer's tables, when they exist
    import app.db.admin_models  # noqa: F401


def _url() -> str:
    url = context.config.get_main_option("sqlalchemy.url")
    if url:
        return url
    from app.config import Settings

    return Settings().database_url


def run_migrations_offline() -> None:
    """Emit SQL for `_url()` without connecting."""
    url = _url()
    context.configure(url=url, target_metadata=Base.metadata, literal_binds=True,
                      render_as_batch=is_sqlite(url))
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    """Migrate the database at `_url()` (or the connection a test passes in)."""
    connection = context.config.attributes.get("connection")
    if connection is not None:
        _run(connection, is_sqlite(str(connection.engine.url)))
        return
    url = _url()
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            _run(conn, is_sqlite(url))
    finally:
        engine.dispose()


def _run(connection, sqlite: bool) -> None:
    context.configure(connection=connection, target_metadata=Base.metadata,
                      render_as_batch=sqlite, compare_type=True)
    if not sqlite:
        with context.begin_transaction():
            context.run_migrations()
        return
    # SQLite's batch mode rebuilds a table (copy, DROP, rename); with foreign keys on, the DROP
    # of a table other rows point at fails. SQLite's documented procedure: foreign keys off
    # outside the transaction, rebuild, then check every reference (sqlite.org/lang_altertable).
    raw = connection.connection.driver_connection
    raw.execute("PRAGMA foreign_keys=OFF")
    try:
        with context.begin_transaction():
            context.run_migrations()
        broken = raw.execute("PRAGMA foreign_key_check").fetchall()
        if broken:
            raise RuntimeError(f"foreign keys broken by the migration: {broken[:5]}")
    finally:
        raw.execute("PRAGMA foreign_keys=ON")


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
