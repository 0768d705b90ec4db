"""The durable job queue: jobs and their shards in one database (SQLite WAL by default).

Every state change is a short transaction, so the API and the dispatcher can share the
database, and a coordinator killed at any point restarts from what was committed.
"""

from __future__ import annotations

import base64
import hashlib
import json
import uuid
from datetime import UTC, datetime
from typing import Any

from morphid.schemas.jobs import JobPage, JobProgress, JobState, JobView
from morphid.services import migrations
from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    create_engine,
    delete,
    event,
    func,
    select,
    text,
    update,
)
from sqlalchemy.engine import Engine
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column, sessionmaker


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    pass


class JobRow(Base):
    __tablename__ = "jobs"
    __table_args__ = ({"sqlite_autoincrement": True},)  # a seq is never handed out twice

    seq: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)  # submission order, for cursors
    id: Mapped[str] = mapped_column(String(36), unique=True)
    kind: Mapped[str] = mapped_column(String(16))
    state: Mapped[str] = mapped_column(String(16), index=True)
    spec: Mapped[dict] = mapped_column(JSON)
    spec_hash: Mapped[str] = mapped_column(String(64))
    idempotency_key: Mapped[str | None] = mapped_column(String(200), unique=True, nullable=True)
    dataset_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    result: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    shards_total: Mapped[int] = mapped_column(Integer, default=0)
    shards_done: Mapped[int] = mapped_column(Integer, default=0)
    robots_total: Mapped[int] = mapped_column(Integer, default=0)
    robots_done: Mapped[int] = mapped_column(Integer, default=0)
    robots_per_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    epochs_done: Mapped[int] = mapped_column(Integer, default=0)
    epochs_total: Mapped[int] = mapped_column(Integer, default=0)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)


class ShardRow(Base):
    __tablename__ = "shards"

    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id"), primary_key=True)
    index: Mapped[int] = mapped_column(Integer, primary_key=True)
    state: Mapped[str] = mapped_column(String(16))  # queued, running, done
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    robots: Mapped[int] = mapped_column(Integer)
    first_robot: Mapped[int] = mapped_column(Integer)
    result: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class DatasetOwnerRow(Base):
    """The job that writes (or wrote) datasets/<dataset_id>/. The primary key makes a second
    claim of an id fail inside the transaction that inserts its job: one owner per id."""

    __tablename__ = "dataset_owners"

    dataset_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id"), unique=True)


class IdempotencyConflict(Exception):
    """The Idempotency-Key was used before with a different body."""


class DatasetTaken(Exception):
    """Another job owns the dataset id (it writes, wrote, or failed writing it)."""

    def __init__(self, dataset_id: str, owner: JobRow) -> None:
        message = f"dataset {dataset_id!r} belongs to {owner.state} job {owner.id}"
        if owner.state == JobState.FAILED.value:
            message += f"; retry it (POST /v1/jobs/{owner.id}/retry) or cancel it to free the id"
        super().__init__(message)


def spec_hash(spec: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def _encode_cursor(seq: int) -> str:
    return base64.urlsafe_b64encode(str(seq).encode()).decode()


MAX_SEQ = 2**63 - 1  # SQLite's INTEGER


def _decode_cursor(cursor: str) -> int:
    try:
        seq = int(base64.urlsafe_b64decode(cursor.encode()).decode())
    except (ValueError, UnicodeDecodeError):
        seq = -1
    if not 0 <= seq <= MAX_SEQ:
        raise ValueError(f"cursor {cursor[:40]!r} is not one this server handed out")
    return seq


def _utc(moment: datetime | None) -> datetime | None:
    """SQLite keeps no time zone: what the store wrote was UTC, so say so on the way out."""
    return moment.replace(tzinfo=UTC) if moment is not None and moment.tzinfo is None else moment


def make_engine(url: str) -> Engine:
    """An engine on the job database, its schema upgraded to this morphid's revision."""
    sqlite = url.startswith("sqlite")
    engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30} if sqlite else {})
    if sqlite:

        @event.listens_for(engine, "connect")
        def _wal(dbapi_connection, _record) -> None:
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.close()

    migrations.upgrade(engine)
    return engine


