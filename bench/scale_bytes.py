"""Bytes per robot: where a shard's bytes go and what other Parquet options or layouts
would save.

Measured on real shards (physics, not the stand-in): each file is re-encoded in memory
with each option set, nothing is written next to it. Shards of every format are read as
their trials and re-encoded as formats 2 and 3 write them, so one old run measures all.
"""

from __future__ import annotations

import collections
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from morphid.schemas.dataset_format import (
    column_array,
    parquet_write_options,
    stored_trials,
    trial_schema,
    with_derived_columns,
)
from morphid.workers.gait import rest_from_targets

ZSTD_LEVELS = (1, 3, 9, 19)  # pyarrow's default for zstd is 1


@dataclass
class BytesFigures:
    source: str
    trials_per_robot: float
    bytes_per_trial: float
    mb_per_1000_robots_at_10_trials: float
    per_column: dict[str, float]  # bytes per trial, as written today
    joint_residual_bits: float  # what an ideal coder of format 3's joint residuals needs, bits per sample
    options: dict[str, tuple[float, float]]  # option -> (bytes per trial, encode seconds per 1,000 trials)


def _encode(table: pa.Table, **options) -> tuple[int, float]:
    sink = pa.BufferOutputStream()
    start = time.perf_counter()
    pq.write_table(table, sink, **options)
    return sink.getvalue().size, time.perf_counter() - start


def _per_column(paths: list[Path]) -> tuple[dict[str, float], int]:
    sizes: collections.Counter = collections.Counter()
    rows = 0
    for path in paths:
        meta = pq.read_metadata(path)
        rows += meta.num_rows
        for g in range(meta.num_row_groups):
            for c in range(meta.row_group(g).num_columns):
                column = meta.row_group(g).column(c)
                sizes[column.path_in_schema.split(".")[0]] += column.total_compressed_size
    return {name: size / rows for name, size in sizes.most_common()}, rows


def as_format_2(table: pa.Table) -> pa.Table:
    """A shard's trials as format 2 stored them: no targets, the rest posture they oscillate
    about in their place (recovered exactly from a format 1 shard's targets), the joint
    angles and the orientation as plain float32 (decoded from a format 3 shard)."""
    if "targets" not in table.column_names:
        return with_derived_columns(table).drop_columns(["targets"])
    rest = np.stack([rest_from_targets(t) for t in column_array(table, "targets")]).astype(np.float32)
    field = trial_schema(1).field("rest_targets")
    values = pa.FixedSizeListArray.from_arrays(pa.array(rest.reshape(-1)), type=field.type)
    return table.drop_columns(["targets"]).append_column(field, values)


def time_major(table: pa.Table) -> pa.Table:
    """The recordings laid out channel by channel (each joint's 161 samples together)
    instead of sub-step by sub-step: a layout measured, not used."""
    for name in ("base_position", "base_orientation", "joint_positions"):
        array = np.ascontiguousarray(np.swapaxes(column_array(table, name), 1, 2))
        field = table.schema.field(name)
        values = pa.FixedSizeListArray.from_arrays(pa.array(array.reshape(-1)), type=field.type)
        table = table.set_column(table.schema.get_field_index(name), field, values)
    return table


def residual_entropy_bits(residuals: np.ndarray) -> float:
    """Bits per zigzag-coded residual an ideal coder needs if it knows each one's binary
    order of magnitude from their histogram and nothing about the bits below it: the
    order's entropy and the bits under the leading one (the lowest is the sign)."""
    order = np.floor(np.log2(np.maximum(residuals, 1))).astype(np.int64)
    _, counts = np.unique(order, return_counts=True)
    p = counts / counts.sum()
    return float(-(p * np.log2(p)).sum() + order.mean())


def measure_shards(source: str, paths: list[Path]) -> BytesFigures:
    per_column, rows = _per_column(paths)
    table = pa.concat_tables([pq.read_table(p) for p in paths])
    robots = len(set(table.column("robot_index").to_pylist()))
    bytes_per_trial = sum(p.stat().st_size for p in paths) / rows
    current = as_format_2(table)
    base = parquet_write_options(current.schema)
    coded = stored_trials(current)
    tables = {
        "format 2": current,
        "format 2, time-major arrays": time_major(current),
        "format 3 (joints, w predicted)": coded,
    }
    if "targets" in table.column_names:
        tables = {"format 1 (targets stored)": table, **tables}
    variants = {
        f"{label}, zstd level {level}": (t, parquet_write_options(t.schema) | {"compression_level": level})
        for label, t in tables.items()
        for level in ZSTD_LEVELS
    }
    variants["format 2, no byte-stream-split, zstd 1"] = (current, base | {"use_byte_stream_split": False})
    variants["format 2, dictionary on floats too, zstd 1"] = (current, base | {"use_dictionary": True})
    _encode(table.slice(0, 10), **base)  # the first write loads codecs; keep it out of the timings
    options = {}
    for name, (t, kwargs) in variants.items():
        size, seconds = _encode(t, **kwargs)
        options[name] = (size / rows, seconds / rows * 1000)
    return BytesFigures(
        source,
        rows / robots,
        bytes_per_trial,
        bytes_per_trial * 10 * 1000 / 1e6,
        per_column,
        residual_entropy_bits(column_array(coded, "joint_position_residuals")),
        options,
    )
