"""A train job as one Ray task: it drives Ray Train from inside the cluster, so the
coordinator can cancel it like any shard and a restart simply resubmits it (the trainer
resumes from its last checkpoint)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import ray
from morphid.schemas.training import TrainingOptions
from morphid.trainer.config import TrainConfig

if TYPE_CHECKING:
    from morphid.trainer.registry import RegisteredModel


def train_job(config: TrainConfig, board: Any | None = None) -> dict[str, Any]:
    from morphid.services.gallery import gallery_hook
    from morphid.trainer.dataset import Dataset
    from morphid.trainer.training import run_training

    def progress(epoch: int, epochs: int, metrics: Any) -> None:
        if board is not None:
            board.report.remote(0, epoch)

    registered = run_training(config, progress, extend_report=gallery_hook(Dataset.open(config.dataset)))
    return train_result(registered)


def train_result(registered: RegisteredModel) -> dict[str, Any]:
    """A train job's result: the model, its per-robot metrics on the held-out robots
    ("metrics") and on its training robots ("train_metrics"), and how training ended."""
    from morphid.trainer.report import stop_summary

    card = registered.card
    folder = registered.path.relative_to(registered.path.parents[2])  # models/<name>/<version>: anyone may read a job
    return {
        "model": registered.name,
        "version": registered.version,
        "path": str(folder),
        "metrics": card.metrics.get("test_robots"),
        "train_metrics": card.metrics.get("train_robots"),
        "stopped": card.training.stopped,  # "early_stopping" or "epochs"
        "epochs_run": card.training.epochs_run,
        "epochs": card.training.config.get("epochs"),
        "best_epoch": card.training.best_epoch,
        "patience": card.training.config.get("patience"),
        "stop_summary": stop_summary(card),
        "report": str(folder / "report.md"),
    }


train_task = ray.remote(num_cpus=0, max_retries=0)(train_job)


def train_config(dataset_id: str, training: TrainingOptions, datasets_dir: Path, models_dir: Path) -> TrainConfig:
    """A train job's run: its options (checked when it was submitted) on this server's
    dataset and registry."""
    return TrainConfig.of(training, str(datasets_dir / dataset_id), str(models_dir))
