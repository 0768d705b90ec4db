"""Job contracts of the coordinator: what can be submitted, and what a job looks like.

A job spec is discriminated by `kind`. Unknown fields are errors, so a misspelt setting is
refused with a 422 naming it instead of being silently ignored.
"""

from __future__ import annotations

import enum
from datetime import datetime
from typing import Annotated, Any, Literal

from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.dataset_format import DatasetId
from morphid.schemas.generation import DEFAULT_SHARD_SIZE, MAX_ROBOTS_PER_JOB, MAX_SHARD_SIZE, GenerateSpec
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import InvalidCodeError, RobotCode
from morphid.schemas.training import TrainingOptions
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

JOB_ID_REGEX = r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$"  # a uuid, as the store makes them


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
    sample_job: str = Field(pattern=JOB_ID_REGEX, description="id of a succeeded sample job")
    babbling: BabblingSettings = Field(default_factory=BabblingSettings)
    dataset_id: DatasetId | None = None


class GenerateJob(_Spec):
    """Sample and babble in one job: the usual way to make a dataset."""

    kind: Literal["generate"]
    robots: int = Field(ge=1, le=MAX_ROBOTS_PER_JOB)
    seed: int = Field(0, ge=0)
    shard_size: int = Field(DEFAULT_SHARD_SIZE, ge=1, le=MAX_SHARD_SIZE)
    babbling: BabblingSettings = Field(default_factory=BabblingSettings)
    dataset_id: DatasetId | None = None

    def generation(self) -> GenerateSpec:
        return GenerateSpec(robots=self.robots, seed=self.seed, shard_size=self.shard_size, babbling=self.babbling)


class TrainJob(_Spec):
    """Fit a classifier on a dataset of this server and register it."""

    kind: Literal["train"]
    dataset_id: DatasetId
    training: TrainingOptions = Field(default_factory=TrainingOptions, examples=[{"architecture": "om", "epochs": 30}])


class IdentifyJob(_Spec):
    """Identify a committed dataset's robots with no trained model (kinematic ranking, then
    physics replays that certify), one Ray task per dataset shard. Writes each robot's
    result and the paper's metrics of identified against true codes."""

    kind: Literal["identify"]
    dataset_id: DatasetId
    robots: list[str] | None = Field(
        None,
        min_length=1,
        max_length=MAX_ROBOTS_PER_JOB,
        description="codes of the dataset's robots to identify; default: all of them",
    )
    max_robots: int | None = Field(
        None, ge=1, le=MAX_ROBOTS_PER_JOB, description="only the first N (by robot index) of those"
    )
    trials_per_robot: int | None = Field(
        None, ge=1, le=1000, description="the first K recorded trials of each robot; default: all"
    )
    model: str | None = Field(None, description="a registered model whose head probabilities order the candidates")
    version: int | None = Field(None, ge=1, description="of `model`; default: its latest when the job starts")
    identify: IdentifySettings = Field(default_factory=IdentifySettings)

    @field_validator("robots")
    @classmethod
    def _codes(cls, codes: list[str] | None) -> list[str] | None:
        """Each a code of the family, written canonically; repeats are dropped."""
        if codes is None:
            return None
        out: list[str] = []
        for i, text in enumerate(codes):
            try:
                code = str(RobotCode.parse(text))
            except InvalidCodeError as e:
                raise ValueError(f"robots[{i}] {text!r} is not a code of the family: {e}") from None
            if code not in out:
                out.append(code)
        return out

    @model_validator(mode="after")
    def _version_needs_model(self) -> IdentifyJob:
        if self.version is not None and self.model is None:
            raise ValueError("version is given without a model")
        return self


JobSpec = Annotated[SampleJob | RolloutJob | GenerateJob | TrainJob | IdentifyJob, Field(discriminator="kind")]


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
