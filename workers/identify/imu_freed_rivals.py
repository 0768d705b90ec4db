"""Does the IMU answer stay ahead of its near rivals with the IMU's tilt freed for each alike?

Without a position the recording's frame is the IMU's: an IMU mounted a degree or two off
level, and declared level, tilts every candidate's legs the same way, and a wrong code
whose legs lean with it explains the recording better than the true code, which was never
given the tilt. bench/identify.py --audit ("imu mounted tilted, undeclared") found one,
consistent and 71 nats ahead at 2 deg: a level test on the answer cannot see it (the
wrong code had absorbed the tilt and gained 8 nats from a fitted one), while the true
code, given a tilt of its own, led it by 260 nats.

So, as on the camera path (freed_rivals), the term is freed for the answer and for each
near rival alike, under a wide prior (FREE_IMU_TILT_STD_RAD, any mount a robot could
carry; the declared drift kept): each code's pair score at its own best tilt (the secant
fit of imu_mount_tilt, then scored exactly there), and no rival may lead the answer by
3:1 odds (certificate.FREED_MARGIN_NATS). The rivals are the camera path's: each side's
best candidates and the 26 neighbours of the answer's leg, the other side as the answer's.
"""

from __future__ import annotations

import math

from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import RobotCode
from morphid.schemas.world import ImuModel
from morphid.workers.identify.freed_rivals import FreedMargin, lead_over_near_rivals
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.heights import Frames
from morphid.workers.identify.imu_mount_tilt import secant_tilt, tilted_score
from morphid.workers.identify.search_result import SearchResult

FREE_IMU_TILT_STD_RAD = math.radians(5.0)  # wide: an IMU mount a robot could carry, several degrees off level


def imu_freed_margin(result: SearchResult, settings: IdentifySettings, noise: HeightNoise) -> FreedMargin:
    """The answer's lead over its near rivals, each at an IMU tilt of its own; trials on
    the answer's clock."""
    frames = Frames.relative(result.trials)
    imu = ImuModel(tilt_bias_std_rad=FREE_IMU_TILT_STD_RAD, tilt_drift_rad=settings.imu.tilt_drift_rad)
    start = result.terms.imu_mount_tilt_rad

    def freed(code: RobotCode) -> float:
        tilt = secant_tilt(frames, code, noise.relative_m, imu, start)
        return tilted_score(frames, code, noise.relative_m, imu, tilt)

    return lead_over_near_rivals(result, freed)
