"""Drawing robots that stand: uniform codes, each put through the validity filter.

Draw i of stream s uses rng_for(seed, SAMPLING, s, i), and is judged in its world
(schemas.world.robot_dynamics: the spec's, or one drawn from the job's ranges at (s, i)),
so the robots a stream yields depend only on (seed, s, the ranges), never on who runs it
or how often it is retried.
"""

from __future__ import annotations

import collections
import itertools
from collections.abc import Iterator

from morphid.schemas.morphology import sample_code
from morphid.schemas.seeding import Purpose, rng_for
from morphid.schemas.world import DynamicsRanges, robot_dynamics
from morphid.workers.posture import FilterResult, find_rest_posture
from morphid.workers.sim import PhysicsSession


def filtered_draws(
    session: PhysicsSession, seed: int, stream: int = 0, start: int = 0, world: DynamicsRanges | None = None
) -> Iterator[tuple[int, FilterResult]]:
    """Endless (draw index, filter verdict) for uniformly drawn codes, accepted or not."""
    for draw in itertools.count(start):
        rng = rng_for(seed, Purpose.SAMPLING, stream, draw)
        dynamics = robot_dynamics(world, seed, stream, draw)
        yield draw, find_rest_posture(session, sample_code(rng), rng, dynamics=dynamics)


def accepted_draws(
    session: PhysicsSession,
    seed: int,
    rejected: collections.Counter,
    stream: int = 0,
    start: int = 0,
    world: DynamicsRanges | None = None,
) -> Iterator[tuple[int, FilterResult]]:
    """The accepted draws of a stream; each rejection is counted by reason in `rejected`."""
    for draw, result in filtered_draws(session, seed, stream, start, world):
        if result.accepted:
            yield draw, result
        else:
            rejected[result.reason] += 1


def take_accepted(
    session: PhysicsSession, n: int, seed: int, stream: int = 0, world: DynamicsRanges | None = None
) -> tuple[list[tuple[int, FilterResult]], collections.Counter]:
    """The first n accepted draws of a stream, and the rejections met on the way."""
    rejected: collections.Counter = collections.Counter()
    return list(itertools.islice(accepted_draws(session, seed, rejected, stream, world=world), n)), rejected
