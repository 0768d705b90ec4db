"""The IMU path's pair search: without a base position, legs 1 and 2 searched together.

With no position, every candidate is placed with the base at height 0 from the measured
roll, pitch and joint angles (yaw moves nothing vertically), and the ground of a frame is
where the robot's lowest point is: the lowest of its four legs and its body. That ground
depends on both right legs at once (each with its mirror), so the score of a code is no
longer a sum of one score per leg, and the 10,368^2 pairs cannot all be scored.

The search is by exact best responses: with one side's candidate fixed, every one of the
other side's 10,368 candidates is scored exactly (a few passes over a (frames, 10,368)
array), and the sides take turns until neither moves. It starts from a few seeds per side
(`seeds`: candidates against the body alone, paired by where their lowest-height curves
agree). The answer is the best fixed point found; bench/identify.py --no-position counts
how often the true code scores better than it (a search miss).

The score is the stance/swing likelihood (likelihood.height_nll)
of each leg's height above the frame's ground, for all four legs. The lowest point is at
the ground by construction, so a true code, whose robot stands on three or four legs,
earns the stance likelihood for all of them, where a wrong code placed at the measured
tilt usually earns it for one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from morphid.schemas.morphology import RobotCode
from morphid.workers.identify.heights import FACE_OF, Frames, body_heights, candidate_leg, right_leg_heights
from morphid.workers.identify.likelihood import TABLE_STEPS_PER_STD, nll_table

SEEDS_PER_SIDE = 512  # each side's best candidates against the body alone, paired with the other side
PARTNERS = 64  # each seed's nearest curves of the other side, in least squares ...
AGREE_STEPS = 2 * TABLE_STEPS_PER_STD  # ... among which agreeing frames (within 2 noise stds) are counted
CLIMBS_PER_SIDE = 3  # each side's candidates in the best-scoring of those pairs start best-response climbs
MAX_ROUNDS = 8  # best responses per side before a search stops, fixed point or not
SIDES = 2  # side 0: legs 1 and 4 (leg 1's candidates); side 1: legs 2 and 3 (leg 2's)


@dataclass(frozen=True)
class Pair:
    """A code as candidate indices of legs 1 and 2, and its score (lower is better)."""

    legs: tuple[int, int]
    score: float

    @property
    def code(self) -> RobotCode:
        return RobotCode.from_right_legs(candidate_leg(self.legs[0]), candidate_leg(self.legs[1]))


def scaled_heights(frames: Frames, sigma_m: float) -> tuple[list[np.ndarray], np.ndarray]:
    """Every candidate's heights (PairScorer.heights) and the body's lowest point over
    the frames (relative to the base), trials concatenated, in table steps."""
    scale = np.float32(TABLE_STEPS_PER_STD / sigma_m)
    pairs = list(zip(frames.z_rows, frames.joints))
    heights = [
        np.concatenate([right_leg_heights(z, q, side).reshape(2, len(z), -1) for z, q in pairs], axis=1) * scale
        for side in range(SIDES)
    ]
    return heights, np.concatenate([body_heights(z) for z in frames.z_rows]) * scale


class PairScorer:
    """Every candidate's heights over the frames, in whole table steps, and the pair score.

    heights[s] is (2, T, 10,368): side s's right leg and its mirror leg, by the right
    leg's candidate index; body (T,) the body's lowest point. Heights are rounded to the
    table's steps once, so a height above the ground is an index into the table with no
    rounding or clipping per candidate (the table reaches the highest): the responses,
    which every search is made of, take half the passes.
    """

    def __init__(self, heights: list[np.ndarray], body: np.ndarray, sigma_m: float) -> None:
        self.heights = [np.rint(h).astype(np.int32) for h in heights]
        self.body = np.rint(body).astype(np.int32)
        self.sigma_m = sigma_m
        highest = max(int(h.max()) for h in [*self.heights, self.body])
        lowest = min(int(h.min()) for h in [*self.heights, self.body])
        table = nll_table(sigma_m)
        self._table = np.concatenate([table, np.full(max(0, highest - lowest + 1 - len(table)), table[-1])])

    @classmethod
    def measured(cls, frames: Frames, sigma_m: float) -> PairScorer:
        """The scorer of the frames (relative to the base), trials concatenated."""
        return cls(*scaled_heights(frames, sigma_m), sigma_m)

    def _nll(self, above: np.ndarray) -> np.ndarray:
        """Summed over frames: the likelihood cost of heights (T, ...) above the ground,
        in table steps."""
        return self._table.take(above).sum(axis=0, dtype=np.float64)

    def responses(self, side: int, other: int | None) -> np.ndarray:
        """(10,368,) the score of each candidate of `side` with the other side's candidate
        `other` (None: the other side's legs left out, the body alone beside it);
        candidates on the other's face cost inf, a code's legs stand on distinct faces."""
        own = self.heights[side]
        if other is None:
            floor = self.body
            fixed: list[np.ndarray] = []
        else:
            fixed = list(self.heights[1 - side][:, :, other])
            floor = np.minimum(np.minimum(*fixed), self.body)
        ground = np.minimum(own[0], own[1])
        np.minimum(ground, floor[:, None], out=ground)
        above = np.empty_like(ground)
        cost = self._nll(np.subtract(own[0], ground, out=above)) + self._nll(np.subtract(own[1], ground, out=above))
        for legs in fixed:
            cost += self._nll(np.subtract(legs[:, None], ground, out=above))
        if other is not None:
            cost[FACE_OF[other] == FACE_OF] = np.inf
        return cost

    def scores(self, pairs: list[tuple[int, int]]) -> np.ndarray:
        """(P,) the score of each code (leg 1's, leg 2's candidate index)."""
        index = np.array(pairs, np.intp).reshape(-1, SIDES)
        legs = [self.heights[s][:, :, index[:, s]] for s in range(SIDES)]  # (2, T, P) each
        ground = np.minimum(np.minimum(legs[0].min(axis=0), legs[1].min(axis=0)), self.body[:, None])
        return sum(self._nll(side[k] - ground) for side in legs for k in range(2))

    def grid(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """(len(first), len(second)) the score of every code pairing leg 1's candidates
        `first` with leg 2's `second`."""
        one, two = self.heights[0][:, :, first, None], self.heights[1][:, :, None, second]
        ground = np.minimum(np.minimum(one.min(axis=0), two.min(axis=0)), self.body[:, None, None])
        return sum(self._nll(side[k] - ground) for side in (one, two) for k in range(2))

    def score(self, legs: tuple[int, int]) -> float:
        return float(self.scores([legs])[0])


@dataclass(frozen=True)
class PairSearch:
    answer: Pair
    optima: list[Pair]  # every distinct fixed point (or last pair) the seeds reached, best first
    responses: tuple[np.ndarray, np.ndarray]  # each side's scores with the answer's other side fixed


def climb(scorer: PairScorer, side: int, start: int) -> Pair:
    """Alternate exact best responses from `start` on `side` until neither side moves."""
    legs = [0, 0]
    legs[side] = start
    moving = 1 - side
    for sweep in range(2 * MAX_ROUNDS):
        best = int(np.argmin(scorer.responses(moving, legs[1 - moving])))
        if best == legs[moving] and sweep > 0:
            break
        legs[moving] = best
        moving = 1 - moving
    pair = (legs[0], legs[1])
    return Pair(pair, scorer.score(pair))


def seeds(
    scorer: PairScorer, alone: list[np.ndarray], per_side: int = SEEDS_PER_SIDE, climbs: int = CLIMBS_PER_SIDE
) -> list[tuple[int, int]]:
    """(side, candidate) to climb from. Each side's `per_side` best candidates against
    the body alone are paired with the other side's candidate whose lowest-height curve
    agrees with theirs in the most frames (where both sides stand, the true legs' lowest
    points are the same ground), looked for among the PARTNERS nearest in least squares
    (one matrix product); those pairs are scored exactly, and the candidates of the
    `climbs` best pairs of each side start."""
    lowest = [(scorer.heights[s].min(axis=0) - scorer.body[:, None]).astype(np.float32) for s in range(SIDES)]
    norms = [(h * h).sum(axis=0) for h in lowest]
    starts = []
    for side in range(SIDES):
        mine = np.argsort(alone[side], kind="stable")[:per_side]
        distance = norms[side][mine, None] + norms[1 - side][None, :] - 2 * (lowest[side][:, mine].T @ lowest[1 - side])
        distance[FACE_OF[mine][:, None] == FACE_OF[None, :]] = np.inf
        near = np.argpartition(distance, PARTNERS, axis=1)[:, :PARTNERS]  # (seeds, PARTNERS)
        level = np.abs(lowest[1 - side][:, near] - lowest[side][:, mine, None]) < np.float32(AGREE_STEPS)
        partner = near[np.arange(len(mine)), level.sum(axis=0).argmax(axis=1)]
        pairs = [(int(a), int(b)) if side == 0 else (int(b), int(a)) for a, b in zip(mine, partner)]
        best = np.argsort(scorer.scores(pairs), kind="stable")[:climbs]
        starts += [(side, int(mine[i])) for i in best]
    return starts


def fixed_points(
    scorer: PairScorer, per_side: int = SEEDS_PER_SIDE, climbs_per_side: int = CLIMBS_PER_SIDE
) -> list[Pair]:
    """Every distinct code the best-response climbs from the seeds reach, best first
    (`per_side` seeds and `climbs_per_side` climbs a side: fewer where many searches are
    run, one per tilt)."""
    alone = [scorer.responses(side, None) for side in range(SIDES)]
    climbs = [climb(scorer, side, start) for side, start in seeds(scorer, alone, per_side, climbs_per_side)]
    return sorted({p.legs: p for p in climbs}.values(), key=lambda p: p.score)


def search(scorer: PairScorer) -> PairSearch:
    """The best code the best-response climbs from the seeds reach."""
    ranked = fixed_points(scorer)
    answer = ranked[0]
    responses = (scorer.responses(0, answer.legs[1]), scorer.responses(1, answer.legs[0]))
    return PairSearch(answer, ranked, responses)
