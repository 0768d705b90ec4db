"""/v1/identify: a robot's exact configuration from its recording, no trained model needed.

Each identification is seconds of physics in a Ray worker of its own (~325 MB), so the
endpoint hands out at most the identify WorkLimit's running slots at once and keeps a
bounded queue; past it a request gets 503 with Retry-After before its body is parsed.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated

import pyarrow as pa
from fastapi import APIRouter, Depends, HTTPException, Query, Request, status
from fastapi.concurrency import run_in_threadpool
from morphid.schemas.identify import IdentifyRequest, IdentifyResponse, IdentifySettings
from morphid.schemas.predict import MAX_TRIALS_PER_REQUEST, RecordingIn
from morphid.schemas.recording_arrow import (
    ARROW_STREAM,
    TIMES_SUFFIX,
    check_timed_schema,
    is_timed,
    timed_trials,
    timed_trials_from_arrow,
    trials_from_arrow,
)
from morphid.schemas.streams import StreamReport
from morphid.services.api.deps import errors, field_error, require_token
from morphid.services.api.recording_body import JSON, PARQUET, json_body, media_type, openapi_body, parquet_table
from morphid.services.evidence_plot import clearance_out
from morphid.services.identification import arrays_prior, arrays_trials, model_prior, recording_trials
from morphid.services.limits import WorkLimit
from morphid.services.metrics import PREDICT_SECONDS, PREDICTIONS
from morphid.services.prediction import ModelCache, RecordingError
from morphid.services.recordings import robots_of_rows
from morphid.trainer.predict import Predictor
from morphid.trainer.registry import ModelNotFoundError
from morphid.workers.identify import Prior, Trial, check_trials
from morphid.workers.tasks import identify_task
from pydantic import BaseModel, ConfigDict, Field, ValidationError

router = APIRouter(prefix="/v1", tags=["identify"])


class IdentifyOptions(BaseModel):
    """The query of an Arrow or Parquet body (a JSON body carries every option as a field)."""

    model_config = ConfigDict(extra="forbid")

    model: str | None = Field(None, description="a registered model whose head probabilities order the candidates")
    version: int | None = Field(None, ge=1, description="of `model`; default: its latest")
    clearance: bool = Field(False, description="answer with the evidence's curves too (IdentifyResponse.clearance)")
    settings: str | None = Field(
        None,
        description="how to identify, the JSON body's settings as one JSON object (noise, ground_height_m, "
        'encoder_offset_std_rad, imu, ...; e.g. {"noise": {"position_std_m": 0.002}}); default: an exact recording',
    )

    def identify_settings(self) -> IdentifySettings:
        """The settings the query declares; a 422 naming the setting that is wrong."""
        if self.settings is None:
            return IdentifySettings()
        try:
            return IdentifySettings.model_validate_json(self.settings)
        except ValidationError as e:
            first = e.errors(include_url=False)[0]
            where = ".".join(str(part) for part in first["loc"])
            raise field_error(f"settings.{where}".rstrip("."), first["msg"], where="query") from None


def cache(request: Request) -> ModelCache:
    return request.app.state.model_cache


def limit(request: Request) -> WorkLimit:
    return request.app.state.identify_limit


@dataclass(frozen=True)
class _Body:
    """A request body read: how to identify, the trials, and how to make the prior."""

    settings: IdentifySettings
    model: str | None
    version: int | None
    trials: list[Trial]
    prior: Callable[[Predictor], Prior]
    streams: list[list[StreamReport]] | None = None  # a timed recording's, per trial
    clearance: bool = False  # answer with the evidence's curves


def _read(kind: str, body: bytes, options: IdentifyOptions, query: bool) -> _Body:
    """The body, whichever of the three encodings it comes in; an Arrow or Parquet body's
    arrays become trials as they are, with no lists in between."""
    if kind == JSON:
        if query:
            raise field_error("", "a JSON body carries its options as fields, not query parameters", where="query")
        request = json_body(body, IdentifyRequest)
        return _recording_body(request, request.settings(), request.model, request.version, request.clearance)
    if kind == ARROW_STREAM:
        if is_timed(body):
            return _timed_body(timed_trials_from_arrow(body), options)
        arrays = trials_from_arrow(body, None)
    else:
        table = parquet_table(body)
        if any(name.endswith(TIMES_SUFFIX) for name in table.schema.names):
            return _timed_body(_parquet_timed_trials(table), options)
        robots = robots_of_rows(table)
        if len(robots) != 1:
            shown = ", ".join(list(robots)[:3]) + (", ..." if len(robots) > 3 else "")
            raise ValueError(f"the Parquet rows hold {len(robots)} robots ({shown}); send one robot's rows")
        arrays = next(iter(robots.values()))
    return _Body(
        options.identify_settings(),
        options.model,
        options.version,
        arrays_trials(arrays),
        lambda predictor: arrays_prior(predictor, arrays),
        clearance=options.clearance,
    )


def _recording_body(
    recording: RecordingIn, settings: IdentifySettings, model: str | None, version: int | None, clearance: bool
) -> _Body:
    """A JSON body's trials, or a timed Arrow or Parquet body's read as one."""
    trials, streams = recording_trials(recording)
    return _Body(
        settings, model, version, trials, lambda predictor: model_prior(predictor, recording), streams, clearance
    )


def _timed_body(timed: list[dict], options: IdentifyOptions) -> _Body:
    """A timed recording's trials (schemas.recording_arrow.timed_table's) from an Arrow or
    Parquet body, read as the JSON body's are, the settings from the query."""
    recording = RecordingIn.model_validate({"trials": timed})
    return _recording_body(recording, options.identify_settings(), options.model, options.version, options.clearance)