class JobStore:
    def __init__(self, url: str) -> None:
        self.engine = make_engine(url)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)

    def session(self) -> Session:
        return self._sessions()

    def close(self) -> None:
        """Fold the write-ahead log into the database and close every pooled connection: SQLite
        deletes jobs.db-wal and -shm when the last connection closes, so a clean stop leaves
        one file behind, as a backup or a copy expects."""
        if self.engine.dialect.name == "sqlite":
            with self.engine.connect() as connection:
                connection.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")
        self.engine.dispose()

    def ping(self) -> None:
        with self.session() as s:
            s.execute(text("SELECT 1"))

    # --- submission and reading -------------------------------------------------------

    def by_idempotency_key(self, key: str, spec: dict[str, Any]) -> JobRow | None:
        """The job submitted earlier under `key`; IdempotencyConflict if its body differed."""
        with self.session() as s:
            job = s.scalar(select(JobRow).where(JobRow.idempotency_key == key))
        if job is not None and job.spec_hash != spec_hash(spec):
            raise IdempotencyConflict(f"Idempotency-Key {key!r} was used with a different body")
        return job

    def submit(
        self,
        kind: str,
        spec: dict[str, Any],
        dataset_id: str | None,
        idempotency_key: str | None,
        writes_dataset: bool = False,
    ) -> tuple[JobRow, bool]:
        """(job, created). The same key with the same spec returns the first job. A job that
        writes a dataset without naming it gets the id '<kind>-<first 8 of the job id>'; the
        id's owner row is inserted with the job, so of two jobs naming one id one fails here
        (DatasetTaken), whatever checks they passed before. The database numbers the job."""
        if idempotency_key is not None and (existing := self.by_idempotency_key(idempotency_key, spec)) is not None:
            return existing, False
        job_id = str(uuid.uuid4())
        owned = dataset_id or (f"{kind}-{job_id[:8]}" if writes_dataset else None)
        job = JobRow(
            id=job_id,
            kind=kind,
            state=JobState.QUEUED.value,
            spec=spec,
            spec_hash=spec_hash(spec),
            idempotency_key=idempotency_key,
            dataset_id=owned,
            created_at=utcnow(),
        )
        try:
            with self.session() as s, s.begin():
                s.add(job)
                if owned is not None:
                    s.add(DatasetOwnerRow(dataset_id=owned, job_id=job_id))
        except IntegrityError:  # a racing submission took the key or the dataset id
            if idempotency_key is not None and (existing := self.by_idempotency_key(idempotency_key, spec)) is not None:
                return existing, False
            if dataset_id is not None and (owner := self.dataset_owner(dataset_id)) is not None:
                raise DatasetTaken(dataset_id, owner) from None
            raise
        return job, True

    def get(self, job_id: str) -> JobRow | None:
        with self.session() as s:
            return _job(s, job_id)

    def list(self, state: JobState | None = None, limit: int = 50, cursor: str | None = None) -> JobPage:
        """Newest first; next_cursor continues after the last job of this page."""
        query = select(JobRow).order_by(JobRow.seq.desc()).limit(limit + 1)
        if state is not None:
            query = query.where(JobRow.state == state.value)
        if cursor is not None:
            query = query.where(JobRow.seq < _decode_cursor(cursor))
        with self.session() as s:
            rows = list(s.scalars(query))
        more = len(rows) > limit
        rows = rows[:limit]
        return JobPage(jobs=[view(r) for r in rows], next_cursor=_encode_cursor(rows[-1].seq) if more else None)

    def dataset_owner(self, dataset_id: str) -> JobRow | None:
        with self.session() as s:
            return s.scalar(
                select(JobRow)
                .join(DatasetOwnerRow, DatasetOwnerRow.job_id == JobRow.id)
                .where(DatasetOwnerRow.dataset_id == dataset_id)
            )

    # --- cancellation and retries -------------------------------------------------------

    def cancel(self, job_id: str) -> JobRow | None:
        """A queued job that never ran is cancelled at once; a running one, or a retried one
        whose shards are on disk, when the dispatcher sees it (it stops the shards, then
        deletes the uncommitted files). A failed job is the caller's: see `end`."""
        with self.session() as s, s.begin():
            job = _job(s, job_id)
            if job is None or JobState(job.state).finished:
                return job
            never_ran = (
                job.state == JobState.QUEUED.value
                and s.scalar(select(ShardRow.index).where(ShardRow.job_id == job_id).limit(1)) is None
            )
            if not (never_ran and _end(s, job_id, JobState.CANCELLED, JobState.QUEUED)):
                s.execute(update(JobRow).where(JobRow.id == job_id).values(cancel_requested=True))
        return self.get(job_id)

    def end(self, job_id: str, state: JobState, was: JobState = JobState.RUNNING, **values: Any) -> bool:
        """Move a job from `was` to a final state (False if it was not in `was`): see `_end`."""
        with self.session() as s, s.begin():
            return _end(s, job_id, state, was, **values)

    def retry(self, job_id: str) -> JobRow | None:
        """Queue a failed job again: its done shards are kept (the dispatcher checks their
        files first), the others run with fresh attempts, then it commits. None if the job
        is not failed."""
        with self.session() as s, s.begin():
            retried = s.execute(
                update(JobRow)
                .where(JobRow.id == job_id, JobRow.state == JobState.FAILED.value)
                .values(state=JobState.QUEUED.value, error=None, finished_at=None)
            ).rowcount
            if retried:
                s.execute(
                    update(ShardRow)
                    .where(ShardRow.job_id == job_id, ShardRow.state != "done")
                    .values(state="queued", attempts=0, updated_at=utcnow())
                )
        return self.get(job_id) if retried else None

    # --- the dispatcher's side ----------------------------------------------------------

    def claim_next(self) -> JobRow | None:
        """Move the oldest queued job to running (a guarded update, safe with several coordinators)."""
        with self.session() as s, s.begin():
            job = s.scalar(select(JobRow).where(JobRow.state == JobState.QUEUED.value).order_by(JobRow.seq).limit(1))
            if job is None:
                return None
            claimed = s.execute(
                update(JobRow)
                .where(JobRow.id == job.id, JobRow.state == JobState.QUEUED.value)
                .values(state=JobState.RUNNING.value, started_at=utcnow())
            ).rowcount
        return self.get(job.id) if claimed else None

    def running(self) -> list[JobRow]:
        with self.session() as s:
            return list(s.scalars(select(JobRow).where(JobRow.state == JobState.RUNNING.value).order_by(JobRow.seq)))

    def add_shards(self, job_id: str, shards: list[tuple[int, int, int]], robots_total: int) -> None:
        """Record a job's plan: (index, first robot, robots) per shard; idempotent."""
        with self.session() as s, s.begin():
            if s.scalar(select(ShardRow.index).where(ShardRow.job_id == job_id).limit(1)) is not None:
                return
            for index, first, robots in shards:
                s.add(
                    ShardRow(
                        job_id=job_id,
                        index=index,
                        state="queued",
                        robots=robots,
                        first_robot=first,
                        updated_at=utcnow(),
                    )
                )
            job = _job(s, job_id)
            job.shards_total, job.robots_total = len(shards), robots_total

    def shards(self, job_id: str) -> list[ShardRow]:
        with self.session() as s:
            return list(s.scalars(select(ShardRow).where(ShardRow.job_id == job_id).order_by(ShardRow.index)))

    def shard(self, job_id: str, index: int) -> ShardRow | None:
        with self.session() as s:
            return s.get(ShardRow, (job_id, index))

    def queued_shards(self, job_id: str, limit: int, from_index: int = 0) -> list[ShardRow]:
        """Up to `limit` queued shards of the job in index order, starting at `from_index`
        (a dispatcher that remembers where it stopped reads only what it submits)."""
        with self.session() as s:
            return list(
                s.scalars(
                    select(ShardRow)
                    .where(ShardRow.job_id == job_id, ShardRow.index >= from_index, ShardRow.state == "queued")
                    .order_by(ShardRow.index)
                    .limit(limit)
                )
            )

    def done_tally(self, job_id: str) -> tuple[int, int]:
        """(shards, robots) of the job's done shards, counted by the database."""
        with self.session() as s:
            shards, robots = s.execute(
                select(func.count(), func.coalesce(func.sum(ShardRow.robots), 0)).where(
                    ShardRow.job_id == job_id, ShardRow.state == "done"
                )
            ).one()
        return shards, robots

    def set_shard(self, job_id: str, index: int, **values: Any) -> None:
        with self.session() as s, s.begin():
            s.execute(
                update(ShardRow)
                .where(ShardRow.job_id == job_id, ShardRow.index == index)
                .values(updated_at=utcnow(), **values)
            )

    def set_job(self, job_id: str, **values: Any) -> None:
        with self.session() as s, s.begin():
            s.execute(update(JobRow).where(JobRow.id == job_id).values(**values))

    def requeue_running_shards(self) -> int:
        """After a restart nothing of ours runs: shards left 'running' go back to the queue."""
        with self.session() as s, s.begin():
            return s.execute(
                update(ShardRow).where(ShardRow.state == "running").values(state="queued", updated_at=utcnow())
            ).rowcount


