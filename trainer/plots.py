"""The report's figures as PNG files: Fig. 4 style accuracy bars, the leg-class confusion
matrix and learning curves.

Matplotlib's object API (Figure, no pyplot) keeps no global state and needs no display,
so plots can be drawn from any thread or Ray worker.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from morphid.schemas.constants import PAPER_JNT_ACC_MEAN, PAPER_LEG_ACC
from morphid.schemas.morphology import LEG_PAIRS
from morphid.trainer.metrics import Metrics

DPI = 120
_GROUPS = (("Leg-Acc", "leg_acc"), ("Jnt-Acc", "jnt_acc_mean"), ("Tot-Acc", "tot_acc"))
_PAPER = {"leg_acc": PAPER_LEG_ACC, "jnt_acc_mean": PAPER_JNT_ACC_MEAN}


def accuracy_bars(
    results: Mapping[str, tuple[str, Metrics]], path: Path, title: str = "accuracy on held-out robots"
) -> Path:
    """The paper's Fig. 4: Leg-, Jnt- and Tot-Acc per model. `results` maps a legend label
    to (the paper's name of its architecture, our metrics); the paper's published value,
    where there is one, is drawn hatched beside ours. Each bar carries its value: at this
    scale they are small, and a reader compares them with chance and the paper."""
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    labels = list(results)
    width = 0.8 / max(1, 2 * len(labels))
    for i, label in enumerate(labels):
        paper_name, metrics = results[label]
        ours = [getattr(metrics, key) for _, key in _GROUPS]
        paper = [_PAPER.get(key, {}).get(paper_name, np.nan) for _, key in _GROUPS]
        x = np.arange(len(_GROUPS)) + (2 * i - len(labels) + 0.5) * width
        bars = ax.bar(x, ours, width, label=f"{label} (ours)")
        ax.bar_label(bars, fmt="%.3f", fontsize=7, padding=2)
        published = ax.bar(
            x + width,
            paper,
            width,
            color=bars[0].get_facecolor(),
            alpha=0.45,
            hatch="//",
            label=f"{paper_name} (paper)" if not np.all(np.isnan(paper)) else None,
        )
        ax.bar_label(published, labels=["" if np.isnan(v) else f"{v:.3f}" for v in paper], fontsize=7, padding=2)
    ax.set_xticks(np.arange(len(_GROUPS)), [name for name, _ in _GROUPS])
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("metric (Leg-Acc: face pair of legs 1 and 2; Jnt-Acc: mean of 6 joints; Tot-Acc: all 7 heads)")
    ax.set_ylabel("accuracy (fraction right)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def confusion_plot(matrix: np.ndarray, path: Path) -> Path:
    """Leg-class confusion, rows normalised to the true class's count."""
    fig = Figure(figsize=(8, 7))
    ax = fig.subplots()
    totals = matrix.sum(axis=1, keepdims=True)
    shown = ax.imshow(
        np.divide(matrix, totals, out=np.zeros(matrix.shape), where=totals > 0), cmap="viridis", vmin=0, vmax=1
    )
    names = [f"{a}-{b}" for a, b in LEG_PAIRS]
    ax.set_xticks(range(len(names)), names, rotation=90, fontsize=6)
    ax.set_yticks(range(len(names)), names, fontsize=6)
    ax.set_xlabel("predicted (face of leg 1 - face of leg 2)")
    ax.set_ylabel("true (face of leg 1 - face of leg 2)")
    ax.set_title("leg head: where each true face pair's windows were predicted")
    fig.colorbar(shown, ax=ax, fraction=0.046, label="fraction of the true class")
    return _save(fig, path)


def learning_curves(history: Sequence[Mapping[str, float]], path: Path, best_epoch: int | None = None) -> Path:
    """Loss (left) and 7-head accuracy (right) per epoch, training and validation, with the
    best epoch (lowest validation loss, the weights registered by default) marked: where
    the validation curve turns is what early stopping acted on."""
    fig = Figure(figsize=(9, 4))
    loss_ax, acc_ax = fig.subplots(1, 2)
    epochs = [h["epoch"] for h in history]
    for split, name in (("train", "training"), ("val", "validation")):
        loss_ax.plot(epochs, [h[f"{split}_loss"] for h in history], marker=".", label=name)
        acc_ax.plot(epochs, [h[f"{split}_tot_acc"] for h in history], marker=".", label=name)
    loss_ax.set(xlabel="epoch", ylabel="loss (weighted cross-entropy of the 7 heads)", title="loss")
    acc_ax.set(xlabel="epoch", ylabel="Tot-Acc (fraction of the 7 heads right)", title="7-head accuracy", ylim=(0, 1))
    best = next((h for h in history if h["epoch"] == best_epoch), None)
    for ax, key in ((loss_ax, "val_loss"), (acc_ax, "val_tot_acc")):
        if best is not None:
            ax.axvline(best_epoch, color="grey", ls="--", lw=1, label=f"best epoch {best_epoch}")
            ax.annotate(
                f"{best[key]:.3f}", (best_epoch, best[key]), textcoords="offset points", xytext=(4, 6), fontsize=8
            )
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(
        f"training over {len(history)} epochs" + (f"; lowest validation loss at epoch {best_epoch}" if best else "")
    )
    return _save(fig, path)


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    return path
