"""Submission order from the database's own counter.

`seq` was computed by the store as max(seq) + 1, with retries when two submissions raced
for it. It becomes the table's integer primary key with AUTOINCREMENT (SQLite's rowid,
never handed out twice); the job's uuid `id` stays unique, so the shards' and dataset
owners' references to it hold. SQLite cannot change a primary key in place: the table is
rebuilt from its reflected columns and its rows copied, order and all.

Revision ID: 0004
Revises: 0003
"""

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

UNIQUE = {"idempotency_key"}  # besides the uuid while seq is the key


def _rebuild(seq_is_key: bool) -> None:
    """jobs made again from its reflected columns with the other primary key, rows copied."""
    old = sa.Table("jobs", sa.MetaData(), autoload_with=op.get_bind())
    key = "seq" if seq_is_key else "id"
    unique = UNIQUE | ({"id"} if seq_is_key else set())
    columns = [
        sa.Column(
            c.name,
            c.type,
            primary_key=c.name == key,
            autoincrement=c.name == key and seq_is_key,
            nullable=c.nullable and c.name not in ("seq", "id"),
            unique=c.name in unique,
            server_default=c.server_default.arg if c.server_default is not None else None,
        )
        for c in old.columns
    ]
    op.create_table("jobs_rebuilt", *columns, sqlite_autoincrement=seq_is_key)
    names = ", ".join(f'"{c.name}"' for c in old.columns)
    op.execute(f"INSERT INTO jobs_rebuilt ({names}) SELECT {names} FROM jobs")
    op.drop_index("ix_jobs_state", "jobs")
    op.drop_table("jobs")
    op.rename_table("jobs_rebuilt", "jobs")
    op.create_index("ix_jobs_state", "jobs", ["state"])


def upgrade() -> None:
    op.drop_index("ix_jobs_seq", "jobs")
    _rebuild(seq_is_key=True)


def downgrade() -> None:
    _rebuild(seq_is_key=False)
    op.create_index("ix_jobs_seq", "jobs", ["seq"], unique=True)
