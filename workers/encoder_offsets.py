"""Constant encoder calibration offsets, fitted for each of a leg's best candidates.

An encoder that reads 1 deg off moves a foot by millimetres in every frame, the size of a
tracking camera's noise but never averaging out, and that is enough to put a wrong
candidate ahead of the true one now and then. The offsets belong to the robot, but each
candidate explains the recording with offsets of its own, so a fair comparison fits them
per candidate: the profile likelihood, the stance/swing likelihood at the best offsets
plus their Gaussian prior (the declared spread). Three parameters for each of 10,368
candidates is too much for the grid, so the grid ranks with the offsets counted as noise
and its best REFIT_PER_LEG candidates of each leg, with the neighbours of the best, are
refitted.

The fit is the mixture's EM: each frame's stance responsibility at the current offsets,
then the offsets that put the stance frames at the ground, linearised in the joint angles
(derivatives by finite differences), with the prior as a ridge.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from morphid.schemas.constants import NUM_JOINT_CODES
from morphid.schemas.morphology import LegCode
from morphid.workers.contact_scoring import (
    STANCE_WEIGHT,
    SWING_RANGE_M,
    fitted_ground,
    height_nll,
    leg_height,
)
from scipy import special

REFIT_PER_LEG = 12
EM_ROUNDS = 3
JACOBIAN_STEP_RAD = 1e-3


@dataclass(frozen=True)
class Refit:
    nll: float  # profile negative log-likelihood: the fitted heights' plus the offsets' prior
    ground_m: float
    offsets_rad: np.ndarray  # (2, 3): the right leg's three joints, then its mirror leg's


def neighbours(leg: LegCode) -> list[LegCode]:
    """The 26 codes on the same face whose three joints are each at most one step away."""
    steps = itertools.product((-1, 0, 1), repeat=3)
    return [
        LegCode(leg.face, *((c + d) % NUM_JOINT_CODES for c, d in zip(leg.joints, step)))
        for step in steps
        if step != (0, 0, 0)
    ]


def _leg_block(z_rows: np.ndarray, angles: np.ndarray, leg: LegCode) -> tuple[np.ndarray, np.ndarray]:
    """(T,) heights and (T, 3) their derivatives by the three joint angles."""
    heights = leg_height(z_rows, angles, leg).astype(np.float64)
    jacobian = np.empty((len(heights), 3))
    for j in range(3):
        moved = angles.copy()
        moved[:, j] += JACOBIAN_STEP_RAD
        jacobian[:, j] = (leg_height(z_rows, moved, leg) - heights) / JACOBIAN_STEP_RAD
    return heights, jacobian


def _stance_responsibility(u: np.ndarray, sigma_m: float) -> np.ndarray:
    log_stance = math.log(STANCE_WEIGHT / (sigma_m * math.sqrt(2 * math.pi))) - 0.5 * u * u
    log_swing = math.log((1 - STANCE_WEIGHT) / SWING_RANGE_M) + special.log_ndtr(u)
    return np.exp(log_stance - np.logaddexp(log_stance, log_swing))


def refit(
    z_rows: list[np.ndarray],
    joints: list[np.ndarray],
    leg: int,
    code: LegCode,
    sigma_m: float,
    ground_m: float | None,
    spread_rad: float,
    drift_m: float = 0.0,
) -> Refit:
    """Right leg `leg` (0 or 1) as `code`, with its mirror leg, over every trial's frames.
    With a drifting pose, each trial's ground also drifts (a line in time from its start,
    its change per trial fitted with the declared drift as its prior), so that the
    offsets do not absorb the drift."""
    mirror = 3 - leg
    blocks = [
        [_leg_block(z, q[:, 3 * k : 3 * k + 3], c) for z, q in zip(z_rows, joints)]
        for k, c in ((leg, code), (mirror, code.mirrored()))
    ]
    heights = [np.concatenate([h for h, _ in side]) for side in blocks]
    ramps = _drift_columns([len(z) for z in z_rows], drift_m)
    jacobians = [np.concatenate([np.concatenate([j for _, j in side]), ramps], axis=1) for side in blocks]
    prior = np.concatenate([np.full(3, 1.0 / spread_rad**2), np.full(ramps.shape[1], 1.0)])
    offsets = np.zeros((2, 3 + ramps.shape[1]))
    ground = ground_m
    for _ in range(EM_ROUNDS):
        corrected = [h + j @ o for h, j, o in zip(heights, jacobians, offsets)]
        ground = ground_m if ground_m is not None else float(fitted_ground(np.concatenate(corrected)))
        for side in range(2):
            weight = _stance_responsibility((corrected[side] - ground) / sigma_m, sigma_m)
            a = jacobians[side] * np.sqrt(weight)[:, None]
            b = (ground - heights[side]) * np.sqrt(weight)
            offsets[side] = np.linalg.solve(a.T @ a + sigma_m**2 * np.diag(prior), a.T @ b)
    corrected = np.concatenate([h + j @ o for h, j, o in zip(heights, jacobians, offsets)])
    penalty = 0.5 * float(np.sum(offsets**2 * prior))
    return Refit(float(height_nll(corrected, ground, sigma_m)) + penalty, float(ground), offsets[:, :3])


def _drift_columns(frames: list[int], drift_m: float) -> np.ndarray:
    """(sum frames, trials) per trial a ramp from 0 at its start to drift_m at its end
    (zero columns without drift): the ground's drift, one unit-prior factor per trial."""
    if drift_m == 0.0:
        return np.zeros((sum(frames), 0))
    columns = np.zeros((sum(frames), len(frames)))
    start = 0
    for i, n in enumerate(frames):
        columns[start : start + n, i] = np.linspace(0.0, -drift_m, n)
        start += n
    return columns
