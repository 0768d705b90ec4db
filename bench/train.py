"""Training throughput: the Ray Train loop vs a plain PyTorch loop, same model and data.

    .venv/bin/python bench/train.py --dataset DATASET [--model om] [--width 64] [--epochs 4]
                                    [--workers 1] [--batch-size 128]
    .venv/bin/python bench/train.py --synthetic 20000 [--window 160] ...   # no physics needed

Both loops run trainer.steps.train_epoch with the same model settings on the same
windows: the training split of DATASET, or random windows (throughput does not care what
the numbers mean). The plain loop holds them as tensors in this process and shuffles them
itself; the Ray Train loop (trainer.training.fit, one process per worker, one CPU each)
streams its shard from materialised Ray Data blocks. The plain loop gets as many torch
threads as the Ray run has workers. Rates are training windows per second over the
training phase of each epoch, median over epochs 2.. (epoch 1 warms up), fp32 and bf16
autocast. Target: Ray >= 0.9 x plain. Epochs should be seconds long: Ray Data's per-epoch
start is a fixed cost that dominates an epoch of a few batches.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np
import pyarrow as pa
import ray
import torch
from morphid.schemas.constants import DEFAULT_STEPS, NUM_FEATURES, SUBSTEPS_PER_STEP
from morphid.trainer.config import TrainConfig
from morphid.trainer.data import FEATURES, LABELS, split_datasets, window_length
from morphid.trainer.dataset import Dataset
from morphid.trainer.models import ARCHITECTURES, HEAD_SIZES, build_model
from morphid.trainer.registry import NormalisationCard
from morphid.trainer.splits import split_robots
from morphid.trainer.steps import train_epoch
from morphid.trainer.training import connect_ray, fit


def plain_loop(config: TrainConfig, features: np.ndarray, labels: np.ndarray, norm: NormalisationCard) -> list[float]:
    """Windows per second of each epoch of a single-process loop over in-memory tensors."""
    torch.manual_seed(config.split_seed)
    x, y = torch.from_numpy(features), torch.from_numpy(labels)
    model = build_model(
        config.architecture, config.width, features.shape[1], np.array(norm.mean), np.array(norm.std), config.dropout
    )
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    rates = []
    for _ in range(config.epochs):
        batches = ((x[i], y[i]) for i in torch.randperm(len(x)).split(config.batch_size))
        totals = train_epoch(
            model,
            batches,
            optimizer,
            leg_weight=config.leg_loss_weight,
            gradient_clip=ARCHITECTURES[config.architecture].gradient_clip,
            device=torch.device("cpu"),
            bf16=config.bf16,
        )
        rates.append(totals.count / totals.seconds)
    return rates


def ray_loop(
    config: TrainConfig, windows: dict[str, ray.data.Dataset], norm: NormalisationCard, window: int
) -> list[float]:
    """Windows per second of each epoch of the Ray Train loop."""
    return [h["train_samples_per_s"] for h in fit(config, windows, norm, window).history]


def dataset_windows(config: TrainConfig) -> tuple[np.ndarray, np.ndarray, dict[str, ray.data.Dataset]]:
    """The training split of a real dataset, as arrays and as the trainer's Ray datasets."""
    dataset = Dataset.open(config.dataset)
    split = split_robots(
        dataset.robots().column("code").to_pylist(), config.split_seed, config.test_fraction, config.val_fraction
    )
    arrays = dataset.arrays()
    train = np.isin(arrays["code"], sorted(split.train))
    return arrays["features"][train], arrays["labels"][train], split_datasets(dataset, split)


def synthetic_windows(count: int, window: int) -> tuple[np.ndarray, np.ndarray, dict[str, ray.data.Dataset]]:
    rng = np.random.default_rng(0)
    features = rng.normal(size=(count, window, NUM_FEATURES)).astype(np.float32)
    labels = np.stack([rng.integers(size, size=count) for size in HEAD_SIZES], axis=1)
    val = max(2, count // 10)
    windows = {"train": _blocks(features, labels), "val": _blocks(features[:val], labels[:val])}
    return features, labels, windows


def _blocks(features: np.ndarray, labels: np.ndarray, rows: int = 256) -> ray.data.Dataset:
    """Windows as Ray Data blocks of `rows`, like the shards of a generated dataset."""
    from ray.data.extensions import ArrowTensorArray

    tables = [
        pa.table(
            {
                FEATURES: ArrowTensorArray.from_numpy(features[i : i + rows]),
                LABELS: ArrowTensorArray.from_numpy(labels[i : i + rows]),
            }
        )
        for i in range(0, len(features), rows)
    ]
    return ray.data.from_arrow(tables).materialize()


def main() -> None:
    parser = argparse.ArgumentParser()
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--dataset", help="a generated dataset: its training split")
    source.add_argument("--synthetic", type=int, help="this many random training windows")
    parser.add_argument("--window", type=int, default=DEFAULT_STEPS * SUBSTEPS_PER_STEP, help="T of synthetic windows")
    parser.add_argument("--model", default="om", choices=sorted(ARCHITECTURES))
    parser.add_argument("--width", type=int, default=64)
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--batch-size", type=int, default=128)
    args = parser.parse_args()

    connect_ray()
    with tempfile.TemporaryDirectory() as registry:
        base = TrainConfig(
            dataset=args.dataset or "synthetic",
            registry=registry,
            architecture=args.model,
            width=args.width,
            epochs=args.epochs,
            batch_size=args.batch_size,
            workers=args.workers,
            patience=None,
        )
        if args.dataset:
            features, labels, windows = dataset_windows(base)
            window = window_length(Dataset.open(args.dataset))
        else:
            features, labels, windows = synthetic_windows(args.synthetic, args.window)
            window = args.window
        flat = features.reshape(-1, NUM_FEATURES)
        norm = NormalisationCard(mean=flat.mean(axis=0).tolist(), std=flat.std(axis=0).tolist(), count=len(flat))
        print(
            f"{args.model} H={args.width}: {len(features)} training windows of {window} x {NUM_FEATURES}, "
            f"batch {args.batch_size}, {args.epochs} epochs, {args.workers} worker(s) / torch thread(s)"
        )
        print(f"{'precision':>9} | {'plain PyTorch':>15} | {'Ray Train':>15} | ratio")
        torch.set_num_threads(args.workers)
        for bf16 in (False, True):
            config = base.model_copy(update={"bf16": bf16})
            start = time.perf_counter()
            plain = statistics.median(plain_loop(config, features, labels, norm)[1:] or [float("nan")])
            plain_s = time.perf_counter() - start
            start = time.perf_counter()
            ray_rate = statistics.median(ray_loop(config, windows, norm, window)[1:] or [float("nan")])
            ray_s = time.perf_counter() - start
            print(
                f"{'bf16' if bf16 else 'fp32':>9} | {plain:10.0f} win/s | {ray_rate:10.0f} win/s | {ray_rate / plain:5.2f}"
                f"   (wall: plain {plain_s:.1f} s, Ray incl. worker start {ray_s:.1f} s)"
            )


if __name__ == "__main__":
    main()
