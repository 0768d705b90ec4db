"""Bytes per robot and read cost per trial: what formats 2, 3 and 4 store, what other
Parquet options would, and what reading each back costs.

Measured on real shards (physics, not the stand-in), read only: each shard's trials are
re-encoded in memory, one buffer per shard as the shard writer writes it, in each format
and with each option, nothing written next to them. Reading is morphid's reader
(read_trials, decoding included) on those buffers, so the three formats are timed side by
side on the same trials and the same machine. Shards of any format serve as the source.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from morphid.schemas.dataset_format import (
    array_field,
    column_array,
    leaf_path,
    parquet_write_options,
    stored_trials,
    trial_schema,
)
from morphid.schemas.dataset_layout import read_trials
from morphid.schemas.dataset_legacy import ENCODED_COLUMNS
from morphid.schemas.recording_codec import encode_joint_positions, encode_orientation
from morphid.workers.gait import rest_from_targets

ZSTD_LEVELS = (1, 3, 9, 19, 22)
FORMAT_2_ZSTD_LEVEL = 1  # pyarrow's default, which format 2 was written with
READ_REPEATS = 5  # the fastest of these reads is the figure: the machine is shared
TRIALS_PER_ROBOT_QUOTED = 10  # the paper's protocol, which the MB figures are given at
ROBOTS_QUOTED = 1000


@dataclass
class FormatFigures:
    bytes_per_trial: float
    mb_per_1000_robots_at_10_trials: float
    encode_s_per_1000_trials: float  # Parquet and, for format 3, the codec
    read_ms_per_trial: float  # read_trials of a whole shard, decoding included


@dataclass
class BytesFigures:
    source: str
    trials_per_robot: float
    trials_per_shard: float
    formats: dict[str, FormatFigures]  # as each format writes a shard
    per_column: dict[str, float]  # format 4 as written, B per trial
    options: dict[str, tuple[float, float]]  # format 4 otherwise: (B per trial, encode s per 1,000 trials)


def shard_trials(path: Path) -> pa.Table:
    """A shard's trials in trial_schema, whatever its format; a format 1 shard's rest
    posture, which it did not store, recovered exactly from its targets."""
    with pq.ParquetFile(path) as parquet:
        table = read_trials(parquet)
    if "rest_targets" not in table.column_names:
        rest = np.stack([rest_from_targets(t) for t in column_array(table, "targets")]).astype(np.float32)
        field = trial_schema(1).field("rest_targets")
        table = table.append_column(
            field, pa.FixedSizeListArray.from_arrays(pa.array(rest.reshape(-1)), type=field.type)
        )
    return stored_trials(table)


def as_format_2(table: pa.Table) -> pa.Table:
    """Trials as format 2 stored them: the targets left out (readers recompute them)."""
    return table.drop_columns(["targets"])


def as_format_3(table: pa.Table) -> pa.Table:
    """Trials as format 3 stored them: format 2's columns, the joint angles and the
    orientation's w as residuals against the prediction schemas.recording_codec repeats."""
    rows = column_array(table, "joint_positions").shape[1]
    xyz, w_residuals = encode_orientation(column_array(table, "base_orientation"))
    joint_residuals = encode_joint_positions(
        column_array(table, "joint_positions"), column_array(table, "targets"), column_array(table, "rest_targets")
    )
    coded = {
        array_field("base_orientation_xyz", pa.float32(), (rows, 3)): xyz,
        array_field("base_orientation_w_residuals", pa.int64(), (rows,)): w_residuals,
        array_field("joint_position_residuals", pa.int64(), (rows, 12)): joint_residuals,
    }
    table = as_format_2(table).drop_columns(["base_orientation", "joint_positions"])
    for field, values in coded.items():
        table = table.append_column(
            field, pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), type=field.type)
        )
    return table


def format_2_options(schema: pa.Schema) -> dict[str, Any]:
    """Format 2's writer options: today's, at pyarrow's default zstd level."""
    return parquet_write_options(schema) | {"compression_level": FORMAT_2_ZSTD_LEVEL}


def format_3_options(schema: pa.Schema) -> dict[str, Any]:
    """Format 3's writer options: the residuals byte-stream-split like the floats."""
    options = parquet_write_options(schema)
    coded = [leaf_path(schema.field(name)) for name in ENCODED_COLUMNS]
    return options | {
        "use_dictionary": [p for p in options["use_dictionary"] if p not in coded],
        "use_byte_stream_split": sorted(set(options["use_byte_stream_split"]) | set(coded)),
    }


