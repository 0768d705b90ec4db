"""/v1/models: the registry, and predict / verify on a registered model."""

from __future__ import annotations

import contextlib
import time
from collections.abc import AsyncIterator, Iterator
from datetime import datetime
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Depends, HTTPException, Path, Query, Request, status
from fastapi.concurrency import run_in_threadpool
from morphid.schemas.dataset_format import DatasetId
from morphid.schemas.model_inputs import FEATURE_NAMES
from morphid.schemas.predict import PredictOptions, PredictRequest, PredictResponse, VerifyRequest, VerifyResponse
from morphid.schemas.recording_arrow import trials_from_arrow
from morphid.services.api.deps import errors, field_error, require_token
from morphid.services.api.recording_body import Body, is_arrow, json_body, openapi_body
from morphid.services.batching import ForwardBatcher
from morphid.services.metrics import PREDICT_SECONDS, PREDICTIONS
from morphid.services.prediction import (
    ModelCache,
    predict_response,
    recording_features,
    trials_features,
    verify_response,
)
from morphid.trainer.predict import Predictor
from morphid.trainer.registry import ArchitectureCard, ModelNotFoundError, ModelRegistry, RegisteredModel
from pydantic import BaseModel, Field

router = APIRouter(prefix="/v1/models", tags=["models"])


ModelName = Annotated[DatasetId, Path(description="a registered model's name (same rule as dataset ids)")]


class ModelSummary(BaseModel):
    name: str
    versions: list[int]
    latest: int
    architecture: str
    metrics: dict[str, Any] | None = Field(description="the latest version's per-robot metrics on its held-out robots")


class ModelDataset(BaseModel):
    """The dataset a version was trained on (its id; the server's path stays inside)."""

    id: str
    sha256: str = Field(description="of the dataset's meta/info.json, which lists every shard's sha256")
    robots: int
    trials: int


class ModelVersion(BaseModel):
    version: int
    created_at: datetime
    architecture: ArchitectureCard
    dataset: ModelDataset
    metrics: dict[str, Any]


class ModelInput(BaseModel):
    """What predict and verify take: each trial's arrays and their shapes."""

    window_substeps: int
    features: list[str]
    trial: dict[str, list[int]] = Field(description="array name -> its shape")


class ModelView(BaseModel):
    name: str
    versions: list[ModelVersion]
    input: ModelInput


async def registry(request: Request) -> ModelRegistry:
    return request.app.state.registry


async def cache(request: Request) -> ModelCache:
    return request.app.state.model_cache


def not_found(error: ModelNotFoundError) -> HTTPException:
    return HTTPException(status.HTTP_404_NOT_FOUND, str(error).strip("'\""))


@router.get("", response_model=list[ModelSummary])
def list_models(models: ModelRegistry = Depends(registry)) -> list[ModelSummary]:
    out = []
    for name in models.names():
        latest = models.get(name)
        out.append(
            ModelSummary(
                name=name,
                versions=models.versions(name),
                latest=latest.version,
                architecture=latest.card.architecture.name,
                metrics=latest.card.metrics.get("test_robots"),
            )
        )
    return out


@router.get("/{name}", response_model=ModelView, responses=errors(404, 422))
def show_model(name: ModelName, models: ModelRegistry = Depends(registry)) -> ModelView:
    try:
        window = models.get(name).card.architecture.window
    except ModelNotFoundError as e:
        raise not_found(e) from None
    versions = [models.get(name, v) for v in models.versions(name)]
    return ModelView(
        name=name,
        versions=[
            ModelVersion(
                version=m.version,
                created_at=m.card.created_at,
                architecture=m.card.architecture,
                dataset=ModelDataset.model_validate(m.card.dataset.model_dump(exclude={"root"})),
                metrics=m.card.metrics,
            )
            for m in versions
        ],
        input=ModelInput(
            window_substeps=window,
            features=list(FEATURE_NAMES),
            trial={
                "targets": [window, 12],
                "base_position": [window + 1, 3],
                "base_orientation": [window + 1, 4],
                "base_euler": [window + 1, 3],
                "joint_positions": [window + 1, 12],
            },
        ),
    )


async def batcher(request: Request) -> ForwardBatcher:
    return request.app.state.forward_batcher


async def predict_place(request: Request) -> AsyncIterator[None]:
    """A place among the predict and verify requests in flight: each holds its body and
    inputs until its forward pass, so their number bounds the memory a burst takes."""
    async with request.app.state.predict_limit.place():
        yield


