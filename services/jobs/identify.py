"""An identify job: a committed dataset's robots identified with no trained model, one
task per dataset shard (services/identify_task.py); it writes results/<job id>/."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import ray
from morphid.schemas.generation import ShardPlan
from morphid.schemas.jobs import IdentifyJob
from morphid.services.identify_task import (
    IdentifyPlanError,
    chosen_robots,
    finalize_identify,
    identify_shard_task,
    plan_identify,
    resolve_model,
    shard_file_intact,
)
from morphid.services.jobs.base import JobHandler, JobRun, Plan, Refused, check_robots, dataset_root, require_dataset
from morphid.services.settings import Settings
from morphid.services.store import JobStore
from morphid.trainer.dataset import Dataset
from morphid.trainer.registry import ModelNotFoundError


def _source(run: JobRun[IdentifyJob]) -> Path:
    return dataset_root(run.settings, run.spec.dataset_id)


class IdentifyHandler(JobHandler[IdentifyJob]):
    spec = IdentifyJob

    def check(self, spec: IdentifyJob, store: JobStore, settings: Settings) -> None:
        """The dataset, the chosen robots and the model exist, before anything is queued."""
        root = require_dataset(settings, spec.dataset_id)
        try:
            dataset = Dataset.open(root)
            robots = len(chosen_robots(dataset, spec))
        except IdentifyPlanError as e:
            raise Refused(e.field, str(e)) from None
        except (ValueError, OSError) as e:  # a dataset this morphid cannot read
            raise Refused("dataset_id", f"dataset {spec.dataset_id!r} cannot be read: {type(e).__name__}") from None
        check_robots(robots, settings)
        try:
            resolve_model(spec, dataset, settings.models_dir)
        except IdentifyPlanError as e:
            raise Refused(e.field, str(e)) from None
        except (ModelNotFoundError, ValueError) as e:  # no such model, or a name no model can have
            raise Refused("model", str(e).strip("'\"")) from None

    def plan(self, run: JobRun[IdentifyJob]) -> Plan:
        """From the committed dataset; the model version is pinned here."""
        dataset = Dataset.open(_source(run))
        plan = plan_identify(dataset, run.spec, run.settings.models_dir)
        shards = [ShardPlan(s.index, s.robots[0], len(s.robots)) for s in plan.shards]
        return Plan(shards, plan.robots, detail=plan)

    def task(self, run: JobRun[IdentifyJob], shard: ShardPlan) -> ray.ObjectRef:
        plan = run.plan.detail
        identify_shard = next(s for s in plan.shards if s.index == shard.index)
        model = (str(plan.model.path), plan.model.version) if plan.model else None
        return identify_shard_task.remote(
            str(_source(run)),
            identify_shard,
            run.spec,
            model,
            str(run.results_root / identify_shard.name),
            run.board(),
        )

    def intact(self, run: JobRun[IdentifyJob], result: dict[str, Any] | None) -> bool:
        return shard_file_intact(run.results_root, result)

    def finalize(self, run: JobRun[IdentifyJob], results: list[dict[str, Any]]) -> dict[str, Any]:
        robots = Dataset.open(_source(run)).robots()
        return finalize_identify(run.settings.home, run.results_root, run.spec, results, robots)

    def discard(self, run: JobRun[IdentifyJob]) -> None:
        shutil.rmtree(run.results_root, ignore_errors=True)  # partial results
