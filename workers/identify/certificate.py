"""The certificate: is the answer consistent with the recording, and does the evidence rule out every other code?

**Consistent.** A certificate that only compares candidates certifies the least-bad one,
even when the recording departs from the model in a way the model does not cover (a
camera frame that is tilted, a leg that is not the family's). So the answer is first
tested against what holds for the true code in every world the model covers, whatever
the dynamics: the robot stands on the ground, on at least two legs in every frame
(babbling never jumps or balances on one foot), so its two lowest legs sit at the ground
within the height noise, and no leg goes through it. That is geometry, read from the
recording's own poses and angles, so friction, masses and motors do not move it. What
the model lets differ is taken out before the test, so that it is not mistaken for a
departure: the answer's fitted encoder offsets and a drifting pose (the ground as a line
in time, its change bounded by the declared drift) on the camera path, the fitted IMU
mount tilt without a position, where the ground of each frame is free. The statistics
are in units of the per-frame height noise.

**Evidence.** The answer's margin over every rival its search scored as it scored the
answer: geometry on the camera path (GEOMETRY_MARGIN_NATS, over a complete refitted set,
with no near rival clearly ahead once every sensor term is freed for each: freed_rivals),
proprioception without a position (PROPRIOCEPTIVE_MARGIN_NATS, with no near rival clearly
ahead once the IMU's tilt is freed for each: imu_freed_rivals), or a physics replay in
the simulator's world (replay). Each margin is read at the evidence the recording holds
(Consistency.noise_scale).

`verdict` turns the two into what the answer says: certified, and by what, or why not.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from morphid.schemas.identify import Evidence, IdentifySettings, Stopped
from morphid.workers.identify.camera_mount import mount_test
from morphid.workers.identify.camera_tilt import tilt_test
from morphid.workers.identify.encoder_offsets import TermPriors
from morphid.workers.identify.freed_rivals import encoder_test
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.heights import Frames, base_z_rows, body_heights, robot_heights
from morphid.workers.identify.imu_mount_tilt import tilt_chi2, untilted_frames, within_scan
from morphid.workers.identify.residual_memory import variance_inflation
from morphid.workers.identify.search_result import SearchResult
from morphid.workers.identify.time_offset import RATE_STEP
from scipy import stats

GEOMETRY_MARGIN_NATS = 30.0  # the next code's kinematic score over the answer's, for geometry (bench/identify.py)
FREED_MARGIN_NATS = -math.log(3.0)  # and with every sensor term freed for each (freed_rivals), no near rival
# ahead of the answer by Jeffreys' "substantial" odds, 3:1: stated, not tuned. The audit's wrong certificates' true
# codes led them freed by 7.6-62.5 nats; 3-5% of true answers trail a rival freed by more (bench/identify.py --logs)
PROPRIOCEPTIVE_MARGIN_NATS = 60.0  # the same without a position. Consistent wrong answers reached 38.7 nats
# (bench/identify.py --no-position, seed 3730947550) and then, from a fresh seed at 45, 43.5 (seed 304353059, both
# at 1 deg of IMU noise, where the score's independent legs are least true)
CAMERA_SUPPORT_RMS_LIMIT = 1.6  # noise stds: above 99.6% of 1,002 true answers, below a wrong one (bench/identify.py)
IMU_SUPPORT_RMS_LIMIT = 0.75  # noise stds, stricter: with the ground of each frame free a wrong code's two lowest
# legs meet it more easily. True answers reached 0.73 (25 robots at 0.5 deg); wrong codes that absorbed a tilt,
# 0.69-0.87 (bench/identify.py --no-position, a first run)
BELOW_STDS = 4.0  # a leg deeper than this under the ground goes through it
BELOW_FRACTION_LIMIT = 0.02  # of leg-frames
SUPPORT_LEGS = 2  # the legs a standing robot has on the ground in every frame, at least
OFFSETS_CHI2_LIMIT = float(stats.chi2.ppf(0.999, 12))  # the fitted encoder offsets over their declared spread
TILT_NATS_LIMIT = 15.0  # a tilted frame's gain: true answers <= 6.4 (55 recordings), frames tilted 3 deg >= 21.5
MOUNT_NATS_LIMIT = TILT_NATS_LIMIT  # a moved camera mount's gain, held to the tilt's: true answers 0.1-3.1, a mount
# declared 5 cm wrong 41-346 (8 robots, bench/identify.py --logs)
IMU_TILT_CHI2_LIMIT = OFFSETS_CHI2_LIMIT  # the fitted IMU mount tilt over its declared spread: held to the offsets'
# 12-parameter limit, as it was measured (within_scan bounds a wide declared tilt first)


@dataclass(frozen=True)
class ConsistencyLimits:
    """Where each consistency statistic stops being what a true code gives."""

    support_rms: float
    below_fraction: float = BELOW_FRACTION_LIMIT
    offsets_chi2: float = OFFSETS_CHI2_LIMIT
    tilt_nats: float = TILT_NATS_LIMIT
    mount_nats: float = MOUNT_NATS_LIMIT
    imu_tilt_chi2: float = IMU_TILT_CHI2_LIMIT


CAMERA_LIMITS = ConsistencyLimits(support_rms=CAMERA_SUPPORT_RMS_LIMIT)
IMU_LIMITS = ConsistencyLimits(support_rms=IMU_SUPPORT_RMS_LIMIT)


@dataclass(frozen=True)
class Consistency:
    support_rms: float  # RMS over frames of the two lowest legs less the ground, noise stds
    below_fraction: float  # of leg-frames (the body's, without a position) more than BELOW_STDS under the ground
    offsets_chi2: float = 0.0  # the fitted encoder offsets squared in units of their declared spread; 0: none
    tilt_nats: float = 0.0  # how much better a tilted camera frame fits (camera_tilt)
    tilt_rad: tuple[float, float] | None = None  # the tilt that fits best, about the frame's x and y
    mount_nats: float = 0.0  # how much better a camera mounted elsewhere fits (camera_mount)
    mount_error_m: tuple[float, float] | None = None  # where the camera fits best less where it was declared
    encoder_nats: float = 0.0  # how much better the encoders fit freed (encoder_test); reported, not a limit
    imu_tilt_chi2: float = 0.0  # the fitted IMU mount tilt squared in units of its declared spread; 0: none
    imu_tilt_within_scan: bool = True  # the fitted IMU mount tilt lies where the tilt scan searched
    clock_within_search: bool = True  # the fitted clock rate lies inside the declared max_clock_rate
    residual_inflation: float = 1.0  # how much the support residuals remember frame to frame (residual_memory)
    limits: ConsistencyLimits = field(default=CAMERA_LIMITS)

    @property
    def noise_scale(self) -> float:
        """How many times the margin's nats overstate the evidence the recording holds (1
        where it reads as declared). The two lowest legs of a standing robot are at the
        ground, so their residuals measure the noise the recording has, in size and in time:
        every nat scales with 1/sigma^2, so a margin scored at the declared noise of a
        recording twice as noisy is 4x what it supports, and counts every frame as a fresh
        draw, so residuals that wander slowly carry the evidence of fewer frames
        (residual_inflation). Each path's margin certifies divided by this: never on the
        declared figure where the recording shows more."""
        return max(1.0, self.support_rms) ** 2 * self.residual_inflation

    @property
    def consistent(self) -> bool:
        limits = self.limits
        return (
            self.support_rms <= limits.support_rms
            and self.below_fraction <= limits.below_fraction
            and self.offsets_chi2 <= limits.offsets_chi2
            and self.tilt_nats <= limits.tilt_nats
            and self.mount_nats <= limits.mount_nats
            and self.imu_tilt_chi2 <= limits.imu_tilt_chi2
            and self.imu_tilt_within_scan
            and self.clock_within_search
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


def clock_within_search(rate: float, max_rate: float) -> bool:
    """A rate the search stopped at its bound is a clock the model does not fit: it may run
    faster still, or not at one rate at all."""
    return max_rate == 0.0 or abs(rate) < max_rate - RATE_STEP / 2


def camera_consistency(result: SearchResult, settings: IdentifySettings, noise: HeightNoise) -> Consistency:
    """The answer's support and penetration statistics over every frame of every trial,
    with its fitted encoder offsets taken out (their size in offsets_chi2), beside its
    camera_tilt and camera_mount tests, whether its clock fit inside its bound and how much
    the two lowest legs' mean residual remembers in time. Offsets far beyond the declared spread are the answer bending to a
    departure the model does not cover, not encoders; a slope the offsets can follow
    within their spread shows in the tilt test."""
    corrections = result.terms.encoder_corrections_rad
    chi2 = 0.0 if corrections is None else float(np.sum((corrections / settings.encoder_offset_std_rad) ** 2))
    priors = TermPriors.of(settings, noise)
    tilt = tilt_test(result.trials, result.code, priors)
    mount = mount_test(result.trials, result.code, priors)
    encoders = encoder_test(result.trials, result.code, priors)
    sigma_m, drift_m = noise.frame_m, settings.pose_drift_m
    support, below = [], []
    for trial in result.corrected_trials():
        heights = robot_heights(
            base_z_rows(trial.base_position, trial.base_orientation), trial.joint_positions, result.code
        ).astype(np.float64)
        lowest = np.sort(heights, axis=1)[:, :SUPPORT_LEGS]
        ground = _ground_line(lowest.mean(axis=1), result.terms.ground_m, drift_m)
        support.append((lowest - ground[:, None]) / sigma_m)
        below.append((heights - ground[:, None]) < -BELOW_STDS * sigma_m)
    residuals = np.concatenate(support)
    return Consistency(
        support_rms=float(math.sqrt(np.mean(residuals**2))),
        below_fraction=float(np.concatenate(below).mean()),
        residual_inflation=variance_inflation([s.mean(axis=1) for s in support]),
        offsets_chi2=chi2,
        tilt_nats=tilt.nats,
        tilt_rad=tilt.tilt_rad,
        mount_nats=mount.nats,
        mount_error_m=mount.error_m,
        encoder_nats=encoders,
        clock_within_search=clock_within_search(result.terms.clock_rate, settings.max_clock_rate),
    )


def imu_consistency(result: SearchResult, settings: IdentifySettings, noise: HeightNoise) -> Consistency:
    """The camera path's statistics with the ground of each frame free (the two lowest
    legs less their mean, and the share of frames whose body lies BELOW_STDS under that
    ground: a robot babbling stands on its legs, never on its body), at the fitted IMU
    mount tilt, which must lie where the scan searched (imu_mount_tilt.within_scan). Their
    mean is the frame's ground, so what the residuals remember in time is read from the
    half gap between them."""
    tilt = result.terms.imu_mount_tilt_rad
    frames = Frames.relative(result.trials)
    if tilt is not None:
        frames = untilted_frames(frames, tilt)
    sigma_m = noise.relative_m
    support, below = [], []
    for z, q in zip(frames.z_rows, frames.joints):
        lowest = np.sort(robot_heights(z, q, result.code).astype(np.float64), axis=1)[:, :SUPPORT_LEGS]
        ground = lowest.mean(axis=1)
        support.append((lowest - ground[:, None]) / sigma_m)
        below.append(body_heights(z) < ground - BELOW_STDS * sigma_m)
    residuals = np.concatenate(support)
    return Consistency(
        support_rms=float(math.sqrt(np.mean(residuals**2))),
        below_fraction=float(np.concatenate(below).mean()),
        residual_inflation=variance_inflation([s[:, 1] for s in support]),
        imu_tilt_chi2=0.0 if tilt is None else tilt_chi2(tilt, settings.imu),
        imu_tilt_within_scan=tilt is None or within_scan(tilt, settings.imu),
        limits=IMU_LIMITS,
    )


@dataclass(frozen=True)
class Verdict:
    evidence: tuple[Evidence, ...]  # what certified the answer; empty when nothing did
    stopped: Stopped


def verdict(
    consistency: Consistency, certifiable: bool, evidence: Iterable[tuple[Evidence, bool]], replay_strayed: bool
) -> Verdict:
    """What the answer says. Evidence counts only for a consistent answer at a noise the
    path's evidence is sound at; an answer that is not certified says the first reason:
    inconsistent, noise_too_high, over_threshold (its replay strayed), not_unique."""
    if not consistency.consistent:
        return Verdict((), Stopped.INCONSISTENT)
    held = tuple(name for name, holds in evidence if holds) if certifiable else ()
    if held:
        return Verdict(held, Stopped.CERTIFIED)
    if not certifiable:
        return Verdict((), Stopped.NOISE_TOO_HIGH)
    return Verdict((), Stopped.OVER_THRESHOLD if replay_strayed else Stopped.NOT_UNIQUE)
