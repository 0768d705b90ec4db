"""identify from proprioception alone: roll, pitch and joint angles, no base position.

A robot with an IMU and encoders and no tracking camera records no base position, and its
yaw drifts freely. What it does record fixes every candidate's legs relative to the base
(proprioceptive_search), and a true code stands on three or four of its legs at the
lowest of them in every frame. The search gives the answer; with a declared IMU tilt
(schemas.world.ImuModel) the tilt is fitted on it (imu_tilt) and the search is run
again at the corrected orientation.

The answer is certified when both hold, as on the camera path (workers/identify):

- it is **consistent**: its two lowest legs meet one ground in every frame within the
  height noise (support_rms, the camera path's statistic with the ground of each frame
  free, within SUPPORT_RMS_LIMIT), its body is not under its legs, and a fitted tilt lies
  within its declared spread. A recording the model does not cover (an IMU tilted further than declared, a
  leg that is not the family's) fails here and is refused as `inconsistent`;
- the evidence (**proprioception**) rules out the other codes: every code that differs
  from the answer in one side's leg scores at least PROPRIOCEPTIVE_MARGIN_NATS worse
  (exact: the best responses score all of them), and so does every other fixed point
  the search reached; with a fitted tilt, the closest of them are compared at tilts of
  their own. Codes that differ in both sides and were reached by no climb are
  the search's blind spot; bench/identify.py --no-position counts how often the truth is
  one of them.
"""

from __future__ import annotations

import math
import time

import numpy as np
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import RobotCode
from morphid.schemas.noise import NoiseModel
from morphid.workers.consistency import BELOW_STDS, SUPPORT_LEGS, Consistency
from morphid.workers.contact_scoring import height_noise_m, robot_heights
from morphid.workers.identify import REPORTED_PER_LEG, Identification, LegCandidate
from morphid.workers.imu_tilt import fit_tilt, tilt_chi2, untilted
from morphid.workers.proprioceptive_search import (
    PairScorer,
    SearchResult,
    body_heights,
    candidate_leg,
    level_rows,
    search,
)
from morphid.workers.replay import Trial

PROPRIOCEPTIVE_MARGIN_NATS = 45.0  # the next code's score over the answer's, for the evidence: consistent wrong
# answers reached 38.7 in bench/identify.py --no-position (seed 3730947550, 465 answers; at 30, 2 were certified)
SUPPORT_RMS_LIMIT = 0.75  # noise stds, stricter than the camera path's: with the ground of each frame free a
# wrong code's two lowest legs meet it more easily. True answers reached 0.73 (25 robots at 0.5 deg); wrong
# codes that absorbed a tilt, 0.69-0.87 (bench/identify.py --no-position, a first run)
TILT_STARTS = 3  # the first search's fixed points a declared tilt is fitted on
TILT_LEVER_M = 0.15  # half the width of a stance: how far a tilt error moves a foot against the others


def ranking_noise_m(settings: IdentifySettings) -> float:
    """The height noise of a leg relative to the base, with no position noise in it: the
    IMU's white noise and the encoders'; a declared tilt widens it until it is fitted."""
    noise = NoiseModel(
        orientation_std_rad=settings.noise.orientation_std_rad, joint_std_rad=settings.noise.joint_std_rad
    )
    sigma = height_noise_m(noise, settings.encoder_offset_std_rad)
    imu = settings.imu
    return math.sqrt(sigma**2 + (TILT_LEVER_M * (imu.tilt_bias_std_rad + imu.tilt_drift_rad)) ** 2)


def fitted_noise_m(settings: IdentifySettings) -> float:
    """The height noise once the tilt is fitted: the white noise alone."""
    return ranking_noise_m(settings.model_copy(update={"imu": type(settings.imu)()}))


def posture_check(
    z_rows: list[np.ndarray], joints: list[np.ndarray], code: RobotCode, sigma_m: float, chi2: float
) -> Consistency:
    """The camera path's consistency statistics with the ground of each frame free: the
    two lowest legs less their mean, and the share of frames whose body lies BELOW_STDS
    under that ground (a robot babbling stands on its legs, never on its body)."""
    support, below = [], []
    for z, q in zip(z_rows, joints):
        lowest = np.sort(robot_heights(z, q, code).astype(np.float64), axis=1)[:, :SUPPORT_LEGS]
        ground = lowest.mean(axis=1)
        support.append((lowest - ground[:, None]) / sigma_m)
        below.append(body_heights(z) < ground - BELOW_STDS * sigma_m)
    residuals = np.concatenate(support)
    return Consistency(
        support_rms=float(math.sqrt(np.mean(residuals**2))),
        below_fraction=float(np.concatenate(below).mean()),
        offsets_chi2=chi2,
        tilt_nats=0.0,  # with no position the frame's tilt is the IMU's, fitted and bounded by chi2
    )


