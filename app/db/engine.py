"""Engines per URL: SQLite with WAL + ``BEGIN IMMEDIATE``, PostgreSQL with row locks.

With SQLite, pysqlite's own deferred ``BEGIN`` lets two writers both read and then fail to upgrade
("database is locked", 380 of 600 transactions in the issue's measurement despite a busy timeout).
SQLAlchemy's documented pysqlite recipe disables the driver's transaction handling and emits BEGIN
itself; we emit ``BEGIN IMMEDIATE`` so a writer takes the lock up front and waits in busy_timeout.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

from app.config import ensure_sqlite_dir

SQLITE_BUSY_TIMEOUT_MS = 30_000
READ_ONLY = "implied_read_only"


def is_sqlite(url: str) -> bool:
    """Whether `url` names a SQLite database."""
    return url.startswith("sqlite")


def make_engine(url: str, **kwargs: Any) -> Engine:
    """An engine for `url`, configured for concurrent study traffic."""
    if not is_sqlite(url):
        return create_engine(url, pool_pre_ping=True, pool_size=10, max_overflow=20, **kwargs)
    ensure_sqlite_dir(url)
    engine = create_engine(
        url, connect_args={"timeout": SQLITE_BUSY_TIMEOUT_MS / 1000, "check_same_thread": False},
        **kwargs,
    )
    _install_sqlite_recipe(engine)
    return engine


def _install_sqlite_recipe(engine: Engine) -> None:
    """WAL, busy timeout, foreign keys, and SQLAlchemy's pysqlite BEGIN recipe (as IMMEDIATE)."""

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None  # the driver must not emit BEGIN itself
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Any) -> None:
        read_only = conn.get_execution_options().get(READ_ONLY, False)
        conn.exec_driver_sql("BEGIN" if read_only else "BEGIN IMMEDIATE")


def read_only(db: Session) -> None:
    """Mark `db`'s next transaction as a reader: on SQLite a deferred BEGIN, which in WAL mode
    never waits for or blocks the writer (call before the transaction's first statement)."""
    if not db.in_transaction():  # inside a transaction it keeps the mode it began with
        db.connection(execution_options={READ_ONLY: True})


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    """Sessions that keep loaded objects usable after commit (pages render after the commit)."""
    return sessionmaker(engine, expire_on_commit=False)
