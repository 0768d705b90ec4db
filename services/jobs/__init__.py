"""The job kinds, one handler each, and the one place they are registered.

HANDLERS maps a kind to its handler; JobSpec, the body POST /v1/jobs accepts, is the
union of the handlers' specs, so a kind registered here is a kind the API takes.
"""

from __future__ import annotations

from typing import Annotated, Union

from morphid.services.jobs.base import JobHandler, JobRun
from morphid.services.jobs.generate import GenerateHandler
from morphid.services.jobs.identify import IdentifyHandler
from morphid.services.jobs.rollout import RolloutHandler
from morphid.services.jobs.sample import SampleHandler
from morphid.services.jobs.train import TrainHandler
from morphid.services.settings import Settings
from morphid.services.store import JobRow, JobStore
from pydantic import Field

HANDLERS: dict[str, JobHandler] = {
    h.kind: h for h in (SampleHandler(), RolloutHandler(), GenerateHandler(), TrainHandler(), IdentifyHandler())
}

JobSpec = Annotated[Union[tuple(h.spec for h in HANDLERS.values())], Field(discriminator="kind")]  # noqa: UP007


def open_run(job: JobRow, store: JobStore, settings: Settings) -> JobRun:
    """The job with its spec parsed by its kind's handler."""
    return JobRun(job, HANDLERS[job.kind], store, settings)


def discard_output(store: JobStore, settings: Settings, job: JobRow) -> None:
    """Delete what a cancelled job wrote and never committed, before its dataset id is
    freed (so no new owner's files are deleted)."""
    run = open_run(job, store, settings)
    run.handler.discard(run)
