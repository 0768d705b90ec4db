"""What a dispatcher tick reads: queued shards from where it stopped, done counts from the
database or a running total, never every shard row of a job (a 160k-robot job has
thousands; bench/scale.py measures the ticks)."""

from __future__ import annotations

from pathlib import Path

from morphid.services.store import JobStore
from morphid.workers.progress import ProgressBoard


def planned_job(tmp_path: Path, shards: int) -> tuple[JobStore, str]:
    store = JobStore(f"sqlite:///{tmp_path / 'jobs.db'}")
    job, _ = store.submit("generate", {"kind": "generate", "robots": 3 * shards}, None, None)
    store.add_shards(job.id, [(k, 3 * k, 3) for k in range(shards)], 3 * shards)
    return store, job.id


def test_queued_shards_start_where_asked_and_skip_running_and_done(tmp_path: Path) -> None:
    store, job = planned_job(tmp_path, 6)
    store.set_shard(job, 0, state="done")
    store.set_shard(job, 1, state="running")
    assert [s.index for s in store.queued_shards(job, 2)] == [2, 3]
    assert [s.index for s in store.queued_shards(job, 10, from_index=4)] == [4, 5]
    store.set_shard(job, 1, state="queued")  # a failed shard back in the queue
    assert [s.index for s in store.queued_shards(job, 1)] == [1]
    assert store.queued_shards(job, 5, from_index=6) == []


def test_done_tally_counts_shards_and_robots_of_done_shards_only(tmp_path: Path) -> None:
    store, job = planned_job(tmp_path, 4)
    assert store.done_tally(job) == (0, 0)
    store.set_shard(job, 1, state="done")
    store.set_shard(job, 3, state="done")
    store.set_shard(job, 2, state="running")
    assert store.done_tally(job) == (2, 6)
    assert store.shard(job, 3).state == "done" and store.shard(job, 9) is None


def test_the_progress_board_counts_a_retried_shard_once(ray_local) -> None:
    board = ProgressBoard.remote()
    for shard, robots in ((0, 5), (1, 2), (1, 0), (1, 4), (0, 6)):  # shard 1 retried from zero
        board.report.remote(shard, robots)
    assert ray_local.get(board.robots_done.remote()) == 10
    ray_local.kill(board)
