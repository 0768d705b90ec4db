"""/v1/models: the registry, and predict / verify on a registered model."""

from __future__ import annotations

import time
from datetime import datetime
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Request, status
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field

from morphid.schemas.dataset_format import DatasetId
from morphid.schemas.features import FEATURE_NAMES
from morphid.schemas.predict import PredictRequest, PredictResponse, VerifyRequest, VerifyResponse
from morphid.services.api.deps import errors, field_error, require_token
from morphid.services.metrics import PREDICTIONS, PREDICT_SECONDS
from morphid.services.prediction import ModelCache, RecordingError, predict, verify
from morphid.trainer.registry import ArchitectureCard, ModelNotFoundError, ModelRegistry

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


def registry(request: Request) -> ModelRegistry:
    return request.app.state.registry


def cache(request: Request) -> ModelCache:
    return request.app.state.model_cache


def _not_found(error: ModelNotFoundError) -> HTTPException:
    return HTTPException(status.HTTP_404_NOT_FOUND, str(error).strip("'\""))


@router.get("", response_model=list[ModelSummary])
def list_models(models: ModelRegistry = Depends(registry)) -> list[ModelSummary]:
    out = []
    for name in models.names():
        latest = models.get(name)
        out.append(ModelSummary(name=name, versions=models.versions(name), latest=latest.version,
                                architecture=latest.card.architecture.name, metrics=latest.card.metrics.get("test_robots")))
    return out


@router.get("/{name}", response_model=ModelView, responses=errors(404, 422))
def show_model(name: ModelName, models: ModelRegistry = Depends(registry)) -> ModelView:
    try:
        window = models.get(name).card.architecture.window
    except ModelNotFoundError as e:
        raise _not_found(e) from None
    versions = [models.get(name, v) for v in models.versions(name)]
    return ModelView(
        name=name,
        versions=[ModelVersion(version=m.version, created_at=m.card.created_at, architecture=m.card.architecture,
                               dataset=ModelDataset.model_validate(m.card.dataset.model_dump(exclude={"root"})),
                               metrics=m.card.metrics) for m in versions],
        input=ModelInput(window_substeps=window, features=list(FEATURE_NAMES),
                         trial={"targets": [window, 12], "base_position": [window + 1, 3], "base_orientation": [window + 1, 4],
                                "base_euler": [window + 1, 3], "joint_positions": [window + 1, 12]}),
    )


async def _serve(kind: str, name: str, body, handler, models: ModelCache):
    start = time.perf_counter()
    try:
        registered, predictor = await run_in_threadpool(models.get, name, body.version)
        response = await run_in_threadpool(handler, registered, predictor, body)
    except ModelNotFoundError as e:
        raise _not_found(e) from None
    except (RecordingError, ValueError) as e:  # a bad recording, or a model name that cannot exist
        raise field_error("", str(e)) from None
    PREDICTIONS.labels(kind, name).inc()
    PREDICT_SECONDS.labels(kind).observe(time.perf_counter() - start)
    return response


@router.post("/{name}/predict", response_model=PredictResponse, dependencies=[Depends(require_token)],
             responses=errors(400, 401, 404, 413, 422))
async def predict_robot(name: ModelName, body: PredictRequest, models: ModelCache = Depends(cache)) -> PredictResponse:
    """The robot's whole configuration from its recording; several trials are combined."""
    return await _serve("predict", name, body, predict, models)


@router.post("/{name}/verify", response_model=VerifyResponse, dependencies=[Depends(require_token)],
             responses=errors(400, 401, 404, 413, 422))
async def verify_robot(name: ModelName, body: VerifyRequest, models: ModelCache = Depends(cache)) -> VerifyResponse:
    """Whether the recording still comes from the expected configuration, and which heads disagree."""
    return await _serve("verify", name, body, verify, models)
