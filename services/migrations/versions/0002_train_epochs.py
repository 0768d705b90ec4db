"""Train jobs' epoch progress.

Revision ID: 0002
Revises: 0001
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as jobs:
        jobs.add_column(sa.Column("epochs_done", sa.Integer, nullable=False, server_default="0"))
        jobs.add_column(sa.Column("epochs_total", sa.Integer, nullable=False, server_default="0"))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as jobs:
        jobs.drop_column("epochs_total")
        jobs.drop_column("epochs_done")