def margin_nats(result: SearchResult) -> float:
    """The best score of any other code the search saw, less the answer's."""
    answer = result.answer
    rivals = [float(np.partition(r, 1)[1]) for r in result.responses]  # the best is the answer's own leg
    rivals += [p.score for p in result.optima[1:]]
    return min(rivals) - answer.score


def rivals(result: SearchResult) -> list[RobotCode]:
    """The codes a fitted tilt could put ahead of the answer: each side's runner-up with
    the answer's other side, and the next fixed point the search reached. Each is
    compared at a tilt of its own, fitted as the answer's was: at the answer's tilt a
    wrong code's margin over the truth was certified (1 of 8 robots at 1 deg)."""
    legs = result.answer.legs
    out = []
    for side, response in enumerate(result.responses):
        other = list(legs)
        other[side] = int(np.argsort(response, kind="stable")[1])
        out.append(RobotCode.from_right_legs(candidate_leg(other[0]), candidate_leg(other[1])))
    return out + [p.code for p in result.optima[1:2]]


def _legs(result: SearchResult) -> tuple[list[LegCandidate], list[LegCandidate]]:
    """Each side's best candidates with the answer's other side fixed, best first."""
    out = []
    for response in result.responses:
        order = np.argsort(response, kind="stable")[:REPORTED_PER_LEG]
        out.append([LegCandidate(candidate_leg(int(i)), float(response[i]), 0.0) for i in order])
    return out[0], out[1]


def _tilted_search(
    measured: list[np.ndarray],
    joints: list[np.ndarray],
    first: SearchResult,
    sigma_m: float,
    settings: IdentifySettings,
) -> tuple[SearchResult, np.ndarray, float]:
    """The search at the fitted tilt, the tilt and the margin. The tilt is fitted on each
    of the first search's best TILT_STARTS fixed points (at the measured tilt a wrong code
    can absorb the tilt and fit best; fitted, the true code fits far better), the search
    runs at the best of those tilts, and the tilt is refitted on its answer. The margin is
    over the rivals and over the first search's fixed points, each at its own tilt."""
    imu = settings.imu
    fits = {p.legs: fit_tilt(measured, joints, p.code, sigma_m, imu) for p in first.optima[:TILT_STARTS]}
    start = min(fits.values(), key=lambda fit: fit[1])[0]
    result = search(PairScorer([untilted(z, start) for z in measured], joints, sigma_m))
    tilt, own = fits.get(result.answer.legs) or fit_tilt(measured, joints, result.answer.code, sigma_m, imu)
    others = [fit_tilt(measured, joints, code, sigma_m, imu)[1] for code in rivals(result)]
    others += [score for legs, (_, score) in fits.items() if legs != result.answer.legs]
    return result, tilt, min(others) - own


def identify_without_position(trials: list[Trial], settings: IdentifySettings) -> Identification:
    """The configuration that best explains `trials` from their orientation and joints
    alone, and whether it is certified."""
    if not trials:
        raise ValueError("identify needs at least one trial")
    start = time.process_time()
    z_rows = [level_rows(t.base_orientation) for t in trials]
    joints = [np.asarray(t.joint_positions, np.float32) for t in trials]
    sigma = ranking_noise_m(settings)
    result = search(PairScorer(z_rows, joints, sigma))
    tilt, chi2 = None, 0.0
    margin = margin_nats(result)
    if settings.imu.tilt_bias_std_rad > 0 or settings.imu.tilt_drift_rad > 0:
        sigma = fitted_noise_m(settings)
        result, tilt, margin = _tilted_search(z_rows, joints, result, sigma, settings)
        z_rows = [untilted(z, tilt) for z in z_rows]
        chi2 = tilt_chi2(tilt, settings.imu)
    answer = result.answer.code
    consistency = posture_check(z_rows, joints, answer, sigma, chi2)
    consistent = consistency.consistent and consistency.support_rms <= SUPPORT_RMS_LIMIT
    certified = consistent and margin >= PROPRIOCEPTIVE_MARGIN_NATS
    stopped = "certified" if certified else "inconsistent" if not consistent else "not_unique"
    return Identification(
        code=answer,
        certified=certified,
        evidence=("proprioception",) if certified else (),
        stopped=stopped,
        time_offset_s=0.0,
        encoder_offsets_rad=None,
        margin_nats=margin,
        consistency=consistency,
        replay_error=None,
        threshold=None,
        replays=0,
        legs=_legs(result),
        kinematic_s=time.process_time() - start,
        replay_s=0.0,
        tilt_rad=None if tilt is None else tuple(float(t) for t in tilt),
    )