def time_major(table: pa.Table) -> pa.Table:
    """The recordings and targets laid out channel by channel (each joint's samples
    together) instead of sub-step by sub-step: a layout measured, not used."""
    for name in ("base_position", "base_orientation", "joint_positions", "targets"):
        array = np.ascontiguousarray(np.swapaxes(column_array(table, name), 1, 2))
        field = table.schema.field(name)
        values = pa.FixedSizeListArray.from_arrays(pa.array(array.reshape(-1)), type=field.type)
        table = table.set_column(table.schema.get_field_index(name), field, values)
    return table


FORMATS: dict[str, tuple[Callable[[pa.Table], pa.Table], Callable[[pa.Schema], dict[str, Any]]]] = {
    "format 2 (targets recomputed)": (as_format_2, format_2_options),
    "format 3 (also joints and w predicted)": (as_format_3, format_3_options),
    "format 4 (all plain, what is written)": (lambda t: t, parquet_write_options),
}


def _encode(table: pa.Table, options: dict[str, Any]) -> tuple[pa.Buffer, float]:
    sink = pa.BufferOutputStream()
    start = time.perf_counter()
    pq.write_table(table, sink, **options)
    return sink.getvalue(), time.perf_counter() - start


def _read_seconds(buffer: pa.Buffer) -> float:
    times = []
    for _ in range(READ_REPEATS):
        start = time.perf_counter()
        read_trials(pq.ParquetFile(pa.BufferReader(buffer)))
        times.append(time.perf_counter() - start)
    return min(times)


def _column_bytes(buffers: list[pa.Buffer]) -> dict[str, int]:
    sizes: collections.Counter = collections.Counter()
    for buffer in buffers:
        meta = pq.read_metadata(pa.BufferReader(buffer))
        for g in range(meta.num_row_groups):
            for c in range(meta.row_group(g).num_columns):
                column = meta.row_group(g).column(c)
                sizes[column.path_in_schema.split(".")[0]] += column.total_compressed_size
    return dict(sizes.most_common())


def _format_figures(shards: list[pa.Table], convert, options_of) -> tuple[FormatFigures, list[pa.Buffer]]:
    rows = sum(t.num_rows for t in shards)
    buffers, encode_s, read_s = [], 0.0, 0.0
    for table in shards:
        start = time.perf_counter()
        stored = convert(table)
        buffer, _ = _encode(stored, options_of(stored.schema))
        encode_s += time.perf_counter() - start
        read_s += _read_seconds(buffer)
        buffers.append(buffer)
    size = sum(b.size for b in buffers) / rows
    mb = size * TRIALS_PER_ROBOT_QUOTED * ROBOTS_QUOTED / 1e6
    return FormatFigures(size, mb, encode_s / rows * 1000, read_s / rows * 1000), buffers


def _variants() -> dict[str, tuple[Callable[[pa.Table], pa.Table], dict[str, Any]]]:
    """Format 4 with one writer option or layout changed: (layout, options to override)."""
    variants = {f"zstd level {level}": (lambda t: t, {"compression_level": level}) for level in ZSTD_LEVELS}
    variants["no byte-stream-split"] = (lambda t: t, {"use_byte_stream_split": False})
    variants["dictionary on floats too"] = (lambda t: t, {"use_dictionary": True})
    variants["time-major arrays"] = (time_major, {})
    return variants


def measure_shards(source: str, paths: list[Path]) -> BytesFigures:
    shards = [shard_trials(p) for p in paths]
    rows = sum(t.num_rows for t in shards)
    robots = len({i for t in shards for i in t.column("robot_index").to_pylist()})
    _encode(shards[0].slice(0, 10), parquet_write_options(shards[0].schema))  # loads the codecs: not timed
    formats, buffers = {}, {}
    for name, (convert, options_of) in FORMATS.items():
        formats[name], buffers[name] = _format_figures(shards, convert, options_of)
    options = {}
    for name, (layout, override) in _variants().items():
        size, seconds = 0, 0.0
        for table in shards:
            stored = layout(table)
            buffer, spent = _encode(stored, parquet_write_options(stored.schema) | override)
            size, seconds = size + buffer.size, seconds + spent
        options[name] = (size / rows, seconds / rows * 1000)
    per_column = {k: v / rows for k, v in _column_bytes(buffers[list(FORMATS)[-1]]).items()}
    return BytesFigures(source, rows / robots, rows / len(shards), formats, per_column, options)
