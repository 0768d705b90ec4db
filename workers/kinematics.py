"""The kinematic chain of spec 2.1 as homogeneous transforms.

The URDF builder takes its joint origins from here, and the rest-posture search uses the
same forward kinematics to rank candidate postures before it simulates any of them.
"""

from __future__ import annotations

import math

import numpy as np
from morphid.schemas.constants import (
    BODY_INRADIUS_M,
    FACE_GAMMA_STEP_DEG,
    FACES_PER_LAYER,
    FOOT_OFFSET_M,
    JOINT1_OFFSET_M,
    JOINT1_ROTATION,
    JOINT_CODE_STEP_RAD,
    LAYER_ALPHA_DEG,
    LAYER_GAMMA_OFFSET_DEG,
    MODULE_LENGTH_M,
    MOUNT_ROTATION_OFFSET,
    NUM_JOINT_CODES,
)
from morphid.schemas.morphology import LegCode


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], dtype=float)


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)


def translation(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def face_angles(face: int) -> tuple[float, float]:
    """(alpha, gamma) in radians: tilt of the face normal from +z and its azimuth."""
    layer = face // FACES_PER_LAYER
    alpha = math.radians(LAYER_ALPHA_DEG[layer])
    gamma = math.radians(LAYER_GAMMA_OFFSET_DEG[layer] + FACE_GAMMA_STEP_DEG * (face % FACES_PER_LAYER))
    return alpha, gamma


def face_normal(face: int) -> np.ndarray:
    alpha, gamma = face_angles(face)
    return np.array([math.sin(gamma) * math.sin(alpha), -math.cos(gamma) * math.sin(alpha), math.cos(alpha)])


def mount_transform(face: int, c1: int) -> np.ndarray:
    """Body -> face mount; the mount's z axis is the outward face normal."""
    alpha, gamma = face_angles(face)
    turn = ((c1 + MOUNT_ROTATION_OFFSET) % NUM_JOINT_CODES) * JOINT_CODE_STEP_RAD
    return rot_z(gamma) @ rot_x(alpha) @ rot_z(turn) @ translation(0, 0, BODY_INRADIUS_M)


def joint1_origin() -> np.ndarray:
    r1 = np.eye(4)
    r1[:3, :3] = JOINT1_ROTATION
    return translation(0, 0, JOINT1_OFFSET_M) @ r1


def twist_origin(code: int) -> np.ndarray:
    """Origin of joints 2 and 3: one module length on, then the twist code about x."""
    return translation(MODULE_LENGTH_M, 0, 0) @ rot_x(code * JOINT_CODE_STEP_RAD)


def foot_origin() -> np.ndarray:
    return translation(*FOOT_OFFSET_M)


def leg_origins(leg: LegCode) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The fixed parts of one leg's chain: mount, joint 1, joint 2 and joint 3 origins."""
    return (mount_transform(leg.face, leg.c1), joint1_origin(), twist_origin(leg.c2), twist_origin(leg.c3))


def _rot_z_batch(angles: np.ndarray) -> np.ndarray:
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros((*angles.shape, 4, 4))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    out[..., 2, 2] = out[..., 3, 3] = 1.0
    return out


def leg_frames(leg: LegCode, angles: np.ndarray) -> np.ndarray:
    """Body-frame transforms of module 1, module 2, leg link and foot for joint angles
    of shape (..., 3); returns shape (..., 4, 4, 4) indexed [frame, row, col]."""
    angles = np.asarray(angles, dtype=float)
    mount, j1, j2, j3 = leg_origins(leg)
    module1 = mount @ j1 @ _rot_z_batch(angles[..., 0])
    module2 = module1 @ j2 @ _rot_z_batch(angles[..., 1])
    link = module2 @ j3 @ _rot_z_batch(angles[..., 2])
    foot = link @ foot_origin()
    return np.stack([module1, module2, link, foot], axis=-3)
