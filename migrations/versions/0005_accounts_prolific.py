"""Per-study rights (the experimenters named on a study) and an index to find a recruit by
PROLIFIC_PID at session start (issue 13).

Revision ID: 0005_accounts_prolific
Revises: 0003_linear_derived_labels
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005_accounts_prolific"
down_revision = "0003_linear_derived_labels"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "study_experimenters",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("granted_by", sa.String(64), nullable=False, comment="username or cli"),
        sa.Column("at", sa.DateTime(timezone=True), nullable=False, comment="UTC"),
        sa.ForeignKeyConstraint(["study_id"], ["studies.id"],
                                name="fk_study_experimenters_study_id_studies"),
        sa.ForeignKeyConstraint(["user_id"], ["admin_users.id"],
                                name="fk_study_experimenters_user_id_admin_users"),
        sa.PrimaryKeyConstraint("id", name="pk_study_experimenters"),
        sa.UniqueConstraint("study_id", "user_id", name="uq_study_experimenters_study_id_user_id"),
    )
    op.create_index("ix_study_experimenters_study_id", "study_experimenters", ["study_id"])
    op.create_index("ix_study_experimenters_user_id", "study_experimenters", ["user_id"])
    op.create_index("ix_recruitment_ids_name_value", "recruitment_ids", ["name", "value"])


def downgrade() -> None:
    op.drop_index("ix_recruitment_ids_name_value", table_name="recruitment_ids")
    op.drop_index("ix_study_experimenters_user_id", table_name="study_experimenters")
    op.drop_index("ix_study_experimenters_study_id", table_name="study_experimenters")
    op.drop_table("study_experimenters")
