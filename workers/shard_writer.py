"""Writes a dataset: trial shards while a job runs, then meta/ once at commit.

Every file is written whole or not at all and info.json goes last, so a reader either sees
a complete dataset or none. Where the files go is schemas.dataset_layout's.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.fs as pafs
from morphid.schemas.constants import SUBSTEPS_PER_STEP
from morphid.schemas.dataset_format import (
    TrialRecord,
    column_array,
    field_shape,
    parquet_bytes,
    robots_schema,
    stored_trials,
    trial_schema,
)
from morphid.schemas.dataset_info import DatasetInfo, ShardInfo
from morphid.schemas.dataset_layout import DatasetLayout

_ROBOT_COLUMNS = ["robot_index", "code"]


def rows_to_table(rows: Sequence[object], schema: pa.Schema) -> pa.Table:
    """A table of `schema` with one row per object; each column is read from the attribute
    of the same name, so the schema alone decides what is stored. Rows are TrialRecords
    for trial_schema, RobotRows (or objects with their attribute names) for robots."""
    return pa.Table.from_arrays([_column(rows, f) for f in schema], schema=schema)


def write_shard(
    data: pa.Table | Sequence[TrialRecord],
    root: str | os.PathLike[str],
    name: str,
    filesystem: pafs.FileSystem | None = None,
) -> ShardInfo:
    """Write shard `name` (such as shard-00000.parquet) of the dataset at `root` (a local
    path or URI, or a path inside `filesystem`) atomically, and return what info.json
    records about it. Records are laid out with the trial schema their own shapes imply, a
    table is one of trial_schema; either is stored as it is, once stored_trials checked it.
    """
    table = data if isinstance(data, pa.Table) else records_table(list(data))
    if table.num_rows == 0:
        raise ValueError(f"{os.fspath(root)}: shard {name} holds at least one trial, got none")
    layout = DatasetLayout.at(root, filesystem)
    buffer = parquet_bytes(stored_trials(table))
    layout.write_shard(name, buffer)
    return ShardInfo(
        name=name,
        rows=table.num_rows,
        robots=pc.count_distinct(table.column("robot_index")).as_py(),
        sha256=hashlib.sha256(buffer).hexdigest(),
        bytes=buffer.size,
    )


def commit_dataset(
    root: str | os.PathLike[str],
    info: DatasetInfo,
    robots_table: pa.Table,
    shards: Sequence[ShardInfo],
    *,
    filesystem: pafs.FileSystem | None = None,
    hashed_by_writers: bool = False,
) -> DatasetInfo:
    """Publish a dataset: check the shards, write robots.parquet, then info.json last.
    Returns the info as written (with `shards` as its shard list).

    Refuses (ShardIntegrityError or ValueError) when a shard is missing or altered, when
    the counts in `info` disagree with the files, or when robot indices are not unique
    and shared by robots.parquet and the shards.

    `hashed_by_writers`: the shard infos come from write_shard, which hashed the very
    buffer it wrote, so the commit checks sizes and reads each shard's robot columns only,
    instead of every byte again (minutes of the head node's CPU at the paper's 160k robots).
    """
    layout = DatasetLayout.at(root, filesystem)
    final = DatasetInfo.model_validate(info.model_dump() | {"shards": [s.model_dump() for s in shards]})
    if not final.shards:
        raise ValueError(f"dataset {final.dataset_id}: nothing to commit, no shards given")
    for shard in final.shards:
        layout.verify_shard(shard, content=not hashed_by_writers)
    robots = robots_table.cast(robots_schema(final.generation.randomised))
    _check_counts(final, robots, sum(s.rows for s in final.shards))
    _check_shards_robots(layout, final, robots)
    layout.write_meta(final, robots)
    return final


def _check_shards_robots(layout: DatasetLayout, info: DatasetInfo, robots: pa.Table) -> None:
    """Check, one shard at a time, that the trials have the babbling settings' length and
    belong to the robots of robots.parquet, and that every robot has trials."""
    robot_index = column_array(robots, "robot_index")
    order = np.argsort(robot_index, kind="stable")
    known_index = robot_index[order]
    known_codes = np.array(robots.column("code").to_pylist(), dtype=object)[order]
    seen = np.zeros(robots.num_rows, dtype=bool)
    for shard in info.shards:
        with layout.open_shard(shard.name) as parquet:
            substeps = field_shape(parquet.schema_arrow.field("gait_parameters"))[0] * SUBSTEPS_PER_STEP
            # two small columns: Arrow's thread pool would cost more than the read (2 ms vs 0.7)
            table = parquet.read(columns=_ROBOT_COLUMNS, use_threads=False)
        if substeps != info.generation.babbling.substeps:
            raise ValueError(
                f"shard {shard.name}: trials have {substeps} sub-steps, the babbling "
                f"settings give {info.generation.babbling.substeps}"
            )
        seen[_robot_positions(shard.name, table, known_index, known_codes)] = True
    if not seen.all():
        raise ValueError(f"robots without trials in any shard: robot_index {known_index[~seen].tolist()}")


def _robot_positions(name: str, table: pa.Table, known_index: np.ndarray, known_codes: np.ndarray) -> np.ndarray:
    """Positions in the sorted `known_index` of the shard's rows, once each row's
    robot_index is known to name a robot of robots.parquet with the same code (workers
    assign global indices; a slip shows here). A dataset may hold any unique indices, e.g.
    a block of a larger run."""
    index = column_array(table, "robot_index")
    position = np.minimum(np.searchsorted(known_index, index), len(known_index) - 1)
    missing = known_index[position] != index
    if missing.any():
        raise ValueError(f"shard {name}: robot_index {int(index[missing][0])} is not in robots.parquet")
    if known_codes[position].tolist() != table.column("code").to_pylist():
        raise ValueError(f"shard {name}: codes disagree with robots.parquet for the same robot_index")
    return position


def _check_counts(info: DatasetInfo, robots: pa.Table, rows: int) -> None:
    index = column_array(robots, "robot_index")
    if len(np.unique(index)) != len(index) or (len(index) and index.min() < 0):
        raise ValueError("robots table: robot_index must be non-negative, each index once")
    if info.counts.robots != robots.num_rows or info.counts.trials != rows:
        raise ValueError(
            f"counts say {info.counts.robots} robots and {info.counts.trials} trials; the files "
            f"hold {robots.num_rows} robots and {rows} trials"
        )


def records_table(records: list[TrialRecord]) -> pa.Table:
    """Trials as a table of the trial schema their own shapes imply."""
    return rows_to_table(records, trial_schema(records[0].steps) if records else trial_schema())


def _column(rows: Sequence[object], column: pa.Field) -> pa.Array:
    values = [getattr(row, column.name) for row in rows]
    shape = field_shape(column)
    if not shape:
        return pa.array(values, type=column.type)
    for k, value in enumerate(values):
        if np.shape(value) != shape:
            raise ValueError(f"row {k}: {column.name} has shape {np.shape(value)}, the schema expects {shape}")
    value_type = column.type.value_type.to_pandas_dtype()
    flat = np.asarray(values, dtype=value_type).reshape(-1)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=column.type)
