"""A robot's raw trials out of a dataset, shaped as the predict endpoint takes them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from morphid.schemas.dataset_format import RAW_COLUMNS, array_field, column_array, parquet_bytes
from morphid.schemas.dataset_legacy import with_derived_columns
from morphid.schemas.files import write_atomic
from morphid.trainer.dataset import Dataset
from morphid.workers.posture import RestPosture

OPTIONAL_COLUMN = "base_position"  # of RAW_COLUMNS: a robot without a tracking camera records none


def robot_trials(dataset: Dataset, code: str) -> dict[str, np.ndarray]:
    """(K, ...) arrays of every recorded trial of `code`, by raw column name. Shard by shard,
    the recording read only from shards that hold the robot: one robot of a large dataset
    costs a pass over its codes, not over its recordings."""
    parts = []
    for shard in dataset.info.shards:
        codes = dataset.layout.read_shard(shard.name, ["code"]).column("code")
        if pc.any(pc.equal(codes, code)).as_py():
            table = dataset.layout.read_shard(shard.name, ["code", *RAW_COLUMNS])
            parts.append(table.filter(pc.equal(table.column("code"), code)))
    if not parts:
        raise KeyError(f"robot {code} is not in dataset {dataset.info.dataset_id}")
    table = pa.concat_tables(parts)
    return {name: column_array(table, name) for name in RAW_COLUMNS}


def robots_of_rows(table: pa.Table) -> dict[str, dict[str, np.ndarray]]:
    """Each robot's trials, by code in the rows' order, of Parquet trial rows (a shard, or
    any table with its columns); ValueError naming the columns it lacks. base_position may
    be missing (a robot with an IMU and no camera): identify goes without it."""
    table = with_derived_columns(table)  # a format 2 or 3 shard derives some columns
    missing = [c for c in ("code", *RAW_COLUMNS) if c not in table.column_names and c != OPTIONAL_COLUMN]
    if missing:
        raise ValueError(f"Parquet rows need the columns {missing}")
    codes = np.asarray(table.column("code").to_pylist(), dtype=object)
    arrays = {name: column_array(table, name) for name in RAW_COLUMNS if name in table.column_names}
    return {code: {n: a[codes == code] for n, a in arrays.items()} for code in dict.fromkeys(codes)}


def recording_json(trials: dict[str, np.ndarray]) -> dict[str, Any]:
    """The predict request body holding these trials (orientation as quaternions; no
    base_position where they hold none, no targets where they are not finite: a robot's
    log without commands)."""
    names = [name for name in RAW_COLUMNS if name in trials and np.isfinite(trials[name]).all()]
    count = len(trials[names[0]])
    return {"trials": [{name: trials[name][k].tolist() for name in names} for k in range(count)]}


def recording_arrays(body: dict[str, Any]) -> dict[str, np.ndarray]:
    """The trials of a predict request body as (K, rows, width) float32 arrays by field name
    (what an Arrow body carries); ValueError when the body has no trials or they differ."""
    trials = body.get("trials")
    if not trials:
        raise ValueError("the recording holds no raw trials (feature windows travel as JSON only)")
    names = [name for name in trials[0] if trials[0][name] is not None]
    try:
        return {name: np.asarray([trial[name] for trial in trials], dtype=np.float32) for name in names}
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"the trials do not all hold the same fields {names} with arrays of the same shape") from None


def write_trial_rows(path: Path, trials: dict[str, np.ndarray], code: str) -> None:
    """Trials (K, rows, width) by field name as Parquet trial rows of one robot (a shard's
    columns; `code` its code where known), written atomically; ValueError where the trials
    hold no targets, which Parquet trial rows must."""
    if "targets" not in trials or not np.isfinite(trials["targets"]).all():
        raise ValueError("Parquet trial rows need the commanded targets, and the log holds none: write JSON")
    count = len(trials["joint_positions"])
    columns = {"code": pa.array([code] * count), "trial": pa.array(range(count), pa.int32())}
    fields = [pa.field("code", pa.string()), pa.field("trial", pa.int32())]
    for name in (n for n in RAW_COLUMNS if n in trials):
        array = np.asarray(trials[name], np.float32)
        fields.append(array_field(name, pa.float32(), array.shape[1:]))
        columns[name] = pa.FixedSizeListArray.from_arrays(pa.array(array.reshape(-1)), type=fields[-1].type)
    table = pa.Table.from_arrays(list(columns.values()), schema=pa.schema(fields))
    write_atomic(path, parquet_bytes(table))


def stored_postures(dataset: Dataset) -> dict[str, RestPosture]:
    """code -> the settled rest posture meta/robots.parquet stores: the posture the robot
    was filtered and babbled in, which a new posture search (its own random stream) need
    not find again."""
    table = dataset.robots()
    angles, positions, orientations = (
        column_array(table, name) for name in ("rest_posture", "rest_base_position", "rest_base_orientation")
    )
    return {
        code: RestPosture(tuple(map(float, a)), tuple(map(float, p)), tuple(map(float, q)))  # type: ignore[arg-type]
        for code, a, p, q in zip(table.column("code").to_pylist(), angles, positions, orientations)
    }
