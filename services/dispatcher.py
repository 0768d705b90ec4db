"""The dispatcher: turns queued jobs into Ray shard tasks and finished shards into datasets.

It runs as one background thread of the coordinator. All state lives in the JobStore;
what is kept in memory (object refs of running shards, progress boards) is rebuilt after
a restart by requeueing shards that were running, while shards recorded as done are
kept when their files are still on disk with the recorded sha256.
"""

from __future__ import annotations

import json
import logging
import shutil
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import ray
from morphid.schemas.dataset_layout import DatasetLayout, ShardIntegrityError
from morphid.schemas.files import write_atomic
from morphid.schemas.generation import GenerateSpec, ShardPlan, plan_shards
from morphid.schemas.jobs import GenerateJob, IdentifyJob, JobState, RolloutJob, SampleJob, TrainJob
from morphid.services.identify_task import (
    IdentifyPlan,
    finalize_identify,
    identify_shard_task,
    plan_identify,
    shard_file_intact,
)
from morphid.services.public_errors import public_error
from morphid.services.settings import Settings
from morphid.services.store import DATASET_KINDS, JobRow, JobStore, ShardRow, utcnow
from morphid.services.train_task import train_config, train_task
from morphid.trainer.dataset import Dataset
from morphid.workers.generate import commit, submit_shard
from morphid.workers.progress import ProgressBoard
from morphid.workers.shard_codec import result_from_json, result_to_json, sampled_from_json, sampled_to_json
from morphid.workers.tasks import rollout_task, sample_task

log = logging.getLogger("morphid.dispatcher")
CANCEL_WAIT_S = 10.0  # how long a cancel waits for the stopped shards' workers to exit
SPECS = {
    "sample": SampleJob,
    "rollout": RolloutJob,
    "generate": GenerateJob,
    "train": TrainJob,
    "identify": IdentifyJob,
}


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


def dataset_root(settings: Settings, dataset_id: str) -> Path:
    return settings.datasets_dir / dataset_id


def results_root(settings: Settings, job_id: str) -> Path:
    """Where an identify job writes: one file per shard, then results.parquet and metrics.json."""
    return settings.results_dir / job_id


