"""The metrics of spec 6 on integer predictions: pure numpy, no model in sight.

Predictions and truths are (N, 7) integer arrays in label order (leg class, then the six
joint codes). The same functions score single windows and robots whose windows were
combined, so the two levels can never be computed differently.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from morphid.schemas.constants import MAX_JOINT_DISTANCE, NUM_JOINT_HEADS, NUM_LEG_CLASSES, NUM_LEG_CLASSES_UNORDERED
from morphid.schemas.morphology import LEG_PAIRS, UNORDERED_LEG_PAIRS, joint_distance, unordered_leg_class

NUM_HEADS = 1 + NUM_JOINT_HEADS  # the leg head, then the joint heads
_TO_UNORDERED = np.array([unordered_leg_class(k) for k in range(len(LEG_PAIRS))])
if len(LEG_PAIRS) != NUM_LEG_CLASSES or len(UNORDERED_LEG_PAIRS) != NUM_LEG_CLASSES_UNORDERED:
    raise AssertionError("label tables disagree with the spec's class counts")


@dataclass(frozen=True)
class Metrics:
    """Spec 6 on one set of predictions; accuracies are fractions, Err-Dist is d / 6."""

    count: int
    leg_acc: float  # 30-class ordered pair
    leg_acc_unordered: float  # 15-class, the release's comparison
    jnt_acc: tuple[float, ...]  # per joint head
    jnt_acc_mean: float
    tot_acc: float  # mean over the 7 heads
    exact_rate: float  # all 7 right: the whole robot identified
    err_dist_mean: tuple[float, ...]  # per joint head
    err_dist_std: tuple[float, ...]
    err_dist_mean_all: float
    leg_class_acc: tuple[float | None, ...]  # per true leg class; None where it never occurs
    leg_class_count: tuple[int, ...]

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> Metrics:
        """Inverse of to_dict (JSON turns the tuples into lists)."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


def score(predicted: np.ndarray, true: np.ndarray) -> Metrics:
    """All of spec 6 for (N, 7) predictions against (N, 7) labels; N must be > 0."""
    predicted, true = np.asarray(predicted), np.asarray(true)
    if predicted.shape != true.shape or predicted.ndim != 2 or predicted.shape[1] != NUM_HEADS:
        raise ValueError(f"predicted and true must both be (N, {NUM_HEADS}), got {predicted.shape} and {true.shape}")
    if len(true) == 0:
        raise ValueError("no predictions to score")
    right = predicted == true
    head_acc = right.mean(axis=0)
    distance = joint_distance(predicted[:, 1:], true[:, 1:]) / MAX_JOINT_DISTANCE
    leg_true, leg_right = true[:, 0], right[:, 0]
    counts = np.bincount(leg_true, minlength=NUM_LEG_CLASSES)
    hits = np.bincount(leg_true, weights=leg_right, minlength=NUM_LEG_CLASSES)
    return Metrics(
        count=len(true),
        leg_acc=float(head_acc[0]),
        leg_acc_unordered=float(np.mean(_TO_UNORDERED[predicted[:, 0]] == _TO_UNORDERED[leg_true])),
        jnt_acc=_floats(head_acc[1:]),
        jnt_acc_mean=float(head_acc[1:].mean()),
        tot_acc=float(head_acc.mean()),
        exact_rate=float(right.all(axis=1).mean()),
        err_dist_mean=_floats(distance.mean(axis=0)),
        err_dist_std=_floats(distance.std(axis=0)),
        err_dist_mean_all=float(distance.mean()),
        leg_class_acc=tuple(float(h / c) if c else None for h, c in zip(hits, counts)),
        leg_class_count=tuple(int(c) for c in counts),
    )


def leg_confusion(predicted_leg: np.ndarray, true_leg: np.ndarray) -> np.ndarray:
    """(30, 30) counts, row = true leg class, column = predicted."""
    matrix = np.zeros((NUM_LEG_CLASSES, NUM_LEG_CLASSES), dtype=np.int64)
    np.add.at(matrix, (np.asarray(true_leg), np.asarray(predicted_leg)), 1)
    return matrix


def combine_windows(log_probs: Sequence[np.ndarray], groups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One prediction per group (robot) from several windows: per head, the class with the
    largest summed log-probability (the windows as independent evidence).

    log_probs holds 7 arrays (N, classes); returns (sorted group ids (G,), predicted (G, 7)).
    """
    ids, inverse = np.unique(np.asarray(groups), return_inverse=True)
    predicted = np.empty((len(ids), len(log_probs)), dtype=np.int64)
    for head, values in enumerate(log_probs):
        summed = np.zeros((len(ids), values.shape[1]), dtype=np.float64)
        np.add.at(summed, inverse, values)
        predicted[:, head] = summed.argmax(axis=1)
    return ids, predicted


def robot_probabilities(log_probs: Sequence[np.ndarray]) -> list[np.ndarray]:
    """One robot's windows (7 arrays (K, classes)) combined as combine_windows does, kept
    as a probability vector per head (renormalised) so callers can report top-k."""
    out = []
    for head in log_probs:
        total = head.astype(np.float64).sum(axis=0)
        p = np.exp(total - total.max())
        out.append(p / p.sum())
    return out


def _floats(values: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in values)
