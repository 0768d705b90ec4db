"""/v1/robots/{code}: the URDF and a rendered picture of any member of the family."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Response
from fastapi.concurrency import run_in_threadpool

from morphid.schemas.morphology import InvalidCodeError, RobotCode
from morphid.services.api.deps import field_error, settings
from morphid.services.settings import Settings

router = APIRouter(prefix="/v1/robots", tags=["robots"])


def _parse(code: str) -> RobotCode:
    try:
        return RobotCode.parse(code)
    except InvalidCodeError as e:
        raise field_error("code", str(e), where="path") from None


@router.get("/{code}/urdf", response_class=Response, responses={200: {"content": {"application/xml": {}}}})
def robot_urdf(code: str) -> Response:
    from morphid.workers.urdf import urdf_xml

    return Response(urdf_xml(_parse(code)), media_type="application/xml")


def _render_png(code: RobotCode, config: Settings) -> bytes | None:
    """The robot standing in its rest posture; cached by code (rendering costs a posture search)."""
    from morphid.schemas.seeding import Purpose, rng_for
    from morphid.workers.posture import find_rest_posture
    from morphid.workers.render import render, save_png
    from morphid.workers.sim import PhysicsSession

    cached = config.home / "renders" / f"{code}.png"
    if cached.exists():
        return cached.read_bytes()
    with PhysicsSession(config.home / "urdf") as session:
        result = find_rest_posture(session, code, rng_for(0, Purpose.SAMPLING, 0, 0))
        if not result.accepted:
            return None
        image = render(session.load(code), result.posture)
    tmp = cached.with_suffix(".tmp.png")
    save_png(image, tmp).replace(cached)
    return cached.read_bytes()


@router.get("/{code}/image.png", response_class=Response, responses={200: {"content": {"image/png": {}}}})
async def robot_image(code: str, config: Settings = Depends(settings)) -> Response:
    robot = _parse(code)
    png = await run_in_threadpool(_render_png, robot, config)
    if png is None:
        raise field_error("code", f"{robot} does not stand (the validity filter rejects it)", where="path")
    return Response(png, media_type="image/png")
