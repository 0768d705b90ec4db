"""Reads a committed dataset as the trainer and the services use it, through its
DatasetLayout: only the shards meta/info.json lists (never a glob), so files a crashed or
running job left in data/ are invisible, each shard's sha256 checked before use if asked.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.fs as pafs
from morphid.schemas.dataset_format import column_array, table_inputs
from morphid.schemas.dataset_info import DatasetInfo
from morphid.schemas.dataset_layout import DatasetLayout
from morphid.schemas.dataset_legacy import columns_to_read, derived_to_compute, with_derived_columns
from morphid.schemas.sensed_trials import sensed_trials
from morphid.schemas.world import SensorModel

if TYPE_CHECKING:
    import ray.data

MODEL_COLUMNS = [  # the trial columns the model's view (`model_arrays`) is computed from
    "robot_index",
    "code",
    "trial",
    "leg_class",
    "joint_codes",
    "targets",
    "base_position",
    "base_orientation",
    "joint_positions",
]


class Dataset:
    """A committed dataset on local disk or behind a pyarrow filesystem."""

    def __init__(self, layout: DatasetLayout, info: DatasetInfo) -> None:
        self._layout = layout
        self._info = info

    @classmethod
    def open(
        cls, root: str | os.PathLike[str], *, filesystem: pafs.FileSystem | None = None, verify: bool = False
    ) -> Dataset:
        """Open the dataset at `root` (path or URI, or a path inside `filesystem`); with
        `verify`, check every shard's sha256 first (reads all bytes once)."""
        layout = DatasetLayout.at(root, filesystem)
        dataset = cls(layout, layout.read_info())
        if verify:
            dataset.verify()
        return dataset

    @property
    def info(self) -> DatasetInfo:
        return self._info

    @property
    def layout(self) -> DatasetLayout:
        """Where the dataset's files are (filesystem and root)."""
        return self._layout

    @property
    def root(self) -> str:
        """The dataset folder as a path inside the layout's filesystem."""
        return self._layout.base

    def verify(self) -> None:
        """Raise ShardIntegrityError naming the first shard that is missing or altered."""
        for shard in self._info.shards:
            self._layout.verify_shard(shard)

    def shard_paths(self) -> list[str]:
        """Paths (inside the layout's filesystem) of the shards info.json lists, in its order."""
        return self._layout.shard_files(self._info)

    def robots(self) -> pa.Table:
        """meta/robots.parquet, one row per robot; `.to_pandas()` for a DataFrame."""
        return self._layout.read_robots()

    def trials(self, columns: list[str] | None = None) -> pa.Table:
        """All shards as one table, one row per trial (array columns stay FixedSizeList)."""
        return pa.concat_tables(list(self._shard_tables(columns)))

    def arrays(self, sensors: SensorModel | None = None) -> dict[str, Any]:
        """The model's view, shard by shard: features (N, T, 33) float32 model inputs, labels (N, 7)
        int64 (leg class, then the six joint codes), robot_index (N,) int64, code (list);
        with `sensors`, of the recordings as those sensors would have made them."""
        parts = list(self.shard_arrays(sensors))
        merged: dict[str, Any] = {
            key: np.concatenate([p[key] for p in parts]) for key in ("features", "labels", "robot_index")
        }
        merged["code"] = [code for p in parts for code in p["code"]]
        return merged

    def shard_arrays(self, sensors: SensorModel | None = None) -> Iterator[dict[str, Any]]:
        """`arrays()` one shard at a time, so a pass over a large dataset (evaluation)
        never holds more than one shard's features."""
        for table in self._shard_tables(MODEL_COLUMNS):
            yield model_arrays(table, sensors, self._info.generation.seed)

    def ray_dataset(self, columns: list[str] | None = None) -> ray.data.Dataset:
        """The trial rows as a Ray Dataset over exactly the listed shards (all columns or
        just `columns`); an older format's derived columns computed in the read tasks."""
        import ray.data

        with self._layout.open_shard(self._info.shards[0].name) as parquet:  # one job writes every shard alike
            stored = parquet.schema_arrow.names
        dataset = ray.data.read_parquet(self.shard_paths(), filesystem=self._layout.filesystem)
        dataset = dataset.select_columns(columns_to_read(columns, stored))  # pushed down into the read
        if not derived_to_compute(columns, stored):
            return dataset
        return dataset.map_batches(with_derived_columns, fn_kwargs={"columns": columns}, batch_format="pyarrow")

    def _shard_tables(self, columns: list[str] | None) -> Iterator[pa.Table]:
        """One shard at a time, so a caller that reduces each never holds them all."""
        for shard in self._info.shards:
            yield self._layout.read_shard(shard.name, columns)


def model_arrays(table: pa.Table, sensors: SensorModel | None = None, seed: int = 0) -> dict[str, Any]:
    """The model's view of a table of trials (MODEL_COLUMNS at least, in format 4's columns
    as every reader gives them), as in `arrays()`; with `sensors`, their artefacts are
    drawn from the dataset's `seed` before the features are computed (schemas.sensed_trials)."""
    if sensors is not None:
        table = sensed_trials(table, sensors, seed)
    leg_class = column_array(table, "leg_class")[:, None]
    labels = np.concatenate([leg_class, column_array(table, "joint_codes")], axis=1)
    return {
        "features": table_inputs(table),
        "labels": labels.astype(np.int64),
        "robot_index": column_array(table, "robot_index").astype(np.int64),
        "code": table.column("code").to_pylist(),
    }
