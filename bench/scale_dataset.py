"""Commit and open against shard count, on stand-in shards written in this process.

For each shard count a dataset of that many stand-in shards (ROBOTS_PER_SHARD robots,
each with the job's trials) is written once, then committed twice side by side with the
production commit: as a job commits (trusting the writers' hashes: sizes and robot
columns read) and re-hashing every shard. Then
meta/ sizes and the time to open it: Dataset.open, a Ray Data dataset over its shards
(built and counted), and DuckDB counting its rows.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.dataset_format import robots_schema
from morphid.schemas.dataset_layout import INFO_PATH, ROBOTS_PATH
from morphid.schemas.generation import GenerateSpec, plan_shards
from morphid.trainer.dataset import Dataset
from morphid.workers.shard_writer import commit_dataset, rows_to_table
from morphid.workers.tasks import ShardResult

from bench.standin import standin_info, standin_rollout

ROBOTS_PER_SHARD = 1  # the shard count is what is measured; bytes per shard come from the coordinator runs


@dataclass
class DatasetFigures:
    shards: int
    robots: int
    data_mb: float
    write_s: float
    commit_s: float  # trusting the writers' hashes (as a job commits)
    commit_reading_s: float  # re-hashing every shard
    info_kb: float
    robots_kb: float
    open_s: float
    ray_data_s: float
    duckdb_s: float


def _write(root: Path, spec: GenerateSpec) -> tuple[list[ShardResult], float]:
    start = time.perf_counter()
    results = [standin_rollout(plan, spec, str(root)) for plan in plan_shards(spec)]
    return results, time.perf_counter() - start


def _commit(root: Path, spec: GenerateSpec, results: list[ShardResult], hashed_by_writers: bool) -> float:
    for meta in (INFO_PATH, ROBOTS_PATH):
        (root / meta).unlink(missing_ok=True)
    rows = [row for r in results for row in r.robots]
    info = standin_info(root.name, spec, results)
    start = time.perf_counter()
    commit_dataset(
        str(root),
        info,
        rows_to_table(rows, robots_schema()),
        [r.shard for r in results],
        hashed_by_writers=hashed_by_writers,
    )
    return time.perf_counter() - start


def _timed(work) -> float:
    start = time.perf_counter()
    work()
    return time.perf_counter() - start


def _ray_data(root: Path) -> None:
    dataset = Dataset.open(root).ray_dataset(columns=["robot_index"])
    dataset.count()


def _duckdb(root: Path) -> None:
    import duckdb

    paths = Dataset.open(root).shard_paths()
    duckdb.sql(
        "SELECT count(*), count(DISTINCT robot_index) FROM read_parquet($paths)", params={"paths": paths}
    ).fetchall()


def measure(shards: int, trials: int, workdir: Path) -> DatasetFigures:
    import ray
    import ray.data

    root = workdir / f"dataset-{shards}"
    shutil.rmtree(root, ignore_errors=True)
    spec = GenerateSpec(
        robots=shards * ROBOTS_PER_SHARD, seed=3, shard_size=ROBOTS_PER_SHARD, babbling=BabblingSettings(trials=trials)
    )
    results, write_s = _write(root, spec)
    commit_reading_s = _commit(root, spec, results, hashed_by_writers=False)
    commit_s = _commit(root, spec, results, hashed_by_writers=True)
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="warning")
        ray.data.DataContext.get_current().enable_progress_bars = False
    _ray_data(root)  # the first pass also starts Ray Data's workers (and the first DuckDB call
    _duckdb(root)  # loads its library); the second of each is timed
    figures = DatasetFigures(
        shards=shards,
        robots=spec.robots,
        data_mb=sum(r.shard.bytes for r in results) / 1e6,
        write_s=write_s,
        commit_s=commit_s,
        commit_reading_s=commit_reading_s,
        info_kb=(root / INFO_PATH).stat().st_size / 1e3,
        robots_kb=(root / ROBOTS_PATH).stat().st_size / 1e3,
        open_s=_timed(lambda: Dataset.open(root)),
        ray_data_s=_timed(lambda: _ray_data(root)),
        duckdb_s=_timed(lambda: _duckdb(root)),
    )
    shutil.rmtree(root)
    return figures
