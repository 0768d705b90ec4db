"""The dataset layout contract: folders, Arrow schemas, Parquet options and meta/info.json.

```
<root>/meta/info.json        DatasetInfo: settings, counts, the shard list (written last)
<root>/meta/robots.parquet   one row per robot (robots_schema)
<root>/meta/stats.json       FeatureStats: per-feature mean/std of the model input
<root>/data/shard-00000.parquet ...  one row per trial (trial_schema)
```
Arrays are FixedSizeList columns whose field metadata holds their shape as JSON (for
example {"shape": "[161, 3]"}), so pandas, DuckDB, Ray Data or plain pyarrow read the
files as they are and can reshape without morphid. Readers trust the shard list in
info.json, never a glob: a shard is part of a dataset only once info.json names it.
"""

from __future__ import annotations

import hashlib
import json
import os
import posixpath
import re
from dataclasses import dataclass
from datetime import datetime
from functools import cached_property
from typing import Annotated, Any

import numpy as np
import pyarrow as pa
import pyarrow.fs as pafs
from morphid.schemas.babbling import NUM_GAIT_PARAMETERS
from morphid.schemas.constants import (
    DEFAULT_STEPS,
    NUM_FEATURES,
    NUM_JOINT_HEADS,
    NUM_JOINTS,
    SUBSTEPS_PER_STEP,
)
from morphid.schemas.features import FEATURE_NAMES, POSITION_DIM, QUATERNION_DIM, trial_features, trial_inputs
from morphid.schemas.generation import GenerateSpec
from morphid.schemas.morphology import Labels, RobotCode
from pydantic import BaseModel, ConfigDict, Field, StringConstraints, field_validator, model_validator

FORMAT_VERSION = 1
META_DIR = "meta"
DATA_DIR = "data"
INFO_PATH = f"{META_DIR}/info.json"
ROBOTS_PATH = f"{META_DIR}/robots.parquet"
STATS_PATH = f"{META_DIR}/stats.json"
SHAPE_KEY = "shape"
# Dataset ids and model names are folder names: a-z, 0-9, '.', '_', '-', no '..' (each dot
# is followed by another character or ends the name). One regex for the API's patterns too.
NAME_REGEX = r"^[a-z0-9](?:\.?[a-z0-9_-])*\.?$"
NAME_MAX_LENGTH = 64  # characters
DATASET_ID_PATTERN = re.compile(NAME_REGEX)  # fullmatch: a trailing "\n" is no match
DatasetId = Annotated[str, StringConstraints(pattern=NAME_REGEX, max_length=NAME_MAX_LENGTH)]
SHARD_NAME_PATTERN = re.compile(r"shard-\d{5,}\.parquet")
SHA256_PATTERN = r"^[0-9a-f]{64}$"
_HASH_CHUNK_BYTES = 1 << 20


class NotADatasetError(FileNotFoundError):
    """The folder has no meta/info.json, so nothing in it is a committed dataset."""


class ShardIntegrityError(ValueError):
    """A shard listed in info.json is missing, or its bytes are not the ones recorded."""


# --- Names and places --------------------------------------------------------------------


def shard_name(index: int) -> str:
    """The file name of shard `index` inside data/."""
    if index < 0:
        raise ValueError(f"shard index must be >= 0, got {index}")
    return f"shard-{index:05d}.parquet"


def shard_path(name: str) -> str:
    """The path of a shard relative to the dataset root; the name is checked first,
    because it may come from an info.json written by someone else."""
    if not SHARD_NAME_PATTERN.fullmatch(name):
        raise ValueError(f"shard name {name!r} must look like {shard_name(0)!r}")
    return f"{DATA_DIR}/{name}"


def validate_dataset_id(dataset_id: str) -> str:
    """The id itself if it is safe as a folder name (datasets/<id>/), else ValueError."""
    if len(dataset_id) > NAME_MAX_LENGTH or not DATASET_ID_PATTERN.fullmatch(dataset_id):
        raise ValueError(
            f"dataset id {dataset_id!r} must be 1-64 characters of a-z, 0-9, '.', '_', '-', "
            "start with a letter or digit and contain no '..'"
        )
    return dataset_id


def resolve_path(location: str | os.PathLike[str]) -> tuple[pafs.FileSystem, str]:
    """The filesystem and path of a dataset root or file given as a local path or a URI."""
    text = os.fspath(location)
    if "://" in text:
        filesystem, path = pafs.FileSystem.from_uri(text)
        return filesystem, path.rstrip("/")
    return pafs.LocalFileSystem(), os.path.abspath(text)


def file_sha256(filesystem: pafs.FileSystem, path: str) -> str:
    """Hex sha256 of a file, streamed so a large shard never sits in memory whole."""
    digest = hashlib.sha256()
    with filesystem.open_input_stream(path) as stream:
        while chunk := stream.read(_HASH_CHUNK_BYTES):
            digest.update(chunk)
    return digest.hexdigest()


