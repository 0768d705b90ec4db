"""The camera path's search: every leg candidate ranked in the camera's world, the streams on one clock.

The kinematic stage (grid_scores) ranks all 10,368 candidates of each right leg by how
their geometry meets the ground over every frame, after pairing the pose and joint
streams on one clock (time_offset). Each leg's best candidates are combined into codes
(with a classifier's prior, if any, reordering them); the answer is the best. Where
encoder offsets are declared, the candidates the grid ranks near each leg's best are
refitted with offsets of their own (encoder_offsets) and ranked by that profile
likelihood, so the answer and its rivals are scored alike.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator

import numpy as np
from morphid.schemas.constants import RIGHT_FACES
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import LegCode, RobotCode
from morphid.workers.identify.encoder_offsets import (
    REFIT_GAP_NATS_PER_FRAME,
    REFIT_MAX_PER_LEG,
    REFIT_MIN_PER_LEG,
    TermPriors,
    neighbours,
    refit,
)
from morphid.workers.identify.grid_scores import LegScores, leg_scores
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.heights import CODE_SHAPE, Frames
from morphid.workers.identify.prior import Prior
from morphid.workers.identify.recording import Trial
from morphid.workers.identify.search_result import FittedTerms, LegCandidate, SearchResult
from morphid.workers.identify.time_offset import Clock, clock_span_s, coarse_offset, refine_clock

COMBINED_PER_LEG = 24  # each leg's best candidates that are paired into codes
RESCORE_S = 0.015  # the fine time offset this far from the coarse one: the kinematic stage is run again there
CLOCK_REFITS = 2  # the clock fitted to the answer, and again where the stage run again named another

Legs = tuple[list[LegCandidate], list[LegCandidate]]


def best_candidates(scores: LegScores, count: int) -> list[LegCandidate]:
    """The `count` best-scoring candidates of one leg, best first, and each face's best
    after them: a pair of legs needs two faces, and a clock far out put both legs' 24 best
    on one face, which left no code to name."""
    flat = scores.nll.ravel()
    order = np.argsort(flat, kind="stable")[:count]
    per_face = scores.nll.reshape(len(RIGHT_FACES), -1)
    face_bests = np.argmin(per_face, axis=1) + per_face.shape[1] * np.arange(len(RIGHT_FACES))
    extra = sorted(set(face_bests.tolist()) - set(order.tolist()), key=lambda i: flat[i])
    out = []
    for index in [*order, *extra]:
        f, c1, c2, c3 = np.unravel_index(index, CODE_SHAPE)
        out.append(
            LegCandidate(
                LegCode(RIGHT_FACES[f], int(c1), int(c2), int(c3)),
                float(flat[index]),
                float(scores.ground_m.ravel()[index]),
            )
        )
    return out


def _pairs(
    leg1: list[LegCandidate], leg2: list[LegCandidate], prior: Prior | None
) -> list[tuple[float, LegCandidate, LegCandidate]]:
    """Valid combinations (legs on distinct faces) as (total, leg 1's, leg 2's), best total first."""
    pairs = [
        (a.score + b.score + (0.0 if prior is None else prior.cost(a.leg, b.leg)), a, b)
        for a in leg1
        for b in leg2
        if a.leg.face != b.leg.face
    ]
    return sorted(pairs, key=lambda p: p[0])


def ranked_codes(legs: Legs, prior: Prior | None) -> Iterator[tuple[RobotCode, float]]:
    """Valid codes from the two legs' candidates, best total first, each with the ground
    height its legs were scored at."""
    for _, a, b in _pairs(*legs, prior):
        yield RobotCode.from_right_legs(a.leg, b.leg), (a.ground_m + b.ground_m) / 2


def _answer(legs: Legs, prior: Prior | None) -> tuple[LegCandidate, LegCandidate]:
    _, a, b = _pairs(*legs, prior)[0]
    return a, b


def _margin_nats(legs: Legs, answer: RobotCode) -> float:
    """How much worse the best other code scores than the answer, kinematics alone."""
    costs = {str(RobotCode.from_right_legs(a.leg, b.leg)): a.score + b.score for _, a, b in _pairs(*legs, prior=None)}
    own = costs.pop(str(answer))
    return min(costs.values()) - own


def encoder_corrections(leg1: LegCandidate, leg2: LegCandidate) -> np.ndarray | None:
    """(12,) corrections to the joint angles, JOINT_NAMES order (legs 1, 2, 3, 4), from the
    right legs' candidates (legs 3 and 4 are their mirrors); None where none were fitted."""
    if leg1.offsets_rad is None or leg2.offsets_rad is None:
        return None
    return np.concatenate([leg1.offsets_rad[0], leg2.offsets_rad[0], leg2.offsets_rad[1], leg1.offsets_rad[1]])


