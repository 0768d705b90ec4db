"""The base's pose in numbers: its dimensions, and the rotation maths between quaternions
and roll, pitch, yaw that the model inputs, the identify replay and the services share.

Quaternions are x y z w (PyBullet's order); Euler angles roll, pitch, yaw in PyBullet's
convention, R = Rz(yaw) Ry(pitch) Rx(roll).
"""

from __future__ import annotations

import numpy as np
from morphid.schemas.finite import as_finite

POSITION_DIM = 3  # x, y, z
QUATERNION_DIM = 4  # x, y, z, w (PyBullet order)
EULER_DIM = 3  # roll, pitch, yaw


def euler_from_quaternion(q: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (..., 3) of quaternions (..., 4) in x y z w order.

    Same convention as PyBullet's getEulerFromQuaternion, so features computed here from a
    stored quaternion equal those from the Euler angles PyBullet reports. Quaternions are
    normalised first: float32 storage leaves them slightly off unit length.
    """
    q = as_finite("quaternion", q)
    if q.shape[-1:] != (QUATERNION_DIM,):
        raise ValueError(f"quaternion must have shape (..., {QUATERNION_DIM}), got {q.shape}")
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm == 0.0):
        raise ValueError("quaternion contains a zero-length quaternion")
    x, y, z, w = np.moveaxis(q / norm, -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def quaternion_from_euler(euler: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) x y z w of roll, pitch, yaw (..., 3): the inverse of
    euler_from_quaternion (PyBullet's getQuaternionFromEuler)."""
    euler = as_finite("euler", euler)
    if euler.shape[-1:] != (EULER_DIM,):
        raise ValueError(f"euler must have shape (..., {EULER_DIM}), got {euler.shape}")
    cr, cp, cy = np.moveaxis(np.cos(euler / 2), -1, 0)
    sr, sp, sy = np.moveaxis(np.sin(euler / 2), -1, 0)
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi], so a turn across the +-pi seam stays small."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=np.float64), 2.0 * np.pi)
    return np.where(wrapped <= -np.pi, wrapped + 2.0 * np.pi, wrapped)  # float rounding at -pi
