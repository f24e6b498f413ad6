"""lease owners of any length; indexes for listing by creation time

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-20 10:00:00

A runner's owner name is hostname:pid:uuid, and a hostname may be long: jobs.lease_owner becomes
TEXT (PostgreSQL enforced the old VARCHAR(64), so every claim by such a runner failed). SQLite
never enforces a VARCHAR length, so its column is left as it is rather than copying the table.
Job and experiment lists sort by created_at (then id) by default.
"""
from alembic import op
import sqlalchemy as sa


revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None


def upgrade() -> None:
    if op.get_bind().dialect.name != "sqlite":
        op.alter_column("jobs", "lease_owner", type_=sa.Text(), existing_type=sa.String(length=64),
                        existing_nullable=True)
    op.create_index("ix_jobs_created_at_id", "jobs", ["created_at", "id"], unique=False)
    op.create_index("ix_experiments_created_at_id", "experiments", ["created_at", "id"], unique=False)


def downgrade() -> None:
    op.drop_index("ix_experiments_created_at_id", table_name="experiments")
    op.drop_index("ix_jobs_created_at_id", table_name="jobs")
    if op.get_bind().dialect.name != "sqlite":
        op.alter_column("jobs", "lease_owner", type_=sa.String(length=64), existing_type=sa.Text(),
                        existing_nullable=True, postgresql_using="left(lease_owner, 64)")
