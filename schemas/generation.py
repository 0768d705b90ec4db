"""What a dataset-generation job asks for, and how it is cut into shards.

The specs are built from parts, each declaring its fields once: `SamplingSpec` (how many
robots, the seed, robots per shard), `BabblingPart` (how each robot is babbled) and
`WorldPart` (the world each robot is babbled in). A job kind's spec (schemas/jobs.py) is
these parts plus its `kind`.
"""

from __future__ import annotations

from dataclasses import dataclass

from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.world import DynamicsRanges
from pydantic import BaseModel, ConfigDict, Field

MAX_ROBOTS_PER_JOB = 1_000_000
MAX_SHARD_SIZE = 10_000
DEFAULT_SHARD_SIZE = 25


class Spec(BaseModel):
    """Every spec and spec part: unknown fields are errors, so a misspelt setting is
    refused naming it instead of being silently ignored."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class SamplingSpec(Spec):
    """Which robots a job draws: shard k holds robots k*shard_size onwards, drawn from
    sampling stream k, so the same fields give the same robots."""

    robots: int = Field(ge=1, le=MAX_ROBOTS_PER_JOB, description="robots in the dataset")
    seed: int = Field(0, ge=0, description="every random draw of the job derives from it")
    shard_size: int = Field(DEFAULT_SHARD_SIZE, ge=1, le=MAX_SHARD_SIZE, description="robots per shard")


class BabblingPart(Spec):
    babbling: BabblingSettings = Field(default_factory=BabblingSettings)


class WorldPart(Spec):
    world: DynamicsRanges | None = Field(
        None,
        description="randomised physics: each robot draws its friction, link masses and motors from these ranges "
        "(factors on the spec's values), from the job seed and where it was drawn; none (JSON null): the spec's "
        "fixed world for every robot",
    )

    @property
    def randomised(self) -> bool:
        """Whether each robot has a world of its own (stored in meta/robots.parquet)."""
        return self.world is not None


class GenerateSpec(WorldPart, BabblingPart, SamplingSpec):
    """N robots that stand, babbled and written as shards: what a dataset records it was made with."""


@dataclass(frozen=True)
class ShardPlan:
    """Shard `index` holds robots first_robot .. first_robot + robots - 1, drawn from
    sampling stream `index`."""

    index: int
    first_robot: int
    robots: int


def plan_shards(spec: SamplingSpec) -> list[ShardPlan]:
    return [
        ShardPlan(k, first, min(spec.shard_size, spec.robots - first))
        for k, first in enumerate(range(0, spec.robots, spec.shard_size))
    ]
