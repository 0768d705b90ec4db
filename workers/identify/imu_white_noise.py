"""The IMU's white noise as what it is: each frame's roll and pitch a little off.

PairScorer counts the orientation's noise in every leg's height noise, as if each leg
erred on its own (ORIENTATION_LEVER_M times its spread). But a frame read a degree off
tilts all four legs as one plane: at 1 deg that share is 5 mm of a 5.6 mm noise, wide
enough that a wrong code, whose legs miss one ground by a few mm in a pattern no tilt
makes, scores as well as the truth (37 of 39 misses at 1 deg were the score's,
bench/identify.py --no-position). This score fits each frame's tilt error under its
Gaussian prior instead, and leaves each leg only the encoders' and the floor's noise:

- the tilt and the ground of a frame are one weighted least-squares step on the legs
  that stand (within STANCE_STDS of the lowest at the measured orientation), linear in
  each height's slopes (imu_mount_tilt.TiltSecant's);
- the frame costs the stance/swing likelihood at that tilt plus the tilt's prior, or at
  the measured orientation where that is cheaper: each frame's tilt is its own, so the
  per-frame minimum is still a score of one explanation of the recording.

Scoring every candidate so is about twelve of PairScorer's responses (0.25 s against
0.02), so the search runs in two stages (white_noise_search): PairScorer's search and the
best candidates against the body alone give the starts, and best responses over a pool (the candidates PairScorer
ranks best with the other side fixed, and the best alone) climb with this score. The
answer's responses are then exact over all 10,368 candidates of each side; where one
moves, the climb goes on with exact responses, so the margin is over every code that
differs from the answer in one side's leg.
"""

from __future__ import annotations

import numpy as np
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.heights import FACE_OF, Frames
from morphid.workers.identify.imu_mount_tilt import TiltSecant
from morphid.workers.identify.imu_pair_search import SIDES, Pair, PairScorer, PairSearch, climb, fixed_points
from morphid.workers.identify.likelihood import TABLE_STEPS_PER_STD, nll_table

STANCE_STDS = 2.5  # a leg within this many of the coarse score's noise stds of the lowest stands, for the fit
COARSE_STARTS = 3  # PairScorer's best fixed points, each a start for the fine climbs ...
ALONE_STARTS = 2  # ... and each side's best candidates against the body alone
POOL = 256  # a pooled response scores this many of PairScorer's best with the other side fixed, and as many alone
MAX_SETTLES = 4  # exact response rounds after the pooled climbs, before the answer is taken as it stands

Leg = tuple[np.ndarray, np.ndarray, np.ndarray]  # heights and their slopes about the body's x and y, table steps


class WhiteNoiseScorer:
    """Every candidate's heights and slopes (from a TiltSecant at the encoders' noise
    sigma_m), scored with each frame's tilt fitted under the white noise's prior,
    jitter_rad per axis. stance_steps: the fit's stance threshold, in table steps."""

    def __init__(self, secant: TiltSecant, jitter_rad: float, stance_steps: float) -> None:
        (heights, body), ((hx, bx), (hy, by)) = secant.level, secant.slopes
        self.sides = [[(heights[s][k], hx[s][k], hy[s][k]) for k in range(2)] for s in range(SIDES)]
        self.body: Leg = (body[:, None], bx[:, None], by[:, None])
        self._ridge = np.float32(TABLE_STEPS_PER_STD**2 / jitter_rad**2)  # steps^2 / rad^2
        self._prior = np.float32(0.5 / jitter_rad**2)  # nats / rad^2
        self._stance = np.float32(stance_steps)
        self._table = nll_table(secant.sigma_m)

    def _nll(self, above: np.ndarray, cost: np.ndarray, steps: np.ndarray) -> None:
        """cost += the likelihood cost of heights `above` the ground (table steps, >= 0)."""
        np.add(above, np.float32(0.5), out=above)
        np.copyto(steps, above, casting="unsafe")
        np.add(cost, self._table.take(steps, mode="clip"), out=cost)

    def _frame_costs(self, legs: list[Leg]) -> np.ndarray:
        """(T, N) each frame's cost of legs' heights and slopes (T, N) or (T, 1)."""
        body_h, body_x, body_y = self.body
        shape = np.broadcast_shapes(*(h.shape for h, _, _ in legs))
        ground = np.array(np.broadcast_to(body_h, shape))
        for h, _, _ in legs:
            np.minimum(ground, h, out=ground)
        moments = np.zeros((9, *shape), np.float32)
        count, sx, sy, sh, sxx, sxy, syy, sxh, syh = moments
        above, stance, wx, wy, wa, tmp = (np.empty(shape, np.float32) for _ in range(6))
        steps = np.empty(shape, np.int32)
        level = np.zeros(shape, np.float32)
        for h, x, y in legs:
            np.subtract(h, ground, out=above)
            np.less(above, self._stance, out=stance, casting="unsafe")
            np.multiply(stance, x, out=wx)
            np.multiply(stance, y, out=wy)
            np.multiply(stance, above, out=wa)
            for total, a, b in ((sxx, wx, wx), (sxy, wx, wy), (syy, wy, wy), (sxh, wx, wa), (syh, wy, wa)):
                np.multiply(a, b, out=tmp)
                np.add(total, tmp, out=total)
            for total, a in ((count, stance), (sx, wx), (sy, wy), (sh, wa)):
                np.add(total, a, out=total)
            self._nll(above, level, steps)
        np.maximum(count, 1.0, out=count)
        axx = sxx - sx * sx / count + self._ridge
        ayy = syy - sy * sy / count + self._ridge
        axy = sxy - sx * sy / count
        bx, by = sxh - sx * sh / count, syh - sy * sh / count
        det = axx * ayy - axy * axy
        tx, ty = (axy * by - ayy * bx) / det, (axy * bx - axx * by) / det
        turned = [h + tx * x + ty * y for h, x, y in legs]
        turned_ground = body_h + tx * body_x + ty * body_y
        for h in turned:
            np.minimum(turned_ground, h, out=turned_ground)
        fitted = self._prior * (tx * tx + ty * ty)
        for h in turned:
            self._nll(np.subtract(h, turned_ground, out=h), fitted, steps)
        return np.minimum(fitted, level, out=fitted)

    def _side(self, side: int, index: np.ndarray | slice) -> list[Leg]:
        return [(h[:, index], x[:, index], y[:, index]) for h, x, y in self.sides[side]]

    def alone(self, side: int) -> np.ndarray:
        """(10,368,) each candidate of `side` with the body alone beside it."""
        return self._frame_costs(self._side(side, slice(None))).sum(axis=0, dtype=np.float64)

    def responses(self, side: int, other: int, pool: np.ndarray | None = None) -> np.ndarray:
        """(10,368,) the score of each candidate of `side` (of `pool` only, the rest inf)
        with the other side's candidate `other`; candidates on its face cost inf."""
        index = np.arange(len(FACE_OF)) if pool is None else pool
        fixed = [(h[:, other, None], x[:, other, None], y[:, other, None]) for h, x, y in self.sides[1 - side]]
        own = self._side(side, index)
        legs = own + fixed if side == 0 else fixed + own  # in scores()' order, so the answer's own entry is its score
        cost = np.full(len(FACE_OF), np.inf)
        cost[index] = self._frame_costs(legs).sum(axis=0, dtype=np.float64)
        cost[FACE_OF[other] == FACE_OF] = np.inf
        return cost

    def scores(self, pairs: list[tuple[int, int]]) -> np.ndarray:
        """(P,) the score of each code (leg 1's, leg 2's candidate index)."""
        index = np.array(pairs, np.intp).reshape(-1, SIDES)
        legs = self._side(0, index[:, 0]) + self._side(1, index[:, 1])
        return self._frame_costs(legs).sum(axis=0, dtype=np.float64)

    def score(self, legs: tuple[int, int]) -> float:
        return float(self.scores([legs])[0])


