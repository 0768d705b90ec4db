"""meta/info.json: what a committed dataset declares about itself (DatasetInfo), its counts
and its shard list, and the `features` listing of its columns that follows from the format.

What the shards hold is schemas.dataset_format's; where the files are schemas.dataset_layout's.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

import pyarrow as pa
from morphid.schemas.constants import DEFAULT_STEPS
from morphid.schemas.dataset_features import Feature, column_description, world_column_description
from morphid.schemas.dataset_format import (
    FORMAT_VERSION,
    WORLD_COLUMNS,
    field_shape,
    robots_schema,
    trial_schema,
    validate_dataset_id,
    validate_shard_name,
)
from morphid.schemas.dataset_legacy import LEGACY_FORMAT_VERSIONS
from morphid.schemas.generation import GenerateSpec
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

READABLE_FORMAT_VERSIONS = (*LEGACY_FORMAT_VERSIONS, FORMAT_VERSION)
SHA256_PATTERN = r"^[0-9a-f]{64}$"


def trial_features_listing(steps: int = DEFAULT_STEPS) -> dict[str, Feature]:
    """meta/info.json's `features`: every column of trial_schema(steps) with its dtype,
    shape, unit and dimension names, the way LeRobot's info.json describes its columns."""
    return {
        field.name: Feature(
            dtype=_dtype_name(field.type.value_type if field_shape(field) else field.type),
            shape=list(field_shape(field)),
            **column_description(field.name),
        )
        for field in trial_schema(steps)
    }


def _dtype_name(value_type: pa.DataType) -> str:
    return "string" if pa.types.is_string(value_type) else value_type.to_pandas_dtype().__name__


def robot_world_features() -> dict[str, Feature]:
    """meta/info.json's `robot_features` of a randomised dataset: robots.parquet's world columns."""
    schema = robots_schema(randomised=True)
    return {
        name: Feature(dtype="float64", shape=list(field_shape(schema.field(name))), **world_column_description(name))
        for name in WORLD_COLUMNS
    }


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class DatasetCounts(_Model):
    robots: int = Field(ge=0)  # in the dataset (rows of meta/robots.parquet)
    trials: int = Field(ge=0)  # rows over all shards
    rejected: dict[str, int] = Field(default_factory=dict)  # configurations, by filter reason
    dropped_for_falls: int = Field(0, ge=0)  # accepted robots that kept falling in babbling


class ShardInfo(_Model):
    name: str  # file name inside data/
    rows: int = Field(ge=0)
    robots: int = Field(ge=0)
    sha256: str = Field(pattern=SHA256_PATTERN)
    bytes: int = Field(ge=0)

    @field_validator("name")
    @classmethod
    def _name(cls, name: str) -> str:
        return validate_shard_name(name)


class DatasetInfo(_Model):
    """meta/info.json. Written last at commit: a dataset exists once this file does."""

    format_version: int = FORMAT_VERSION
    generator_version: str
    created_at: datetime
    dataset_id: str
    physics: dict[str, Any]
    generation: GenerateSpec  # the job as submitted: robots, seed, shard size, babbling
    counts: DatasetCounts
    shards: list[ShardInfo] = Field(default_factory=list)
    splits: dict[str, list[int]] = Field(default_factory=dict)  # name -> robot_index; trainer's
    features: dict[str, Feature] = Field(default_factory=dict)  # column -> what it holds; from format 4
    robot_features: dict[str, Feature] = Field(default_factory=dict)  # robots.parquet's world columns, if randomised

    @field_validator("dataset_id")
    @classmethod
    def _dataset_id(cls, dataset_id: str) -> str:
        return validate_dataset_id(dataset_id)

    @field_validator("format_version")
    @classmethod
    def _format_version(cls, version: int) -> int:
        if version not in READABLE_FORMAT_VERSIONS:
            raise ValueError(f"format_version {version} is not one this morphid reads {READABLE_FORMAT_VERSIONS}")
        return version

    @model_validator(mode="after")
    def _describe_features(self) -> DatasetInfo:
        """A format 4 dataset's shards hold trial_schema's columns, so their listing follows
        from the babbling settings; an older info.json has none and keeps none."""
        if self.format_version == FORMAT_VERSION and not self.features:
            self.features = trial_features_listing(self.generation.babbling.steps)
        if self.generation.randomised and not self.robot_features:
            self.robot_features = robot_world_features()
        return self

    @model_validator(mode="after")
    def _unique_shards(self) -> DatasetInfo:
        names = [s.name for s in self.shards]
        if len(set(names)) != len(names):
            raise ValueError(f"shard names must be unique, got {names}")
        return self
