"""A generate job: sample and babble in one job, a sample -> rollout task chain per shard."""

from __future__ import annotations

import ray
from morphid.schemas.generation import GenerateSpec, ShardPlan, plan_shards
from morphid.schemas.jobs import GenerateJob
from morphid.services.jobs.base import JobRun, Plan
from morphid.services.jobs.dataset_kinds import DatasetHandler
from morphid.workers.generate import submit_shard


class GenerateHandler(DatasetHandler[GenerateJob]):
    spec = GenerateJob

    def plan(self, run: JobRun[GenerateJob]) -> Plan:
        return Plan(plan_shards(run.spec), run.spec.robots)

    def task(self, run: JobRun[GenerateJob], shard: ShardPlan) -> ray.ObjectRef:
        return submit_shard(shard, run.spec, str(run.dataset_root), run.board())

    def generation(self, run: JobRun[GenerateJob]) -> GenerateSpec:
        return run.spec.generation()