class _Pooled:
    """WhiteNoiseScorer's responses over a pool, in the shape climb() reads: the coarse
    scorer's POOL best with the other side fixed, and each side's best alone."""

    def __init__(self, fine: WhiteNoiseScorer, coarse: PairScorer, alone_best: list[np.ndarray]) -> None:
        self.fine, self.coarse, self.alone_best = fine, coarse, alone_best

    def responses(self, side: int, other: int) -> np.ndarray:
        near = np.argpartition(self.coarse.responses(side, other), POOL)[:POOL]
        return self.fine.responses(side, other, np.union1d(near, self.alone_best[side]))

    def score(self, legs: tuple[int, int]) -> float:
        return self.fine.score(legs)


def _answer_responses(fine: WhiteNoiseScorer, pair: Pair) -> tuple[np.ndarray, np.ndarray]:
    return fine.responses(0, pair.legs[1]), fine.responses(1, pair.legs[0])


def _settled(fine: WhiteNoiseScorer, pair: Pair) -> tuple[Pair, tuple[np.ndarray, np.ndarray]]:
    """The pair climbed with exact responses until neither side's best response beats
    it (or MAX_SETTLES rounds), and its exact responses."""
    responses = _answer_responses(fine, pair)
    for _ in range(MAX_SETTLES):
        better = [s for s in range(SIDES) if responses[s].min() < pair.score]
        if not better:
            break
        pair = climb(fine, better[0], int(np.argmin(responses[better[0]])))
        responses = _answer_responses(fine, pair)
    return pair, responses


def scorers(frames: Frames, noise: HeightNoise) -> tuple[PairScorer, WhiteNoiseScorer]:
    """The coarse and the fine scorer of the frames (relative to the base): the coarse at
    a leg's height noise with the orientation's share in it, the fine at the encoders'
    alone, with the orientation's white noise fitted frame by frame."""
    secant = TiltSecant.measured(frames, noise.encoders_m)
    stance_steps = STANCE_STDS * noise.relative_m / noise.encoders_m * TABLE_STEPS_PER_STD
    return secant.level_scorer(noise.relative_m), WhiteNoiseScorer(secant, noise.jitter_rad, stance_steps)


def white_noise_search(coarse: PairScorer, fine: WhiteNoiseScorer) -> tuple[PairSearch, float]:
    """The best code the fine climbs reach, with the margin of every other code the
    search saw over it: each side's exact runner-up and the other fixed points."""
    starts = [(0, p.legs[0]) for p in fixed_points(coarse)[:COARSE_STARTS]]
    alone = [fine.alone(side) for side in range(SIDES)]
    for side in range(SIDES):
        starts += [(side, int(c)) for c in np.argsort(alone[side], kind="stable")[:ALONE_STARTS]]
    pooled = _Pooled(fine, coarse, [np.argpartition(a, POOL)[:POOL] for a in alone])
    reached = {p.legs: p for p in (climb(pooled, side, start) for side, start in starts)}
    ranked = sorted(reached.values(), key=lambda p: p.score)
    answer, responses = _settled(fine, ranked[0])
    others = [p for p in ranked if p.legs != answer.legs]
    rivals = [float(np.partition(r, 1)[1]) for r in responses] + [p.score for p in others]
    return PairSearch(answer, [answer, *others], responses), min(rivals) - answer.score
