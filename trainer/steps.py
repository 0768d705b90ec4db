"""One epoch of training or validation over any iterable of (features, labels) batches.

The Ray Train loop and the plain-PyTorch baseline of bench/train.py both run these, so
the benchmark compares data paths and orchestration, never two versions of the step.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from morphid.trainer.augment import rename_half
from morphid.trainer.metrics import NUM_HEADS
from morphid.trainer.models import Logits
from torch import nn


@dataclass
class EpochTotals:
    """Sums over an epoch's windows; add two to merge, `as_tensor` to all-reduce."""

    count: float = 0.0
    loss_sum: float = 0.0
    correct: list[float] = field(default_factory=lambda: [0.0] * NUM_HEADS)
    seconds: float = 0.0

    def add(self, loss: torch.Tensor, logits: Logits, labels: torch.Tensor) -> None:
        n = len(labels)
        self.count += n
        self.loss_sum += float(loss) * n
        for head, values in enumerate(logits):
            self.correct[head] += float((values.argmax(dim=1) == labels[:, head]).sum())

    def as_tensor(self) -> torch.Tensor:
        return torch.tensor([self.count, self.loss_sum, *self.correct], dtype=torch.float64)

    @classmethod
    def from_tensor(cls, values: torch.Tensor, seconds: float) -> EpochTotals:
        count, loss_sum, *correct = values.tolist()
        return cls(count, loss_sum, correct, seconds)

    @property
    def loss(self) -> float:
        return self.loss_sum / self.count if self.count else float("nan")

    @property
    def head_acc(self) -> list[float]:
        return [c / self.count if self.count else float("nan") for c in self.correct]

    def summary(self, prefix: str) -> dict[str, float]:
        """loss, leg / joint-mean / 7-head accuracy, samples per second, with a prefix."""
        acc = self.head_acc
        return {
            f"{prefix}_loss": self.loss,
            f"{prefix}_leg_acc": acc[0],
            f"{prefix}_jnt_acc": sum(acc[1:]) / (NUM_HEADS - 1),
            f"{prefix}_tot_acc": sum(acc) / NUM_HEADS,
            f"{prefix}_samples_per_s": self.count / self.seconds if self.seconds else 0.0,
        }


def morphology_loss(logits: Logits, labels: torch.Tensor, leg_weight: float) -> torch.Tensor:
    """L = lambda CE_leg + (1 - lambda) mean of the 6 CE_joint (spec 5)."""
    leg = F.cross_entropy(logits[0].float(), labels[:, 0])
    joints = torch.stack([F.cross_entropy(x.float(), labels[:, h]) for h, x in enumerate(logits[1:], start=1)])
    return leg_weight * leg + (1.0 - leg_weight) * joints.mean()


def autocast(device: torch.device, bf16: bool) -> contextlib.AbstractContextManager:
    """bfloat16 autocast on the device when asked (works on CPU as on GPU), else nothing."""
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()


def train_epoch(
    model: nn.Module,
    batches: Iterable[tuple[torch.Tensor, torch.Tensor]],
    optimizer: torch.optim.Optimizer,
    *,
    leg_weight: float,
    gradient_clip: float | None,
    device: torch.device,
    bf16: bool = False,
    rename_legs: bool = False,
) -> EpochTotals:
    """One pass of optimisation; with rename_legs, half the windows have legs 1 and 2 renamed
    (trainer.augment). Batches of one window are skipped: BatchNorm cannot take
    statistics from a single sample (the data shards of all workers have equal row counts,
    so every worker skips the same step and DDP stays in lockstep)."""
    model.train()
    totals, start = EpochTotals(), time.perf_counter()
    for features, labels in batches:
        if len(labels) < 2:
            continue
        features, labels = features.to(device), labels.to(device)
        if rename_legs:
            features, labels = rename_half(features, labels)
        with autocast(device, bf16):
            logits = model(features)
        loss = morphology_loss(logits, labels, leg_weight)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if gradient_clip is not None:
            nn.utils.clip_grad_norm_(model.parameters(), gradient_clip)
        optimizer.step()
        totals.add(loss.detach(), logits, labels)
    totals.seconds = time.perf_counter() - start
    return totals


@torch.no_grad()
def validate_epoch(
    model: nn.Module,
    batches: Iterable[tuple[torch.Tensor, torch.Tensor]],
    *,
    leg_weight: float,
    device: torch.device,
    bf16: bool = False,
) -> EpochTotals:
    """Loss and per-head accuracy of the model in evaluation mode."""
    model.eval()
    totals, start = EpochTotals(), time.perf_counter()
    for features, labels in batches:
        features, labels = features.to(device), labels.to(device)
        with autocast(device, bf16):
            logits = model(features)
        totals.add(morphology_loss(logits, labels, leg_weight), logits, labels)
    totals.seconds = time.perf_counter() - start
    return totals
