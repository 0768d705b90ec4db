"""Job contracts of the coordinator: what can be submitted, and what a job looks like.

A job spec is discriminated by `kind`. Unknown fields are errors, so a misspelt setting is
refused with a 422 naming it instead of being silently ignored.
"""

from __future__ import annotations

import enum
from datetime import datetime
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field

from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.generation import DEFAULT_SHARD_SIZE, MAX_ROBOTS_PER_JOB, MAX_SHARD_SIZE, GenerateSpec

DATASET_ID_REGEX = r"^[a-z0-9][a-z0-9._-]{0,63}$"


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SampleJob(_Spec):
    """Draw robots that stand (codes with rest postures); no babbling."""

    kind: Literal["sample"]
    robots: int = Field(ge=1, le=MAX_ROBOTS_PER_JOB)
    seed: int = Field(0, ge=0)
    shard_size: int = Field(DEFAULT_SHARD_SIZE, ge=1, le=MAX_SHARD_SIZE)


class RolloutJob(_Spec):
    """Babble the robots a finished sample job drew, into a dataset."""

    kind: Literal["rollout"]
    sample_job: str = Field(description="id of a succeeded sample job")
    babbling: BabblingSettings = Field(default_factory=BabblingSettings)
    dataset_id: str | None = Field(None, pattern=DATASET_ID_REGEX)


class GenerateJob(_Spec):
    """Sample and babble in one job: the usual way to make a dataset."""

    kind: Literal["generate"]
    robots: int = Field(ge=1, le=MAX_ROBOTS_PER_JOB)
    seed: int = Field(0, ge=0)
    shard_size: int = Field(DEFAULT_SHARD_SIZE, ge=1, le=MAX_SHARD_SIZE)
    babbling: BabblingSettings = Field(default_factory=BabblingSettings)
    dataset_id: str | None = Field(None, pattern=DATASET_ID_REGEX)

    def generation(self) -> GenerateSpec:
        return GenerateSpec(robots=self.robots, seed=self.seed, shard_size=self.shard_size, babbling=self.babbling)


class TrainJob(_Spec):
    """Fit a classifier on a dataset of this server and register it. `training` holds the
    trainer's options (architecture, epochs, width, workers, ...); the server checks them
    against the trainer's config when the job is submitted."""

    kind: Literal["train"]
    dataset_id: str = Field(pattern=DATASET_ID_REGEX)
    training: dict[str, Any] = Field(default_factory=dict, examples=[{"architecture": "om", "epochs": 30}])


JobSpec = Annotated[Union[SampleJob, RolloutJob, GenerateJob, TrainJob], Field(discriminator="kind")]


class JobState(str, enum.Enum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def finished(self) -> bool:
        return self in (JobState.SUCCEEDED, JobState.FAILED, JobState.CANCELLED)


class JobProgress(BaseModel):
    shards_done: int = 0
    shards_total: int = 0
    robots_done: int = 0
    robots_total: int = 0
    robots_per_s: float | None = None
    eta_s: float | None = None
    epochs_done: int = 0  # train jobs
    epochs_total: int = 0


class JobView(BaseModel):
    """A job as the API shows it."""

    id: str
    kind: str
    state: JobState
    spec: dict[str, Any]
    progress: JobProgress
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    error: str | None = None
    result: dict[str, Any] | None = None


class JobPage(BaseModel):
    jobs: list[JobView]
    next_cursor: str | None = None
