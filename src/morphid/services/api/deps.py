"""Dependencies shared by the routers: the app's state and the bearer-token guard."""

from __future__ import annotations

import secrets

from fastapi import Depends, HTTPException, Request, status

from morphid.services.settings import Settings
from morphid.services.store import JobStore


async def settings(request: Request) -> Settings:  # async: a plain def would cost a thread-pool hop per request
    return request.app.state.settings


def store(request: Request) -> JobStore:
    return request.app.state.store


async def require_token(request: Request, config: Settings = Depends(settings)) -> None:
    """Mutating endpoints need 'Authorization: Bearer <token>' when a token is configured."""
    if config.api_token is None:
        return
    scheme, _, token = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() != "bearer" or not secrets.compare_digest(token.encode(), config.api_token.encode()):
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "missing or wrong bearer token", headers={"WWW-Authenticate": "Bearer"})


def field_error(field: str, message: str, status_code: int = status.HTTP_422_UNPROCESSABLE_CONTENT,
                where: str = "body") -> HTTPException:
    """An error in the shape FastAPI gives validation errors, naming the field (dotted path,
    or "" for the whole body) of the request's body, path or query."""
    return HTTPException(status_code, [{"loc": [where, *(field.split(".") if field else [])], "msg": message, "type": "value_error"}])
