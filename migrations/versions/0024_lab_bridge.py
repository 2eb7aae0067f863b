"""Lab mode (issue 24): robot device tokens, the robot command outbox, button presses.

Revision ID: 0024_lab_bridge
Revises: 0005_accounts_prolific
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0024_lab_bridge"
down_revision = "0005_accounts_prolific"
branch_labels = None
depends_on = None

UTC = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "lab_devices",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("token_hash", sa.String(64), nullable=False, comment="sha256 hex"),
        sa.Column("label", sa.String(200), nullable=False, comment="e.g. panda-1"),
        sa.Column("created_by", sa.String(64), nullable=False, comment="username or cli"),
        sa.Column("created_at", UTC, nullable=False, comment="UTC"),
        sa.Column("revoked_at", UTC, nullable=True, comment="UTC; revoked tokens refused"),
        sa.ForeignKeyConstraint(["study_id"], ["studies.id"],
                                name="fk_lab_devices_study_id_studies"),
        sa.PrimaryKeyConstraint("id", name="pk_lab_devices"),
        sa.UniqueConstraint("token_hash", name="uq_lab_devices_token_hash"),
    )
    op.create_index("ix_lab_devices_study_id", "lab_devices", ["study_id"])
    op.create_table(
        "lab_commands",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("uid", sa.String(64), nullable=False, comment="s<sess>e<ep>t<t>a<n>"),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("episode_id", sa.Integer(), nullable=False),
        sa.Column("t", sa.Integer(), nullable=False, comment="step index within the episode"),
        sa.Column("attempt", sa.Integer(), nullable=False),
        sa.Column("action", sa.String(120), nullable=False, comment="the robot's action key"),
        sa.Column("payload", sa.JSON(), nullable=False, comment="the command as sent"),
        sa.Column("status", sa.String(16), nullable=False,
                  comment="pending | accepted | done | failed | cancelled"),
        sa.Column("reason", sa.Text(), nullable=True, comment="failed: the executor's reason"),
        sa.Column("deliveries", sa.Integer(), nullable=False, comment="times sent"),
        sa.Column("created_at", UTC, nullable=False, comment="UTC"),
        sa.Column("sent_at", UTC, nullable=True, comment="UTC, first delivery"),
        sa.Column("accepted_at", UTC, nullable=True, comment="UTC"),
        sa.Column("finished_at", UTC, nullable=True, comment="UTC, done/failed stored"),
        sa.Column("device_id", sa.Integer(), nullable=True),
        sa.ForeignKeyConstraint(["session_id"], ["sessions.id"],
                                name="fk_lab_commands_session_id_sessions"),
        sa.ForeignKeyConstraint(["episode_id"], ["episodes.id"],
                                name="fk_lab_commands_episode_id_episodes"),
        sa.ForeignKeyConstraint(["device_id"], ["lab_devices.id"],
                                name="fk_lab_commands_device_id_lab_devices"),
        sa.PrimaryKeyConstraint("id", name="pk_lab_commands"),
        sa.UniqueConstraint("uid", name="uq_lab_commands_uid"),
        sa.UniqueConstraint("session_id", "episode_id", "t", "attempt",
                            name="uq_lab_commands_session_id_episode_id_t_attempt"),
    )
    op.create_index("ix_lab_commands_study_id", "lab_commands", ["study_id"])
    op.create_index("ix_lab_commands_session_id", "lab_commands", ["session_id"])
    op.create_index("ix_lab_commands_status", "lab_commands", ["status"])
    op.create_table(
        "lab_presses",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("button", sa.String(8), nullable=False,
                  comment="accept (green) | reject (red)"),
        sa.Column("key", sa.String(32), nullable=True, comment="the key the button box typed"),
        sa.Column("source", sa.String(16), nullable=False, comment="console | bridge"),
        sa.Column("client_time", sa.String(64), nullable=True,
                  comment="ISO time of the sender"),
        sa.Column("server_time", UTC, nullable=False, comment="UTC, at arrival"),
        sa.Column("episode_id", sa.Integer(), nullable=True,
                  comment="the judged step's episode"),
        sa.Column("t", sa.Integer(), nullable=True, comment="the judged step's index"),
        sa.Column("attached", sa.String(16), nullable=False,
                  comment="open | closed | none (docs/lab.md)"),
        sa.Column("used", sa.Boolean(), nullable=False,
                  comment="true: became the step's explicit feedback"),
        sa.ForeignKeyConstraint(["session_id"], ["sessions.id"],
                                name="fk_lab_presses_session_id_sessions"),
        sa.ForeignKeyConstraint(["episode_id"], ["episodes.id"],
                                name="fk_lab_presses_episode_id_episodes"),
        sa.PrimaryKeyConstraint("id", name="pk_lab_presses"),
    )
    op.create_index("ix_lab_presses_session_id", "lab_presses", ["session_id"])


def downgrade() -> None:
    op.drop_index("ix_lab_presses_session_id", table_name="lab_presses")
    op.drop_table("lab_presses")
    for name in ("status", "session_id", "study_id"):
        op.drop_index(f"ix_lab_commands_{name}", table_name="lab_commands")
    op.drop_table("lab_commands")
    op.drop_index("ix_lab_devices_study_id", table_name="lab_devices")
    op.drop_table("lab_devices")
