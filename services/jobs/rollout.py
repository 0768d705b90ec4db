"""A rollout job: babble, into a dataset, the robots a succeeded sample job drew (one
task per shard of the sample job)."""

from __future__ import annotations

import ray
from morphid.schemas.generation import GenerateSpec, ShardPlan
from morphid.schemas.jobs import JobState, RolloutJob, SampleJob
from morphid.services.jobs.base import JobRun, Plan, Refused
from morphid.services.jobs.dataset_kinds import DatasetHandler
from morphid.services.settings import Settings
from morphid.services.store import JobStore
from morphid.workers.shard_codec import sampled_from_json
from morphid.workers.tasks import rollout_task


class RolloutHandler(DatasetHandler[RolloutJob]):
    spec = RolloutJob

    def check(self, spec: RolloutJob, store: JobStore, settings: Settings) -> None:
        sample = store.get(spec.sample_job)
        if sample is None or sample.kind != "sample" or sample.state != JobState.SUCCEEDED.value:
            raise Refused("sample_job", f"{spec.sample_job!r} is not a succeeded sample job")
        super().check(spec, store, settings)

    def plan(self, run: JobRun[RolloutJob]) -> Plan:
        """The sample job's shards, and the generation the dataset records (its sampling
        with this job's babbling)."""
        sample = run.store.get(run.spec.sample_job)
        shards = [ShardPlan(s.index, s.first_robot, s.robots) for s in run.store.shards(sample.id)]
        sampling = SampleJob.model_validate(sample.spec).model_dump(exclude={"kind"})
        generation = GenerateSpec(**sampling, babbling=run.spec.babbling, world=run.spec.world)
        return Plan(shards, sample.robots_total, detail=generation)

    def task(self, run: JobRun[RolloutJob], shard: ShardPlan) -> ray.ObjectRef:
        sampled = run.store.shard(run.spec.sample_job, shard.index)
        return rollout_task.remote(
            sampled_from_json(sampled.result), run.spec.babbling, str(run.dataset_root), run.board(), run.spec.world
        )

    def generation(self, run: JobRun[RolloutJob]) -> GenerateSpec:
        return run.plan.detail
