"""Liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Response, status
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from morphid.services.api.deps import store
from morphid.services.metrics import REGISTRY
from morphid.services.store import JobStore

router = APIRouter(tags=["health"])


@router.get("/healthz")
def healthz() -> dict:
    return {"status": "ok"}


@router.get("/readyz")
def readyz(response: Response, jobs: JobStore = Depends(store)) -> dict:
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
    return {"ready": all(checks.values()), **checks}


@router.get("/metrics")
def metrics() -> Response:
    return Response(generate_latest(REGISTRY), media_type=CONTENT_TYPE_LATEST)
