"""Constant encoder calibration offsets, fitted for each of a leg's best candidates.

An encoder that reads 1 deg off moves a foot by millimetres in every frame, the size of a
tracking camera's noise but never averaging out, and that is enough to put a wrong
candidate ahead of the true one now and then. The offsets belong to the robot, but each
candidate explains the recording with offsets of its own, so a fair comparison fits them
per candidate: the profile likelihood, the stance/swing likelihood at the best offsets
plus their Gaussian prior (the declared spread). Three parameters for each of 10,368
candidates is too much for the grid, so the grid ranks with the offsets counted as noise
and the candidates it ranks near the best of each leg, with the neighbours of the best,
are refitted.

The fit is the mixture's EM: each frame's stance responsibility at the current offsets,
then the offsets that put the stance frames at the ground, linearised in the joint angles
(derivatives by finite differences), with the prior as a ridge.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np
from morphid.schemas.constants import NUM_JOINT_CODES
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import LegCode, RobotCode
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.heights import Frames, leg_height
from morphid.workers.identify.likelihood import fitted_ground, height_nll, stance_responsibility

REFIT_MIN_PER_LEG = 12  # the grid's best this many of each leg are always refitted ...
REFIT_GAP_NATS_PER_FRAME = 1.0  # ... and every one within this (times the frames) of the grid's best ...
REFIT_MAX_PER_LEG = 96  # ... up to this many; true legs trailed by up to 105 nats in 161 frames (bench/identify.py)
EM_ROUNDS = 3
JACOBIAN_STEP_RAD = 1e-3


@dataclass(frozen=True)
class TermPriors:
    """What the camera path's sensor terms are fitted under: the height noise, the ground
    (None: fitted), and the declared spreads, which are the terms' Gaussian priors."""

    sigma_m: float
    ground_m: float | None
    offset_std_rad: float  # each encoder's constant offset
    drift_m: float  # the pose's drift over a trial

    @classmethod
    def of(cls, settings: IdentifySettings, noise: HeightNoise) -> TermPriors:
        return cls(noise.frame_m, settings.ground_height_m, settings.encoder_offset_std_rad, settings.pose_drift_m)


@dataclass(frozen=True)
class FitLeg:
    """One leg over every frame: its heights and their derivatives by its own three
    encoder offsets and by the parameters every leg of a fit shares (drift, a tilt)."""

    heights: np.ndarray  # (F,) m
    own: np.ndarray  # (F, 3) m/rad
    shared: np.ndarray  # (F, k)


@dataclass(frozen=True)
class Refit:
    nll: float  # profile negative log-likelihood: the fitted heights' plus the parameters' prior
    ground_m: float
    offsets_rad: np.ndarray  # (legs, 3): for a right leg's candidate, the leg's, then its mirror leg's
    shared: np.ndarray  # (k,) the shared parameters


def neighbours(leg: LegCode) -> list[LegCode]:
    """The 26 codes on the same face whose three joints are each at most one step away."""
    steps = itertools.product((-1, 0, 1), repeat=3)
    return [
        LegCode(leg.face, *((c + d) % NUM_JOINT_CODES for c, d in zip(leg.joints, step)))
        for step in steps
        if step != (0, 0, 0)
    ]


def _leg_block(z_rows: np.ndarray, angles: np.ndarray, leg: LegCode) -> tuple[np.ndarray, np.ndarray]:
    """(T,) heights and (T, 3) their derivatives by the three joint angles, the four
    evaluations in one call (most of a call's cost is per call, not per frame)."""
    moved = np.tile(angles, (4, 1, 1))
    moved[1:, :, :] += JACOBIAN_STEP_RAD * np.eye(3)[:, None, :]
    frames = len(angles)
    stacked = leg_height(np.tile(z_rows, (4, 1)), moved.reshape(4 * frames, 3), leg).astype(np.float64)
    heights, *steps = stacked.reshape(4, frames)
    return heights, (np.stack(steps, axis=1) - heights[:, None]) / JACOBIAN_STEP_RAD


def fit_leg(frames: Frames, leg: int, code: LegCode, shared: np.ndarray) -> FitLeg:
    """Leg `leg` (0..3, code order) as `code` over every trial's frames."""
    blocks = [_leg_block(z, q[:, 3 * leg : 3 * leg + 3], code) for z, q in zip(frames.z_rows, frames.joints)]
    return FitLeg(np.concatenate([h for h, _ in blocks]), np.concatenate([j for _, j in blocks]), shared)


