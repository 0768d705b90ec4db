"""The dataset's contents in the current format: names, Arrow schemas, Parquet options
and the records.

Where each file lives is schemas.dataset_layout's, and meta/info.json
schemas.dataset_info's. Arrays are FixedSizeList<float32> (or int8) columns whose field
metadata holds their shape as JSON (for example {"shape": "[161, 3]"}), and
meta/info.json's `features` name every column's dimensions and unit, so pandas, DuckDB,
Ray Data or plain pyarrow read the recording and the commanded targets as the numbers
they are, without morphid. Format 4 stores every column as it is read; shards of formats
1-3 stored some in a form a reader turns back into them (schemas.dataset_legacy).
"""

from __future__ import annotations

import dataclasses
import json
import re
import typing
from dataclasses import dataclass
from functools import cached_property
from typing import Annotated, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from morphid.schemas.babbling import NUM_GAIT_PARAMETERS
from morphid.schemas.constants import (
    DEFAULT_STEPS,
    NUM_JOINT_HEADS,
    NUM_JOINTS,
    SUBSTEPS_PER_STEP,
)
from morphid.schemas.finite import as_finite
from morphid.schemas.gait import trial_targets
from morphid.schemas.model_inputs import trial_features, trial_inputs
from morphid.schemas.morphology import Labels, RobotCode
from morphid.schemas.rotations import POSITION_DIM, QUATERNION_DIM
from morphid.schemas.world import NUM_MASS_LINKS, Dynamics
from pydantic import StringConstraints

# 4: every column stored as it is read, the recording and the targets plain float32 (the
# formats before it, still read, are schemas.dataset_legacy's)
FORMAT_VERSION = 4
SHAPE_KEY = "shape"
# Dataset ids and model names are folder names: a-z, 0-9, '.', '_', '-', no '..' (each dot
# is followed by another character or ends the name). One regex for the API's patterns too.
NAME_REGEX = r"^[a-z0-9](?:\.?[a-z0-9_-])*\.?$"
NAME_MAX_LENGTH = 64  # characters
DATASET_ID_PATTERN = re.compile(NAME_REGEX)  # fullmatch: a trailing "\n" is no match
DatasetId = Annotated[str, StringConstraints(pattern=NAME_REGEX, max_length=NAME_MAX_LENGTH)]
SHARD_NAME_PATTERN = re.compile(r"shard-\d{5,}\.parquet")


# --- Names and places --------------------------------------------------------------------


def shard_name(index: int) -> str:
    """The file name of shard `index` inside data/."""
    if index < 0:
        raise ValueError(f"shard index must be >= 0, got {index}")
    return f"shard-{index:05d}.parquet"


def validate_shard_name(name: str) -> str:
    """The name itself if info.json may list it, else ValueError: it becomes a path, and
    may come from an info.json written by someone else."""
    if not SHARD_NAME_PATTERN.fullmatch(name):
        raise ValueError(f"shard name {name!r} must look like {shard_name(0)!r}")
    return name


def validate_folder_name(name: str, what: str) -> str:
    """The name itself if it is safe as a folder under the home (datasets/<id>/,
    models/<name>/), else a ValueError that names `what` was wrong."""
    if len(name) > NAME_MAX_LENGTH or not DATASET_ID_PATTERN.fullmatch(name):
        raise ValueError(
            f"{what} {name!r} must be 1-64 characters of a-z, 0-9, '.', '_', '-', "
            "start with a letter or digit and contain no '..'"
        )
    return name


def validate_dataset_id(dataset_id: str) -> str:
    return validate_folder_name(dataset_id, "dataset id")


# --- Arrow schemas -----------------------------------------------------------------------


def array_field(name: str, value_type: pa.DataType, shape: tuple[int, ...]) -> pa.Field:
    """A FixedSizeList column holding one array of `shape` per row, the shape in metadata.

    The child is named "element" because that is what Parquet's compliant nested type
    writes, so a schema read back from a file equals the one it was written with.
    """
    size = int(np.prod(shape))
    list_type = pa.list_(pa.field("element", value_type, nullable=False), size)
    return pa.field(name, list_type, nullable=False, metadata={SHAPE_KEY: json.dumps(list(shape))})


