"""Shard work results as plain JSON, so the coordinator can keep them in its database and
pick a job up again after a restart. Pydantic derives the codec from the dataclasses
themselves, so a field added to one is carried without a change here."""

from __future__ import annotations

from typing import Any

from morphid.workers.tasks import SampledShard, ShardResult
from pydantic import TypeAdapter

_SAMPLED = TypeAdapter(SampledShard)
_RESULT = TypeAdapter(ShardResult)  # a stored result's extra keys (e.g. the old "moments") are ignored


def sampled_to_json(sampled: SampledShard) -> dict[str, Any]:
    return _SAMPLED.dump_python(sampled, mode="json")


def sampled_from_json(data: dict[str, Any]) -> SampledShard:
    return _SAMPLED.validate_python(data)


def result_to_json(result: ShardResult) -> dict[str, Any]:
    return _RESULT.dump_python(result, mode="json")


def result_from_json(data: dict[str, Any]) -> ShardResult:
    return _RESULT.validate_python(data)
