"""/v1/identify: a robot's exact configuration from its recording, no trained model needed."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, Depends, HTTPException, Request, status
from fastapi.concurrency import run_in_threadpool
from morphid.schemas.identify import IdentifyRequest, IdentifyResponse
from morphid.services.api.deps import errors, field_error, require_token
from morphid.services.identification import model_prior, recording_trials
from morphid.services.metrics import PREDICT_SECONDS, PREDICTIONS
from morphid.services.prediction import ModelCache, RecordingError
from morphid.trainer.registry import ModelNotFoundError
from morphid.workers.tasks import identify_task

router = APIRouter(prefix="/v1", tags=["identify"])


def cache(request: Request) -> ModelCache:
    return request.app.state.model_cache


@router.post(
    "/identify",
    response_model=IdentifyResponse,
    dependencies=[Depends(require_token)],
    responses=errors(400, 401, 404, 413, 422),
)
async def identify_robot(body: IdentifyRequest, models: ModelCache = Depends(cache)) -> IdentifyResponse:
    """The kinematic stage ranks every leg candidate, physics replays certify the best code.
    Runs as a Ray task, so the API stays responsive while it simulates."""
    try:
        trials = await run_in_threadpool(recording_trials, body)
        prior = None
        if body.model is not None:
            _, predictor = await run_in_threadpool(models.get, body.model, body.version)
            prior = await run_in_threadpool(model_prior, predictor, body)
    except ModelNotFoundError as e:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(e).strip("'\"")) from None
    except (RecordingError, ValueError) as e:
        raise field_error("", str(e)) from None
    result = await asyncio.wrap_future(identify_task.remote(trials, body.settings(), prior).future())
    PREDICTIONS.labels("identify", body.model or "").inc()
    PREDICT_SECONDS.labels("identify").observe(result.seconds)
    return result.response(len(trials), body.model)