def _parquet_timed_trials(table: pa.Table) -> list[dict]:
    check_timed_schema(table.schema)
    if table.num_rows > MAX_TRIALS_PER_REQUEST:
        raise ValueError(f"at most {MAX_TRIALS_PER_REQUEST} trials per request, the Parquet rows hold {table.num_rows}")
    return timed_trials(table)


@router.post(
    "/identify",
    response_model=IdentifyResponse,
    dependencies=[Depends(require_token)],
    responses=errors(400, 401, 404, 413, 415, 422, 503),
    openapi_extra=openapi_body(
        IdentifyRequest,
        "The trials of one robot, or a timed recording (schemas.recording_arrow.timed_table); the model and the "
        "settings, if any, go in the query. Parquet trial rows too.",
    ),
)
async def identify_robot(
    request: Request,
    options: Annotated[IdentifyOptions, Query()],
    models: ModelCache = Depends(cache),
    identifications: WorkLimit = Depends(limit),
) -> IdentifyResponse:
    """The kinematic stage ranks every leg candidate, physics replays certify the best code.
    Runs as a Ray task, so the API stays responsive while it simulates. The body is JSON,
    an Arrow stream (application/vnd.apache.arrow.stream) or Parquet trial rows of one
    robot (application/vnd.apache.parquet, e.g. a one-robot dataset's shard); either of
    the two may hold a timed recording instead (schemas.recording_arrow.timed_table),
    with the settings in the query's `settings`."""
    kind = media_type(request, (JSON, ARROW_STREAM, PARQUET))
    async with identifications.place() as place:
        try:
            body = await run_in_threadpool(_read, kind, await request.body(), options, bool(request.query_params))
            check_trials(body.trials, body.settings)
            prior = None
            if body.model is not None:
                _, predictor = await run_in_threadpool(models.get, body.model, body.version)
                prior = await run_in_threadpool(body.prior, predictor)
        except ModelNotFoundError as e:
            raise HTTPException(status.HTTP_404_NOT_FOUND, str(e).strip("'\"")) from None
        except (RecordingError, ValueError) as e:  # ArrowBodyError too; a JSON body's 422 passes as it is
            raise field_error("", str(e)) from None
        async with place.turn():
            result = await asyncio.wrap_future(identify_task.remote(body.trials, body.settings, prior).future())
    PREDICTIONS.labels("identify", body.model or "").inc()
    PREDICT_SECONDS.labels("identify").observe(result.seconds)
    response = result.response(len(body.trials), body.model, body.streams)
    if body.clearance:
        response.clearance = await run_in_threadpool(clearance_out, result, body.settings)
    return response
