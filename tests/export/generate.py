"""A bigger study database made from recorded sessions: each row copied with offset ids.

Used by the export memory test to grow a database to 30+ sessions without replaying the flow
(`bench/export.py` builds its study through the flow instead).
"""

from __future__ import annotations

from sqlalchemy import Engine, insert, select

from app.db.base import Base

# The tables holding one study's sessions (their rows are copied; configs and accounts are not).
SESSION_TABLES = ("participants", "recruitment_ids", "sessions", "consents", "demographics",
                  "assignments", "episodes", "steps", "explicit_feedback", "unchosen_labels",
                  "learner_updates", "derived_labels", "belief_snapshots", "survey_answers",
                  "events", "session_exclusions")
OFFSET = 1_000_000


def _shifted(row: dict, table, copy: int) -> dict:
    """`row` with its own id and its references to copied tables moved to copy `copy`."""
    out = dict(row)
    for col in table.columns:
        value = out.get(col.name)
        copied = col.primary_key or {fk.column.table.name for fk in col.foreign_keys} & set(
            SESSION_TABLES)
        if value is None or not (copied or (table.name, col.name) == ("sessions", "token")):
            continue
        out[col.name] = value + copy * OFFSET if isinstance(value, int) else f"{value}c{copy}"
    return out


def multiply(engine: Engine, copies: int, batch: int = 2000) -> None:
    """Add `copies` copies of every session (and everything it owns) to the database."""
    with engine.begin() as conn:
        for name in SESSION_TABLES:
            table = Base.metadata.tables[name]
            rows = [dict(r._mapping) for r in conn.execute(select(table))]
            for copy in range(1, copies + 1):
                shifted = [_shifted(r, table, copy) for r in rows]
                for i in range(0, len(shifted), batch):
                    conn.execute(insert(table), shifted[i:i + batch])
