"""Headless pictures of a robot standing in its rest posture (PyBullet's TinyRenderer)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from morphid.schemas.morphology import RobotCode
from morphid.schemas.seeding import Purpose, rng_for
from morphid.workers.bullet import pybullet
from morphid.workers.posture import RestPosture, find_rest_posture
from morphid.workers.sim import PhysicsSession, SimRobot
from PIL import Image

WIDTH_PX, HEIGHT_PX = 640, 480
CAMERA_DISTANCE_M = 0.95
CAMERA_YAW_DEG, CAMERA_PITCH_DEG = 35.0, -25.0
FIELD_OF_VIEW_DEG = 45.0


def render(robot: SimRobot, posture: RestPosture, width: int = WIDTH_PX, height: int = HEIGHT_PX) -> np.ndarray:
    """RGB image (height, width, 3) uint8 of the robot placed at its settled rest pose."""
    robot.reset(np.asarray(posture.angles), posture.base_position, posture.base_orientation)
    p = robot.client
    target = list(posture.base_position)
    view = p.computeViewMatrixFromYawPitchRoll(target, CAMERA_DISTANCE_M, CAMERA_YAW_DEG, CAMERA_PITCH_DEG, 0.0, 2)
    projection = p.computeProjectionMatrixFOV(FIELD_OF_VIEW_DEG, width / height, 0.01, 10.0)
    _, _, rgba, _, _ = p.getCameraImage(
        width,
        height,
        view,
        projection,
        renderer=pybullet.ER_TINY_RENDERER,
        lightDirection=[1.0, -1.0, 2.0],
        shadow=1,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3]


def standing_png(session: PhysicsSession, code: RobotCode, posture: RestPosture | None = None) -> bytes | None:
    """The robot standing in its rest posture, as PNG bytes: the one given (a dataset's
    stored posture), or one a posture search finds (seconds of CPU; the one `morphid
    robot check` finds); None when it does not stand (the validity filter rejects it)."""
    if posture is None:
        result = find_rest_posture(session, code, rng_for(0, Purpose.SAMPLING, 0, 0))
        if not result.accepted:
            return None
        posture = result.posture
    out = io.BytesIO()
    Image.fromarray(render(session.load(code), posture)).save(out, format="PNG")
    return out.getvalue()


def save_png(image: np.ndarray, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)
    return path
