"""Progress from inside running tasks, for progress bars and the job API.

Rollout tasks report how many robots their shard has done (a train task, its epochs); a
retried shard reports from zero again, so the board keeps each shard's latest count
rather than a running sum.
"""

from __future__ import annotations

import ray


@ray.remote(num_cpus=0)
class ProgressBoard:
    def __init__(self) -> None:
        self._robots: dict[int, int] = {}
        self._total = 0  # sum of _robots, kept so a poll costs the same at 10 shards or 10,000

    def report(self, shard: int, robots_done: int) -> None:
        self._total += robots_done - self._robots.get(shard, 0)
        self._robots[shard] = robots_done

    def robots_done(self) -> int:
        return self._total
