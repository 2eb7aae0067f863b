"""Alembic migrations and the SQLAlchemy models describe the same schema, on both backends."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, inspect

from app.db.base import Base


def test_upgrade_head_matches_models(empty_db_url):
    from tests.conftest import migrate

    db_url = empty_db_url
    migrate(db_url)
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            context = MigrationContext.configure(conn, opts={"compare_type": True})
            diff = compare_metadata(context, Base.metadata)
            tables = set(inspect(conn).get_table_names())
    finally:
        engine.dispose()
    assert diff == []
    assert {"sessions", "steps", "learner_updates", "belief_snapshots", "events"} <= tables


def test_upgrade_is_idempotent(db_url):
    from tests.conftest import migrate

    migrate(db_url)  # a second upgrade to head changes nothing and does not fail
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            version = conn.exec_driver_sql("SELECT version_num FROM alembic_version").scalar()
    finally:
        engine.dispose()
    assert version is not None
