"""/v1/jobs: submit, list, show and cancel jobs."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Depends, Header, HTTPException, Path, Query, Response, status
from morphid.schemas.dataset_layout import DatasetLayout
from morphid.schemas.jobs import (
    JOB_ID_REGEX,
    GenerateJob,
    IdentifyJob,
    JobPage,
    JobSpec,
    JobState,
    JobView,
    RolloutJob,
    TrainJob,
)
from morphid.services.api.deps import errors, field_error, require_token, settings, store
from morphid.services.dispatcher import dataset_root, discard_output
from morphid.services.identify_task import IdentifyPlanError, chosen_robots, resolve_model
from morphid.services.metrics import JOBS_SUBMITTED
from morphid.services.settings import Settings
from morphid.services.store import DatasetTaken, IdempotencyConflict, JobStore, view
from morphid.trainer.dataset import Dataset
from morphid.trainer.registry import ModelNotFoundError

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])


def _check_limits(spec, config: Settings) -> None:
    robots = getattr(spec, "robots", None)
    if isinstance(robots, int) and robots > config.max_robots_per_job:
        raise field_error(
            "robots", f"{robots} robots is over this server's limit of {config.max_robots_per_job} per job", 413
        )
    babbling = getattr(spec, "babbling", None)
    if babbling is not None and babbling.trials > config.max_trials_per_robot:
        raise field_error(
            "babbling.trials",
            f"{babbling.trials} trials is over this server's limit of {config.max_trials_per_robot}",
            413,
        )
    if babbling is not None and babbling.steps > config.max_steps_per_trial:
        raise field_error(
            "babbling.steps", f"{babbling.steps} steps is over this server's limit of {config.max_steps_per_trial}", 413
        )


def _dataset_id(spec, jobs: JobStore, config: Settings) -> str | None:
    """The id the job will write, if it names one that is free. That it stays free is the
    database's to keep (JobStore.submit): this only answers the usual case early."""
    if not isinstance(spec, (GenerateJob, RolloutJob)) or spec.dataset_id is None:
        return None
    if (owner := jobs.dataset_owner(spec.dataset_id)) is not None:
        raise DatasetTaken(spec.dataset_id, owner)
    if DatasetLayout.at(dataset_root(config, spec.dataset_id)).is_committed():
        raise field_error("dataset_id", f"dataset {spec.dataset_id!r} exists on this server", 409)
    return spec.dataset_id


def _check_training(spec, config: Settings) -> None:
    if not isinstance(spec, TrainJob):
        return
    if not DatasetLayout.at(dataset_root(config, spec.dataset_id)).is_committed():
        raise field_error("dataset_id", f"no committed dataset {spec.dataset_id!r} on this server")


def _check_identify(spec, config: Settings) -> None:
    """The dataset, the chosen robots and the model exist, before anything is queued."""
    if not isinstance(spec, IdentifyJob):
        return
    root = dataset_root(config, spec.dataset_id)
    if not DatasetLayout.at(root).is_committed():
        raise field_error("dataset_id", f"no committed dataset {spec.dataset_id!r} on this server")
    try:
        dataset = Dataset.open(root)
        robots = len(chosen_robots(dataset, spec))
    except IdentifyPlanError as e:
        raise field_error(e.field, str(e)) from None
    except (ValueError, OSError) as e:  # a dataset this morphid cannot read
        raise field_error("dataset_id", f"dataset {spec.dataset_id!r} cannot be read: {type(e).__name__}") from None
    if robots > config.max_robots_per_job:
        raise field_error(
            "robots", f"{robots} robots is over this server's limit of {config.max_robots_per_job} per job", 413
        )
    try:
        resolve_model(spec, dataset, config.models_dir)
    except IdentifyPlanError as e:
        raise field_error(e.field, str(e)) from None
    except (ModelNotFoundError, ValueError) as e:  # no such model, or a name no model can have
        raise field_error("model", str(e).strip("'\"")) from None


