"""What a per-epoch checkpoint holds: enough to continue a run as if it never stopped.

Besides the weights and the optimiser, it keeps the best weights so far (early stopping
returns those, not the last ones), the early-stopping counters and the metric history, so
a resumed run's history and its stopping decision are those of an uninterrupted run.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from typing import Any

import torch

STATE_FILE = "state.pt"
EARLY_STOPPING, ALL_EPOCHS = "early_stopping", "epochs"  # TrainState.stop_reason


@dataclass
class TrainState:
    epoch: int = 0  # epochs completed
    model: dict[str, Any] = field(default_factory=dict)
    optimizer: dict[str, Any] = field(default_factory=dict)
    best_model: dict[str, Any] = field(default_factory=dict)
    best_epoch: int = 0
    best_val_loss: float = float("inf")  # the validation loss of the best epoch
    best_score: float = float("inf")  # the monitored metric of the best epoch, as lower-is-better
    stopped_early: bool = False
    history: list[dict[str, float]] = field(default_factory=list)
    resumed_at: list[int] = field(default_factory=list)  # epochs completed when each resume began

    def save(self, directory: str | os.PathLike[str]) -> None:
        torch.save(asdict(self), os.path.join(directory, STATE_FILE))

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> TrainState:
        """weights_only: a checkpoint is data, never code to unpickle."""
        return cls(**torch.load(os.path.join(directory, STATE_FILE), map_location="cpu", weights_only=True))

    def record(
        self,
        metrics: dict[str, float],
        model_state: dict[str, Any],
        optimizer_state: dict[str, Any],
        patience: int | None,
        monitor: str = "val_loss",
    ) -> None:
        """Book one finished epoch: history, best weights, the early-stopping verdict.

        `monitor` names the metric the best epoch is chosen by: a loss falls, an accuracy
        (any other name) rises."""
        self.epoch = int(metrics["epoch"])
        self.history.append(metrics)
        self.model, self.optimizer = model_state, optimizer_state
        score = metrics[monitor] if monitor.endswith("loss") else -metrics[monitor]
        if score < self.best_score:
            self.best_score, self.best_val_loss, self.best_epoch = score, metrics["val_loss"], self.epoch
            self.best_model = {k: v.detach().clone() for k, v in model_state.items()}
        self.stopped_early = patience is not None and self.epoch - self.best_epoch >= patience

    def finished(self, epochs: int) -> bool:
        return self.stopped_early or self.epoch >= epochs

    def stop_reason(self, epochs: int) -> str:
        """Why the run ended: "early_stopping" when patience ended it before `epochs`,
        else "epochs" (it ran them all, even if patience ran out on the last one)."""
        return EARLY_STOPPING if self.stopped_early and self.epoch < epochs else ALL_EPOCHS
