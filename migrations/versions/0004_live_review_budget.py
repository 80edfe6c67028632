"""live answers reach the review queue by a budget: their uncertainty and triage state

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-17 12:10:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("recommendations", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("review_uncertainty", sa.Float(), server_default="0", nullable=False)
        )
        batch_op.add_column(sa.Column("review_triage", sa.String(length=20), nullable=True))
        batch_op.create_index(
            "ix_recommendations_review_triage", ["review_triage", "created_at"], unique=False
        )


def downgrade() -> None:
    with op.batch_alter_table("recommendations", schema=None) as batch_op:
        batch_op.drop_index("ix_recommendations_review_triage")
        batch_op.drop_column("review_triage")
        batch_op.drop_column("review_uncertainty")
