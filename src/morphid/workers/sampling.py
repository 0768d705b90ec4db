"""Drawing robots that stand: uniform codes, each put through the validity filter.

Draw i of a stream uses the generator rng_for(seed, stream, i), so the robots a stream
yields depend only on (seed, stream), never on who runs it or how often it is retried.
"""

from __future__ import annotations

from typing import Iterator

from morphid.schemas.morphology import sample_code
from morphid.schemas.seeding import rng_for
from morphid.workers.posture import FilterResult, find_rest_posture
from morphid.workers.sim import PhysicsSession


def filtered_draws(session: PhysicsSession, seed: int, stream: int = 0) -> Iterator[FilterResult]:
    """Endless filter verdicts for uniformly drawn codes, accepted and rejected alike."""
    draw = 0
    while True:
        rng = rng_for(seed, stream, draw)
        yield find_rest_posture(session, sample_code(rng), rng)
        draw += 1


def sample_valid(session: PhysicsSession, n: int, seed: int, stream: int = 0, max_draws: int | None = None) -> tuple[list[FilterResult], list[FilterResult]]:
    """(accepted, rejected) after drawing until n robots are accepted (or max_draws)."""
    accepted: list[FilterResult] = []
    rejected: list[FilterResult] = []
    for result in filtered_draws(session, seed, stream):
        (accepted if result.accepted else rejected).append(result)
        if len(accepted) >= n or (max_draws is not None and len(accepted) + len(rejected) >= max_draws):
            break
    return accepted, rejected
