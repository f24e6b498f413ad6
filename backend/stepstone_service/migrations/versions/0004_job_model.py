"""the model a job was adapted on: jobs.model

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-24 09:30:00

jobs.model holds what the job's controllers were tuned on besides θ, as the runner that first ran
it had it (`tasks.model_stamp`: the task's physics settings and the controller's revision and
constants). NULL for the jobs already stored: their model was not recorded, and their path
documents say nothing of it rather than claim the current one.
"""
from alembic import op
import sqlalchemy as sa


revision = '0004'
down_revision = '0003'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("jobs", sa.Column("model", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("model")
