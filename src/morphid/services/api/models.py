"""/v1/models: the registry, and predict / verify on a registered model."""

from __future__ import annotations

import time

from fastapi import APIRouter, Depends, HTTPException, Request, status
from fastapi.concurrency import run_in_threadpool

from morphid.schemas.features import FEATURE_NAMES
from morphid.schemas.predict import PredictRequest, PredictResponse, VerifyRequest, VerifyResponse
from morphid.services.api.deps import field_error, require_token
from morphid.services.metrics import PREDICTIONS, PREDICT_SECONDS
from morphid.services.prediction import ModelCache, RecordingError, predict, verify
from morphid.trainer.registry import ModelNotFoundError, ModelRegistry

router = APIRouter(prefix="/v1/models", tags=["models"])


def registry(request: Request) -> ModelRegistry:
    return request.app.state.registry


def cache(request: Request) -> ModelCache:
    return request.app.state.model_cache


def _not_found(error: ModelNotFoundError) -> HTTPException:
    return HTTPException(status.HTTP_404_NOT_FOUND, str(error).strip("'\""))


@router.get("")
def list_models(models: ModelRegistry = Depends(registry)) -> list[dict]:
    out = []
    for name in models.names():
        latest = models.get(name)
        out.append({"name": name, "versions": models.versions(name), "latest": latest.version,
                    "architecture": latest.card.architecture.name, "metrics": latest.card.metrics.get("test_robots")})
    return out


@router.get("/{name}")
def show_model(name: str, models: ModelRegistry = Depends(registry)) -> dict:
    try:
        window = models.get(name).card.architecture.window
    except ModelNotFoundError as e:
        raise _not_found(e) from None
    except ValueError as e:  # not a valid model name
        raise field_error("name", str(e), where="path") from None
    versions = [models.get(name, v) for v in models.versions(name)]
    return {
        "name": name,
        "versions": [{"version": m.version, "created_at": m.card.created_at, "architecture": m.card.architecture.model_dump(),
                      "dataset": m.card.dataset.model_dump(), "metrics": m.card.metrics} for m in versions],
        "input": {"window_substeps": window, "features": list(FEATURE_NAMES),
                  "trial": {"targets": [window, 12], "base_position": [window + 1, 3],
                            "base_orientation": [window + 1, 4], "base_euler": [window + 1, 3],
                            "joint_positions": [window + 1, 12]}},
    }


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


@router.post("/{name}/predict", response_model=PredictResponse, dependencies=[Depends(require_token)])
async def predict_robot(name: str, body: PredictRequest, models: ModelCache = Depends(cache)) -> PredictResponse:
    """The robot's whole configuration from its recording; several trials are combined."""
    return await _serve("predict", name, body, predict, models)


@router.post("/{name}/verify", response_model=VerifyResponse, dependencies=[Depends(require_token)])
async def verify_robot(name: str, body: VerifyRequest, models: ModelCache = Depends(cache)) -> VerifyResponse:
    """Whether the recording still comes from the expected configuration, and which heads disagree."""
    return await _serve("verify", name, body, verify, models)
