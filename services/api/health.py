"""Liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request, Response, status
from morphid.schemas.version import __version__
from morphid.services.api.deps import store
from morphid.services.metrics import REGISTRY
from morphid.services.store import JobStore
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from pydantic import BaseModel

router = APIRouter(tags=["health"])


@router.get("/healthz")
async def healthz() -> dict:
    """On the event loop: no thread to wait for when every API thread is busy."""
    return {"status": "ok"}


class Readiness(BaseModel):
    ready: bool
    ray: bool
    database: bool


@router.get("/readyz", response_model=Readiness, responses={503: {"model": Readiness, "description": "not ready"}})
def readyz(response: Response, jobs: JobStore = Depends(store)) -> Readiness:
    """Ready when the database answers and Ray is connected."""
    import ray

    checks = {"ray": ray.is_initialized()}
    try:
        jobs.ping()
        checks["database"] = True
    except Exception:
        checks["database"] = False
    if not all(checks.values()):
        response.status_code = status.HTTP_503_SERVICE_UNAVAILABLE
    return Readiness(ready=all(checks.values()), **checks)


@router.get(
    "/metrics", response_class=Response, responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}}
)
def metrics() -> Response:
    return Response(generate_latest(REGISTRY), media_type=CONTENT_TYPE_LATEST)


class ServerInfo(BaseModel):
    version: str
    token_required: bool
    identify_running: int
    identify_waiting: int


@router.get("/v1/server", response_model=ServerInfo)
async def server_info(request: Request) -> ServerInfo:
    """What a client asks before acting: whether POSTs need the token, and how many
    identifications may run and wait at once."""
    limit = request.app.state.identify_limit
    return ServerInfo(
        version=__version__,
        token_required=request.app.state.settings.api_token is not None,
        identify_running=limit.running,
        identify_waiting=limit.waiting,
    )
