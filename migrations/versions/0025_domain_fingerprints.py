"""Domain plugins (issue 22): every episode records its domain's fingerprint (distribution, version,
behaviour / scene / words hashes, render version); preference option keys need not be A-F, so
episodes.true_option takes up to 64 characters.

Revision ID: 0025_domain_fingerprints
Revises: 0024_lab_bridge
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0025_domain_fingerprints"
down_revision = "0024_lab_bridge"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("episodes") as batch:
        batch.add_column(sa.Column("domain_fingerprint", sa.JSON(), nullable=True))
        batch.alter_column("true_option", existing_type=sa.String(8), type_=sa.String(64),
                           existing_nullable=True)


def downgrade() -> None:
    with op.batch_alter_table("episodes") as batch:
        batch.alter_column("true_option", existing_type=sa.String(64), type_=sa.String(8),
                           existing_nullable=True)
        batch.drop_column("domain_fingerprint")
