"""Engines per URL: SQLite with WAL + ``BEGIN IMMEDIATE``, PostgreSQL with row locks.

Writers and readers begin differently (issue 12): a writer's transaction takes SQLite's write lock
up front; a reader (`read_only`, `snapshot`) begins deferred, which in WAL mode reads one snapshot
and never waits for or blocks a writer. On PostgreSQL readers are plain reads; `snapshot` makes
a long reader (an export, an evaluation) see one consistent REPEATABLE READ snapshot.

With SQLite, pysqlite's own deferred ``BEGIN`` lets two writers both read and then fail to upgrade
("database is locked" despite a busy timeout). SQLAlchemy's documented pysqlite recipe disables the
driver's transaction handling and emits BEGIN itself; we emit ``BEGIN IMMEDIATE`` so a writer takes
the lock up front and waits in busy_timeout.

Within one process, writers first queue on a Python lock (`_WriteQueue`): SQLite's busy handler
polls with sleeps of up to 100 ms, so threads contending for the write lock would sleep while it
is free. Other processes still meet in busy_timeout. The measurements behind both: docs/server.md,
"Why the code is shaped so".
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

from app.config import ensure_sqlite_dir

SQLITE_BUSY_TIMEOUT_MS = 30_000
# PostgreSQL connections a server process keeps open, all of them pooled (no overflow): an
# overflow connection is closed when it comes back, so past the pool's size every request paid a
# new backend (fork, auth; issue 26: at 350-500 participants the churn took the box over).
# 24: four server processes stay within PostgreSQL's default max_connections (100, 3 reserved)
DB_POOL_SIZE = 24
READ_ONLY = "implied_read_only"
_READING: ContextVar[bool] = ContextVar("implied_reading", default=False)  # see `reading`


def is_sqlite(url: str) -> bool:
    """Whether `url` names a SQLite database."""
    return url.startswith("sqlite")


def make_engine(url: str, pool_size: int = DB_POOL_SIZE, **kwargs: Any) -> Engine:
    """An engine for `url`, configured for concurrent study traffic (`pool_size`: PostgreSQL's
    connections kept, at most, by this process)."""
    if not is_sqlite(url):
        return create_engine(url, pool_pre_ping=True, pool_size=pool_size, max_overflow=0,
                             **kwargs)
    ensure_sqlite_dir(url)
    engine = create_engine(
        url, connect_args={"timeout": SQLITE_BUSY_TIMEOUT_MS / 1000, "check_same_thread": False},
        **kwargs,
    )
    _install_sqlite_recipe(engine)
    return engine


class _WriteQueue:
    """One process's SQLite writers, in turn: taken at BEGIN IMMEDIATE, given back at the end of
    the transaction (commit, rollback, or the connection's return to the pool)."""

    FLAG = "implied_write_queue"

    def __init__(self) -> None:
        self._lock = threading.Lock()  # not an RLock: a transaction may end in another thread

    def enter(self, info: dict) -> None:
        """Wait for the writers before us (bounded: past the busy timeout, SQLite decides)."""
        if not info.get(self.FLAG) and self._lock.acquire(timeout=SQLITE_BUSY_TIMEOUT_MS / 1000):
            info[self.FLAG] = True

    def leave(self, info: dict) -> None:
        """Let the next writer in (no-op for a connection that did not enter)."""
        if info.pop(self.FLAG, False):
            self._lock.release()

    def leave_connection(self, dbapi_connection: Any) -> None:
        """`leave` for a pooled connection (a bare one, at first connect, never entered)."""
        try:
            info = dbapi_connection.info
        except (AttributeError, NotImplementedError):
            return
        self.leave(info)


def _install_sqlite_recipe(engine: Engine) -> None:
    """WAL, busy timeout, foreign keys, and SQLAlchemy's pysqlite BEGIN recipe (as IMMEDIATE)."""
    queue = _WriteQueue()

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
        read_only = conn.get_execution_options().get(READ_ONLY, False) or _READING.get()
        if read_only:
            conn.exec_driver_sql("BEGIN")
            return
        queue.enter(conn.info)
        try:
            conn.exec_driver_sql("BEGIN IMMEDIATE")
        except BaseException:
            queue.leave(conn.info)
            raise

    dialect = engine.dialect  # its own instance: leave the queue once COMMIT/ROLLBACK ran
    base_commit, base_rollback = dialect.do_commit, dialect.do_rollback

    def do_commit(dbapi_connection: Any) -> None:
        try:
            base_commit(dbapi_connection)
        finally:
            queue.leave_connection(dbapi_connection)

    def do_rollback(dbapi_connection: Any) -> None:
        try:
            base_rollback(dbapi_connection)
        finally:
            queue.leave_connection(dbapi_connection)

    dialect.do_commit, dialect.do_rollback = do_commit, do_rollback

    @event.listens_for(engine, "checkin")
    def _on_checkin(_dbapi_connection: Any, record: Any) -> None:
        queue.leave(record.info)


def read_only(db: Session) -> None:
    """Mark `db`'s next transaction as a reader: on SQLite a deferred BEGIN, which in WAL mode
    never waits for or blocks the writer (call before the transaction's first statement)."""
    if not db.in_transaction():  # inside a transaction it keeps the mode it began with
        db.connection(execution_options={READ_ONLY: True})


@contextmanager
def reading() -> Iterator[None]:
    """Inside it, a transaction that begins in this thread is a reader's (a deferred BEGIN on
    SQLite), and one that does not begin costs nothing: a page built from rows already in hand
    (after a submission's commit) may still read one, and must not take the write lock for it."""
    token = _READING.set(True)
    try:
        yield
    finally:
        _READING.reset(token)


def snapshot(db: Session) -> None:
    """Make `db`'s next transaction one consistent read-only snapshot (exports, evaluation).

    SQLite: a deferred BEGIN; WAL gives it the database as of its first read until it ends.
    PostgreSQL: REPEATABLE READ, READ ONLY (one snapshot for every statement of the transaction).
    Call before the transaction's first statement; end it with commit or rollback.
    """
    if db.in_transaction():
        raise RuntimeError("snapshot() must start the transaction (call it before any query)")
    options: dict[str, Any] = {READ_ONLY: True}
    if db.get_bind().dialect.name == "postgresql":
        options |= {"isolation_level": "REPEATABLE READ", "postgresql_readonly": True}
    db.connection(execution_options=options)


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    """Sessions that keep loaded objects usable after commit (pages render after the commit)."""
    return sessionmaker(engine, expire_on_commit=False)
