"""Deterministic random streams keyed by where a draw happens, not by who does it.

Every draw derives from (job seed, shard index, robot index, trial index, ...), so a job
gives the same data whatever the number of workers or the order they run in.
"""

from __future__ import annotations

import numpy as np


def rng_for(seed: int, *keys: int) -> np.random.Generator:
    """An independent generator for one (seed, key...) address."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), *map(int, keys)]))