class Dispatcher:
    def __init__(self, store: JobStore, settings: Settings) -> None:
        self.store, self.settings = store, settings
        self._inflight: dict[ray.ObjectRef, _Running] = {}
        self._boards: dict[str, Any] = {}
        self._identify_plans: dict[str, IdentifyPlan] = {}  # rebuilt from the dataset after a restart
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
        """Done shards whose files are gone or altered go back to the queue; how many did."""
        requeued = 0
        for shard in self.store.shards(job.id):
            if shard.state == "done" and not self._output_intact(job, shard.result):
                self.store.set_shard(job.id, shard.index, state="queued", result=None)
                requeued += 1
        self._tallies.pop(job.id, None)  # counted anew from the database, requeued shards included
        self.store.set_job(job.id, shards_done=self._tally(job.id).shards_done)
        return requeued

    def _output_intact(self, job: JobRow, result: dict | None) -> bool:
        """Whether a done shard's file is still on disk as recorded (kinds that write one)."""
        if job.kind in DATASET_KINDS:
            return self._shard_on_disk(job, result)
        if job.kind == "identify":
            return shard_file_intact(results_root(self.settings, job.id), result)
        return True

    def _shard_on_disk(self, job: JobRow, result: dict | None) -> bool:
        if not result:
            return False
        try:
            DatasetLayout.at(dataset_root(self.settings, job.dataset_id)).verify_shard(result_from_json(result).shard)
        except (ShardIntegrityError, FileNotFoundError, OSError):
            return False
        return True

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

    def _plan(self, job: JobRow) -> None:
        if self.store.shards(job.id):  # a retried job: its plan stands, its done shards are checked
            self._recheck(job)
            return
        spec = SPECS[job.kind].model_validate(job.spec)
        if isinstance(spec, TrainJob):
            self.store.add_shards(job.id, [(0, 0, 0)], 0)
            self.store.set_job(job.id, epochs_total=spec.training.epochs)
            return
        if isinstance(spec, IdentifyJob):
            try:
                plan = self._identify_plan(job)
            except Exception as error:  # the dataset or model went away since submission
                log.exception("identify job %s could not be planned", job.id)
                self._end(job, JobState.FAILED, error=self._public(error))
                return
            self.store.add_shards(job.id, [(s.index, s.robots[0], len(s.robots)) for s in plan.shards], plan.robots)
            return
        if isinstance(spec, RolloutJob):
            sample = self.store.get(spec.sample_job)
            shards = [(s.index, s.first_robot, s.robots) for s in self.store.shards(sample.id)]  # once per job
            total = sample.robots_total
        else:
            plans = plan_shards(GenerateSpec(robots=spec.robots, seed=spec.seed, shard_size=spec.shard_size))
            shards = [(p.index, p.first_robot, p.robots) for p in plans]
            total = spec.robots
        self.store.add_shards(job.id, shards, total)

    def _limit(self) -> int:
        return self.settings.max_shards_in_flight or max(1, int(ray.cluster_resources().get("CPU", 1)))

    def _submit(self) -> None:
        free = self._limit() - len(self._inflight)
        if free <= 0:
            return
        for job in self.store.running():
            if job.cancel_requested:
                continue
            tally = self._tally(job.id)
            for shard in self.store.queued_shards(job.id, free, tally.next_queued):
                try:
                    ref = self._shard_task(job, ShardPlan(shard.index, shard.first_robot, shard.robots))
                except Exception as error:  # e.g. an identify job's dataset deleted while it ran
                    log.exception("job %s: shard %d could not be submitted", job.id, shard.index)
                    self._end(job, JobState.FAILED, error=f"shard {shard.index}: {self._public(error)}")
                    break
                self._inflight[ref] = _Running(job.id, shard.index, shard.robots)
                self.store.set_shard(job.id, shard.index, state="running", attempts=shard.attempts + 1)
                tally.next_queued = shard.index + 1
                free -= 1
            if free <= 0:
                return

    def _board(self, job_id: str):
        if job_id not in self._boards:
            self._boards[job_id] = ProgressBoard.remote()
        return self._boards[job_id]

    def _shard_task(self, job: JobRow, plan: ShardPlan) -> ray.ObjectRef:
        spec = SPECS[job.kind].model_validate(job.spec)
        root = str(dataset_root(self.settings, job.dataset_id)) if job.dataset_id else ""
        if isinstance(spec, SampleJob):
            return sample_task.remote(plan, spec.seed)
        if isinstance(spec, TrainJob):
            return train_task.remote(self._train_config(spec), self._board(job.id))
        if isinstance(spec, GenerateJob):
            return submit_shard(plan, spec.generation(), root, self._board(job.id))
        if isinstance(spec, IdentifyJob):
            identify_plan = self._identify_plan(job)
            shard = next(s for s in identify_plan.shards if s.index == plan.index)
            model = identify_plan.model
            out = results_root(self.settings, job.id) / shard.name
            return identify_shard_task.remote(
                str(dataset_root(self.settings, spec.dataset_id)),
                shard,
                spec,
                (str(model.path), model.version) if model else None,
                str(out),
                self._board(job.id),
            )
        sampled = self.store.shard(spec.sample_job, plan.index)
        return rollout_task.remote(sampled_from_json(sampled.result), spec.babbling, root, self._board(job.id))

    def _collect(self) -> None:
        if not self._inflight:
            time.sleep(self.settings.dispatch_interval_s)
            return
        refs = list(self._inflight)
        first, _ = ray.wait(refs, num_returns=1, timeout=self.settings.dispatch_interval_s)  # wakes when a shard ends
        done, _ = ray.wait(refs, num_returns=len(refs), timeout=0) if first else ([], None)
        for ref in done:
            running = self._inflight.pop(ref, None)
            if running is None:
                continue  # its job ended (failed or cancelled) on an earlier ref of this batch
            job = self.store.get(running.job_id)
            try:
                value = ray.get(ref)
            except Exception as error:  # a task that raised (worker deaths are retried by Ray)
                self._shard_failed(job, running.shard, error)
                continue
            result = {"sample": sampled_to_json, "train": dict, "identify": dict}.get(job.kind, result_to_json)(value)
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

    def _identify_plan(self, job: JobRow) -> IdentifyPlan:
        """The job's shards and their robots, from the committed dataset (deterministic, so
        a restarted coordinator plans the same shards); the model version is pinned here."""
        if job.id not in self._identify_plans:
            spec = IdentifyJob.model_validate(job.spec)
            dataset = Dataset.open(dataset_root(self.settings, spec.dataset_id))
            self._identify_plans[job.id] = plan_identify(dataset, spec, self.settings.models_dir)
        return self._identify_plans[job.id]

    def _train_config(self, spec: TrainJob):
        return train_config(spec.dataset_id, spec.training, self.settings.datasets_dir, self.settings.models_dir)

    def _update_progress(self, job: JobRow) -> None:
        if job.kind == "train":
            self._update_epochs(job)
            return
        robots = min(max(self._tally(job.id).robots_done, self._board_count(job.id) or 0), job.robots_total)
        if robots == job.robots_done:
            return  # the rate is robots over time at the last robot; no write until the next
        elapsed = (utcnow() - _aware(job.started_at)).total_seconds()
        self.store.set_job(job.id, robots_done=robots, robots_per_s=robots / elapsed if elapsed > 0 else None)

    def _update_epochs(self, job: JobRow) -> None:
        epochs = self._board_count(job.id)
        if epochs is not None and epochs != job.epochs_done:
            self.store.set_job(job.id, epochs_done=epochs)

    def _board_count(self, job_id: str) -> int | None:
        """What the job's running tasks last reported (robots, or a train task's epochs);
        None when the job has no board or it did not answer in time."""
        if job_id not in self._boards:
            return None
        try:
            return ray.get(self._boards[job_id].robots_done.remote(), timeout=2)
        except ray.exceptions.GetTimeoutError:
            return None

    # --- endings ------------------------------------------------------------------------

    def _finish_if_complete(self, job: JobRow) -> None:
        """Reads the job's shard rows once: when its tally says they are all done."""
        if not job.shards_total or self._tally(job.id).shards_done < job.shards_total:
            return
        shards = self.store.shards(job.id)
        if any(s.state != "done" for s in shards):  # the tally drifted (it should not): count again
            del self._tallies[job.id]
            return
        try:
            result = self._finalize(job, shards)
        except Exception as error:  # e.g. a full disk: the shards stay, a retry commits them
            log.exception("job %s could not be finalised", job.id)
            self._end(
                job,
                JobState.FAILED,
                error=f"finishing failed, every shard is done and kept ({_retry_hint(job)}): {self._public(error)}",
            )
            return
        self._end(job, JobState.SUCCEEDED, result=result)

    def _finalize(self, job: JobRow, shards: list[ShardRow]) -> dict[str, Any]:
        spec = SPECS[job.kind].model_validate(job.spec)
        if isinstance(spec, TrainJob):
            return shards[0].result
        if isinstance(spec, SampleJob):
            return self._write_samples(job, [sampled_from_json(s.result) for s in shards])
        if isinstance(spec, IdentifyJob):
            return finalize_identify(
                self.settings.home, results_root(self.settings, job.id), spec, [s.result for s in shards]
            )
        results = [result_from_json(s.result) for s in shards]
        if isinstance(spec, RolloutJob):
            sample = SampleJob.model_validate(self.store.get(spec.sample_job).spec)
            generation = GenerateSpec(
                robots=sample.robots, seed=sample.seed, shard_size=sample.shard_size, babbling=spec.babbling
            )
        else:
            generation = spec.generation()
        info = commit(generation, str(dataset_root(self.settings, job.dataset_id)), job.dataset_id, results)
        return {
            "dataset_id": info.dataset_id,
            "robots": info.counts.robots,
            "trials": info.counts.trials,
            "rejected": info.counts.rejected,
            "dropped_for_falls": info.counts.dropped_for_falls,
            "bytes": sum(s.bytes for s in info.shards),
            "nodes": sorted({r.node_id for r in results}),
        }

    def _write_samples(self, job: JobRow, sampled) -> dict[str, Any]:
        path = self.settings.samples_dir / f"{job.id}.jsonl"
        path.parent.mkdir(parents=True, exist_ok=True)
        rejected: dict[str, int] = {}
        lines = []
        for shard in sampled:
            for reason, n in shard.rejected.items():
                rejected[reason] = rejected.get(reason, 0) + n
            for _, r in shard.robots:
                lines.append(json.dumps({"code": str(r.code), "rest_posture_rad": r.posture.angles}))
        write_atomic(path, ("\n".join(lines) + "\n").encode())
        return {"robots": len(lines), "rejected": rejected, "robots_file": str(path.relative_to(self.settings.home))}

    def _cancel(self, job: JobRow) -> None:
        self._stop_shards(job.id)
        discard_output(self.store, self.settings, job)
        self._end(job, JobState.CANCELLED)

    def _stop_shards(self, job_id: str) -> None:
        """Cancel the job's shards still running and wait (briefly) until they are gone, so
        that no worker writes into a folder about to be deleted."""
        refs = [ref for ref, running in self._inflight.items() if running.job_id == job_id]
        for ref in refs:
            ray.cancel(ref, force=True, recursive=True)
            del self._inflight[ref]
        if refs:
            ray.wait(refs, num_returns=len(refs), timeout=CANCEL_WAIT_S)

    def _end(self, job: JobRow, state: JobState, **values: Any) -> None:
        self._stop_shards(job.id)
        self._identify_plans.pop(job.id, None)
        self._tallies.pop(job.id, None)
        board = self._boards.pop(job.id, None)
        if board is not None:
            ray.kill(board)
        self.store.end(job.id, state, **values)


def _retry_hint(job: JobRow) -> str:
    return f"POST /v1/jobs/{job.id}/retry runs what is left"


def discard_output(store: JobStore, settings: Settings, job: JobRow) -> None:
    """Delete what a cancelled job wrote and never committed, before its dataset id is
    freed (so no new owner's files are deleted). The dataset folder goes only while this
    job owns the id and holds no meta/info.json: never a dataset another job committed."""
    if job.dataset_id is not None:
        owner = store.dataset_owner(job.dataset_id)
        root = dataset_root(settings, job.dataset_id)
        if owner is not None and owner.id == job.id and not DatasetLayout.at(root).is_committed():
            shutil.rmtree(root, ignore_errors=True)
    if job.kind == "identify":
        shutil.rmtree(results_root(settings, job.id), ignore_errors=True)  # partial results


def _aware(moment: datetime) -> datetime:
    """SQLite hands datetimes back naive; they were stored as UTC."""
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)
