"""Train / validation / test split by robot, drawn from a seed.

The unit is the configuration code, not the row or the robot_index: every trial of a
robot, and of any second robot that happens to share its code (at 200k robots of an
89.6M-member family about 200 codes repeat), lands in one split, so held-out robots are
truly unseen. The draw depends only on (seed, the set of codes), never on shard order.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from morphid.schemas.seeding import Purpose, rng_for

SPLIT_NAMES = ("train", "val", "test")


@dataclass(frozen=True)
class RobotSplit:
    """Disjoint sets of codes; `test` is what evaluation calls held out."""

    seed: int
    train: frozenset[str]
    val: frozenset[str]
    test: frozenset[str]

    def of(self, name: str) -> frozenset[str]:
        if name not in SPLIT_NAMES:
            raise ValueError(f"split must be one of {SPLIT_NAMES}, got {name!r}")
        return getattr(self, name)

    def to_dict(self) -> dict[str, list[str]]:
        return {name: sorted(self.of(name)) for name in SPLIT_NAMES}

    @classmethod
    def from_dict(cls, seed: int, splits: dict[str, list[str]]) -> RobotSplit:
        return cls(seed, *(frozenset(splits[name]) for name in SPLIT_NAMES))


def split_robots(codes: Iterable[str], seed: int, test_fraction: float, val_fraction: float) -> RobotSplit:
    """Shuffle the distinct codes with the seed's SPLIT stream; the first test_fraction are
    held out, val_fraction of the rest validate, the remainder train. Each split gets at
    least one code, so at least 3 distinct codes are needed."""
    distinct = np.array(sorted(set(codes)), dtype=object)
    if len(distinct) < len(SPLIT_NAMES):
        raise ValueError(f"a split needs at least {len(SPLIT_NAMES)} distinct robots, the dataset has {len(distinct)}")
    order = distinct[rng_for(seed, Purpose.SPLIT).permutation(len(distinct))]
    n_test = _at_least_one(len(order) * test_fraction)
    n_val = _at_least_one((len(order) - n_test) * val_fraction)
    if n_test + n_val >= len(order):
        raise ValueError(
            f"{len(order)} robots are too few for test_fraction {test_fraction} and val_fraction {val_fraction}"
        )
    test, val, train = np.split(order, [n_test, n_test + n_val])
    return RobotSplit(seed, frozenset(train), frozenset(val), frozenset(test))


def held_out(codes: Iterable[str], split: RobotSplit) -> frozenset[str]:
    """The codes a model with this split never trained or validated on: its test split on
    its own dataset, every unseen robot on another dataset."""
    return frozenset(codes) - split.train - split.val


def _at_least_one(value: float) -> int:
    return max(1, round(value))
