"""What the export tables' rows share: values as exported, batched reads, rows of one model."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from datetime import datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.base import as_utc
from app.export.columns import Col

BATCH = 500  # rows per database round trip (belief snapshots are ~7 kB each in Python)

Rows = Callable[[Session, list[int]], Iterator[dict[str, Any]]]


def plain(value: Any) -> Any:
    """A column value as exported: datetimes aware in UTC (SQLite hands back naive ones)."""
    return as_utc(value) if isinstance(value, datetime) else value


def batched(db: Session, query: Any) -> Any:
    """The query's result, fetched `BATCH` rows at a time (a server-side cursor on PostgreSQL)."""
    return db.execute(query.execution_options(yield_per=BATCH))


def column_rows(model: type, cols: list[Col]) -> Rows:
    """Rows of one model's own columns, named as in `cols` (datetimes as ISO 8601)."""
    names = [c.name for c in cols]
    columns = [getattr(model, c.source.split(".", 1)[1]) for c in cols]
    assert all(c.source.startswith(f"{model.__tablename__}.") for c in cols), model

    def rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
        query = select(*columns).where(model.session_id.in_(ids)).order_by(model.id)
        for row in batched(db, query):
            yield {name: plain(value) for name, value in zip(names, row, strict=True)}

    return rows
