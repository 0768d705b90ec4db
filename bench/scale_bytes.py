"""Bytes per robot: where a shard's bytes go, what other Parquet options would save, and
whether the commanded targets could be recomputed instead of stored.

Measured on real shards (physics, not the stand-in): each file is re-encoded in memory
with each option set, nothing is written next to it.
"""

from __future__ import annotations

import collections
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from morphid.schemas.constants import TARGET_SCALE_RAD
from morphid.schemas.dataset_format import column_array, parquet_write_options
from morphid.trainer.dataset import Dataset
from morphid.workers.gait import gait_targets

ZSTD_LEVELS = (1, 3, 9, 19)  # pyarrow's default for zstd is 1


@dataclass
class BytesFigures:
    source: str
    trials_per_robot: float
    bytes_per_trial: float
    mb_per_1000_robots_at_10_trials: float
    per_column: dict[str, float]  # bytes per trial, as written today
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


def measure_shards(source: str, paths: list[Path]) -> BytesFigures:
    per_column, rows = _per_column(paths)
    table = pa.concat_tables([pq.read_table(p) for p in paths])
    robots = len(set(table.column("robot_index").to_pylist()))
    bytes_per_trial = sum(p.stat().st_size for p in paths) / rows
    base = parquet_write_options(table.schema)
    variants = {f"today, zstd level {level}": base | {"compression_level": level} for level in ZSTD_LEVELS}
    variants["no byte-stream-split, zstd 3"] = base | {"use_byte_stream_split": False, "compression_level": 3}
    variants["dictionary on floats too, zstd 3"] = base | {"use_dictionary": True, "compression_level": 3}
    _encode(table.slice(0, 10), **base)  # the first write loads codecs; keep it out of the timings
    options = {}
    for name, kwargs in variants.items():
        size, seconds = _encode(table, **kwargs)
        options[name] = (size / rows, seconds / rows * 1000)
    without_targets = table.drop_columns(["targets"])
    size, seconds = _encode(without_targets, **parquet_write_options(without_targets.schema))
    options["targets not stored (zstd 1)"] = (size / rows, seconds / rows * 1000)
    return BytesFigures(source, rows / robots, bytes_per_trial, bytes_per_trial * 10 * 1000 / 1e6, per_column, options)


def targets_recomputed(dataset_root: Path) -> tuple[int, int, float]:
    """(stored target values, values a recomputation from the stored gait parameters and
    rest posture gets bit-identical, largest difference): what dropping the column would
    rest on."""
    dataset = Dataset.open(dataset_root)
    robots = dataset.robots()
    rest = dict(zip(robots.column("robot_index").to_pylist(), column_array(robots, "rest_posture")))
    trials = dataset.trials(["robot_index", "gait_parameters", "targets"])
    parameters, stored = column_array(trials, "gait_parameters"), column_array(trials, "targets")
    same, worst = 0, 0.0
    for index, p, targets in zip(trials.column("robot_index").to_pylist(), parameters, stored):
        normalised = np.asarray(rest[index], np.float64) / TARGET_SCALE_RAD
        again = np.concatenate([gait_targets(normalised, cycle.astype(np.float64)) for cycle in p]).astype(np.float32)
        same += int((again.view(np.int32) == targets.view(np.int32)).sum())
        worst = max(worst, float(np.abs(again - targets).max()))
    return stored.size, same, worst