def verify_shard(filesystem: pafs.FileSystem, base: str, shard: ShardInfo, *, content: bool = True) -> None:
    """Raise ShardIntegrityError unless the shard file exists with the recorded size and
    sha256; both the committer and the reader call this, so they agree on what 'intact' is.
    Without `content` the size only: for a commit whose writers hashed the bytes they wrote."""
    path = posixpath.join(base, shard_path(shard.name))
    found = filesystem.get_file_info(path)
    if found.type != pafs.FileType.File:
        raise ShardIntegrityError(f"shard {shard.name} is missing: no file at {path}")
    if found.size != shard.bytes:
        raise ShardIntegrityError(f"shard {shard.name} has {found.size} bytes, {shard.bytes} were recorded ({path})")
    if not content:
        return
    actual = file_sha256(filesystem, path)
    if actual != shard.sha256:
        raise ShardIntegrityError(
            f"shard {shard.name} fails sha256 verification: recorded {shard.sha256}, file has "
            f"{actual} ({path} is corrupted or was replaced)"
        )


# --- Arrow schemas -----------------------------------------------------------------------


def _array_field(name: str, value_type: pa.DataType, shape: tuple[int, ...]) -> pa.Field:
    """A FixedSizeList column holding one array of `shape` per row, the shape in metadata.

    The child is named "element" because that is what Parquet's compliant nested type
    writes, so a schema read back from a file equals the one it was written with.
    """
    size = int(np.prod(shape))
    list_type = pa.list_(pa.field("element", value_type, nullable=False), size)
    return pa.field(name, list_type, nullable=False, metadata={SHAPE_KEY: json.dumps(list(shape))})


def trial_schema(steps: int = DEFAULT_STEPS) -> pa.Schema:
    """One row per trial of `steps` gait cycles, T = steps * SUBSTEPS_PER_STEP sub-steps."""
    if steps < 1:
        raise ValueError(f"a trial has at least one gait step, got steps={steps}")
    substeps = steps * SUBSTEPS_PER_STEP
    return pa.schema(
        [
            pa.field("robot_index", pa.int64(), nullable=False),
            pa.field("code", pa.string(), nullable=False),
            pa.field("trial", pa.int16(), nullable=False),
            pa.field("leg_class", pa.int8(), nullable=False),
            pa.field("leg_class_unordered", pa.int8(), nullable=False),
            _array_field("joint_codes", pa.int8(), (NUM_JOINT_HEADS,)),
            _array_field("gait_parameters", pa.float32(), (steps, NUM_GAIT_PARAMETERS)),
            _array_field("targets", pa.float32(), (substeps, NUM_JOINTS)),
            _array_field("base_position", pa.float32(), (substeps + 1, POSITION_DIM)),
            _array_field("base_orientation", pa.float32(), (substeps + 1, QUATERNION_DIM)),
            _array_field("joint_positions", pa.float32(), (substeps + 1, NUM_JOINTS)),
        ]
    )


def robots_schema() -> pa.Schema:
    """meta/robots.parquet: one row per robot in the dataset, robot_index unique (0..N-1 for generate jobs)."""
    return pa.schema(
        [
            pa.field("robot_index", pa.int64(), nullable=False),
            pa.field("code", pa.string(), nullable=False),
            pa.field("leg_class", pa.int8(), nullable=False),
            _array_field("joint_codes", pa.int8(), (NUM_JOINT_HEADS,)),
            _array_field("rest_posture", pa.float32(), (NUM_JOINTS,)),  # rad
            _array_field("rest_base_position", pa.float32(), (POSITION_DIM,)),
            _array_field("rest_base_orientation", pa.float32(), (QUATERNION_DIM,)),
            pa.field("urdf_sha256", pa.string(), nullable=False),
            pa.field("posture_candidates_simulated", pa.int16(), nullable=False),
            pa.field("aborted_trials", pa.int16(), nullable=False),
        ]
    )


def field_shape(field: pa.Field) -> tuple[int, ...]:
    """The per-row shape of a column: () for scalars, the metadata shape for arrays."""
    if not pa.types.is_fixed_size_list(field.type):
        return ()
    if not field.metadata or SHAPE_KEY.encode() not in field.metadata:
        raise ValueError(f"array column {field.name!r} has no {SHAPE_KEY!r} in its field metadata")
    return tuple(json.loads(field.metadata[SHAPE_KEY.encode()]))


def column_array(table: pa.Table, name: str) -> np.ndarray:
    """A column as numpy (rows, *shape), reshaped with the shape its field carries."""
    field = table.schema.field(name)
    column = table.column(name).combine_chunks()
    if pa.types.is_fixed_size_list(field.type):
        column = column.flatten()
    return column.to_numpy(zero_copy_only=False).reshape(table.num_rows, *field_shape(field))


def _raw(table: pa.Table) -> tuple[np.ndarray, ...]:
    return tuple(
        column_array(table, name) for name in ("targets", "base_position", "base_orientation", "joint_positions")
    )


