"""/v1/jobs: submit, list, show and cancel jobs."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Depends, Header, HTTPException, Path, Query, Response, status
from morphid.schemas.jobs import JOB_ID_REGEX, JobPage, JobState, JobView
from morphid.services.api.deps import errors, field_error, require_token, settings, store
from morphid.services.jobs import HANDLERS, JobSpec, discard_output
from morphid.services.jobs.base import Refused, check_limits
from morphid.services.metrics import JOBS_SUBMITTED
from morphid.services.settings import Settings
from morphid.services.store import DatasetTaken, IdempotencyConflict, JobStore, view

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])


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
    handler = HANDLERS[spec.kind]
    normalised = spec.model_dump(mode="json")
    try:
        check_limits(spec, config)
        existing = jobs.by_idempotency_key(idempotency_key, normalised) if idempotency_key else None
        if existing is None:
            handler.check(spec, jobs, config)
            job, created = jobs.submit(
                spec.kind, normalised, handler.claims(spec), idempotency_key, handler.writes_dataset
            )
        else:
            job, created = existing, False
    except Refused as e:
        raise HTTPException(e.status_code, [{**err, "loc": ["body", *err["loc"]]} for err in e.errors]) from None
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
