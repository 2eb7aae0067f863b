"""Admin area: accounts, admin sessions, login attempts, append-only audit log, exclusions.

Revision ID: 0002_admin
Revises: 0001_initial
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002_admin"
down_revision = "0001_initial"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)

_SQLITE_TRIGGERS = [
    "CREATE TRIGGER audit_log_no_update BEFORE UPDATE ON audit_log "
    "BEGIN SELECT RAISE(ABORT, 'audit log is append-only'); END",
    "CREATE TRIGGER audit_log_no_delete BEFORE DELETE ON audit_log "
    "BEGIN SELECT RAISE(ABORT, 'audit log is append-only'); END",
]
_PG_TRIGGERS = [
    "CREATE FUNCTION audit_log_append_only() RETURNS trigger AS $$ BEGIN "
    "RAISE EXCEPTION 'audit log is append-only'; END; $$ LANGUAGE plpgsql",
    "CREATE TRIGGER audit_log_no_change BEFORE UPDATE OR DELETE ON audit_log "
    "FOR EACH ROW EXECUTE FUNCTION audit_log_append_only()",
]


def upgrade() -> None:
    op.create_table(
        "admin_users",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("username", sa.String(64), nullable=False, comment="login name"),
        sa.Column("password_hash", sa.String(255), nullable=False, comment="argon2id PHC string"),
        sa.Column("role", sa.String(16), nullable=False, comment="admin | experimenter"),
        sa.Column("active", sa.Boolean(), nullable=False, comment="false = cannot log in"),
        sa.Column("created_at", TZ, nullable=False, comment="UTC"),
        sa.Column("last_login_at", TZ, nullable=True, comment="UTC"),
        sa.PrimaryKeyConstraint("id", name="pk_admin_users"),
        sa.UniqueConstraint("username", name="uq_admin_users_username"),
    )
    op.create_table(
        "admin_sessions",
        sa.Column("id", sa.String(64), nullable=False, comment="random session id"),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("created_at", TZ, nullable=False, comment="UTC"),
        sa.Column("expires_at", TZ, nullable=False, comment="UTC"),
        sa.Column("revoked_at", TZ, nullable=True, comment="UTC; set at logout"),
        sa.ForeignKeyConstraint(
            ["user_id"], ["admin_users.id"], name="fk_admin_sessions_user_id_admin_users"
        ),
        sa.PrimaryKeyConstraint("id", name="pk_admin_sessions"),
    )
    op.create_index("ix_admin_sessions_user_id", "admin_sessions", ["user_id"])
    op.create_table(
        "admin_login_attempts",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("key", sa.String(64), nullable=False, comment="HMAC-SHA256 hex"),
        sa.Column("success", sa.Boolean(), nullable=False),
        sa.Column("at", TZ, nullable=False, comment="UTC"),
        sa.PrimaryKeyConstraint("id", name="pk_admin_login_attempts"),
    )
    op.create_index("ix_admin_login_attempts_key", "admin_login_attempts", ["key"])
    op.create_index("ix_admin_login_attempts_at", "admin_login_attempts", ["at"])
    op.create_table(
        "audit_log",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("at", TZ, nullable=False, comment="UTC"),
        sa.Column("actor", sa.String(64), nullable=False,
                  comment="username (kept if account goes)"),
        sa.Column("role", sa.String(16), nullable=False, comment="actor's role at the time"),
        sa.Column("action", sa.String(32), nullable=False, comment="e.g. login, export"),
        sa.Column("target", sa.String(200), nullable=True, comment="study/session it concerns"),
        sa.Column("detail", sa.JSON(), nullable=False, comment="JSON detail"),
        sa.PrimaryKeyConstraint("id", name="pk_audit_log"),
    )
    op.create_index("ix_audit_log_at", "audit_log", ["at"])
    op.create_index("ix_audit_log_action", "audit_log", ["action"])
    op.create_table(
        "session_exclusions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("reason", sa.String(16), nullable=False,
                  comment="test | bot | inattentive | other"),
        sa.Column("note", sa.Text(), nullable=False, comment="free text"),
        sa.Column("excluded_by", sa.String(64), nullable=False, comment="username"),
        sa.Column("at", TZ, nullable=False, comment="UTC"),
        sa.ForeignKeyConstraint(
            ["session_id"], ["sessions.id"], name="fk_session_exclusions_session_id_sessions"
        ),
        sa.PrimaryKeyConstraint("id", name="pk_session_exclusions"),
        sa.UniqueConstraint("session_id", name="uq_session_exclusions_session_id"),
    )
    dialect = op.get_bind().dialect.name
    for sql in {"sqlite": _SQLITE_TRIGGERS, "postgresql": _PG_TRIGGERS}.get(dialect, []):
        op.execute(sql)


def downgrade() -> None:
    dialect = op.get_bind().dialect.name
    if dialect == "postgresql":
        op.execute("DROP TRIGGER IF EXISTS audit_log_no_change ON audit_log")
        op.execute("DROP FUNCTION IF EXISTS audit_log_append_only()")
    op.drop_table("session_exclusions")
    op.drop_index("ix_audit_log_action", table_name="audit_log")
    op.drop_index("ix_audit_log_at", table_name="audit_log")
    op.drop_table("audit_log")
    op.drop_index("ix_admin_login_attempts_at", table_name="admin_login_attempts")
    op.drop_index("ix_admin_login_attempts_key", table_name="admin_login_attempts")
    op.drop_table("admin_login_attempts")
    op.drop_index("ix_admin_sessions_user_id", table_name="admin_sessions")
    op.drop_table("admin_sessions")
    op.drop_table("admin_users")
