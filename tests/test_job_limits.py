"""The paper's dataset (160,092 robots at 10 trials) is one generate job once the operator
raises MORPHID_MAX_ROBOTS_PER_JOB; the default keeps such a job out with a 413 naming
`robots`."""

from __future__ import annotations

import pytest
from morphid.schemas.generation import GenerateSpec, plan_shards
from morphid.schemas.jobs import GenerateJob
from morphid.services.jobs.base import Refused, check_limits
from morphid.services.settings import Settings

PAPER_ROBOTS = 160_092


def paper_job() -> GenerateJob:
    return GenerateJob(kind="generate", robots=PAPER_ROBOTS, babbling={"trials": 10})


def test_a_paper_scale_job_passes_when_the_operator_raises_the_limit(monkeypatch) -> None:
    monkeypatch.setenv("MORPHID_MAX_ROBOTS_PER_JOB", "200000")
    check_limits(paper_job(), Settings())
    plans = plan_shards(GenerateSpec(robots=PAPER_ROBOTS, shard_size=paper_job().shard_size))
    assert len(plans) == 6404 and sum(p.robots for p in plans) == PAPER_ROBOTS


def test_the_default_limit_refuses_it_naming_robots() -> None:
    with pytest.raises(Refused) as refused:
        check_limits(paper_job(), Settings())
    assert refused.value.status_code == 413 and refused.value.errors[0]["loc"] == ["robots"]
