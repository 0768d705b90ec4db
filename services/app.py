"""The coordinator: FastAPI app factory, lifespan (database, Ray, dispatcher), middleware."""

from __future__ import annotations

import contextlib
import gc
import logging
import math
import signal
import threading
import time
from collections.abc import AsyncIterator, Iterator
from typing import Any

import anyio.to_thread
import ray
import torch
from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi_offline import FastAPIOffline
from morphid.schemas.ray_connection import connect_ray
from morphid.schemas.version import __version__
from morphid.services.api import datasets, health, identify, jobs, models, page, reports, robots
from morphid.services.batching import ForwardBatcher
from morphid.services.dispatcher import Dispatcher
from morphid.services.limits import Busy, WorkLimit
from morphid.services.metrics import LATENCY, REQUESTS
from morphid.services.prediction import ModelCache
from morphid.services.renders import Renders
from morphid.services.settings import Settings
from morphid.services.store import JobStore
from morphid.trainer.registry import ModelRegistry
from starlette.types import ASGIApp, Message, Receive, Scope, Send

log = logging.getLogger("morphid.app")
IDENTIFY_RETRY_AFTER_S = 5  # about one identification of a one-trial recording on a free core
PREDICT_RETRY_AFTER_S = 1  # predictions in flight end within tens of ms


class BodyLimit:
    """413 for request bodies over the limit, whether or not they declare their length.

    The body is read here, before the app sees it: a limit hit while FastAPI itself reads a
    chunked body would surface as its 400 "error parsing the body". What is held is at
    most the limit, once per request."""

    def __init__(self, app: ASGIApp, max_bytes: int, by_path: dict[str, int] | None = None) -> None:
        self.app, self.max_bytes, self.by_path = app, max_bytes, by_path or {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        limit = self.by_path.get(scope.get("path", ""), self.max_bytes)
        declared = dict(scope.get("headers", [])).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            return await self._too_large(send, limit)
        chunks, seen, more = [], 0, True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunks.append(message.get("body", b""))
            seen += len(chunks[-1])
            if seen > limit:
                return await self._too_large(send, limit)
            more = message.get("more_body", False)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if replayed:
                return await receive()  # after the body: only the disconnect is left to wait for
            replayed = True
            return {"type": "http.request", "body": b"".join(chunks), "more_body": False}

        await self.app(scope, replay, send)

    async def _too_large(self, send: Send, limit: int) -> None:
        response = JSONResponse(
            {"detail": f"request body is over this server's limit of {limit} bytes"}, status_code=413
        )
        await response({"type": "http"}, _empty_receive, send)


def _finite(value: Any) -> Any:
    """JSON-safe: a NaN or infinite number in a rejected body is echoed as text."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


async def _validation_error(request: Request, error: RequestValidationError) -> JSONResponse:
    """FastAPI's 422, except that a body holding NaN, Infinity or 1e400 (JSON numbers
    Python reads as non-finite floats) is described instead of failing to serialise."""
    return JSONResponse({"detail": _finite(jsonable_encoder(error.errors()))}, status_code=422)


async def _busy(request: Request, error: Busy) -> JSONResponse:
    """Every endpoint bounded by a WorkLimit answers a full one the same way."""
    return JSONResponse({"detail": str(error)}, status_code=503, headers={"Retry-After": str(error.retry_after_s)})


class RequestMetrics:
    """Counts and times requests by route template (plain ASGI: no per-request task)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        start, status = time.perf_counter(), 500

        async def recording(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, recording)
        finally:
            path = getattr(scope.get("route"), "path", "unmatched")
            REQUESTS.labels(scope["method"], path, str(status)).inc()
            LATENCY.labels(scope["method"], path).observe(time.perf_counter() - start)


async def _empty_receive() -> Message:
    return {"type": "http.request", "body": b""}


@contextlib.contextmanager
def _signal_handlers_kept() -> Iterator[None]:
    """ray.init replaces the SIGTERM handler (with sys.exit, mid-request) and Ray's core
    worker adds a stack dump on top; the server's own handler (uvicorn drains on SIGTERM
    as on Ctrl+C) is put back. Only the main thread can set handlers."""
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main else None
    yield
    if main:
        signal.signal(signal.SIGTERM, previous)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.home.mkdir(parents=True, exist_ok=True)
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.api_threads
        app.state.store = JobStore(settings.db_url)
        app.state.registry = ModelRegistry(settings.models_dir)
        app.state.model_cache = ModelCache(app.state.registry)
        app.state.renders = Renders(settings.render_concurrency, settings.render_cache_bytes)
        started_ray = not ray.is_initialized()
        with _signal_handlers_kept():
            connect_ray(settings.ray_address, settings.ray_num_cpus)
        app.state.identify_limit = WorkLimit(
            "identifications",
            settings.identify_concurrency or int(ray.cluster_resources().get("CPU", 1)),
            settings.identify_waiting,
            IDENTIFY_RETRY_AFTER_S,
        )
        app.state.predict_limit = WorkLimit("predictions", settings.predict_in_flight, 0, PREDICT_RETRY_AFTER_S)
        app.state.forward_batcher = ForwardBatcher(settings.predict_batch_windows)
        torch.set_num_threads(settings.predict_threads)
        app.state.dispatcher = Dispatcher(app.state.store, settings)
        app.state.dispatcher.start()
        gc.freeze()  # what start-up built (torch, Ray, pydantic) lives on; full collections skip it
        log.info("morphid coordinator ready, home %s", settings.home)
        yield
        try:
            app.state.dispatcher.stop()  # first: its tick uses Ray
        finally:
            app.state.store.close()
        if started_ray:
            ray.shutdown()  # the local Ray's processes go with the coordinator, not ~45 s later

    # /docs and /redoc with Swagger UI's and ReDoc's files served from the package, not a CDN
    app = FastAPIOffline(
        title="morphid",
        version=__version__,
        lifespan=lifespan,
        description="Dataset generation, training and prediction for the reconfigurable quadruped family.",
    )
    app.state.settings = settings
    routers = (jobs, datasets, models, reports, identify, robots, health, page)
    for module in routers:
        app.include_router(module.router)
    app.mount("/web", page.files, name="web")

    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(Busy, _busy)
    app.add_middleware(
        BodyLimit,
        max_bytes=settings.max_request_bytes,
        by_path={"/v1/identify": settings.max_identify_request_bytes},
    )
    app.add_middleware(RequestMetrics)
    return app
