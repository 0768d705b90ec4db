"""Shard work results as plain JSON, so the coordinator can keep them in its database and
pick a job up again after a restart."""

from __future__ import annotations

import dataclasses
from typing import Any

from morphid.schemas.dataset_format import ShardInfo
from morphid.schemas.generation import ShardPlan
from morphid.schemas.morphology import RobotCode
from morphid.workers.posture import FilterResult, RestPosture
from morphid.workers.shard_writer import FeatureMoments
from morphid.workers.tasks import RobotRow, SampledShard, ShardResult


def _filter_result_to_json(result: FilterResult) -> dict[str, Any]:
    return {
        "code": str(result.code),
        "posture": dataclasses.asdict(result.posture) if result.posture else None,
        "reason": result.reason,
        "simulated": result.simulated,
        "seconds": result.seconds,
        "reasons": result.reasons,
    }


def _filter_result_from_json(data: dict[str, Any]) -> FilterResult:
    posture = data["posture"]
    return FilterResult(
        RobotCode.parse(data["code"]),
        RestPosture(tuple(posture["angles"]), tuple(posture["base_position"]), tuple(posture["base_orientation"]))
        if posture
        else None,
        data["reason"],
        data["simulated"],
        data["seconds"],
        data["reasons"],
    )


def sampled_to_json(sampled: SampledShard) -> dict[str, Any]:
    return {
        "plan": dataclasses.asdict(sampled.plan),
        "seed": sampled.seed,
        "rejected": sampled.rejected,
        "next_draw": sampled.next_draw,
        "robots": [{"draw": draw, **_filter_result_to_json(r)} for draw, r in sampled.robots],
    }


def sampled_from_json(data: dict[str, Any]) -> SampledShard:
    robots = [(r["draw"], _filter_result_from_json(r)) for r in data["robots"]]
    return SampledShard(ShardPlan(**data["plan"]), data["seed"], robots, data["rejected"], data["next_draw"])


def result_to_json(result: ShardResult) -> dict[str, Any]:
    return {
        "shard": result.shard.model_dump(),
        "robots": [dataclasses.asdict(r) for r in result.robots],
        "rejected": result.rejected,
        "dropped_for_falls": result.dropped_for_falls,
        "seconds": result.seconds,
        "node_id": result.node_id,
        "moments": result.moments.to_json() if result.moments else None,
    }


def result_from_json(data: dict[str, Any]) -> ShardResult:
    robots = [RobotRow(**{k: tuple(v) if isinstance(v, list) else v for k, v in r.items()}) for r in data["robots"]]
    moments = (
        FeatureMoments.from_json(data["moments"]) if data.get("moments") else None
    )  # absent: written before they were kept
    return ShardResult(
        ShardInfo(**data["shard"]),
        robots,
        data["rejected"],
        data["dropped_for_falls"],
        data["seconds"],
        data["node_id"],
        moments,
    )
