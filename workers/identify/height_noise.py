"""How far a recorded height strays from the truth: every height-noise figure identify reads.

A leg point's height is read through the sensors: the camera's position and orientation,
the encoders' angles. Each stage asks its own question of that noise (the camera grid
ranks with constant encoder offsets counted as per-frame noise; the IMU path has no
position noise, and its white-noise score fits the orientation's share frame by frame),
but all of them are answered here, from one declaration of the sensors (the settings),
built once per identification.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from morphid.schemas.identify import IdentifySettings
from morphid.schemas.noise import NoiseModel

HEIGHT_FLOOR_M = 0.002  # contact penetration and float32 storage: the spread of a true stance
ORIENTATION_LEVER_M = 0.3  # distance from the body centre at which a tilt error moves a foot
JOINT_LEVER_M = 0.2  # distance from a joint at which its angle error moves the foot
MAX_CERTIFIED_HEIGHT_NOISE_M = 0.008  # the camera path's replay and geometry measured sound up to 2x camera
# noise (7 mm), not at 4x


def height_noise_m(noise: NoiseModel, encoder_offset_std_rad: float = 0.0) -> float:
    """Standard deviation of a leg point's recorded height, floor included; constant
    encoder offsets, counted as if they were per-frame noise of the same size, widen it."""
    return math.sqrt(
        HEIGHT_FLOOR_M**2
        + noise.position_std_m**2
        + (ORIENTATION_LEVER_M * noise.orientation_std_rad) ** 2
        + 3 * JOINT_LEVER_M**2 * (noise.joint_std_rad**2 + encoder_offset_std_rad**2)
    )


@dataclass(frozen=True)
class HeightNoise:
    """The height noises of one recording's sensors, m (and the IMU's white noise, rad)."""

    frame_m: float  # one frame's leg height in the camera's world: what the answer is scored and checked with
    ranking_m: float  # frame_m widened by the encoder offsets as noise: what the candidate grid ranks with
    relative_m: float  # a leg's height relative to the base (no position): IMU white noise, encoders, offsets
    encoders_m: float  # relative_m without the IMU's white noise, which the white-noise score fits per frame
    jitter_rad: float  # the IMU's white noise per axis

    @classmethod
    def of(cls, settings: IdentifySettings) -> HeightNoise:
        """The declared sensors' noises. The grid ranks with the offsets as noise so that
        the true leg stays among the few that are refitted with offsets (all 112 legs in
        the top 5 at 1 deg, against 20 ranked 12th to 21st at the per-frame noise)."""
        noise, offsets = settings.noise, settings.encoder_offset_std_rad
        relative = NoiseModel(orientation_std_rad=noise.orientation_std_rad, joint_std_rad=noise.joint_std_rad)
        return cls(
            frame_m=height_noise_m(noise),
            ranking_m=height_noise_m(noise, offsets),
            relative_m=height_noise_m(relative, offsets),
            encoders_m=height_noise_m(NoiseModel(joint_std_rad=noise.joint_std_rad), offsets),
            jitter_rad=noise.orientation_std_rad,
        )

    @property
    def camera_certifiable(self) -> bool:
        """Whether the camera path's evidence is sound at this noise: above
        MAX_CERTIFIED_HEIGHT_NOISE_M replays of wrong codes came as close as the truth's at
        4x camera noise (13.5 mm), and geometry certified 1 robot of 94, wrongly, at 33
        nats (bench/identify.py --world, seed 3509468047)."""
        return self.frame_m <= MAX_CERTIFIED_HEIGHT_NOISE_M
