"""The same dataset, config and seed train the same model: bit-identical weights and
metrics with one Ray Train worker. The dataset has one robot per shard, so Ray Data
has eight blocks whose completion order varies from run to run (with two shards the
order rarely changes and the test would prove little)."""

import numpy as np
import pytest
import torch
from morphid.schemas.generation import GenerateSpec
from morphid.trainer.config import TrainConfig
from morphid.trainer.data import split_datasets
from morphid.trainer.dataset import Dataset
from morphid.trainer.splits import split_robots
from morphid.trainer.training import ordered_data, run_training
from morphid.workers.generate import run_generation

SPEC = GenerateSpec(robots=8, seed=1, shard_size=1, babbling={"trials": 4, "steps": 2})


@pytest.fixture(scope="module")
def blocks(ray_local, tmp_path_factory):
    root = tmp_path_factory.mktemp("repro") / "blocks"
    run_generation(SPEC, str(root), "blocks")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("RAY_TRAIN_HEALTH_CHECK_INTERVAL_S", "0.1")  # see tests/test_training.py
        yield Dataset.open(root)


def _timeless(history):
    """Per-epoch metrics without the wall-clock ones (seconds, samples per second)."""
    return [{k: v for k, v in h.items() if k != "epoch_s" and not k.endswith("_samples_per_s")} for h in history]


def test_windows_come_in_dataset_order(blocks):
    split = split_robots(blocks.robots().column("code").to_pylist(), 0, 0.2, 0.1)
    arrays = blocks.arrays()
    expected = arrays["labels"][np.isin(arrays["code"], sorted(split.train))]
    for _ in range(2):
        with ordered_data():
            windows = split_datasets(blocks, split, ("train",))["train"]
        got = np.concatenate([b["labels"] for b in windows.iter_batches(batch_size=None, batch_format="numpy")])
        np.testing.assert_array_equal(got, expected)


def test_same_dataset_config_and_seed_train_the_same_model(blocks, tmp_path):
    """Two runs of one config into two registries, so the second cannot pick up anything
    the first left behind (a run folder of the same config is resumed, not retrained),
    with dropout, training noise, mirroring and leg renaming on (all four draw from torch's RNG). The
    second streams its windows from the shards every epoch instead of materialising them
    once: that changes where the windows live, not the model."""
    runs = []
    for name, stream in (("a", False), ("b", True)):
        config = TrainConfig(
            dataset=blocks.root,
            registry=str(tmp_path / name),
            epochs=3,
            batch_size=8,
            learning_rate=3e-3,
            width=16,
            dropout=0.3,
            noise_std=0.1,
            mirror=True,
            rename_legs=True,
            patience=None,
            stream=stream,
        )
        runs.append(run_training(config))
    a, b = (torch.load(r.path / "weights.pt", weights_only=True) for r in runs)
    assert a.keys() == b.keys()
    assert [k for k in a if not torch.equal(a[k], b[k])] == []
    assert runs[0].card.normalisation == runs[1].card.normalisation
    assert _timeless(runs[0].history()) == _timeless(runs[1].history())
    assert runs[0].card.metrics == runs[1].card.metrics
