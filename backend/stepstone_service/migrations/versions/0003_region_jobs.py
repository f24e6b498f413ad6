"""region jobs: a job may run a 2-D continuation (stepstone.region) instead of one path

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-21 17:00:00

jobs.region holds a region job's RegionSpec (its fields as JSON); NULL for every 1-D job, so the
jobs already stored stay what they were.
"""
from alembic import op
import sqlalchemy as sa


revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("jobs", sa.Column("region", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("region")