def _candidates(trials: list[Trial], settings: IdentifySettings, noise: HeightNoise) -> tuple[Legs, bool]:
    """Each right leg's best candidates, and whether they are complete. Without encoder
    offsets the grid scores every candidate as it scores the answer. With them declared,
    the candidates the grid ranks within REFIT_GAP_NATS_PER_FRAME of its best (at least
    REFIT_MIN_PER_LEG, at most REFIT_MAX_PER_LEG: past that the set is incomplete) are
    refitted with offsets of their own and ranked by that, then the neighbours of the
    best, and of the best among those, until the best stays. A fixed dozen missed true
    legs the grid ranked 22nd to 109th among near ties, and a margin over a set that
    leaves the truth out certified a wrong code; the neighbours are where offsets make
    codes alike (a mount turned one step and a twist turned back one step read the same
    within a degree or two)."""
    scores = leg_scores(trials, noise.ranking_m, settings.ground_height_m)
    if settings.encoder_offset_std_rad == 0.0:
        return (best_candidates(scores[0], COMBINED_PER_LEG), best_candidates(scores[1], COMBINED_PER_LEG)), True
    frames = Frames.placed(trials)
    priors = TermPriors.of(settings, noise)
    reach = REFIT_GAP_NATS_PER_FRAME * frames.count
    (leg1, complete1), (leg2, complete2) = (
        _refitted(s, functools.partial(_refit_candidate, frames, leg, priors), reach) for leg, s in enumerate(scores)
    )
    return (leg1, leg2), complete1 and complete2


def _refit_candidate(frames: Frames, leg: int, priors: TermPriors, code: LegCode) -> LegCandidate:
    """Right leg `leg` as `code`, refitted with encoder offsets of its own."""
    r = refit(frames, leg, code, priors)
    return LegCandidate(code, r.nll, r.ground_m, r.offsets_rad)


def _face_bests(candidates: list[LegCandidate]) -> list[LegCandidate]:
    """The best of `candidates` (best first) on each face."""
    out: dict[int, LegCandidate] = {}
    for c in candidates:
        out.setdefault(c.leg.face, c)
    return list(out.values())


def _refitted(
    grid_scores: LegScores, fitted: Callable[[LegCode], LegCandidate], reach: float
) -> tuple[list[LegCandidate], bool]:
    """One leg's refitted candidates, best first, and whether every one the grid ranked
    within `reach` of its best is among them."""
    grid = best_candidates(grid_scores, REFIT_MAX_PER_LEG + 1)
    near = sum(c.score <= grid[0].score + reach for c in grid)
    first = grid[: min(max(near, REFIT_MIN_PER_LEG), REFIT_MAX_PER_LEG)]
    ranked = {c.leg: fitted(c.leg) for c in [*first, *_face_bests(grid)]}
    best = None
    while (top := min(ranked.values(), key=lambda c: c.score).leg) != best:
        best = top
        ranked |= {code: fitted(code) for code in neighbours(best) if code not in ranked}
    return sorted(ranked.values(), key=lambda c: c.score), near <= REFIT_MAX_PER_LEG


def _on_one_clock(
    trials: list[Trial], settings: IdentifySettings, noise: HeightNoise
) -> tuple[list[Trial], Legs, bool, Clock]:
    """The kinematic stage with the streams paired on one clock: the time offset given,
    or estimated coarse over the whole grid, refined on the answer with the clocks' rate
    (time_offset.refine_clock), and the stage run again where the refined clock moves
    any frame further than RESCORE_S; where that names another answer, its clock is
    fitted again. The aligned trials, each leg's candidates, whether
    they are complete, and the clock."""
    ground = settings.ground_height_m
    offset, limit = settings.time_offset_s, settings.max_time_offset_s
    estimate = offset is None and limit > 0.0
    if offset is None:
        offset = coarse_offset(trials, noise.ranking_m, ground, limit) if estimate else 0.0
    aligned = [t.aligned(offset) for t in trials]
    legs, complete = _candidates(aligned, settings, noise)
    if not estimate:
        return aligned, legs, complete, Clock(offset)
    clock, answer = Clock(offset), None
    for _ in range(CLOCK_REFITS):
        leg1, leg2 = _answer(legs, None)
        if RobotCode.from_right_legs(leg1.leg, leg2.leg) == answer:
            break
        answer = RobotCode.from_right_legs(leg1.leg, leg2.leg)
        corrections = encoder_corrections(leg1, leg2)
        shifted = trials if corrections is None else [t.corrected(corrections) for t in trials]
        fitted = refine_clock(shifted, answer, noise.frame_m, ground, offset, limit, settings.max_clock_rate)
        moved = max(abs(fitted.lateness_s(at) - clock.lateness_s(at)) for at in (0.0, clock_span_s(trials)))
        clock = fitted
        aligned = [t.aligned(clock.offset_s, clock.rate) for t in trials]
        if moved <= RESCORE_S:
            break
        legs, complete = _candidates(aligned, settings, noise)
    return aligned, legs, complete, clock


def search(
    trials: list[Trial], settings: IdentifySettings, noise: HeightNoise, prior: Prior | None = None
) -> SearchResult:
    """The best code for the trials, its candidates and its margin over every other code
    the candidates make (kinematics alone, whatever the prior)."""
    aligned, legs, complete, clock = _on_one_clock(trials, settings, noise)
    leg1, leg2 = _answer(legs, prior)
    code = RobotCode.from_right_legs(leg1.leg, leg2.leg)
    terms = FittedTerms(
        time_offset_s=clock.offset_s,
        clock_rate=clock.rate,
        encoder_corrections_rad=encoder_corrections(leg1, leg2),
        ground_m=(leg1.ground_m + leg2.ground_m) / 2,
    )
    return SearchResult(code, _margin_nats(legs, code), complete, legs, terms, aligned)