def trial_schema(steps: int = DEFAULT_STEPS) -> pa.Schema:
    """One row per trial of `steps` gait cycles, T = steps * SUBSTEPS_PER_STEP sub-steps, as
    writers give it, a format 4 shard stores it and readers see it. Row t of a recording is
    the state after t sub-steps; row t of the targets what the motors were commanded in
    sub-step t + 1."""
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
            array_field("joint_codes", pa.int8(), (NUM_JOINT_HEADS,)),
            array_field("gait_parameters", pa.float32(), (steps, NUM_GAIT_PARAMETERS)),
            array_field("rest_targets", pa.float32(), (NUM_JOINTS,)),
            array_field("base_position", pa.float32(), (substeps + 1, POSITION_DIM)),
            array_field("base_orientation", pa.float32(), (substeps + 1, QUATERNION_DIM)),
            array_field("joint_positions", pa.float32(), (substeps + 1, NUM_JOINTS)),
            array_field("targets", pa.float32(), (substeps, NUM_JOINTS)),
        ]
    )


@dataclass(frozen=True)
class Column:
    """How a record's attribute is stored: its Arrow type, and for an array the shape of
    one row's value."""

    type: pa.DataType
    shape: tuple[int, ...] = ()

    def field(self, name: str) -> pa.Field:
        return array_field(name, self.type, self.shape) if self.shape else pa.field(name, self.type, nullable=False)


def record_schema(record_type: type) -> pa.Schema:
    """The Arrow schema of a dataclass whose fields are Annotated with a Column, one column
    per field in their order, so the record is the one definition of its table."""
    hints = typing.get_type_hints(record_type, include_extras=True)
    return pa.schema([_annotated_column(record_type, f.name, hints[f.name]) for f in dataclasses.fields(record_type)])


def _annotated_column(record_type: type, name: str, hint: Any) -> pa.Field:
    columns = [m for m in getattr(hint, "__metadata__", ()) if isinstance(m, Column)]
    if len(columns) != 1:
        raise TypeError(f"{record_type.__name__}.{name} must be Annotated with exactly one Column")
    return columns[0].field(name)


@dataclass(frozen=True)
class RobotRow:
    """One row of meta/robots.parquet; robots_schema() is derived from these fields."""

    robot_index: Annotated[int, Column(pa.int64())]  # unique in the dataset (0..N-1 for generate jobs)
    code: Annotated[str, Column(pa.string())]
    leg_class: Annotated[int, Column(pa.int8())]
    joint_codes: Annotated[tuple[int, ...], Column(pa.int8(), (NUM_JOINT_HEADS,))]
    rest_posture: Annotated[tuple[float, ...], Column(pa.float32(), (NUM_JOINTS,))]  # rad
    rest_base_position: Annotated[tuple[float, ...], Column(pa.float32(), (POSITION_DIM,))]  # m
    rest_base_orientation: Annotated[tuple[float, ...], Column(pa.float32(), (QUATERNION_DIM,))]  # x y z w
    urdf_sha256: Annotated[str, Column(pa.string())]
    posture_candidates_simulated: Annotated[int, Column(pa.int16())]
    aborted_trials: Annotated[int, Column(pa.int16())]


@dataclass(frozen=True)
class WorldRobotRow(RobotRow):
    """A robot of a randomised dataset: its row and the world it was drawn, the fields of
    schemas.world.Dynamics, in float64 so the stored factors are the ones simulated."""

    ground_friction: Annotated[float, Column(pa.float64())]
    foot_friction: Annotated[float, Column(pa.float64())]
    mass_scales: Annotated[tuple[float, ...], Column(pa.float64(), (NUM_MASS_LINKS,))]
    motor_force: Annotated[float, Column(pa.float64())]
    motor_speed: Annotated[float, Column(pa.float64())]

    @classmethod
    def of(cls, row: RobotRow, dynamics: Dynamics) -> WorldRobotRow:
        return cls(**{f.name: getattr(row, f.name) for f in dataclasses.fields(RobotRow)}, **dict(dynamics))

    @property
    def dynamics(self) -> Dynamics:
        return Dynamics(**{name: getattr(self, name) for name in Dynamics.model_fields})


WORLD_COLUMNS = tuple(Dynamics.model_fields)  # robots.parquet's columns of a randomised dataset


