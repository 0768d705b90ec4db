"""Writes a dataset: trial shards while a job runs, then meta/ once at commit.

Every file is written whole or not at all (temp file, fsync, rename on local disk; one
object put on an object store), and info.json goes last, so a reader either sees a
complete dataset or none. The layout itself is defined in schemas.dataset_format.
"""

from __future__ import annotations

import hashlib
import os
import posixpath
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.fs as pafs
import pyarrow.parquet as pq
from morphid.schemas.constants import NUM_FEATURES
from morphid.schemas.dataset_format import (
    INFO_PATH,
    ROBOTS_PATH,
    STATS_PATH,
    DatasetInfo,
    FeatureStats,
    ShardInfo,
    TrialRecord,
    column_array,
    field_shape,
    parquet_write_options,
    resolve_path,
    robots_schema,
    shard_path,
    table_features,
    trial_schema,
    verify_shard,
)


def rows_to_table(rows: Sequence[object], schema: pa.Schema) -> pa.Table:
    """A table of `schema` with one row per object; each column is read from the attribute
    of the same name, so the schema alone decides what is stored. Rows are TrialRecords
    for trial_schema, or any objects with robots_schema's attribute names for robots."""
    return pa.Table.from_arrays([_column(rows, f) for f in schema], schema=schema)


def write_shard(
    data: pa.Table | Sequence[TrialRecord],
    path: str | os.PathLike[str],
    filesystem: pafs.FileSystem | None = None,
) -> ShardInfo:
    """Write one shard atomically and return what info.json records about it.

    `path` is a local path or URI (or a path inside `filesystem`) ending in a shard name
    such as data/shard-00000.parquet. Records are laid out with the trial schema their
    own shapes imply.
    """
    table = data if isinstance(data, pa.Table) else records_table(list(data))
    if table.num_rows == 0:
        raise ValueError(f"{os.fspath(path)}: a shard holds at least one trial, got none")
    filesystem, path = (filesystem, os.fspath(path)) if filesystem else resolve_path(path)
    name = posixpath.basename(path)
    shard_path(name)  # rejects a name that info.json could not list
    buffer = _parquet_bytes(table)
    _atomic_write(filesystem, path, buffer)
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
    moments: Sequence[FeatureMoments] | None = None,
) -> DatasetInfo:
    """Publish a dataset: check the shards, write robots.parquet and stats.json, then
    info.json last. Returns the info as written (with `shards` as its shard list).

    Refuses (ShardIntegrityError or ValueError) when a shard is missing or altered, when
    the counts in `info` disagree with the files, or when robot indices are not unique
    and shared by robots.parquet and the shards.

    `moments`, one per shard in `shards`' order, are what the writers took of each shard
    as they wrote it (and they hashed the very buffer they wrote): given them, the commit
    reads each shard's robot columns and size only, instead of all its bytes twice (hash,
    then features), minutes of the head node's CPU at the paper's 160k robots.
    """
    filesystem, base = resolve_path(root)
    final = DatasetInfo.model_validate(info.model_dump() | {"shards": [s.model_dump() for s in shards]})
    if not final.shards:
        raise ValueError(f"dataset {final.dataset_id}: nothing to commit, no shards given")
    if moments is not None and len(moments) != len(final.shards):
        raise ValueError(f"{len(moments)} shard moments for {len(final.shards)} shards")
    for shard in final.shards:
        verify_shard(filesystem, base, shard, content=moments is None)
    robots = robots_table.cast(robots_schema())
    _check_counts(final, robots, sum(s.rows for s in final.shards))
    stats = _feature_stats(filesystem, base, final, robots, moments)
    _atomic_write(filesystem, posixpath.join(base, ROBOTS_PATH), _parquet_bytes(robots))
    _atomic_write(filesystem, posixpath.join(base, STATS_PATH), stats.model_dump_json(indent=2).encode())
    _atomic_write(filesystem, posixpath.join(base, INFO_PATH), final.model_dump_json(indent=2).encode())
    return final


@dataclass
class FeatureMoments:
    """Count, mean and sum of squared deviations of each feature, in float64, merged shard
    by shard (Chan et al.), so stats over millions of sub-steps need one shard in memory
    and lose no precision. A writer takes them of its shard while the trials are in
    memory; the commit merges them in shard order, which gives the same numbers, bit for
    bit, as reading the shards back."""

    count: int = 0
    mean: np.ndarray = field(default_factory=lambda: np.zeros(NUM_FEATURES))
    m2: np.ndarray = field(default_factory=lambda: np.zeros(NUM_FEATURES))

    @classmethod
    def of(cls, table: pa.Table) -> FeatureMoments:
        """Of the features of a table of trials (trial_schema columns)."""
        batch = table_features(table).reshape(-1, NUM_FEATURES).astype(np.float64)
        if len(batch) == 0:
            return cls()
        mean = batch.mean(axis=0)
        return cls(len(batch), mean, ((batch - mean) ** 2).sum(axis=0))

    def merge(self, other: FeatureMoments) -> None:
        if other.count == 0:
            return
        total = self.count + other.count
        delta = other.mean - self.mean
        self.m2 = self.m2 + other.m2 + delta**2 * self.count * other.count / total
        self.mean = self.mean + delta * other.count / total
        self.count = total

    def stats(self) -> FeatureStats:
        std = np.sqrt(self.m2 / self.count)
        return FeatureStats(count=self.count, mean=self.mean.tolist(), std=std.tolist())

    def to_json(self) -> dict[str, Any]:
        return {"count": self.count, "mean": self.mean.tolist(), "m2": self.m2.tolist()}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> FeatureMoments:
        return cls(int(data["count"]), np.array(data["mean"], dtype=np.float64), np.array(data["m2"], dtype=np.float64))


