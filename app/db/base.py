"""Declarative base with a naming convention so Alembic batch migrations can name constraints."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import JSON, DateTime, MetaData
from sqlalchemy.orm import DeclarativeBase

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    """Timezone-aware now; every stored time is UTC."""
    return datetime.now(UTC)


def as_utc(ts: datetime) -> datetime:
    """`ts` as an aware UTC time: SQLite returns naive datetimes for timezone columns, and
    PostgreSQL aware ones in the connection's time zone."""
    return ts.astimezone(UTC) if ts.tzinfo else ts.replace(tzinfo=UTC)


class Base(DeclarativeBase):
    """Base of every model (the admin engineer's models share this metadata)."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON, datetime: DateTime(timezone=True)}
