"""What a dataset-generation job asks for, and how it is cut into shards."""

from __future__ import annotations

from dataclasses import dataclass

from morphid.schemas.babbling import BabblingSettings
from pydantic import BaseModel, ConfigDict, Field

MAX_ROBOTS_PER_JOB = 1_000_000
MAX_SHARD_SIZE = 10_000
DEFAULT_SHARD_SIZE = 25


class GenerateSpec(BaseModel):
    """N robots that stand, babbled and written as shards. Unknown fields are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    robots: int = Field(ge=1, le=MAX_ROBOTS_PER_JOB, description="robots in the dataset")
    seed: int = Field(0, ge=0, description="every random draw of the job derives from it")
    shard_size: int = Field(DEFAULT_SHARD_SIZE, ge=1, le=MAX_SHARD_SIZE, description="robots per shard")
    babbling: BabblingSettings = Field(default_factory=BabblingSettings)


@dataclass(frozen=True)
class ShardPlan:
    """Shard `index` holds robots first_robot .. first_robot + robots - 1, drawn from
    sampling stream `index`."""

    index: int
    first_robot: int
    robots: int


def plan_shards(spec: GenerateSpec) -> list[ShardPlan]:
    return [
        ShardPlan(k, first, min(spec.shard_size, spec.robots - first))
        for k, first in enumerate(range(0, spec.robots, spec.shard_size))
    ]
