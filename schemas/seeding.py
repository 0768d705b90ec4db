"""Deterministic random streams keyed by where a draw happens, not by who does it.

Every draw derives from (job seed, purpose, indices...), so a job gives the same data
whatever the number of workers or the order they run in. The purpose tag keeps the
streams of different kinds of draw apart.
"""

from __future__ import annotations

import enum

import numpy as np


class Purpose(enum.IntEnum):
    SAMPLING = 1  # keys: stream (the shard index), draw
    BABBLING = 2  # keys: stream, draw (where the robot was drawn), trial attempt
    SPLIT = 3  # keys: none
    TRAINING = 4  # keys: epoch, worker rank (the epoch's batch shuffle and torch seed)
    WORLD = 5  # keys: stream, draw (a robot's randomised dynamics)
    SENSORS = 6  # the artefacts a sensor model adds to a recording. keys: stream, draw, trial (a robot
    # babbled in a changed world), or robot_index, trial (a dataset's trial as it is read)


def rng_for(seed: int, purpose: Purpose, *keys: int) -> np.random.Generator:
    """An independent generator for one (seed, purpose, key...) address."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(purpose), *map(int, keys)]))
