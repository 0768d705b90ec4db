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

    def report(self, shard: int, robots_done: int) -> None:
        self._robots[shard] = robots_done

    def robots_done(self) -> int:
        return sum(self._robots.values())