_ROBOT_COLUMNS = ["robot_index", "code"]
_STATS_COLUMNS = [*_ROBOT_COLUMNS, "targets", "base_position", "base_orientation", "joint_positions"]


def _feature_stats(
    filesystem: pafs.FileSystem,
    base: str,
    info: DatasetInfo,
    robots: pa.Table,
    moments: Sequence[FeatureMoments] | None,
) -> FeatureStats:
    """Per-feature moments over every shard, one shard at a time (the writers' `moments`
    when given, else taken of the shard's trials); on the way, check that the trials
    belong to the robots of robots.parquet and that every robot has trials."""
    robot_index = column_array(robots, "robot_index")
    order = np.argsort(robot_index, kind="stable")
    known = _RobotIndex(robot_index[order], np.array(robots.column("code").to_pylist(), dtype=object)[order])
    seen = np.zeros(robots.num_rows, dtype=bool)
    total = FeatureMoments()
    for k, shard in enumerate(info.shards):
        with filesystem.open_input_file(posixpath.join(base, shard_path(shard.name))) as source:
            parquet = pq.ParquetFile(source)
            substeps = field_shape(parquet.schema_arrow.field("targets"))[0]
            if (
                moments is not None
            ):  # two small columns: Arrow's thread pool would cost more than the read (2 ms vs 0.7)
                table = parquet.read(columns=_ROBOT_COLUMNS, use_threads=False)
            else:
                table = parquet.read(columns=_STATS_COLUMNS)
        if substeps != info.generation.babbling.substeps:
            raise ValueError(
                f"shard {shard.name}: trials have {substeps} sub-steps, the babbling "
                f"settings give {info.generation.babbling.substeps}"
            )
        seen[_check_robots(shard.name, table, known)] = True
        total.merge(moments[k] if moments is not None else FeatureMoments.of(table))
    if not seen.all():
        raise ValueError(f"robots without trials in any shard: robot_index {known.index[~seen].tolist()}")
    return total.stats()


@dataclass(frozen=True)
class _RobotIndex:
    """robots.parquet's robot_index (sorted) and codes, to look shard rows up in."""

    index: np.ndarray
    codes: np.ndarray


def _check_robots(name: str, table: pa.Table, known: _RobotIndex) -> np.ndarray:
    """Positions in `known` of the shard's rows, once each row's robot_index is known to
    name a robot of robots.parquet with the same code (workers assign global indices; a
    slip shows here). A dataset may hold any unique indices, e.g. a block of a larger run."""
    index = column_array(table, "robot_index")
    position = np.minimum(np.searchsorted(known.index, index), len(known.index) - 1)
    missing = known.index[position] != index
    if missing.any():
        raise ValueError(f"shard {name}: robot_index {int(index[missing][0])} is not in robots.parquet")
    if known.codes[position].tolist() != table.column("code").to_pylist():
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


def _parquet_bytes(table: pa.Table) -> pa.Buffer:
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, **parquet_write_options(table.schema))
    return sink.getvalue()


def _atomic_write(filesystem: pafs.FileSystem, path: str, data: pa.Buffer | bytes) -> None:
    """Write a file so that readers see the old content or the new, never a part."""
    parent = posixpath.dirname(path)
    filesystem.create_dir(parent, recursive=True)
    if not isinstance(filesystem, pafs.LocalFileSystem):
        with filesystem.open_output_stream(path) as out:  # an object appears whole on close
            out.write(data)
        return
    # Hidden and not *.parquet, so a glob over data/ never picks up a half-written file.
    temp = posixpath.join(parent, f".{posixpath.basename(path)}.{uuid.uuid4().hex}.tmp")
    try:
        with open(temp, "xb") as out:
            out.write(memoryview(data))
            out.flush()
            os.fsync(out.fileno())
        os.replace(temp, path)
    except BaseException:
        if os.path.exists(temp):
            os.unlink(temp)
        raise
    folder = os.open(parent, os.O_RDONLY)
    try:
        os.fsync(folder)  # make the rename itself durable
    finally:
        os.close(folder)