def table_features(table: pa.Table) -> np.ndarray:
    """The spec's features (rows, T, 30) float32 of a table of trials (trial_schema columns)."""
    return trial_features(*_raw(table))


def table_inputs(table: pa.Table) -> np.ndarray:
    """Model inputs (rows, T, 33) float32: the features and the base's absolute pose."""
    return trial_inputs(*_raw(table))


# --- Parquet writer options --------------------------------------------------------------


def parquet_write_options(schema: pa.Schema) -> dict[str, Any]:
    """Keyword arguments for pyarrow.parquet.write_table (spec 7 measured the choice).

    Floats get byte-stream-split and no dictionary; every other column a dictionary
    (codes and indices repeat once per trial). Both options take Parquet leaf paths: a
    FixedSizeList column's values live at "<name>.list.element", and pyarrow silently
    ignores a top-level name for a nested column.
    """
    floats, others = [], []
    for field in schema:
        nested = pa.types.is_fixed_size_list(field.type)
        path = f"{field.name}.list.element" if nested else field.name
        value_type = field.type.value_type if nested else field.type
        (floats if pa.types.is_floating(value_type) else others).append(path)
    return {
        "compression": "zstd",
        "use_dictionary": others,
        "use_byte_stream_split": floats,
        "use_compliant_nested_type": True,
    }


# --- One trial as the workers record it --------------------------------------------------


_RECORDED_ARRAYS = ("gait_parameters", "targets", "base_position", "base_orientation", "joint_positions")


@dataclass(frozen=True)
class TrialRecord:
    """One babbling trial of one robot, as numpy arrays (spec 3.2), before it becomes a row.

    Labels are derived from the code rather than stored beside it, so the two can never
    disagree; the attribute names are the trial_schema column names.
    """

    code: str
    robot_index: int
    trial: int
    gait_parameters: np.ndarray  # (steps, 10)
    targets: np.ndarray  # (T, 12) normalised
    base_position: np.ndarray  # (T+1, 3) m
    base_orientation: np.ndarray  # (T+1, 4) quaternion x y z w
    joint_positions: np.ndarray  # (T+1, 12) rad

    def __post_init__(self) -> None:
        RobotCode.parse(self.code)  # raises InvalidCodeError naming the broken rule
        if np.ndim(self.gait_parameters) != 2 or len(self.gait_parameters) < 1:
            raise ValueError(
                f"trial {self.trial} of {self.code}: gait_parameters must have shape "
                f"(steps, {NUM_GAIT_PARAMETERS}) with steps >= 1, got {np.shape(self.gait_parameters)}"
            )
        schema = trial_schema(self.steps)  # the one place that knows each array's shape
        for name in _RECORDED_ARRAYS:
            shape = field_shape(schema.field(name))
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(
                    f"trial {self.trial} of {self.code}: {name} must have shape {shape}, "
                    f"got {np.shape(getattr(self, name))}"
                )

    @property
    def steps(self) -> int:
        """Gait cycles in the trial; T = steps * SUBSTEPS_PER_STEP."""
        return len(self.gait_parameters)

    @cached_property
    def labels(self) -> Labels:
        return RobotCode.parse(self.code).labels

    @property
    def leg_class(self) -> int:
        return self.labels.leg

    @property
    def leg_class_unordered(self) -> int:
        return self.labels.leg_unordered

    @property
    def joint_codes(self) -> tuple[int, ...]:
        return self.labels.joints


# --- meta/info.json and meta/stats.json --------------------------------------------------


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
        shard_path(name)
        return name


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

    @field_validator("dataset_id")
    @classmethod
    def _dataset_id(cls, dataset_id: str) -> str:
        return validate_dataset_id(dataset_id)

    @field_validator("format_version")
    @classmethod
    def _format_version(cls, version: int) -> int:
        if version != FORMAT_VERSION:
            raise ValueError(f"format_version {version} is not the one this morphid reads ({FORMAT_VERSION})")
        return version

    @model_validator(mode="after")
    def _unique_shards(self) -> DatasetInfo:
        names = [s.name for s in self.shards]
        if len(set(names)) != len(names):
            raise ValueError(f"shard names must be unique, got {names}")
        return self


class FeatureStats(_Model):
    """meta/stats.json: mean and population std of each model-input column over all
    sub-steps of all trials, for normalisation."""

    names: list[str] = Field(default_factory=lambda: list(FEATURE_NAMES))
    count: int = Field(ge=0)  # sub-steps the moments were taken over
    mean: list[float]
    std: list[float]

    @model_validator(mode="after")
    def _lengths(self) -> FeatureStats:
        if not len(self.names) == len(self.mean) == len(self.std) == NUM_FEATURES:
            raise ValueError(
                f"names, mean and std must each have {NUM_FEATURES} entries, got "
                f"{len(self.names)}, {len(self.mean)}, {len(self.std)}"
            )
        return self
