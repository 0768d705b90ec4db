"""The dispatcher: turns queued jobs into Ray shard tasks and finished shards into results.

It runs as one background thread of the coordinator and knows no job kind by name: each
kind's handler (services/jobs/) plans the shards, builds their tasks and finalises. All
state lives in the JobStore; what is kept in memory (the shards in flight, each job's
parsed spec, plan and progress board) is rebuilt after a restart by requeueing shards
that were running, while shards recorded as done are kept when their output is still
as recorded.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import ray
from morphid.schemas.generation import ShardPlan
from morphid.schemas.jobs import JobState
from morphid.services.jobs import open_run
from morphid.services.jobs.base import JobRun
from morphid.services.public_errors import public_error
from morphid.services.settings import Settings
from morphid.services.store import JobRow, JobStore, utcnow
from morphid.workers.scheduling import Progress, ShardPool

log = logging.getLogger("morphid.dispatcher")
CANCEL_WAIT_S = 10.0  # how long a cancel waits for the stopped shards' workers to exit


@dataclass
class _Running:
    job_id: str
    shard: int
    robots: int


@dataclass
class _Tally:
    """What the dispatcher keeps of a running job so that a tick reads none of its shard
    rows: shards and robots done, and the lowest index that may still be queued. Seeded
    from the database the first time the job is seen (so also after a restart)."""

    shards_done: int
    robots_done: int
    next_queued: int = 0


class Dispatcher:
    def __init__(self, store: JobStore, settings: Settings) -> None:
        self.store, self.settings = store, settings
        self._pool: ShardPool[_Running] = ShardPool(settings.max_shards_in_flight)
        self._runs: dict[str, JobRun] = {}  # each running job's spec, plan and board
        self._tallies: dict[str, _Tally] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- lifecycle ----------------------------------------------------------------------

    def start(self) -> None:
        self.reconcile()
        self._thread = threading.Thread(target=self._loop, name="morphid-dispatcher", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=30)

    def reconcile(self) -> None:
        """After a restart: running shards go back to the queue; done shards whose files
        are gone or altered are redone."""
        requeued = self.store.requeue_running_shards()
        for job in self.store.running():
            requeued += self._recheck(job)
        if requeued:
            log.info("reconciled: %d shards back in the queue", requeued)

    def _recheck(self, job: JobRow) -> int:
        """Done shards whose output is gone or altered go back to the queue; how many did."""
        run = self._run(job)
        requeued = 0
        for shard in self.store.shards(job.id):
            if shard.state == "done" and not run.handler.intact(run, shard.result):
                self.store.set_shard(job.id, shard.index, state="queued", result=None)
                requeued += 1
        self._tallies.pop(job.id, None)  # counted anew from the database, requeued shards included
        self.store.set_job(job.id, shards_done=self._tally(job.id).shards_done)
        return requeued

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.tick()
            except Exception:  # the loop must outlive any one bad job
                if self._stop.is_set():
                    return  # a tick cut short by the shutdown: the restart reconciles it
                log.exception("dispatcher tick failed")
                time.sleep(self.settings.dispatch_interval_s)

    # --- one round ----------------------------------------------------------------------

    def tick(self) -> None:
        while (job := self.store.claim_next()) is not None:
            self._plan(job)
        for job in self.store.running():
            if job.cancel_requested:
                self._cancel(job)
        self._submit()
        self._collect()
        for job in self.store.running():
            self._update_progress(job)
            self._finish_if_complete(job)

    def _run(self, job: JobRow) -> JobRun:
        """The job's spec is parsed here, once while it runs."""
        if job.id not in self._runs:
            self._runs[job.id] = open_run(job, self.store, self.settings)
        return self._runs[job.id]

    def _plan(self, job: JobRow) -> None:
        if self.store.shards(job.id):  # a retried job: its plan stands, its done shards are checked
            self._recheck(job)
            return
        try:
            plan = self._run(job).plan
        except Exception as error:  # e.g. an identify job's dataset or model went away since submission
            log.exception("job %s could not be planned", job.id)
            self._end(job, JobState.FAILED, error=self._public(error))
            return
        self.store.add_shards(job.id, [(s.index, s.first_robot, s.robots) for s in plan.shards], plan.robots)
        if plan.epochs:
            self.store.set_job(job.id, epochs_total=plan.epochs)

    def _submit(self) -> None:
        free = self._pool.free()
        if free <= 0:
            return
        for job in self.store.running():
            if job.cancel_requested:
                continue
            tally = self._tally(job.id)
            for shard in self.store.queued_shards(job.id, free, tally.next_queued):
                run = self._run(job)
                try:
                    ref = run.handler.task(run, ShardPlan(shard.index, shard.first_robot, shard.robots))
                except Exception as error:  # e.g. an identify job's dataset deleted while it ran
                    log.exception("job %s: shard %d could not be submitted", job.id, shard.index)
                    self._end(job, JobState.FAILED, error=f"shard {shard.index}: {self._public(error)}")
                    break
                self._pool.add(ref, _Running(job.id, shard.index, shard.robots))
                self.store.set_shard(job.id, shard.index, state="running", attempts=shard.attempts + 1)
                tally.next_queued = shard.index + 1
                free -= 1
            if free <= 0:
                return

    def _collect(self) -> None:
        for running, ref in self._pool.finished(self.settings.dispatch_interval_s):  # wakes when a shard ends
            job = self.store.get(running.job_id)
            if JobState(job.state).finished:
                continue  # it ended (failed or cancelled) on an earlier shard of this batch
            try:
                value = ray.get(ref)
            except Exception as error:  # a task that raised (worker deaths are retried by Ray)
                self._shard_failed(job, running.shard, error)
                continue
            result = self._run(job).handler.encode(value)
            tally = self._tally(job.id)  # seeded before this shard counts as done, so it is counted once
            self.store.set_shard(job.id, running.shard, state="done", result=result, error=None)
            tally.shards_done += 1
            tally.robots_done += running.robots
            self.store.set_job(job.id, shards_done=tally.shards_done)

    def _shard_failed(self, job: JobRow, index: int, error: Exception) -> None:
        shard = self.store.shard(job.id, index)
        message = f"shard {index}: {self._public(error)}"
        if shard.attempts < self.settings.max_shard_attempts:
            self.store.set_shard(job.id, index, state="queued", error=message)
            tally = self._tally(job.id)
            tally.next_queued = min(tally.next_queued, index)
            return
        self._end(job, JobState.FAILED, error=f"{message} (after {shard.attempts} attempts; {_retry_hint(job)})")

    def _public(self, error: Exception) -> str:
        return public_error(error, self.settings.home)

    def _tally(self, job_id: str) -> _Tally:
        if job_id not in self._tallies:
            self._tallies[job_id] = _Tally(*self.store.done_tally(job_id))
        return self._tallies[job_id]

    def _update_progress(self, job: JobRow) -> None:
        reported = self._run(job).reported()
        if job.epochs_total:  # a job that counts epochs
            if reported is not None and reported != job.epochs_done:
                self.store.set_job(job.id, epochs_done=reported)
            return
        robots = min(max(self._tally(job.id).robots_done, reported or 0), job.robots_total)
        if robots == job.robots_done:
            return  # the rate is robots over time at the last robot; no write until the next
        elapsed = (utcnow() - _aware(job.started_at)).total_seconds()
        progress = Progress(job.shards_done, job.shards_total, robots, job.robots_total, elapsed)
        self.store.set_job(job.id, robots_done=robots, robots_per_s=progress.robots_per_s or None)

    # --- endings ------------------------------------------------------------------------

    def _finish_if_complete(self, job: JobRow) -> None:
        """Reads the job's shard rows once: when its tally says they are all done."""
        if not job.shards_total or self._tally(job.id).shards_done < job.shards_total:
            return
        shards = self.store.shards(job.id)
        if any(s.state != "done" for s in shards):  # the tally drifted (it should not): count again
            del self._tallies[job.id]
            return
        run = self._run(job)
        try:
            result = run.handler.finalize(run, [s.result for s in shards])
        except Exception as error:  # e.g. a full disk: the shards stay, a retry commits them
            log.exception("job %s could not be finalised", job.id)
            self._end(
                job,
                JobState.FAILED,
                error=f"finishing failed, every shard is done and kept ({_retry_hint(job)}): {self._public(error)}",
            )
            return
        self._end(job, JobState.SUCCEEDED, result=result)

    def _cancel(self, job: JobRow) -> None:
        self._stop_shards(job.id)
        run = self._run(job)
        run.handler.discard(run)
        self._end(job, JobState.CANCELLED)

    def _stop_shards(self, job_id: str) -> None:
        self._pool.cancel(lambda running: running.job_id == job_id, CANCEL_WAIT_S)

    def _end(self, job: JobRow, state: JobState, **values: Any) -> None:
        self._stop_shards(job.id)
        self._tallies.pop(job.id, None)
        run = self._runs.pop(job.id, None)
        if run is not None:
            run.close()
        self.store.end(job.id, state, **values)


def _retry_hint(job: JobRow) -> str:
    return f"POST /v1/jobs/{job.id}/retry runs what is left"


def _aware(moment: datetime) -> datetime:
    """SQLite hands datetimes back naive; they were stored as UTC."""
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)
