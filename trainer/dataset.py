"""Reads a committed dataset: the one class that knows the layout from the reading side.

It trusts only the shard list in meta/info.json (never a glob), so files a crashed or
running job left in data/ are invisible, and it can check each shard's sha256 before use.
"""

from __future__ import annotations

import os
import posixpath
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq
from morphid.schemas.dataset_format import (
    INFO_PATH,
    ROBOTS_PATH,
    STATS_PATH,
    DatasetInfo,
    FeatureStats,
    NotADatasetError,
    column_array,
    resolve_path,
    shard_path,
    table_inputs,
    verify_shard,
)
from pydantic import ValidationError

if TYPE_CHECKING:
    import ray.data
    import torch

MODEL_COLUMNS = [  # the trial columns the model's view (`model_arrays`) is computed from
    "robot_index",
    "code",
    "leg_class",
    "joint_codes",
    "targets",
    "base_position",
    "base_orientation",
    "joint_positions",
]


class Dataset:
    """A committed dataset on local disk or behind a pyarrow filesystem URI."""

    def __init__(self, filesystem: pafs.FileSystem, base: str, info: DatasetInfo) -> None:
        self._filesystem = filesystem
        self._base = base
        self._info = info

    @classmethod
    def open(cls, root: str | os.PathLike[str], *, verify: bool = False) -> Dataset:
        """Open the dataset at `root` (path or URI); with `verify`, check every shard's
        sha256 first (reads all bytes once)."""
        filesystem, base = resolve_path(root)
        path = posixpath.join(base, INFO_PATH)
        if filesystem.get_file_info(path).type != pafs.FileType.File:
            raise NotADatasetError(f"{os.fspath(root)}: not a committed morphid dataset (no {INFO_PATH})")
        with filesystem.open_input_stream(path) as stream:
            text = stream.read()
        try:
            info = DatasetInfo.model_validate_json(text)
        except ValidationError as error:
            raise ValueError(f"{path}: invalid info.json: {error}") from None
        dataset = cls(filesystem, base, info)
        if verify:
            dataset.verify()
        return dataset

    @property
    def info(self) -> DatasetInfo:
        return self._info

    @property
    def root(self) -> str:
        """The dataset folder as a path inside `filesystem`."""
        return self._base

    @property
    def filesystem(self) -> pafs.FileSystem:
        return self._filesystem

    def verify(self) -> None:
        """Raise ShardIntegrityError naming the first shard that is missing or altered."""
        for shard in self._info.shards:
            verify_shard(self._filesystem, self._base, shard)

    def shard_paths(self) -> list[str]:
        """Paths (inside `filesystem`) of the shards info.json lists, in its order."""
        return [posixpath.join(self._base, shard_path(s.name)) for s in self._info.shards]

    def robots(self) -> pa.Table:
        """meta/robots.parquet, one row per robot; `.to_pandas()` for a DataFrame."""
        return pq.read_table(posixpath.join(self._base, ROBOTS_PATH), filesystem=self._filesystem)

    def trials(self, columns: list[str] | None = None) -> pa.Table:
        """All shards as one table, one row per trial (array columns stay FixedSizeList)."""
        return pa.concat_tables(list(self._shard_tables(columns)))

    def arrays(self) -> dict[str, Any]:
        """The model's view, shard by shard: features (N, T, 33) float32 model inputs, labels (N, 7)
        int64 (leg class, then the six joint codes), robot_index (N,) int64, code (list)."""
        parts = list(self.shard_arrays())
        merged: dict[str, Any] = {
            key: np.concatenate([p[key] for p in parts]) for key in ("features", "labels", "robot_index")
        }
        merged["code"] = [code for p in parts for code in p["code"]]
        return merged

    def shard_arrays(self) -> Iterator[dict[str, Any]]:
        """`arrays()` one shard at a time, so a pass over a large dataset (evaluation)
        never holds more than one shard's features."""
        for table in self._shard_tables(MODEL_COLUMNS):
            yield model_arrays(table)

    def torch_tensors(self) -> dict[str, torch.Tensor]:
        """`arrays()` as tensors (features, labels, robot_index); codes are not tensors."""
        import torch

        arrays = self.arrays()
        return {key: torch.from_numpy(arrays[key]) for key in ("features", "labels", "robot_index")}

    def ray_dataset(self, columns: list[str] | None = None) -> ray.data.Dataset:
        """The trial rows as a Ray Dataset over exactly the listed shards (raw columns,
        all of them or just `columns`)."""
        import ray.data

        dataset = ray.data.read_parquet(self.shard_paths(), filesystem=self._filesystem)
        return dataset if columns is None else dataset.select_columns(columns)  # pushed down into the read

    def stats(self) -> FeatureStats:
        """meta/stats.json: per-feature mean/std for normalising the model input."""
        with self._filesystem.open_input_stream(posixpath.join(self._base, STATS_PATH)) as stream:
            return FeatureStats.model_validate_json(stream.read())

    def _shard_tables(self, columns: list[str] | None) -> Iterator[pa.Table]:
        """One shard at a time, so a caller that reduces each never holds them all."""
        for path in self.shard_paths():
            yield pq.read_table(path, columns=columns, filesystem=self._filesystem)


def model_arrays(table: pa.Table) -> dict[str, Any]:
    """The model's view of a table of trials (MODEL_COLUMNS at least), as in `arrays()`."""
    leg_class = column_array(table, "leg_class")[:, None]
    labels = np.concatenate([leg_class, column_array(table, "joint_codes")], axis=1)
    return {
        "features": table_inputs(table),
        "labels": labels.astype(np.int64),
        "robot_index": column_array(table, "robot_index").astype(np.int64),
        "code": table.column("code").to_pylist(),
    }
