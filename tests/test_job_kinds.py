"""A job kind is one handler plus its spec: a kind that exists only in this test, put in
the registry, runs through the real dispatcher (real store on SQLite, real local Ray)
with no other change anywhere."""

from __future__ import annotations

import time
from typing import Any, Literal

import pytest
import ray
from morphid.schemas.generation import ShardPlan, Spec
from morphid.schemas.jobs import JobState
from morphid.services.dispatcher import Dispatcher
from morphid.services.jobs import HANDLERS
from morphid.services.jobs.base import JobHandler, JobRun, Plan
from morphid.services.settings import Settings
from morphid.services.store import JobStore
from pydantic import Field

DEADLINE_S = 120.0


class SquaresJob(Spec):
    kind: Literal["squares"]
    numbers: int = Field(ge=1)
    fail_first: int | None = Field(None, description="this number's task raises on its first attempt")


@ray.remote(num_cpus=0, max_retries=0)
def square(number: int, fail: bool) -> dict[str, int]:
    if fail:
        raise ValueError(f"{number} fails once")
    return {"number": number, "square": number * number}


class SquaresHandler(JobHandler[SquaresJob]):
    """One shard a number; the result is the sum of their squares."""

    spec = SquaresJob

    def __init__(self) -> None:
        self.attempts: dict[int, int] = {}
        self.plans = 0

    def plan(self, run: JobRun[SquaresJob]) -> Plan:
        self.plans += 1
        return Plan([ShardPlan(k, k, 1) for k in range(run.spec.numbers)], run.spec.numbers)

    def task(self, run: JobRun[SquaresJob], shard: ShardPlan) -> ray.ObjectRef:
        self.attempts[shard.index] = self.attempts.get(shard.index, 0) + 1
        fail = shard.index == run.spec.fail_first and self.attempts[shard.index] == 1
        return square.remote(shard.index, fail)

    def finalize(self, run: JobRun[SquaresJob], results: list[dict[str, Any]]) -> dict[str, Any]:
        return {"numbers": [r["number"] for r in results], "sum": sum(r["square"] for r in results)}


@pytest.fixture
def squares(monkeypatch) -> SquaresHandler:
    handler = SquaresHandler()
    monkeypatch.setitem(HANDLERS, handler.kind, handler)
    return handler


def _run_to_the_end(store: JobStore, settings: Settings, job_id: str):
    dispatcher = Dispatcher(store, settings)
    deadline = time.monotonic() + DEADLINE_S
    while not JobState(store.get(job_id).state).finished:
        assert time.monotonic() < deadline, f"job still {store.get(job_id).state}"
        dispatcher.tick()
    return store.get(job_id)


def test_a_kind_registered_from_outside_runs_end_to_end(ray_local, tmp_path, squares) -> None:
    settings = Settings(home=tmp_path, max_shards_in_flight=2, dispatch_interval_s=0.05)
    store = JobStore(settings.db_url)
    job, _ = store.submit("squares", {"kind": "squares", "numbers": 4, "fail_first": 2}, None, None)
    done = _run_to_the_end(store, settings, job.id)
    assert done.state == "succeeded", done.error
    assert done.result == {"numbers": [0, 1, 2, 3], "sum": 0 + 1 + 4 + 9}
    assert (done.shards_done, done.shards_total, done.robots_done, done.robots_total) == (4, 4, 4, 4)
    assert squares.attempts == {0: 1, 1: 1, 2: 2, 3: 1}  # the failed shard alone ran again
    assert squares.plans == 1  # the spec parsed and the plan made once for the whole job
    assert done.dataset_id is None  # the kind writes no dataset, so it owns no id


def test_a_kind_that_cannot_be_planned_fails_naming_why(ray_local, tmp_path, squares, monkeypatch) -> None:
    def refuse(run: JobRun[SquaresJob]) -> Plan:
        raise ValueError("no numbers today")

    monkeypatch.setattr(squares, "plan", refuse)
    settings = Settings(home=tmp_path, dispatch_interval_s=0.05)
    store = JobStore(settings.db_url)
    job, _ = store.submit("squares", {"kind": "squares", "numbers": 2}, None, None)
    done = _run_to_the_end(store, settings, job.id)
    assert done.state == "failed" and "no numbers today" in done.error
