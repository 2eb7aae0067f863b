"""SQLite ids never reused (issue 20): sessions, episodes and steps AUTOINCREMENT.

Without it SQLite gives a new row the largest id + 1, so after a withdrawal deleted the newest
session a new participant got that session's id and its episodes' ids: admin image URLs (cached
for a day) and audit targets ("session:12") then named someone else. PostgreSQL's sequences never
reuse ids; nothing changes there. The tables are rebuilt (batch mode) with their rows.

Revision ID: 0026_sqlite_autoincrement
Revises: 0025_domain_fingerprints
"""

from __future__ import annotations

from alembic import op

revision = "0026_sqlite_autoincrement"
down_revision = "0025_domain_fingerprints"
branch_labels = None
depends_on = None

TABLES = ("sessions", "episodes", "steps")


def _rebuild(autoincrement: bool) -> None:
    if op.get_bind().dialect.name != "sqlite":
        return
    for table in TABLES:
        with op.batch_alter_table(table, recreate="always",
                                  table_kwargs={"sqlite_autoincrement": autoincrement}):
            pass


def upgrade() -> None:
    _rebuild(True)


def downgrade() -> None:
    _rebuild(False)
