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

from morphid.schemas.model_inputs import mirror_inputs
from morphid.trainer.dataset import Dataset
from morphid.trainer.evaluation import evaluate
from morphid.trainer.metrics import Metrics
from morphid.trainer.predict import Predictor


class MirrorViews:
    """A predictor whose window log-probabilities are averaged with their mirror image's;
    what trainer.evaluation.evaluate needs of a predictor is `log_probs`."""

    def __init__(self, predictor: Predictor) -> None:
        self._predictor = predictor

    def log_probs(self, features: np.ndarray) -> list[np.ndarray]:
        plain = self._predictor.log_probs(features)
        mirrored = self._predictor.log_probs(mirror_inputs(features).astype(np.float32))
        return [torch.log_softmax(torch.from_numpy((a + b) / 2), dim=1).numpy() for a, b in zip(plain, mirrored)]


def robot_scores(predictor: Predictor, dataset: Dataset) -> tuple[Metrics, Metrics]:
    """Per-robot metrics on every robot of `dataset`, plain and with mirror views."""
    codes = set(dataset.robots().column("code").to_pylist())
    return evaluate(predictor, dataset, codes).robots, evaluate(MirrorViews(predictor), dataset, codes).robots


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
