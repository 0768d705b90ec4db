"""identify from proprioception alone: roll, pitch and joint angles, no base position.

A robot with an IMU and encoders and no tracking camera records no base position, and its
yaw drifts freely. What it does record fixes every candidate's legs relative to the base
(proprioceptive_search), and a true code stands on three or four of its legs at the
lowest of them in every frame. The search gives the answer. With white IMU noise, each
frame's tilt error is fitted under its prior in the score (imu_jitter); with a declared
IMU tilt (schemas.world.ImuModel) the tilt is scanned for and fitted (imu_tilt).

The answer is certified when both hold, as on the camera path (workers/identify):

- it is **consistent**: its two lowest legs meet one ground in every frame within the
  height noise (support_rms, the camera path's statistic with the ground of each frame
  free, within SUPPORT_RMS_LIMIT), its body is not under its legs, and a fitted tilt lies
  where the scan searched (imu_tilt.within_scan: 2.7 spreads at 1 deg). A recording the model does not cover (an IMU tilted further than declared, a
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
from morphid.schemas.world import ImuModel
from morphid.workers.consistency import BELOW_STDS, SUPPORT_LEGS, Consistency
from morphid.workers.contact_scoring import height_noise_m, robot_heights
from morphid.workers.identify import REPORTED_PER_LEG, Identification, LegCandidate
from morphid.workers.imu_jitter import JitterScorer, jitter_search, scorers
from morphid.workers.imu_tilt import (
    TiltSecant,
    fit_tilt,
    tilt_chi2,
    tilt_grid,
    tilt_prior_nats,
    untilted,
    within_scan,
)
from morphid.workers.proprioceptive_search import (
    SIDES,
    Pair,
    PairScorer,
    SearchResult,
    body_heights,
    candidate_leg,
    climb,
    fixed_points,
    level_rows,
    search,
)
from morphid.workers.replay import Trial

PROPRIOCEPTIVE_MARGIN_NATS = 60.0  # the next code's score over the answer's, for the evidence. Consistent wrong
# answers reached 38.7 nats (bench/identify.py --no-position, seed 3730947550) and then, from a fresh seed at
# 45, 43.5 (seed 304353059, both at 1 deg of IMU noise, where the score's independent legs are least true)
SUPPORT_RMS_LIMIT = 0.75  # noise stds, stricter than the camera path's: with the ground of each frame free a
# wrong code's two lowest legs meet it more easily. True answers reached 0.73 (25 robots at 0.5 deg); wrong
# codes that absorbed a tilt, 0.69-0.87 (bench/identify.py --no-position, a first run)
TILT_SCAN_STRIDE = 2  # the tilt scan reads every second frame: it only has to land near the tilt
TILT_SCAN_SEEDS = 256  # seeds a side at each of the scan's tilts (the search's 512; 64 or 128 missed robots) ...
TILT_SCAN_CLIMBS = 1  # ... and climbs a side from them
TILT_FINE_STARTS = 2  # the scan's best points whose codes are fitted with a tilt of their own
MAX_REFITS = 4  # rounds of fitting the tilt and best-responding to it, in _fitted


def white_noise_m(settings: IdentifySettings, orientation: bool = True) -> float:
    """The height noise of a leg relative to the base, with no position noise in it: the
    IMU's white noise (unless `orientation` is False: the fine score fits it frame by
    frame, imu_jitter) and the encoders'. A declared tilt is not in it; it is fitted."""
    noise = NoiseModel(
        orientation_std_rad=settings.noise.orientation_std_rad if orientation else 0.0,
        joint_std_rad=settings.noise.joint_std_rad,
    )
    return height_noise_m(noise, settings.encoder_offset_std_rad)


def jitter_scorers(
    z_rows: list[np.ndarray], joints: list[np.ndarray], settings: IdentifySettings
) -> tuple[PairScorer, JitterScorer]:
    """imu_jitter's coarse and fine scorers of a recording under the settings' noise."""
    encoders = white_noise_m(settings, orientation=False)
    return scorers(z_rows, joints, white_noise_m(settings), encoders, settings.noise.orientation_std_rad)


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


def runner_up(responses: tuple[np.ndarray, np.ndarray], legs: tuple[int, int], side: int) -> tuple[int, int]:
    """The code that differs from `legs` in `side`'s leg alone and scores best after it."""
    other = list(legs)
    other[side] = int(np.argsort(responses[side], kind="stable")[1])
    return other[0], other[1]


def _legs(result: SearchResult) -> tuple[list[LegCandidate], list[LegCandidate]]:
    """Each side's best candidates with the answer's other side fixed, best first."""
    out = []
    for response in result.responses:
        order = np.argsort(response, kind="stable")[:REPORTED_PER_LEG]
        out.append([LegCandidate(candidate_leg(int(i)), float(response[i]), 0.0) for i in order])
    return out[0], out[1]


