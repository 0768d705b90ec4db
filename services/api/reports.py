"""/v1/models/{name}/report: a version's evaluation report and its figures, what the web
page puts beside the paper's Table I."""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Query, status
from fastapi.responses import FileResponse
from morphid.services.api.deps import errors
from morphid.services.api.models import ModelName, not_found, registry
from morphid.trainer.registry import ModelNotFoundError, ModelRegistry, RegisteredModel
from morphid.trainer.report import REPORT_JSON

router = APIRouter(prefix="/v1/models", tags=["models"])
Version = Annotated[int | None, Query(ge=1, description="default: the latest version")]


def _registered(models: ModelRegistry, name: str, version: int | None) -> RegisteredModel:
    try:
        return models.get(name, version)
    except ModelNotFoundError as e:
        raise not_found(e) from None


def _report(registered: RegisteredModel) -> dict[str, Any]:
    try:
        return json.loads((registered.path / REPORT_JSON).read_text())
    except FileNotFoundError:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"model {registered.name!r} v{registered.version} has no report"
        ) from None


@router.get("/{name}/report", responses=errors(404, 422))
def model_report(name: ModelName, version: Version = None, models: ModelRegistry = Depends(registry)) -> dict:
    """report.json: the held-out evaluation, the paper's Table I numbers for this
    architecture, and the figures' names (GET .../figures/{figure})."""
    return _report(_registered(models, name, version))


@router.get(
    "/{name}/figures/{figure}",
    response_class=FileResponse,
    responses={200: {"content": {"image/png": {}}}, **errors(404, 422)},
)
def model_figure(
    name: ModelName,
    figure: Annotated[str, Path(pattern=r"^[a-z_]{1,40}$", description="a key of the report's figures")],
    version: Version = None,
    models: ModelRegistry = Depends(registry),
) -> FileResponse:
    """A figure the report names; the file is the one report.json lists, never a path
    built from the request."""
    registered = _registered(models, name, version)
    files = _report(registered).get("figures", {})
    path = registered.path / str(files.get(figure, ""))
    if figure not in files or "/" in files[figure] or not path.is_file():
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"model {name!r} has no figure {figure!r}")
    return FileResponse(path, media_type="image/png")
