"""The training data path: Parquet shards -> Ray Data -> one window (trial) per row.

A window is one trial, (T, 33) model inputs (schemas.model_inputs.INPUT_NAMES) with its 7 labels; T = steps x 16 (160 for the
paper's protocol). By default features are computed once per split in Ray tasks and the
result is materialised in the object store (spilling to disk when it is full), because
every epoch reads each window again and recomputing the features each time would cost more
CPU than the small models spend training on them. The windows take ~2x the shards' bytes,
so a dataset whose windows outgrow the object stores and their spill disks is streamed
instead (`stream`): every epoch reads the shards again and recomputes the features in the
read tasks, and nothing but the blocks in flight is held. Either way the workers read their
part with `ray.train.get_dataset_shard`.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from morphid.schemas.constants import SUBSTEPS_PER_STEP
from morphid.schemas.model_inputs import NUM_INPUTS
from morphid.schemas.world import SensorModel
from morphid.trainer.dataset import MODEL_COLUMNS, Dataset, model_arrays
from morphid.trainer.registry import NormalisationCard
from morphid.trainer.splits import RobotSplit

if TYPE_CHECKING:
    import ray.data
    import torch

FEATURES, LABELS = "features", "labels"
SHUFFLE_BUFFER_BATCHES = 8  # local shuffle buffer, in batches: mixes several shards per batch


def window_length(dataset: Dataset) -> int:
    """T, the sub-steps per trial of this dataset."""
    return dataset.info.generation.babbling.steps * SUBSTEPS_PER_STEP


class _SplitWindows:
    """map_batches function: keep the trials of one split's codes, as model rows (seen
    through `sensors` when given, their draws from the dataset's `seed`)."""

    def __init__(self, codes: frozenset[str], sensors: SensorModel | None = None, seed: int = 0) -> None:
        self._codes = pa.array(sorted(codes), type=pa.string())
        self._sensors, self._seed = sensors, seed

    def __call__(self, table: pa.Table) -> dict[str, np.ndarray]:
        kept = table.filter(pc.is_in(table["code"], value_set=self._codes))
        arrays = model_arrays(kept, self._sensors, self._seed)
        return {FEATURES: arrays["features"], LABELS: arrays["labels"]}


def split_datasets(
    dataset: Dataset,
    split: RobotSplit,
    names: tuple[str, ...] = ("train", "val"),
    *,
    stream: bool = False,
    sensors: SensorModel | None = None,
) -> dict[str, ray.data.Dataset]:
    """One Ray Dataset of windows per named split (columns features, labels): materialised,
    or with `stream` computed again from the shards on every pass; with `sensors`, of the
    recordings as those sensors would have made them."""
    base = dataset.ray_dataset(columns=MODEL_COLUMNS)
    seed = dataset.info.generation.seed
    windows = {
        name: base.map_batches(_SplitWindows(split.of(name), sensors, seed), batch_format="pyarrow", batch_size=None)
        for name in names
    }
    return windows if stream else {name: w.materialize() for name, w in windows.items()}


def _moments(batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Count, mean and sum of squared deviations of one batch, per feature (float64)."""
    x = batch[FEATURES].reshape(-1, NUM_INPUTS).astype(np.float64)
    mean = x.mean(axis=0) if len(x) else np.zeros(NUM_INPUTS)
    return {"count": np.array([len(x)]), "mean": mean[None], "m2": ((x - mean) ** 2).sum(axis=0)[None]}


def feature_normalisation(windows: ray.data.Dataset) -> NormalisationCard:
    """Mean and std of each feature over the windows, from per-block moments combined
    with Chan's parallel formula (stable where sum-of-squares would cancel)."""
    count, mean, m2 = 0, np.zeros(NUM_INPUTS), np.zeros(NUM_INPUTS)
    for part in windows.map_batches(_moments, batch_format="numpy", batch_size=None).iter_rows():
        n = int(part["count"])
        if n == 0:
            continue
        delta = part["mean"] - mean
        total = count + n
        mean = mean + delta * n / total
        m2 = m2 + part["m2"] + delta**2 * count * n / total
        count = total
    if count == 0:
        raise ValueError("the training split has no windows to take statistics from")
    return NormalisationCard(mean=mean.tolist(), std=np.sqrt(m2 / count).tolist(), count=count)


def torch_batches(
    shard: ray.data.DataIterator, batch_size: int, shuffle_seed: int | None = None
) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
    """(features, labels) batches of a worker's dataset shard, on the worker's device;
    shuffled through a local buffer when a seed is given (vary it per epoch and worker)."""
    import torch

    batches = shard.iter_torch_batches(
        batch_size=batch_size,
        dtypes={FEATURES: torch.float32, LABELS: torch.int64},
        local_shuffle_buffer_size=None if shuffle_seed is None else batch_size * SHUFFLE_BUFFER_BATCHES,
        local_shuffle_seed=shuffle_seed,
    )
    for batch in batches:
        yield batch[FEATURES], batch[LABELS]