def _fitted(
    z_rows: list[np.ndarray],
    joints: list[np.ndarray],
    legs: tuple[int, int],
    sigma_m: float,
    imu: ImuModel,
    start: np.ndarray,
) -> tuple[Pair, np.ndarray, PairScorer]:
    """The code best-responded to at its own fitted tilt, until the code stays: its pair
    (scored with the tilt's prior), the tilt and the scorer at that tilt."""
    tilt, score = fit_tilt(z_rows, joints, Pair(legs, 0.0).code, sigma_m, imu, start)
    for _ in range(MAX_REFITS):
        scorer = PairScorer.measured([untilted(z, tilt) for z in z_rows], joints, sigma_m)
        moved = climb(scorer, 0, legs[0]).legs
        if moved == legs:
            return Pair(legs, score), tilt, scorer
        legs = moved
        tilt, score = fit_tilt(z_rows, joints, Pair(legs, 0.0).code, sigma_m, imu, tilt)
    return Pair(legs, score), tilt, PairScorer.measured([untilted(z, tilt) for z in z_rows], joints, sigma_m)


def _tilted_search(
    z_rows: list[np.ndarray], joints: list[np.ndarray], sigma_m: float, imu: ImuModel
) -> tuple[SearchResult, np.ndarray, float]:
    """The search over codes and a declared tilt together; the answer, its tilt and its
    margin. A short pair search runs at every point of the tilt's grid (imu_tilt.tilt_grid),
    on every TILT_SCAN_STRIDE-th frame; the TILT_FINE_STARTS best points' codes are then
    fitted (imu_tilt.fit_tilt) and best-responded to at their tilts (_fitted). The margin
    is over every other code the scan found and each side's runner-up with the answer's
    other side, each at a tilt fitted of its own: at the answer's tilt a wrong code's
    margin over the truth was certified (1 of 8 robots at 1 deg)."""
    secant = TiltSecant.measured(
        [z[::TILT_SCAN_STRIDE] for z in z_rows], [q[::TILT_SCAN_STRIDE] for q in joints], sigma_m
    )
    scanned = {}
    for tilt in tilt_grid(imu):
        found = fixed_points(secant.at(tilt), TILT_SCAN_SEEDS, TILT_SCAN_CLIMBS)[0]
        score = TILT_SCAN_STRIDE * found.score + tilt_prior_nats(tilt, imu)
        if found.legs not in scanned or score < scanned[found.legs][0]:
            scanned[found.legs] = (score, tilt)
    starts = sorted(scanned.items(), key=lambda item: item[1][0])[:TILT_FINE_STARTS]
    fine = [_fitted(z_rows, joints, legs, sigma_m, imu, tilt) for legs, (_, tilt) in starts]
    answer, tilt, scorer = min(fine, key=lambda fit: fit[0].score)
    responses = (scorer.responses(0, answer.legs[1]), scorer.responses(1, answer.legs[0]))
    scores = {pair.legs: pair.score for pair, _, _ in fine}  # fitted already
    unfitted = {runner_up(responses, answer.legs, side) for side in range(SIDES)} | set(scanned)
    for legs in unfitted - set(scores):
        start = scanned[legs][1] if legs in scanned else tilt
        scores[legs] = fit_tilt(z_rows, joints, Pair(legs, 0.0).code, sigma_m, imu, start)[1]
    del scores[answer.legs]
    optima = [answer, *sorted((Pair(legs, score) for legs, score in scores.items()), key=lambda p: p.score)]
    margin = min(scores.values(), default=math.inf) - answer.score
    return SearchResult(answer, optima, responses), tilt, margin


def identify_without_position(trials: list[Trial], settings: IdentifySettings) -> Identification:
    """The configuration that best explains `trials` from their orientation and joints
    alone, and whether it is certified."""
    if not trials:
        raise ValueError("identify needs at least one trial")
    start = time.process_time()
    z_rows = [level_rows(t.base_orientation) for t in trials]
    joints = [np.asarray(t.joint_positions, np.float32) for t in trials]
    tilt, chi2 = None, 0.0
    sigma = white_noise_m(settings)
    if settings.imu.tilt_bias_std_rad > 0 or settings.imu.tilt_drift_rad > 0:
        result, tilt, margin = _tilted_search(z_rows, joints, sigma, settings.imu)
        z_rows = [untilted(z, tilt) for z in z_rows]
        chi2 = tilt_chi2(tilt, settings.imu)
    elif settings.noise.orientation_std_rad > 0:
        result, margin = jitter_search(*jitter_scorers(z_rows, joints, settings))
    else:
        result = search(PairScorer.measured(z_rows, joints, sigma))
        margin = margin_nats(result)
    answer = result.answer.code
    consistency = posture_check(z_rows, joints, answer, sigma, chi2)
    consistent = consistency.consistent and consistency.support_rms <= SUPPORT_RMS_LIMIT
    consistent = consistent and (tilt is None or within_scan(tilt, settings.imu))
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
