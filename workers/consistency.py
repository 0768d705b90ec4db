"""Does the answer fit the recording as the world model says a true code must?

A certificate that only compares candidates certifies the least-bad one, even when the
recording departs from the model in a way the model does not cover (a camera frame that
is tilted, a leg that is not the family's). This check tests the answer against what
holds for the true code in every world the model covers, whatever the dynamics: the
robot stands on the ground, on at least two legs in every frame (babbling never jumps or
balances on one foot), so its two lowest legs sit at the ground within the height noise,
and no leg goes through it. That is geometry, read from the recording's own poses and
angles, so friction, masses and motors do not move it.

What the model lets differ is taken out before the test, so that it is not mistaken for
a departure: the answer's fitted encoder offsets (encoder_offsets, applied to the trials
by the caller) and a drifting pose (the ground as a line in time, its change bounded by
the declared drift). The statistics are in units of the per-frame height noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from morphid.schemas.morphology import RobotCode
from morphid.workers.contact_scoring import base_z_rows, robot_heights
from morphid.workers.replay import Trial
from scipy import stats

SUPPORT_RMS_LIMIT = 1.6  # noise stds: above 99.6% of 1,002 true answers, below a wrong one (bench/identify.py)
BELOW_STDS = 4.0  # a leg deeper than this under the ground goes through it
BELOW_FRACTION_LIMIT = 0.02  # of leg-frames
SUPPORT_LEGS = 2  # the legs a standing robot has on the ground in every frame, at least
OFFSETS_CHI2_LIMIT = float(stats.chi2.ppf(0.999, 12))  # the fitted encoder offsets over their declared spread
TILT_NATS_LIMIT = 15.0  # a tilted frame's gain: true answers <= 6.4 (55 recordings), frames tilted 3 deg >= 21.5


@dataclass(frozen=True)
class Consistency:
    support_rms: float  # RMS over frames of the two lowest legs less the ground, noise stds
    below_fraction: float  # of leg-frames more than BELOW_STDS under the ground
    offsets_chi2: float  # sum of the squared fitted encoder offsets in units of their declared spread; 0: none
    tilt_nats: float  # how much better a tilted frame fits (frame_tilt)

    @property
    def consistent(self) -> bool:
        return (
            self.support_rms <= SUPPORT_RMS_LIMIT
            and self.below_fraction <= BELOW_FRACTION_LIMIT
            and self.offsets_chi2 <= OFFSETS_CHI2_LIMIT
            and self.tilt_nats <= TILT_NATS_LIMIT
        )


def _ground_line(lowest: np.ndarray, ground_m: float, drift_m: float) -> np.ndarray:
    """The ground seen through a pose that drifts from the trial's start by up to drift_m
    over it: the least-squares line from ground_m through the lowest points, its change
    bounded by the drift."""
    frames = np.arange(len(lowest), dtype=np.float64)
    if drift_m == 0.0 or len(frames) < 2:
        return np.full(len(frames), ground_m)
    slope = float(frames @ (lowest - ground_m) / (frames @ frames))
    limit = drift_m / frames[-1]
    return ground_m + float(np.clip(slope, -limit, limit)) * frames


def check(
    trials: list[Trial],
    code: RobotCode,
    sigma_m: float,
    ground_m: float,
    drift_m: float,
    offsets_chi2: float = 0.0,
    tilt_nats: float = 0.0,
) -> Consistency:
    """The answer's support and penetration statistics over every frame of every trial
    (the trials with its fitted encoder offsets taken out, whose size is offsets_chi2),
    beside its frame_tilt test. Offsets far beyond the declared spread are the answer
    bending to a departure the model does not cover, not encoders; a slope the offsets
    can follow within their spread shows in the tilt test."""
    support, below = [], []
    for trial in trials:
        heights = robot_heights(
            base_z_rows(trial.base_position, trial.base_orientation), trial.joint_positions, code
        ).astype(np.float64)
        lowest = np.sort(heights, axis=1)[:, :SUPPORT_LEGS]
        ground = _ground_line(lowest.mean(axis=1), ground_m, drift_m)
        support.append((lowest - ground[:, None]) / sigma_m)
        below.append((heights - ground[:, None]) < -BELOW_STDS * sigma_m)
    residuals = np.concatenate(support)
    return Consistency(
        support_rms=float(math.sqrt(np.mean(residuals**2))),
        below_fraction=float(np.concatenate(below).mean()),
        offsets_chi2=offsets_chi2,
        tilt_nats=tilt_nats,
    )
