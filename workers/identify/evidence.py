"""What the certificate read, for a person to see: each leg's lowest point against the ground.

A true code stands on its legs: in every frame at least two of its four legs reach the
ground, and none goes through it. For the answer, or any code beside it (its runner-up),
these are each leg's lowest points above the ground the answer was scored at: with a
camera the fitted ground, the fitted encoder offsets taken out; without a position each
frame's lowest point of legs and body, at the fitted IMU mount tilt.
"""

from __future__ import annotations

import numpy as np
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import RobotCode
from morphid.workers.identify.answer import Identification
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.heights import Frames, body_heights, robot_heights
from morphid.workers.identify.imu_mount_tilt import untilted_frames


def runner_up(answer: Identification) -> RobotCode | None:
    """The code nearest the answer among its candidates: one leg's next candidate with the
    other leg's best, whichever costs less over the answer (a leg's candidates are scored
    with the other leg's best, on either path); None when neither has one."""
    first, second = answer.search.legs
    rivals = [
        (leg[1].score - leg[0].score, (leg[1], second[0]) if k == 0 else (first[0], leg[1]))
        for k, leg in enumerate((first, second))
        if len(leg) > 1
    ]
    rivals = [(cost, pair) for cost, pair in rivals if pair[0].leg.face != pair[1].leg.face]
    if not rivals:
        return None
    _, (leg1, leg2) = min(rivals, key=lambda r: r[0])
    return RobotCode.from_right_legs(leg1.leg, leg2.leg)


def leg_clearance(answer: Identification, code: RobotCode, settings: IdentifySettings) -> tuple[np.ndarray, float]:
    """(T, 4) each leg's lowest point above the answer's ground as `code`, m, the frames of
    every trial one after another, and the height noise it was scored with, m."""
    search, noise = answer.search, HeightNoise.of(settings)
    if search.placed:
        frames = Frames.placed(search.corrected_trials())
        heights = np.concatenate([robot_heights(z, q, code) for z, q in zip(frames.z_rows, frames.joints)])
        return heights - search.terms.ground_m, noise.frame_m
    frames = Frames.relative(search.trials)
    if search.terms.imu_mount_tilt_rad is not None:
        frames = untilted_frames(frames, search.terms.imu_mount_tilt_rad)
    above = []
    for z, q in zip(frames.z_rows, frames.joints):
        legs = robot_heights(z, q, code).astype(np.float64)
        above.append(legs - np.minimum(legs.min(axis=1), body_heights(z))[:, None])
    return np.concatenate(above), noise.relative_m
