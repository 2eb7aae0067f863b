"""The dashboard's Data page: the export's tables of one study, as rows to show."""

from __future__ import annotations

import json
from datetime import datetime
from itertools import islice
from typing import Any

from sqlalchemy.orm import Session

from app.export import tables, wide
from app.export.columns import Col

WIDE = "participants_wide"


def long_tables() -> list[str]:
    """The long tables a click away from the wide one (every export table but the wide)."""
    return [name for name in tables.TABLES if name != WIDE]


def wide_table(db: Session, study_id: str) -> tuple[list[Col], list[dict[str, Any]]]:
    """Columns and rows of participants_wide, exactly as the export writes them."""
    ids = tables.session_ids(db, study_id)
    return wide.columns_for(db, ids), list(wide.rows(db, ids))


def page(db: Session, study_id: str, table: str, offset: int, limit: int
         ) -> tuple[list[Col], list[dict[str, Any]], bool]:
    """Rows offset..offset+limit of one long table, and whether more follow."""
    cols, rows_of, _ = tables.TABLES[table]
    rows = list(islice(rows_of(db, tables.session_ids(db, study_id)), offset, offset + limit + 1))
    return cols, rows[:limit], len(rows) > limit


def cell(value: Any) -> str:
    """A value as text for an HTML cell (the template escapes it)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, datetime):
        return value.isoformat(sep=" ", timespec="seconds")
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list | dict):
        return json.dumps(value, ensure_ascii=False)
    return str(value)
