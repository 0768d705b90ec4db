"""Dependencies shared by the routers: the app's state, the bearer-token guard, and the
error responses the OpenAPI document lists for each route."""

from __future__ import annotations

import secrets
from typing import Any

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from morphid.services.settings import Settings
from morphid.services.store import JobStore
from pydantic import BaseModel, ConfigDict

bearer = HTTPBearer(
    auto_error=False, description="the server's MORPHID_API_TOKEN; needed by every POST when one is set"
)


class FieldError(BaseModel):
    model_config = ConfigDict(extra="allow")  # FastAPI's own validation errors add input, ctx

    loc: list[str | int]
    msg: str
    type: str


class ErrorBody(BaseModel):
    """Every 4xx and 5xx: a sentence, or a list of errors each naming its field."""

    detail: str | list[FieldError]


_MEANINGS = {
    400: "the body is not JSON text (e.g. not UTF-8)",
    401: "missing or wrong bearer token",
    404: "no such job, dataset or model",
    409: "conflicts with the server's state (named in the detail)",
    413: "the body, or the job it asks for, is over this server's limits",
    415: "the body is in a media type this endpoint does not read (named in the detail)",
    422: "a field is invalid (named in the detail)",
    503: "busy: retry after the Retry-After seconds",
}


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The `responses` of a route that can answer these error statuses."""
    return {code: {"model": ErrorBody, "description": _MEANINGS[code]} for code in codes}


async def settings(request: Request) -> Settings:  # async: a plain def would cost a thread-pool hop per request
    return request.app.state.settings


def store(request: Request) -> JobStore:
    return request.app.state.store


async def require_token(
    credentials: HTTPAuthorizationCredentials | None = Depends(bearer), config: Settings = Depends(settings)
) -> None:
    """Mutating endpoints need 'Authorization: Bearer <token>' when a token is configured."""
    if config.api_token is None:
        return
    if credentials is None or not secrets.compare_digest(credentials.credentials.encode(), config.api_token.encode()):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "missing or wrong bearer token", headers={"WWW-Authenticate": "Bearer"}
        )


def field_error(
    field: str, message: str, status_code: int = status.HTTP_422_UNPROCESSABLE_CONTENT, where: str = "body"
) -> HTTPException:
    """An error in the shape FastAPI gives validation errors, naming the field (dotted path,
    or "" for the whole body) of the request's body, path or query."""
    return HTTPException(
        status_code, [{"loc": [where, *(field.split(".") if field else [])], "msg": message, "type": "value_error"}]
    )
