"""A sample job: draw robots that stand (codes with rest postures), one task per shard;
its result is a JSON-lines file of the robots, which a rollout job babbles later."""

from __future__ import annotations

import json
from typing import Any

import ray
from morphid.schemas.files import write_atomic
from morphid.schemas.generation import ShardPlan, plan_shards
from morphid.schemas.jobs import SampleJob
from morphid.services.jobs.base import JobHandler, JobRun, Plan
from morphid.workers.shard_codec import sampled_from_json, sampled_to_json
from morphid.workers.tasks import sample_task


class SampleHandler(JobHandler[SampleJob]):
    spec = SampleJob

    def plan(self, run: JobRun[SampleJob]) -> Plan:
        return Plan(plan_shards(run.spec), run.spec.robots)

    def task(self, run: JobRun[SampleJob], shard: ShardPlan) -> ray.ObjectRef:
        return sample_task.remote(shard, run.spec.seed)

    def encode(self, value: Any) -> dict[str, Any]:
        return sampled_to_json(value)

    def finalize(self, run: JobRun[SampleJob], results: list[dict[str, Any]]) -> dict[str, Any]:
        path = run.settings.samples_dir / f"{run.job_id}.jsonl"
        rejected: dict[str, int] = {}
        lines = []
        for shard in map(sampled_from_json, results):
            for reason, n in shard.rejected.items():
                rejected[reason] = rejected.get(reason, 0) + n
            for _, r in shard.robots:
                lines.append(json.dumps({"code": str(r.code), "rest_posture_rad": r.posture.angles}))
        write_atomic(path, ("\n".join(lines) + "\n").encode())
        return {"robots": len(lines), "rejected": rejected, "robots_file": str(path.relative_to(run.settings.home))}
