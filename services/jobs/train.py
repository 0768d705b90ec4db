"""A train job: one Ray task that drives Ray Train (services/train_task.py); its progress
counts epochs, and its result is the registered model."""

from __future__ import annotations

from typing import Any

import ray
from morphid.schemas.generation import ShardPlan
from morphid.schemas.jobs import TrainJob
from morphid.services.jobs.base import JobHandler, JobRun, Plan, require_dataset
from morphid.services.settings import Settings
from morphid.services.store import JobStore
from morphid.services.train_task import train_config, train_task
from morphid.trainer.config import TrainConfig


def _config(spec: TrainJob, settings: Settings) -> TrainConfig:
    return train_config(spec.dataset_id, spec.training, settings.datasets_dir, settings.models_dir)


class TrainHandler(JobHandler[TrainJob]):
    spec = TrainJob

    def check(self, spec: TrainJob, store: JobStore, settings: Settings) -> None:
        require_dataset(settings, spec.dataset_id)  # the options were checked with the spec

    def plan(self, run: JobRun[TrainJob]) -> Plan:
        config = _config(run.spec, run.settings)
        return Plan([ShardPlan(0, 0, 0)], 0, epochs=config.epochs, detail=config)

    def task(self, run: JobRun[TrainJob], shard: ShardPlan) -> ray.ObjectRef:
        return train_task.remote(run.plan.detail, run.board())

    def finalize(self, run: JobRun[TrainJob], results: list[dict[str, Any]]) -> dict[str, Any]:
        return results[0]