def fit_legs(legs: list[FitLeg], shared_prior: np.ndarray, priors: TermPriors) -> Refit:
    """Every leg's encoder offsets (none when none are declared) and the shared parameters
    at once, with Gaussian priors (the declared spread; shared_prior the shared ones'
    precisions in their columns' units), and an unknown ground with them, by EM on the
    stance/swing mixture. The ground was once the heuristic median of the lowest frames,
    refitted apart from the terms, and a fit with more terms then came out up to 170
    nats worse than one without (the tilt test, ground unknown)."""
    sigma_m, ground_m, spread_rad = priors.sigma_m, priors.ground_m, priors.offset_std_rad
    own = 3 if spread_rad > 0.0 else 0
    design = np.zeros((sum(len(leg.heights) for leg in legs), own * len(legs) + len(shared_prior)))
    row = 0
    for i, leg in enumerate(legs):
        rows = slice(row, row + len(leg.heights))
        design[rows, own * i : own * (i + 1)] = leg.own[:, :own]
        design[rows, own * len(legs) :] = leg.shared
        row = rows.stop
    heights = np.concatenate([leg.heights for leg in legs])
    prior = np.concatenate([np.full(own * len(legs), 1.0 / spread_rad**2 if own else 0.0), shared_prior])
    terms = len(prior)
    unknown = ground_m is None
    if unknown:  # the ground is one more parameter, flat prior: the stance frames' weighted mean
        design, prior = np.hstack([design, -np.ones((len(heights), 1))]), np.append(prior, 0.0)
    params = np.zeros(design.shape[1])
    if unknown:
        params[-1] = float(fitted_ground(heights))
    target = 0.0 if unknown else ground_m  # the heights less the ground (unknown), or the ground
    for _ in range(EM_ROUNDS):
        weight = np.sqrt(stance_responsibility((heights + design @ params - target) / sigma_m, sigma_m))
        a = design * weight[:, None]
        params = np.linalg.solve(a.T @ a + sigma_m**2 * np.diag(prior), a.T @ ((target - heights) * weight))
    ground = float(params[-1]) if unknown else ground_m
    params = params[:terms]
    corrected = heights + design[:, :terms] @ params
    penalty = 0.5 * float(np.sum(params**2 * prior[:terms]))
    offsets = params[: own * len(legs)].reshape(len(legs), own) if own else np.zeros((len(legs), 3))
    return Refit(float(height_nll(corrected, ground, sigma_m)) + penalty, ground, offsets, params[own * len(legs) :])


def with_shared_terms(
    frames: Frames, code: RobotCode, priors: TermPriors, columns: list[np.ndarray], prior: np.ndarray
) -> tuple[float, np.ndarray]:
    """How much better a whole code fits with more shared terms: its four legs fitted, their
    offsets and the drift either way, once without and once with `columns` (each leg's
    (F, k) derivatives of its heights by the terms, `prior` their precisions). The gain in
    nats and the fitted terms."""
    ramps = drift_columns(frames, priors.drift_m)
    without = [fit_leg(frames, k, leg, ramps) for k, leg in enumerate(code.legs)]
    with_terms = [replace(leg, shared=np.hstack([ramps, more])) for leg, more in zip(without, columns)]
    drift_prior = np.ones(ramps.shape[1])
    before = fit_legs(without, drift_prior, priors)
    after = fit_legs(with_terms, np.concatenate([drift_prior, prior]), priors)
    return before.nll - after.nll, after.shared[ramps.shape[1] :]


def refit(frames: Frames, leg: int, code: LegCode, priors: TermPriors) -> Refit:
    """Right leg `leg` (0 or 1) as `code`, with its mirror leg, over every trial's frames.
    With a drifting pose, each trial's ground also drifts (a line in time from its start,
    its change per trial fitted with the declared drift as its prior), so that the
    offsets do not absorb the drift."""
    ramps = drift_columns(frames, priors.drift_m)
    sides = [fit_leg(frames, k, c, ramps) for k, c in ((leg, code), (3 - leg, code.mirrored()))]
    return fit_legs(sides, np.ones(ramps.shape[1]), priors)


def drift_columns(frames: Frames, drift_m: float) -> np.ndarray:
    """(sum frames, trials) per trial a ramp from 0 at its start to drift_m at its end
    (zero columns without drift): the ground's drift, one unit-prior factor per trial."""
    counts = [len(z) for z in frames.z_rows]
    if drift_m == 0.0:
        return np.zeros((sum(counts), 0))
    columns = np.zeros((sum(counts), len(counts)))
    start = 0
    for i, n in enumerate(counts):
        columns[start : start + n, i] = np.linspace(0.0, -drift_m, n)
        start += n
    return columns
