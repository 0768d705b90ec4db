"""The IMU path's search: the code from roll, pitch and joint angles, no base position.

A robot with an IMU and encoders and no tracking camera records no base position, and its
yaw drifts freely. What it does record fixes every candidate's legs relative to the base
(imu_pair_search), and a true code stands on three or four of its legs at the lowest of
them in every frame. With white IMU noise, each frame's tilt error is fitted under its
prior in the score (imu_white_noise); with a declared IMU mount tilt
(schemas.world.ImuModel) the tilt is scanned for and fitted (imu_mount_tilt).

The margin is over every code that differs from the answer in one side's leg (exact: the
best responses score all of them) and every other fixed point the search reached; with
a fitted tilt, the closest of them are compared at tilts of their own. Codes that differ
in both sides and were reached by no climb are the search's blind spot;
bench/identify.py --no-position counts how often the truth is one of them.
"""

from __future__ import annotations

import math

import numpy as np
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import RobotCode
from morphid.schemas.world import ImuModel
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.heights import Frames, candidate_leg
from morphid.workers.identify.imu_mount_tilt import (
    TiltSecant,
    code_score,
    fit_tilt,
    tilt_grid,
    tilt_prior_nats,
    untilted_frames,
)
from morphid.workers.identify.imu_pair_search import (
    SIDES,
    Pair,
    PairScorer,
    PairSearch,
    climb,
    fixed_points,
)
from morphid.workers.identify.imu_pair_search import search as pair_search
from morphid.workers.identify.imu_white_noise import scorers, white_noise_search
from morphid.workers.identify.recording import Trial
from morphid.workers.identify.search_result import REPORTED_PER_LEG, FittedTerms, LegCandidate, SearchResult
from morphid.workers.identify.time_offset import FINE_STEP_S, kept_frames, offset_grid, parabola_vertex

TILT_SCAN_STRIDE = 2  # the tilt scan reads every second frame: it only has to land near the tilt
TILT_SCAN_SEEDS = 256  # seeds a side at each of the scan's tilts (the search's 512; 64 or 128 missed robots) ...
TILT_SCAN_CLIMBS = 1  # ... and climbs a side from them
TILT_FINE_STARTS = 2  # the scan's best points whose codes are fitted with a tilt of their own
MAX_REFITS = 4  # rounds of fitting the tilt and best-responding to it, in _at_own_tilt
RESCORE_S = 0.015  # the orientation this late or early: the search is run again with the streams paired there
OFFSET_SCAN_STEP_S = 0.015  # the answer's offset scan, before it is refined FINE_STEP_S apart


def _margin_nats(result: PairSearch) -> float:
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


def _legs(result: PairSearch) -> tuple[list[LegCandidate], list[LegCandidate]]:
    """Each side's best candidates with the answer's other side fixed, best first."""
    out = []
    for response in result.responses:
        order = np.argsort(response, kind="stable")[:REPORTED_PER_LEG]
        out.append([LegCandidate(candidate_leg(int(i)), float(response[i]), 0.0) for i in order])
    return out[0], out[1]


def _at_own_tilt(
    frames: Frames, legs: tuple[int, int], sigma_m: float, imu: ImuModel, start: np.ndarray
) -> tuple[Pair, np.ndarray, PairScorer]:
    """The code best-responded to at its own fitted tilt, until the code stays: its pair
    (scored with the tilt's prior), the tilt and the scorer at that tilt."""
    tilt, score = fit_tilt(frames, Pair(legs, 0.0).code, sigma_m, imu, start)
    for _ in range(MAX_REFITS):
        scorer = PairScorer.measured(untilted_frames(frames, tilt), sigma_m)
        moved = climb(scorer, 0, legs[0]).legs
        if moved == legs:
            return Pair(legs, score), tilt, scorer
        legs = moved
        tilt, score = fit_tilt(frames, Pair(legs, 0.0).code, sigma_m, imu, tilt)
    return Pair(legs, score), tilt, PairScorer.measured(untilted_frames(frames, tilt), sigma_m)


