"""Job contracts of the coordinator: what can be submitted, and what a job looks like.

A job spec is discriminated by `kind` and composed of the parts in schemas/generation.py
and the two below, so no field is declared twice. Each kind has one handler in
services/jobs/, whose registry also builds the union the API accepts.
"""

from __future__ import annotations

import enum
from datetime import datetime
from typing import Any, Literal

from morphid.schemas.dataset_format import DatasetId
from morphid.schemas.generation import (
    MAX_ROBOTS_PER_JOB,
    BabblingPart,
    GenerateSpec,
    SamplingSpec,
    Spec,
    WorldPart,
)
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import InvalidCodeError, RobotCode
from morphid.schemas.training import TrainingOptions
from pydantic import BaseModel, Field, field_validator, model_validator

JOB_ID_REGEX = r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$"  # a uuid, as the store makes them


class WritesDataset(Spec):
    dataset_id: DatasetId | None = Field(None, description="default: '<kind>-<first 8 of the job id>'")


class ReadsDataset(Spec):
    dataset_id: DatasetId


class SampleJob(SamplingSpec):
    """Draw robots that stand (codes with rest postures); no babbling."""

    kind: Literal["sample"]


class RolloutJob(WorldPart, BabblingPart, WritesDataset):
    """Babble the robots a finished sample job drew, into a dataset (in randomised worlds
    when `world` is given; the sample job stood them in the spec's)."""

    kind: Literal["rollout"]
    sample_job: str = Field(pattern=JOB_ID_REGEX, description="id of a succeeded sample job")


class GenerateJob(GenerateSpec, WritesDataset):
    """Sample and babble in one job: the usual way to make a dataset."""

    kind: Literal["generate"]

    def generation(self) -> GenerateSpec:
        return GenerateSpec.model_validate(self.model_dump(include=set(GenerateSpec.model_fields)))


class TrainJob(ReadsDataset):
    """Fit a classifier on a dataset of this server and register it."""

    kind: Literal["train"]
    training: TrainingOptions = Field(default_factory=TrainingOptions, examples=[{"architecture": "om", "epochs": 30}])


class IdentifyJob(ReadsDataset):
    """Identify a committed dataset's robots with no trained model (kinematic ranking, then
    physics replays that certify), one Ray task per dataset shard. Writes each robot's
    result and the paper's metrics of identified against true codes."""

    kind: Literal["identify"]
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
