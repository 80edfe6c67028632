"""retrain jobs queued for scanhd worker (one queued or running at a time, retries of abandoned
ones) and the consistency reference it fits, shared with the web workers

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-17 15:20:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

PENDING = "status IN ('queued', 'running')"


def upgrade() -> None:
    with op.batch_alter_table("retrain_jobs", schema=None) as batch_op:
        batch_op.add_column(sa.Column("retries", sa.String(length=32), nullable=True))
    # A job left running by the in-process retrains before this revision has no worker to
    # finish it; it would hold the index below forever.
    op.execute("UPDATE retrain_jobs SET status = 'abandoned' WHERE status = 'running'")
    op.create_index(
        "ix_retrain_jobs_one_pending",
        "retrain_jobs",
        [sa.text("(1)")],
        unique=True,
        sqlite_where=sa.text(PENDING),
        postgresql_where=sa.text(PENDING),
    )
    op.create_table(
        "check_references",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("fitted_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("samples", sa.Integer(), nullable=False),
        sa.Column("through_event", sa.Integer(), nullable=False),
        sa.Column("sha256", sa.String(length=64), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
    )


def downgrade() -> None:
    op.drop_table("check_references")
    op.drop_index("ix_retrain_jobs_one_pending", table_name="retrain_jobs")
    with op.batch_alter_table("retrain_jobs", schema=None) as batch_op:
        batch_op.drop_column("retries")
