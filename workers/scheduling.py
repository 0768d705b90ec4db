"""The one scheduling core: Ray tasks in flight, at most a limit at a time, and what a
job's progress reads. The coordinator's dispatcher (many jobs, state in the database)
and `run_generation` (one job, in this process) both drive it.

The limit keeps a large job from flooding Ray's scheduler with thousands of tasks; by
default it is the CPUs Ray has, read again on every call so that a node joining the
cluster gets work.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Generic, TypeVar

import ray

T = TypeVar("T")


def shard_limit(max_in_flight: int | None = None) -> int:
    return max_in_flight or max(1, int(ray.cluster_resources().get("CPU", 1)))


class ShardPool(Generic[T]):
    """Object refs in flight, each with what its owner needs to know of it (`T`)."""

    def __init__(self, max_in_flight: int | None = None) -> None:
        self.max_in_flight = max_in_flight
        self._running: dict[ray.ObjectRef, T] = {}

    def __len__(self) -> int:
        return len(self._running)

    def __iter__(self) -> Iterator[T]:
        return iter(list(self._running.values()))

    def free(self) -> int:
        return max(0, shard_limit(self.max_in_flight) - len(self._running))

    def add(self, ref: ray.ObjectRef, tag: T) -> None:
        self._running[ref] = tag

    def finished(self, timeout_s: float) -> list[tuple[T, ray.ObjectRef]]:
        """Every task finished once the first one has, waiting at most `timeout_s` (and
        sleeping as long when nothing is in flight, so a polling loop does not spin)."""
        if not self._running:
            time.sleep(timeout_s)
            return []
        refs = list(self._running)
        first, _ = ray.wait(refs, num_returns=1, timeout=timeout_s)
        done = ray.wait(refs, num_returns=len(refs), timeout=0)[0] if first else []
        return [(self._running.pop(ref), ref) for ref in done]

    def cancel(self, which: Callable[[T], bool], wait_s: float) -> None:
        """Cancel the tasks `which` picks and wait (at most `wait_s`) until they are gone,
        so that none writes into a folder about to be deleted."""
        refs = [ref for ref, tag in self._running.items() if which(tag)]
        for ref in refs:
            ray.cancel(ref, force=True, recursive=True)
            del self._running[ref]
        if refs:
            ray.wait(refs, num_returns=len(refs), timeout=wait_s)


@dataclass(frozen=True)
class Progress:
    shards_done: int
    shards_total: int
    robots_done: int
    robots_total: int
    elapsed_s: float

    @property
    def robots_per_s(self) -> float:
        return self.robots_done / self.elapsed_s if self.elapsed_s > 0 else 0.0

    @property
    def eta_s(self) -> float | None:
        rate = self.robots_per_s
        return (self.robots_total - self.robots_done) / rate if rate > 0 else None
