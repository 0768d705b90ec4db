"""/v1/robots/{code}: the URDF and a rendered picture of any member of the family."""

from __future__ import annotations

import re
from typing import Annotated

from fastapi import APIRouter, Depends, Path, Request, Response
from morphid.schemas.morphology import InvalidCodeError, RobotCode
from morphid.services.api.deps import errors, field_error
from morphid.services.renders import Renders
from pydantic import AfterValidator

router = APIRouter(prefix="/v1/robots", tags=["robots"])
CODE_REGEX = r"^[0-9]+(_[0-9]+){15}$"
CODE_PATTERN = re.compile(CODE_REGEX)
EXAMPLE_CODE = "10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1"


def _code(text: str) -> RobotCode:
    """The path's code: written as the pattern says (no sign, no spaces), each value in range."""
    try:
        if not CODE_PATTERN.fullmatch(text):
            raise InvalidCodeError(f"code {text!r} must be 16 integers joined by underscores, e.g. {EXAMPLE_CODE}")
        return RobotCode.parse(text)
    except InvalidCodeError as e:
        raise ValueError(str(e)) from None


Code = Annotated[
    str,
    Path(
        description="a robot of the family: 16 integers joined by underscores",
        json_schema_extra={"pattern": CODE_REGEX},
        examples=[EXAMPLE_CODE],
    ),
    AfterValidator(_code),
]


@router.get(
    "/{code}/urdf", response_class=Response, responses={200: {"content": {"application/xml": {}}}, **errors(422)}
)
def robot_urdf(code: Code) -> Response:
    from morphid.workers.urdf import urdf_xml

    return Response(urdf_xml(code), media_type="application/xml")


def renders(request: Request) -> Renders:
    return request.app.state.renders


@router.get(
    "/{code}/image.png", response_class=Response, responses={200: {"content": {"image/png": {}}}, **errors(422, 503)}
)
async def robot_image(code: Code, pictures: Renders = Depends(renders)) -> Response:
    """The robot standing in its rest posture (a posture search, seconds; then cached).
    503 with Retry-After while every render slot is taken (the app's handler of Busy)."""
    png = await pictures.png(code)
    if png is None:
        raise field_error("code", f"{code} does not stand (the validity filter rejects it)", where="path")
    return Response(png, media_type="image/png")
