"""Observation noise of a recording: what a tracking camera and motor encoders add.

The same model perturbs recordings in the benchmarks, tells the identifier how far a
measured height or a replay may stray from the truth, and augments the classifier's
training data, so the three are compared on equal terms.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

MAX_POSITION_STD_M = 0.1
MAX_ANGLE_STD_RAD = 0.5


class NoiseModel(BaseModel):
    """Independent Gaussian noise per recorded frame; zero means an exact recording."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    position_std_m: float = Field(0.0, ge=0.0, le=MAX_POSITION_STD_M, description="base position, per axis, m")
    orientation_std_rad: float = Field(
        0.0, ge=0.0, le=MAX_ANGLE_STD_RAD, description="base orientation, per axis of a small rotation, rad"
    )
    joint_std_rad: float = Field(0.0, ge=0.0, le=MAX_ANGLE_STD_RAD, description="joint positions, rad")

    @classmethod
    def camera_and_encoders(cls) -> NoiseModel:
        """2 mm and 0.5 deg from a tracking camera, 0.1 deg from motor encoders."""
        return cls(position_std_m=0.002, orientation_std_rad=np.radians(0.5), joint_std_rad=np.radians(0.1))

    @property
    def is_exact(self) -> bool:
        return self.position_std_m == self.orientation_std_rad == self.joint_std_rad == 0.0


def perturb_quaternions(q: np.ndarray, std_rad: float, rng: np.random.Generator) -> np.ndarray:
    """Quaternions (..., 4) x y z w, each turned by a small rotation with N(0, std) per axis."""
    rotvec = rng.normal(0.0, std_rad, size=(*q.shape[:-1], 3))
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    axis = np.divide(rotvec, angle, out=np.zeros_like(rotvec), where=angle > 0)
    dx, dy, dz = np.moveaxis(axis * np.sin(half), -1, 0)
    dw = np.cos(half)[..., 0]
    x, y, z, w = np.moveaxis(q, -1, 0)
    out = np.stack(
        [  # d * q: the perturbation applied in the world frame
            dw * x + dx * w + dy * z - dz * y,
            dw * y - dx * z + dy * w + dz * x,
            dw * z + dx * y - dy * x + dz * w,
            dw * w - dx * x - dy * y - dz * z,
        ],
        axis=-1,
    )
    return out.astype(q.dtype)


def add_noise(
    base_position: np.ndarray,
    base_orientation: np.ndarray,
    joint_positions: np.ndarray,
    noise: NoiseModel,
    rng: np.random.Generator | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noisy copies of a recording's measured arrays; the commanded targets carry none."""
    if noise.is_exact:
        return base_position.copy(), base_orientation.copy(), joint_positions.copy()
    position = base_position + rng.normal(0.0, noise.position_std_m, base_position.shape).astype(base_position.dtype)
    orientation = perturb_quaternions(base_orientation, noise.orientation_std_rad, rng)
    joints = joint_positions + rng.normal(0.0, noise.joint_std_rad, joint_positions.shape).astype(joint_positions.dtype)
    return position, orientation, joints
