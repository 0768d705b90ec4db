"""One owner per dataset id, kept by the database.

Two generate jobs could both pass the API's check for a free dataset_id and then both
write datasets/<id>/. The primary key of dataset_owners makes the second claim fail in
the transaction that inserts its job. Existing jobs are given their ids here; where
earlier versions let several jobs write one id, the owner is the succeeded job submitted
last (its commit overwrote the others'), else the oldest unfinished one, else the failed
one submitted last; the other unfinished ones are cancelled, before they write into the
owner's folder.

Revision ID: 0003
Revises: 0002
"""

from datetime import UTC, datetime

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

JOBS = sa.table(
    "jobs",
    sa.column("id"),
    sa.column("state"),
    sa.column("finished_at", sa.DateTime(timezone=True)),
    sa.column("error"),
)
PREFERENCE = {"succeeded": 0, "running": 1, "queued": 1, "failed": 2}  # lower owns; cancelled jobs own nothing


def upgrade() -> None:
    owners = op.create_table(
        "dataset_owners",
        sa.Column("dataset_id", sa.String(64), primary_key=True),
        sa.Column("job_id", sa.String(36), sa.ForeignKey("jobs.id"), nullable=False, unique=True),
    )
    connection = op.get_bind()
    jobs = connection.execute(sa.text("SELECT id, dataset_id, state, seq FROM jobs WHERE dataset_id IS NOT NULL")).all()
    chosen: dict[str, tuple] = {}
    for job in jobs:
        if job.state not in PREFERENCE:
            continue
        rank = (PREFERENCE[job.state], job.seq if job.state in ("queued", "running") else -job.seq)
        if job.dataset_id not in chosen or rank < chosen[job.dataset_id][0]:
            chosen[job.dataset_id] = (rank, job.id)
    op.bulk_insert(owners, [{"dataset_id": dataset_id, "job_id": job_id} for dataset_id, (_, job_id) in chosen.items()])
    for job in jobs:
        owner = chosen.get(job.dataset_id, (None, job.id))[1]
        if job.state in ("queued", "running") and owner != job.id:
            connection.execute(
                JOBS.update()
                .where(JOBS.c.id == job.id)
                .values(
                    state="cancelled",
                    finished_at=datetime.now(UTC),
                    error=f"cancelled on upgrade: job {owner} owns dataset {job.dataset_id!r}",
                )
            )


def downgrade() -> None:
    op.drop_table("dataset_owners")
