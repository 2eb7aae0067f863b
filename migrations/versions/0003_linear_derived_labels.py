"""Derived labels as changes per update (O(steps) per block); background export jobs.

Upgrade converts every block's whole-history rows (each update's labels of every past step) into
the labels that changed since the block's previous update, with accepted NULL for a label an
update no longer gives; downgrade expands them back. Both are lossless: the labels as of every
update are the same before and after (tests/export/test_derived.py).

Revision ID: 0003_linear_derived_labels
Revises: 0002_admin
"""

from __future__ import annotations

from collections.abc import Iterator

import sqlalchemy as sa
from alembic import op

revision = "0003_linear_derived_labels"
down_revision = "0002_admin"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)
CHUNK = 500


def _blocks(conn: sa.Connection) -> list[tuple[int, int]]:
    return [tuple(r) for r in conn.execute(sa.text(
        "SELECT DISTINCT session_id, block_index FROM learner_updates "
        "ORDER BY session_id, block_index"))]


def _updates(conn: sa.Connection, session_id: int, block: int
             ) -> Iterator[tuple[int, list[tuple[int, tuple, bool | None]]]]:
    """(update_id, [(row id, (step_id, agent, action_key), accepted)]) in the block's step order."""
    rows = conn.execute(sa.text(
        "SELECT u.id, d.id, d.step_id, d.agent, d.action_key, d.accepted "
        "FROM learner_updates u JOIN steps s ON s.id = u.step_id "
        "LEFT JOIN derived_labels d ON d.update_id = u.id "
        "WHERE u.session_id = :s AND u.block_index = :b AND u.status = 'done' "
        "ORDER BY s.n, u.id, d.id"), {"s": session_id, "b": block})
    current, labels = None, []
    for uid, did, step_id, agent, key, accepted in rows:
        if uid != current:
            if current is not None:
                yield current, labels
            current, labels = uid, []
        if did is not None:
            labels.append((did, (step_id, agent, key), None if accepted is None else bool(accepted)))
    if current is not None:
        yield current, labels


def _delete(conn: sa.Connection, ids: list[int]) -> None:
    table = sa.table("derived_labels", sa.column("id"))
    for i in range(0, len(ids), CHUNK):
        conn.execute(sa.delete(table).where(table.c.id.in_(ids[i:i + CHUNK])))


def _insert(conn: sa.Connection, rows: list[dict]) -> None:
    if rows:
        table = sa.table("derived_labels", *(sa.column(c) for c in rows[0]))
        conn.execute(sa.insert(table), rows)


def _model(conn: sa.Connection, update_id: int) -> str:
    return conn.execute(sa.text("SELECT implication FROM learner_updates WHERE id = :u"),
                        {"u": update_id}).scalar_one()


def _row(update_id: int, model: str, key: tuple, accepted: bool | None) -> dict:
    return {"update_id": update_id, "step_id": key[0], "model": model, "agent": key[1],
            "action_key": key[2], "accepted": accepted}


def _to_changes(conn: sa.Connection) -> None:
    """Whole-history rows -> per update only what changed since the block's previous update."""
    for session_id, block in _blocks(conn):
        previous: dict[tuple, bool] = {}
        for uid, rows in _updates(conn, session_id, block):
            full = {key: accepted for _, key, accepted in rows}
            _delete(conn, [did for did, key, accepted in rows if previous.get(key) == accepted])
            gone = sorted(k for k in previous if k not in full)
            if gone:
                model = _model(conn, uid)
                _insert(conn, [_row(uid, model, k, None) for k in gone])
            previous = full


def _to_whole_history(conn: sa.Connection) -> None:
    """Changes -> every update's labels of the whole history (the 0002 layout)."""
    for session_id, block in _blocks(conn):
        labels: dict[tuple, bool] = {}
        for uid, rows in _updates(conn, session_id, block):
            changed = {key for _, key, _ in rows}
            for _, key, accepted in rows:
                if accepted is None:
                    labels.pop(key, None)
                else:
                    labels[key] = accepted
            _delete(conn, [did for did, _, accepted in rows if accepted is None])
            unchanged = sorted(k for k in labels if k not in changed)
            if unchanged:
                model = _model(conn, uid)
                _insert(conn, [_row(uid, model, k, labels[k]) for k in unchanged])


def upgrade() -> None:
    with op.batch_alter_table("derived_labels") as batch:
        batch.alter_column("accepted", existing_type=sa.Boolean(), nullable=True)
    _to_changes(op.get_bind())
    op.create_table(
        "export_jobs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("format", sa.String(16), nullable=False),
        sa.Column("options", sa.JSON(), nullable=False),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("slot", sa.Integer(), nullable=True),
        sa.Column("progress", sa.JSON(), nullable=False),
        sa.Column("requested_by", sa.String(64), nullable=False),
        sa.Column("path", sa.String(500), nullable=True),
        sa.Column("size_bytes", sa.BigInteger(), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("pid", sa.Integer(), nullable=True),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("heartbeat_at", TZ, nullable=True),
        sa.Column("finished_at", TZ, nullable=True),
        sa.ForeignKeyConstraint(["study_id"], ["studies.id"],
                                name="fk_export_jobs_study_id_studies"),
        sa.PrimaryKeyConstraint("id", name="pk_export_jobs"),
        sa.UniqueConstraint("slot", name="uq_export_jobs_slot"),
    )
    op.create_index("ix_export_jobs_study_id", "export_jobs", ["study_id"])


def downgrade() -> None:
    op.drop_index("ix_export_jobs_study_id", table_name="export_jobs")
    op.drop_table("export_jobs")
    _to_whole_history(op.get_bind())
    with op.batch_alter_table("derived_labels") as batch:
        batch.alter_column("accepted", existing_type=sa.Boolean(), nullable=False)