def _check_sample_job(spec, jobs: JobStore) -> None:
    if isinstance(spec, RolloutJob):
        sample = jobs.get(spec.sample_job)
        if sample is None or sample.kind != "sample" or sample.state != JobState.SUCCEEDED.value:
            raise field_error("sample_job", f"{spec.sample_job!r} is not a succeeded sample job")


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=JobView,
    dependencies=[Depends(require_token)],
    responses={
        200: {"model": JobView, "description": "an earlier job with the same Idempotency-Key and body"},
        **errors(400, 401, 409, 413, 422),
    },
)
def submit_job(
    response: Response,
    spec: Annotated[JobSpec, Body(examples=[{"kind": "generate", "robots": 20, "seed": 1}])],
    idempotency_key: str | None = Header(None, min_length=1, max_length=200),
    jobs: JobStore = Depends(store),
    config: Settings = Depends(settings),
) -> JobView:
    """Queue a job. The same Idempotency-Key with the same body returns the first job (200)."""
    _check_limits(spec, config)
    normalised = spec.model_dump(mode="json")
    try:
        existing = jobs.by_idempotency_key(idempotency_key, normalised) if idempotency_key else None
        if existing is None:
            _check_sample_job(spec, jobs)
            _check_training(spec, config)
            _check_identify(spec, config)
            job, created = jobs.submit(spec.kind, normalised, _dataset_id(spec, jobs, config), idempotency_key)
        else:
            job, created = existing, False
    except IdempotencyConflict as e:
        raise HTTPException(status.HTTP_409_CONFLICT, str(e)) from None
    except DatasetTaken as e:
        raise field_error("dataset_id", str(e), status.HTTP_409_CONFLICT) from None
    if created:
        JOBS_SUBMITTED.labels(spec.kind).inc()
    response.status_code = status.HTTP_202_ACCEPTED if created else status.HTTP_200_OK
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return view(job)


@router.get("", response_model=JobPage, responses=errors(422))
def list_jobs(
    state: JobState | None = None,
    limit: int = Query(50, ge=1, le=500),
    cursor: str | None = Query(
        None, min_length=1, pattern=r"^[A-Za-z0-9_-]+={0,2}$", description="next_cursor of the page before"
    ),
    jobs: JobStore = Depends(store),
) -> JobPage:
    try:
        return jobs.list(state, limit, cursor)
    except ValueError as e:
        raise field_error("cursor", str(e), where="query") from None


JobId = Annotated[str, Path(pattern=JOB_ID_REGEX, description="a job's id, as POST /v1/jobs answered it")]


@router.get("/{job_id}", response_model=JobView, responses=errors(404, 422))
def show_job(job_id: JobId, jobs: JobStore = Depends(store)) -> JobView:
    job = jobs.get(job_id)
    if job is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no job {job_id!r}")
    return view(job)


@router.post(
    "/{job_id}/cancel",
    response_model=JobView,
    dependencies=[Depends(require_token)],
    responses=errors(401, 404, 409, 413, 422),
)
def cancel_job(job_id: JobId, jobs: JobStore = Depends(store), config: Settings = Depends(settings)) -> JobView:
    """Stops new shards; the job ends 'cancelled' and its partial output is never committed.
    A failed job's kept shards are deleted and its dataset id is free again."""
    job = jobs.cancel(job_id)
    if job is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no job {job_id!r}")
    if job.state == JobState.FAILED.value:
        discard_output(jobs, config, job)
        jobs.end(job_id, JobState.CANCELLED, was=JobState.FAILED)
        job = jobs.get(job_id)
    if job.state == JobState.SUCCEEDED.value:
        raise HTTPException(status.HTTP_409_CONFLICT, f"job {job_id} already ended {job.state}")
    return view(job)


@router.post(
    "/{job_id}/retry",
    response_model=JobView,
    status_code=status.HTTP_202_ACCEPTED,
    dependencies=[Depends(require_token)],
    responses=errors(401, 404, 409, 413, 422),
)
def retry_job(job_id: JobId, jobs: JobStore = Depends(store)) -> JobView:
    """Queue a failed job again: shards done before (their files intact) are kept, the rest
    run, then it commits, e.g. after a commit that failed on a full disk."""
    job = jobs.retry(job_id)
    if job is not None:
        return view(job)
    job = jobs.get(job_id)
    if job is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no job {job_id!r}")
    raise HTTPException(status.HTTP_409_CONFLICT, f"job {job_id} is {job.state}; only a failed job can be retried")
