"""identify's metrics per world-parameter bucket, for a dataset whose robots drew their worlds.

A user asks where identify holds: with slippery ground, weak motors, heavy links? Each
robot's drawn factors are in the dataset's meta/robots.parquet (schemas.dataset_format's
WORLD_COLUMNS); each factor puts a robot in a bucket, low, nominal or high against the
simulator's 1.0, and the bucket's robots are scored from the results' `correct` and
`certified` columns. A dataset of the fixed world has no world columns and no buckets.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa
from morphid.schemas.dataset_format import WORLD_COLUMNS, column_array

NOMINAL_BAND = 0.05  # a factor within 5% of 1.0 counts as the simulator's
BUCKETS = ("low", "nominal", "high")


def _factors(robots: pa.Table) -> dict[str, np.ndarray]:
    """Per world parameter, each robot's factor; the 17 link masses as their mean."""
    factors = {name: column_array(robots, name) for name in WORLD_COLUMNS}
    factors["mass_scale"] = factors.pop("mass_scales").mean(axis=1)
    return factors


def _bucket(factor: np.ndarray) -> np.ndarray:
    return np.where(factor < 1.0 - NOMINAL_BAND, 0, np.where(factor > 1.0 + NOMINAL_BAND, 2, 1))


def world_metrics(robots: pa.Table, results: pa.Table) -> dict[str, dict[str, dict[str, Any]]]:
    """{parameter: {bucket: robots, exact rate, certified rate, certified-but-wrong}} over the
    results' robots, for the parameters the job varied; {} for a fixed-world dataset."""
    if not set(WORLD_COLUMNS) <= set(robots.column_names):
        return {}
    order = np.argsort(column_array(robots, "robot_index"))
    position = order[np.searchsorted(column_array(robots, "robot_index")[order], column_array(results, "robot_index"))]
    correct = column_array(results, "correct").astype(bool)
    certified = column_array(results, "certified").astype(bool)
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for name, factor in _factors(robots).items():
        mine = factor[position]
        if np.ptp(factor) == 0.0:
            continue  # a factor the job fixed says nothing of where identify holds
        buckets = _bucket(mine)
        out[name] = {
            label: {
                "robots": int(inside.sum()),
                "factor_range": [float(mine[inside].min()), float(mine[inside].max())],
                "exact": float(correct[inside].mean()),
                "certified_rate": float(certified[inside].mean()),
                "wrong_certified": int((certified & ~correct)[inside].sum()),
            }
            for k, label in enumerate(BUCKETS)
            if (inside := buckets == k).any()
        }
    return out
