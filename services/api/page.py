"""The web page at `/`: static files from the package (no CDN, no build step) that call
the REST API from the browser, so the page can do nothing a script could not."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

WEB = Path(__file__).resolve().parents[1] / "web"
router = APIRouter(include_in_schema=False)
files = StaticFiles(directory=WEB)  # mounted at /web by the app


@router.get("/")
async def page() -> FileResponse:
    return FileResponse(WEB / "index.html", headers={"Cache-Control": "no-cache"})
