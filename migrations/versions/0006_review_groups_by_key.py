"""review items grouped by their sample's key, so the views of one key are reviewed together

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-17 15:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("review_items", schema=None) as batch_op:
        batch_op.add_column(sa.Column("group_key", sa.String(length=200), nullable=True))
    # Existing items join their sample's key; a live item (or a sample without key) is its own.
    op.execute(
        "UPDATE review_items SET group_key = COALESCE("
        "(SELECT samples.key FROM samples WHERE samples.id = review_items.sample_id), id)"
    )
    with op.batch_alter_table("review_items", schema=None) as batch_op:
        batch_op.alter_column("group_key", existing_type=sa.String(length=200), nullable=False)
        batch_op.create_index(batch_op.f("ix_review_items_group_key"), ["group_key"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("review_items", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_review_items_group_key"))
        batch_op.drop_column("group_key")
