"""Does predicting from each window and its mirror image together help a registered model?

The family is left-right symmetric, so a mirrored recording is a recording of the same
robot (the mirror augmentation trains on that). At prediction a model could average each
window's log-probabilities with its mirror's. This scores registered models on a dataset's
robots both ways (per robot, trials combined), so the idea is measured before it is built.

    .venv/bin/python bench/mirror_views.py --dataset /work/data/lc/held-out \
        /work/data/lc/models/stats-mlp-mirror-w512-4600/1 /work/data/lc/models/stats-mlp-mirror-w512-4600/2
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from morphid.schemas.features import mirror_inputs
from morphid.trainer.dataset import Dataset
from morphid.trainer.metrics import Metrics, combine_windows, score
from morphid.trainer.predict import Predictor


def with_mirror_views(predictor: Predictor, features: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(log-probabilities of the windows, the same averaged with their mirror images')."""
    plain = predictor.log_probs(features)
    mirrored = predictor.log_probs(mirror_inputs(features).astype(np.float32))
    averaged = [torch.log_softmax(torch.from_numpy((a + b) / 2), dim=1).numpy() for a, b in zip(plain, mirrored)]
    return plain, averaged


def robot_scores(predictor: Predictor, dataset: Dataset) -> tuple[Metrics, Metrics]:
    rows, truth, plain, averaged = [], [], [], []
    for shard in dataset.shard_arrays():
        a, b = with_mirror_views(predictor, shard["features"])
        rows.append(shard["robot_index"])
        truth.append(shard["labels"])
        plain.append(a)
        averaged.append(b)
    rows, truth = np.concatenate(rows), np.concatenate(truth)
    _, first = np.unique(rows, return_index=True)
    scores = []
    for parts in (plain, averaged):
        _, predicted = combine_windows([np.concatenate(head) for head in zip(*parts)], rows)
        scores.append(score(predicted, truth[first]))
    return scores[0], scores[1]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--dataset", type=Path, required=True, help="robots none of the models trained on")
    parser.add_argument("models", type=Path, nargs="+", help="registered model folders (models/<name>/<version>)")
    args = parser.parse_args()
    dataset = Dataset.open(args.dataset)
    print(f"{dataset.info.counts.robots} robots, {dataset.info.counts.trials} trials, per robot")
    for folder in args.models:
        for label, m in zip(("plain", "mirror views"), robot_scores(Predictor.load(folder), dataset)):
            joints = ", ".join(f"{j:.3f}" for j in m.jnt_acc)
            print(f"{folder}  {label:13s} Leg-Acc {m.leg_acc:.3f}  Jnt-Acc {m.jnt_acc_mean:.3f}  ({joints})")


if __name__ == "__main__":
    main()