def robots_schema(randomised: bool = False) -> pa.Schema:
    """meta/robots.parquet: one row per robot (RobotRow), with its drawn world
    (WorldRobotRow) when the job randomised the physics."""
    return record_schema(WorldRobotRow if randomised else RobotRow)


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


RAW_COLUMNS = ("targets", "base_position", "base_orientation", "joint_positions")  # what features read


def stored_trials(table: pa.Table) -> pa.Table:
    """A table of trial_schema as a shard stores it, its columns in the schema's order;
    ValueError if one is missing or of another type, or a recording or the targets hold
    NaN or inf (a blown-up simulation, which babbling reruns)."""
    schema = trial_schema(field_shape(table.schema.field("gait_parameters"))[0])
    missing = set(schema.names) - set(table.column_names)
    if missing:
        raise ValueError(f"trials lack the columns {sorted(missing)} of trial_schema")
    table = table.select(schema.names)
    if not table.schema.equals(schema, check_metadata=True):
        raise ValueError(f"trials must have the columns of trial_schema:\n{schema}\ngot\n{table.schema}")
    for name in RAW_COLUMNS:
        as_finite(name, column_array(table, name), np.float32)
    return table


def _raw(table: pa.Table) -> tuple[np.ndarray, ...]:
    return tuple(column_array(table, name) for name in RAW_COLUMNS)


def table_features(table: pa.Table) -> np.ndarray:
    """The spec's features (rows, T, 30) float32 of a table of trials in format 4's columns
    (as a reader gives them, schemas.dataset_legacy's decoding done)."""
    return trial_features(*_raw(table))


def table_inputs(table: pa.Table) -> np.ndarray:
    """Model inputs (rows, T, 33) float32: the features and the base's absolute pose."""
    return trial_inputs(*_raw(table))


# --- Parquet writer options --------------------------------------------------------------
ZSTD_LEVEL = 19


def leaf_path(field: pa.Field) -> str:
    """The Parquet leaf path of a column: a FixedSizeList column's values live at
    "<name>.list.element", and pyarrow silently ignores a top-level name for a nested
    column in per-column options."""
    return f"{field.name}.list.element" if pa.types.is_fixed_size_list(field.type) else field.name


def parquet_write_options(schema: pa.Schema) -> dict[str, Any]:
    """Keyword arguments for pyarrow.parquet.write_table (spec 7 measured the choice).

    Floats get byte-stream-split and no dictionary; every other column a dictionary
    (codes and indices repeat once per trial). zstd at level 19: see docs/benchmarks.md,
    "Bytes per robot", for what each level costs to write and saves.
    """
    floats, others = [], []
    for field in schema:
        value_type = field.type.value_type if pa.types.is_fixed_size_list(field.type) else field.type
        (floats if pa.types.is_floating(value_type) else others).append(leaf_path(field))
    return {
        "compression": "zstd",
        "compression_level": ZSTD_LEVEL,
        "use_dictionary": others,
        "use_byte_stream_split": floats,
        "use_compliant_nested_type": True,
    }


def parquet_bytes(table: pa.Table) -> pa.Buffer:
    """The table as a Parquet file in memory, with the layout's writer options; writers
    hash these very bytes, so a commit need not read a shard back."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, **parquet_write_options(table.schema))
    return sink.getvalue()


# --- One trial as the workers record it --------------------------------------------------


_RECORDED_ARRAYS = ("gait_parameters", "rest_targets", "base_position", "base_orientation", "joint_positions")


@dataclass(frozen=True)
class TrialRecord:
    """One babbling trial of one robot, as numpy arrays (spec 3.2), before it becomes a row.

    Labels are derived from the code rather than stored beside it, so the two can never
    disagree; the attribute names are the trial_schema column names.
    """

    code: str
    robot_index: int
    trial: int
    gait_parameters: np.ndarray  # (steps, 10) float32
    rest_targets: np.ndarray  # (12,) float32, the normalised rest posture the gait oscillates about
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
    def targets(self) -> np.ndarray:
        """(T, 12) float32 normalised targets the trial commanded, recomputed (schemas.gait)."""
        return trial_targets(self.rest_targets, self.gait_parameters)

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
