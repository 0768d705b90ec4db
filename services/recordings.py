"""A robot's raw trials out of a dataset, shaped as the predict endpoint takes them."""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow.compute as pc
from morphid.schemas.dataset_format import RAW_COLUMNS, column_array
from morphid.trainer.dataset import Dataset


def robot_trials(dataset: Dataset, code: str) -> dict[str, np.ndarray]:
    """(K, ...) arrays of every recorded trial of `code`, by raw column name."""
    table = dataset.trials(["code", *RAW_COLUMNS])
    table = table.filter(pc.equal(table.column("code"), code))
    if table.num_rows == 0:
        raise KeyError(f"robot {code} is not in dataset {dataset.info.dataset_id}")
    return {name: column_array(table, name) for name in RAW_COLUMNS}


def recording_json(trials: dict[str, np.ndarray]) -> dict[str, Any]:
    """The predict request body holding these trials (orientation as quaternions)."""
    count = len(trials[RAW_COLUMNS[0]])
    return {"trials": [{name: trials[name][k].tolist() for name in RAW_COLUMNS} for k in range(count)]}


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