def _tilted_search(frames: Frames, sigma_m: float, imu: ImuModel) -> tuple[PairSearch, np.ndarray, float]:
    """The search over codes and a declared tilt together; the answer, its tilt and its
    margin. A short pair search runs at every point of the tilt's grid (imu_mount_tilt.tilt_grid),
    on every TILT_SCAN_STRIDE-th frame; the TILT_FINE_STARTS best points' codes are then
    fitted (imu_mount_tilt.fit_tilt) and best-responded to at their tilts (_at_own_tilt). The margin
    is over every other code the scan found and each side's runner-up with the answer's
    other side, each at a tilt fitted of its own: at the answer's tilt a wrong code's
    margin over the truth was certified (1 of 8 robots at 1 deg)."""
    secant = TiltSecant.measured(frames.strided(TILT_SCAN_STRIDE), sigma_m)
    scanned = {}
    for tilt in tilt_grid(imu):
        found = fixed_points(secant.at(tilt), TILT_SCAN_SEEDS, TILT_SCAN_CLIMBS)[0]
        score = TILT_SCAN_STRIDE * found.score + tilt_prior_nats(tilt, imu)
        if found.legs not in scanned or score < scanned[found.legs][0]:
            scanned[found.legs] = (score, tilt)
    starts = sorted(scanned.items(), key=lambda item: item[1][0])[:TILT_FINE_STARTS]
    fine = [_at_own_tilt(frames, legs, sigma_m, imu, tilt) for legs, (_, tilt) in starts]
    answer, tilt, scorer = min(fine, key=lambda fit: fit[0].score)
    responses = (scorer.responses(0, answer.legs[1]), scorer.responses(1, answer.legs[0]))
    scores = {pair.legs: pair.score for pair, _, _ in fine}  # fitted already
    unfitted = {runner_up(responses, answer.legs, side) for side in range(SIDES)} | set(scanned)
    for legs in unfitted - set(scores):
        start = scanned[legs][1] if legs in scanned else tilt
        scores[legs] = fit_tilt(frames, Pair(legs, 0.0).code, sigma_m, imu, start)[1]
    del scores[answer.legs]
    optima = [answer, *sorted((Pair(legs, score) for legs, score in scores.items()), key=lambda p: p.score)]
    margin = min(scores.values(), default=math.inf) - answer.score
    return PairSearch(answer, optima, responses), tilt, margin


def search(trials: list[Trial], settings: IdentifySettings, noise: HeightNoise) -> SearchResult:
    """The code that best explains `trials` from their orientation and joints alone, and
    its margin over every rival the search saw; the orientation's lateness against the
    joints given, or estimated on the answer (_refined_offset) and the search run again
    at it where it is further than RESCORE_S from in step."""
    offset, limit = settings.time_offset_s, settings.max_time_offset_s
    aligned = [t.aligned(offset or 0.0) for t in trials]
    found, margin, tilt = _search(aligned, settings, noise)
    if offset is None and limit > 0.0:
        offset = _refined_offset(trials, found.answer.code, noise.relative_m, tilt, limit)
        if abs(offset) > RESCORE_S:
            aligned = [t.aligned(offset) for t in trials]
            found, margin, tilt = _search(aligned, settings, noise)
    terms = FittedTerms(time_offset_s=offset or 0.0, imu_mount_tilt_rad=tilt)
    return SearchResult(found.answer.code, margin, True, _legs(found), terms, aligned, placed=False)


def _search(
    trials: list[Trial], settings: IdentifySettings, noise: HeightNoise
) -> tuple[PairSearch, float, np.ndarray | None]:
    """The search on trials paired on one clock: the answer's search, its margin and its
    fitted tilt (None where none is declared)."""
    frames = Frames.relative(trials)
    if settings.imu.tilt_bias_std_rad > 0 or settings.imu.tilt_drift_rad > 0:
        found, tilt, margin = _tilted_search(frames, noise.relative_m, settings.imu)
        return found, margin, tilt
    if noise.jitter_rad > 0:
        return (*white_noise_search(*scorers(frames, noise)), None)
    found = pair_search(PairScorer.measured(frames, noise.relative_m))
    return found, _margin_nats(found), None


def _refined_offset(
    trials: list[Trial], code: RobotCode, sigma_m: float, tilt: np.ndarray | None, limit_s: float
) -> float:
    """The orientation's lateness within +-limit_s that the answer's pair score (at its
    tilt) fits best: on a grid OFFSET_SCAN_STEP_S apart, then FINE_STEP_S apart about the
    best of it; every offset on the frames all of them keep."""
    keep = kept_frames(trials, limit_s)

    def best(offsets: np.ndarray) -> float:
        costs = []
        for o in offsets:
            frames = Frames.relative([t.aligned(o).window(slice(0, n)) for t, n in zip(trials, keep)])
            costs.append(code_score(frames if tilt is None else untilted_frames(frames, tilt), code, sigma_m))
        return parabola_vertex(offsets, np.array(costs))

    coarse = best(offset_grid(0.0, limit_s, OFFSET_SCAN_STEP_S, limit_s))
    return best(offset_grid(coarse, OFFSET_SCAN_STEP_S, FINE_STEP_S, limit_s))