def _job(s: Session, job_id: str) -> JobRow | None:
    return s.scalar(select(JobRow).where(JobRow.id == job_id))


def _end(s: Session, job_id: str, state: JobState, was: JobState, **values: Any) -> bool:
    """The job and its shards in one transaction: shards not done wait for a retry
    ('queued') after a failure and are 'cancelled' after a cancel, which also frees the
    job's dataset id."""
    ended = s.execute(
        update(JobRow)
        .where(JobRow.id == job_id, JobRow.state == was.value)
        .values(state=state.value, finished_at=utcnow(), cancel_requested=False, **values)
    ).rowcount
    if not ended:
        return False
    if state != JobState.SUCCEEDED:
        shard_state = "cancelled" if state == JobState.CANCELLED else "queued"
        s.execute(
            update(ShardRow)
            .where(ShardRow.job_id == job_id, ShardRow.state != "done")
            .values(state=shard_state, updated_at=utcnow())
        )
    if state == JobState.CANCELLED:
        s.execute(delete(DatasetOwnerRow).where(DatasetOwnerRow.job_id == job_id))
    return True


def view(job: JobRow) -> JobView:
    rate = job.robots_per_s
    remaining = job.robots_total - job.robots_done
    progress = JobProgress(
        shards_done=job.shards_done,
        shards_total=job.shards_total,
        robots_done=job.robots_done,
        robots_total=job.robots_total,
        robots_per_s=rate,
        eta_s=remaining / rate if rate and job.state == JobState.RUNNING.value else None,
        epochs_done=job.epochs_done,
        epochs_total=job.epochs_total,
    )
    return JobView(
        id=job.id,
        kind=job.kind,
        state=JobState(job.state),
        spec=job.spec,
        progress=progress,
        created_at=_utc(job.created_at),
        started_at=_utc(job.started_at),
        finished_at=_utc(job.finished_at),
        error=job.error,
        result=job.result,
    )
