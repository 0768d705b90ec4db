"""Using a model: rebuild it from its folder, predict windows, robots and raw trials.

A robot is predicted from all the windows (trials) it is given at once: per head, the
class with the largest summed log-probability. That is the path the evaluation measures
and the predict endpoint serves, so the two cannot drift apart.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from morphid.schemas.model_inputs import NUM_INPUTS, POSE_COLUMNS, trial_inputs
from morphid.schemas.morphology import Labels, RobotCode
from morphid.trainer.metrics import robot_probabilities
from morphid.trainer.models import ARCHITECTURES, MIN_WINDOW, Classifier, build_model
from morphid.trainer.registry import MODEL_FILE, ModelCard

WEIGHTS_FILE = "weights.pt"
PREDICT_BATCH = 1024  # windows per forward pass when predicting


@dataclass(frozen=True)
class RobotPrediction:
    """The whole robot: code and labels, and per head the mean probability, over the
    windows, of the class chosen."""

    code: str
    labels: Labels
    confidence: tuple[float, ...]  # leg head, then the 6 joint heads
    windows: int

    def to_dict(self) -> dict:
        return {
            "code": self.code,
            "leg_class": self.labels.leg,
            "leg_class_unordered": self.labels.leg_unordered,
            "joint_codes": list(self.labels.joints),
            "confidence": list(self.confidence),
            "windows": self.windows,
        }


def save_weights(model: Classifier, folder: str | os.PathLike[str]) -> Path:
    path = Path(folder) / WEIGHTS_FILE
    torch.save(model.state_dict(), path)
    return path


class Predictor:
    """A classifier in evaluation mode on the CPU (or `device`), with numpy in and out."""

    def __init__(
        self,
        model: Classifier,
        window: int,
        card: ModelCard | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.window = window  # T the model was trained on
        self.card = card

    @property
    def reads_pose(self) -> bool:
        """Whether the model reads the base's absolute pose (inputs beyond the spec's 30)."""
        return any(c in POSE_COLUMNS for c in ARCHITECTURES[self.model.architecture].columns)

    @classmethod
    def load(cls, folder: str | os.PathLike[str], device: str | torch.device = "cpu") -> Predictor:
        """A model from its registry folder: model.json and weights.pt, nothing else."""
        folder = Path(folder)
        card = ModelCard.model_validate_json((folder / MODEL_FILE).read_text())
        arch, norm = card.architecture, card.normalisation
        model = build_model(arch.name, arch.width, arch.window, np.array(norm.mean), np.array(norm.std), arch.dropout)
        model.load_state_dict(torch.load(folder / WEIGHTS_FILE, map_location="cpu", weights_only=True))
        return cls(model, arch.window, card, device)

    @torch.no_grad()
    def log_probs(self, features: np.ndarray, batch_size: int = PREDICT_BATCH) -> list[np.ndarray]:
        """Per head, log-softmax (N, classes) float32 of windows (N, T, 33)."""
        features = self._check(features)
        parts: list[list[np.ndarray]] = []
        for start in range(0, len(features), batch_size):
            batch = torch.from_numpy(features[start : start + batch_size]).to(self.device)
            parts.append([torch.log_softmax(x.float(), dim=1).cpu().numpy() for x in self.model(batch)])
        return [np.concatenate(head) for head in zip(*parts)]

    @torch.no_grad()
    def latent(self, features: np.ndarray) -> np.ndarray:
        """z (N, H) of windows (N, T, 30)."""
        return self.model.get_latent(torch.from_numpy(self._check(features)).to(self.device)).cpu().numpy()

    def predict_robot(self, features: np.ndarray) -> RobotPrediction:
        """One robot from its windows (K, T, 30), combined."""
        log_probs = self.log_probs(features)
        predicted = [int(p.argmax()) for p in robot_probabilities(log_probs)]
        leg, *joints = predicted
        labels = Labels(leg, tuple(joints))  # type: ignore[arg-type]
        confidence = tuple(float(np.exp(head[:, c]).mean()) for head, c in zip(log_probs, predicted))
        return RobotPrediction(str(RobotCode.from_labels(labels)), labels, confidence, len(features))

    def predict_trials(
        self, targets: np.ndarray, base_position: np.ndarray, base_orientation: np.ndarray, joint_positions: np.ndarray
    ) -> RobotPrediction:
        """One robot from raw recorded trials (K, T, 12), (K, T+1, 3), (K, T+1, 4) quaternion
        x y z w, (K, T+1, 12) rad, as the dataset stores them (spec 3.2)."""
        return self.predict_robot(trial_inputs(targets, base_position, base_orientation, joint_positions))

    def _check(self, features: np.ndarray) -> np.ndarray:
        features = np.ascontiguousarray(features, dtype=np.float32)
        if features.ndim != 3 or features.shape[2] != NUM_INPUTS or len(features) == 0:
            raise ValueError(f"model inputs must be (N >= 1, T, {NUM_INPUTS}), got {features.shape}")
        if features.shape[1] < MIN_WINDOW:
            raise ValueError(f"windows must have at least {MIN_WINDOW} sub-steps, got {features.shape[1]}")
        if not np.isfinite(features).all():
            raise ValueError("features contain NaN or inf")
        return features