@contextlib.contextmanager
def _model_errors() -> Iterator[None]:
    try:
        yield
    except ModelNotFoundError as e:
        raise not_found(e) from None
    except ValueError as e:  # a model name that cannot exist
        raise field_error("name", str(e), where="path") from None


def _model(models: ModelCache, name: str, version: int | None) -> tuple[RegisteredModel, Predictor]:
    with _model_errors():
        return models.get(name, version)


async def _served_model(models: ModelCache, name: str, version: int | None) -> tuple[RegisteredModel, Predictor]:
    """A loaded model here; one whose weights must be read, on the thread pool."""
    with _model_errors():
        cached = models.cached(name, version)
    return cached or await run_in_threadpool(_model, models, name, version)


def _recording_error(error: ValueError) -> HTTPException:
    return field_error("", str(error))


def _arrow_features(body: bytes, predictor: Predictor) -> np.ndarray:
    """The inputs of an Arrow body, checked against the model's window before it is read."""
    try:
        return trials_features(trials_from_arrow(body, predictor.window), predictor)
    except ValueError as e:  # ArrowBodyError, RecordingError
        raise _recording_error(e) from None


def _from_json(models: ModelCache, name: str, request: Request, body: bytes, model: type[Body]):
    """(the model, the body as `model`, its inputs) of a JSON body, which carries its options
    as fields: query parameters beside it are refused, so none is silently ignored."""
    if request.query_params:
        raise field_error(
            "",
            f"query parameters {sorted(request.query_params)} go with an Arrow body; "
            "a JSON body carries its options as fields",
            where="query",
        )
    parsed = json_body(body, model)
    registered, predictor = _model(models, name, parsed.version)
    try:
        return registered, predictor, parsed, recording_features(parsed, predictor)
    except ValueError as e:  # RecordingError
        raise _recording_error(e) from None


async def _answer(kind: str, name: str, started: float, respond, *args, heavy: bool = False):
    """The response, on the thread pool when `heavy` (a URDF or a latent pass to compute),
    else here: a thread hop costs more than the ~0.1 ms of building it."""
    try:
        response = await run_in_threadpool(respond, *args) if heavy else respond(*args)
    except ValueError as e:  # verify's expected code
        raise _recording_error(e) from None
    PREDICTIONS.labels(kind, name).inc()
    PREDICT_SECONDS.labels(kind).observe(time.perf_counter() - started)
    return response


@router.post(
    "/{name}/predict",
    response_model=PredictResponse,
    dependencies=[Depends(require_token), Depends(predict_place)],
    responses=errors(400, 401, 404, 413, 415, 422, 503),
    openapi_extra=openapi_body(PredictRequest, "The trials; the options go in the query."),
)
async def predict_robot(
    name: ModelName,
    request: Request,
    options: Annotated[PredictOptions, Query()],
    models: ModelCache = Depends(cache),
    forward: ForwardBatcher = Depends(batcher),
) -> PredictResponse:
    """The robot's whole configuration from its recording; several trials are combined.

    The body is JSON (the recording and the options as fields) or, several times cheaper
    to parse, an Arrow IPC stream of the trial rows (application/vnd.apache.arrow.stream)
    with the options as query parameters."""
    started = time.perf_counter()
    if is_arrow(request):  # cheap (buffer copies, ~0.3 ms a trial): here, sparing a thread hop
        registered, predictor = await _served_model(models, name, options.version)
        features = _arrow_features(await request.body(), predictor)
    else:
        registered, predictor, options, features = await run_in_threadpool(
            _from_json, models, name, request, await request.body(), PredictRequest
        )
    log_probs = await forward.log_probs(predictor, features)
    return await _answer(
        "predict",
        name,
        started,
        predict_response,
        registered,
        predictor,
        features,
        log_probs,
        options,
        heavy=options.include_urdf or options.include_latent,
    )


@router.post(
    "/{name}/verify",
    response_model=VerifyResponse,
    dependencies=[Depends(require_token), Depends(predict_place)],
    responses=errors(400, 401, 404, 413, 415, 422, 503),
    openapi_extra=openapi_body(VerifyRequest),
)
async def verify_robot(
    name: ModelName, request: Request, models: ModelCache = Depends(cache), forward: ForwardBatcher = Depends(batcher)
) -> VerifyResponse:
    """Whether the recording still comes from the expected configuration, and which heads disagree."""
    started = time.perf_counter()
    is_arrow(request, arrow_too=False)
    registered, predictor, body, features = await run_in_threadpool(
        _from_json, models, name, request, await request.body(), VerifyRequest
    )
    log_probs = await forward.log_probs(predictor, features)
    return await _answer("verify", name, started, verify_response, registered, predictor, features, log_probs, body)
