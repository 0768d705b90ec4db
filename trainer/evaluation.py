"""Scoring a model on held-out robots, window by window and robot by robot.

The pass streams the dataset one shard at a time, so it never holds more than a shard of
features; what it keeps per window is 7 labels and the heads' log-probabilities.
"""

from __future__ import annotations

from collections.abc import Set
from dataclasses import dataclass

import numpy as np
from morphid.schemas.world import SensorModel
from morphid.trainer.dataset import Dataset
from morphid.trainer.metrics import Metrics, combine_windows, leg_confusion, score
from morphid.trainer.predict import Predictor
from morphid.trainer.registry import RegisteredModel
from morphid.trainer.splits import held_out


@dataclass(frozen=True)
class Evaluation:
    dataset_id: str
    windows: Metrics  # each trial predicted on its own
    robots: Metrics  # all trials of a robot combined
    windows_per_robot: float
    leg_confusion: np.ndarray  # (30, 30) windows, row = true class
    robot_codes: tuple[str, ...]  # per robot, ascending robot_index
    robot_predicted: np.ndarray  # (robots, 7) combined predictions
    robot_truth: np.ndarray  # (robots, 7) their labels
    correct_codes: tuple[str, ...]  # robots identified exactly (all 7 heads, combined)

    def to_dict(self) -> dict:
        return {
            "dataset_id": self.dataset_id,
            "windows": self.windows.to_dict(),
            "robots": self.robots.to_dict(),
            "windows_per_robot": self.windows_per_robot,
            "leg_confusion": self.leg_confusion.tolist(),
            "correct_codes": list(self.correct_codes),
        }


def evaluate(predictor: Predictor, dataset: Dataset, codes: Set[str], sensors: SensorModel | None = None) -> Evaluation:
    """Spec 6 metrics of the predictor on every trial of the robots with these codes, as
    `sensors` would have recorded them when given (the shards hold the physics' truth)."""
    robot_index, labels, codes_of_rows, log_probs = [], [], [], []
    for shard in dataset.shard_arrays(sensors):
        keep = np.fromiter((c in codes for c in shard["code"]), dtype=bool, count=len(shard["code"]))
        if not keep.any():
            continue
        robot_index.append(shard["robot_index"][keep])
        labels.append(shard["labels"][keep])
        codes_of_rows += [c for c, k in zip(shard["code"], keep) if k]
        log_probs.append(predictor.log_probs(shard["features"][keep]))
    if not robot_index:
        raise ValueError(f"dataset {dataset.info.dataset_id} has none of the {len(codes)} held-out robots")
    rows = np.concatenate(robot_index)
    truth = np.concatenate(labels)
    heads = [np.concatenate(head) for head in zip(*log_probs)]
    window_predicted = np.stack([head.argmax(axis=1) for head in heads], axis=1)
    ids, robot_predicted = combine_windows(heads, rows)
    _, first = np.unique(rows, return_index=True)  # a row of each robot, in the order of ids
    robot_truth, robot_codes = truth[first], tuple(codes_of_rows[i] for i in first)
    exact = (robot_predicted == robot_truth).all(axis=1)
    return Evaluation(
        dataset_id=dataset.info.dataset_id,
        windows=score(window_predicted, truth),
        robots=score(robot_predicted, robot_truth),
        windows_per_robot=len(rows) / len(ids),
        leg_confusion=leg_confusion(window_predicted[:, 0], truth[:, 0]),
        robot_codes=robot_codes,
        robot_predicted=robot_predicted,
        robot_truth=robot_truth,
        correct_codes=tuple(c for c, ok in zip(robot_codes, exact) if ok),
    )


def evaluate_model(registered: RegisteredModel, dataset: Dataset, sensors: SensorModel | None = None) -> Evaluation:
    """A registered model on the robots of `dataset` it never trained or validated on:
    its test split on its own dataset, every unseen robot on another one."""
    codes = dataset.robots().column("code").to_pylist()
    return evaluate(Predictor.load(registered.path), dataset, held_out(codes, registered.split()), sensors)
