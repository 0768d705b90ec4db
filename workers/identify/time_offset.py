"""The time offset between a recording's pose stream and its joint stream, and their clocks' rate.

A tracking camera and motor encoders are two clocks, and the kinematic stage pairs the
pose and the joint angles frame by frame: half a sub-step out of step and it loses most
robots. The offset is found in two passes. The coarse pass scores the whole candidate
grid at offsets half a sub-step apart on COARSE_FRAMES frames of each trial: the best legs'
likelihood peaks at the grid point nearest the true offset, and a parabola through it
and its neighbours interpolates. The fine pass scores only the answer's own code on a
FINE_STEP_S grid around that, which costs milliseconds.

Every offset is scored on the same frames (those no offset in the range crops), so the
costs compare.

Two clocks also run at rates of their own: a camera's clock a few tenths of a percent
fast puts its pose 0 ms late at the start of a trial and 100 ms late twenty seconds on,
and no single offset pairs both ends. The rate is read from the answer's lateness in
each half of the recording, then fitted with the offset on the whole recording about its
middle, where the two do not trade against each other (refine_clock).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from morphid.schemas.morphology import RobotCode
from morphid.schemas.world import SUBSTEP_S
from morphid.workers.identify.grid_scores import leg_scores, score_heights
from morphid.workers.identify.heights import base_z_rows, right_leg_height
from morphid.workers.identify.recording import Trial
from scipy import optimize

COARSE_STEP_S = SUBSTEP_S / 2
COARSE_FRAMES = 20  # frames of each trial the coarse pass reads, evenly spaced (every 8th of 161)
FINE_STEP_S = 0.005
FINE_SPAN_S = COARSE_STEP_S  # either side of the coarse estimate
RATE_STEP = 0.0005  # the clock fit's unit of rate (0.05%), as FINE_STEP_S is its unit of lateness
RATE_EVIDENCE_NATS = 25.0  # a rate is kept where it fits this much better than one offset: a free rate gained
# 1.3-10.4 nats on clocks that ran together and 190-540 on a clock 0.5% fast (8 robots, bench/identify.py --logs)
HALVES_STEP_S = 0.01  # the halves' grid: their estimate only starts the fit
CLOCK_FIT = {"xatol": 0.1, "fatol": 0.05}  # Nelder-Mead's tolerances: a tenth of a unit, 0.05 nats


def offset_grid(centre: float, span: float, step: float, limit: float) -> np.ndarray:
    """Offsets `step` apart from `centre` out to `span` either side, within +-limit."""
    half = math.ceil(span / step - 1e-9)
    return np.unique(np.clip(centre + step * np.arange(-half, half + 1), -limit, limit))


def parabola_vertex(offsets: np.ndarray, costs: np.ndarray) -> float:
    """The parabola's minimum through the best grid point and its neighbours."""
    i = int(np.argmin(costs))
    if i == 0 or i == len(costs) - 1:
        return float(offsets[i])
    left, mid, right = costs[i - 1 : i + 2]
    curvature = left - 2 * mid + right
    shift = 0.5 * (left - right) / curvature if curvature > 0 else 0.0
    return float(offsets[i] + shift * (offsets[i + 1] - offsets[i]))


def kept_frames(trials: list[Trial], limit_s: float) -> list[int]:
    """Per trial, the frames every lateness within limit_s keeps."""
    return [len(t.base_orientation) - math.ceil(limit_s / SUBSTEP_S) for t in trials]


def clock_span_s(trials: list[Trial]) -> float:
    """The longest trial's time from its first row to its last, s."""
    return SUBSTEP_S * max(len(t.base_orientation) - 1 for t in trials)


def _half(trial: Trial, which: int) -> slice:
    """The rows of the trial's first (0) or second (1) half, sharing the middle row."""
    middle = len(trial.base_position) // 2
    return slice(0, middle + 1) if which == 0 else slice(middle, len(trial.base_position))


def _rows(trial: Trial, rows: slice) -> Trial:
    return Trial(trial.targets, trial.base_position[rows], trial.base_orientation[rows], trial.joint_positions[rows])


def coarse_offset(trials: list[Trial], sigma: float, ground_m: float | None, limit_s: float) -> float:
    """The offset in [-limit_s, limit_s] whose aligned frames the best legs fit best."""
    offsets = offset_grid(0.0, limit_s, COARSE_STEP_S, limit_s)
    keep = kept_frames(trials, limit_s)
    costs = []
    for offset in offsets:
        strided = [_rows(t.aligned(offset), slice(0, n, max(1, n // COARSE_FRAMES))) for t, n in zip(trials, keep)]
        costs.append(sum(float(s.nll.min()) for s in leg_scores(strided, sigma, ground_m)))
    return parabola_vertex(offsets, np.array(costs))


def code_cost(trials: list[Trial], code: RobotCode, sigma: float, ground_m: float | None, keep: list[int]) -> float:
    """The kinematic stage's negative log-likelihood of one whole code on each trial's
    first `keep` frames."""
    cost = 0.0
    for leg in (0, 1):
        heights = np.concatenate(
            [
                right_leg_height(
                    base_z_rows(t.base_position[:n], t.base_orientation[:n]), t.joint_positions[:n], leg, code.legs[leg]
                ).reshape(-1)
                for t, n in zip(trials, keep)
            ]
        )
        cost += float(score_heights(heights, sigma, ground_m).nll)
    return cost


def refine_offset(
    trials: list[Trial], code: RobotCode, sigma: float, ground_m: float | None, around_s: float, limit_s: float
) -> float:
    """The offset within FINE_SPAN_S of `around_s` (and limit_s of 0) that fits `code` best."""
    offsets = offset_grid(around_s, FINE_SPAN_S, FINE_STEP_S, limit_s)
    return _best_offset(trials, code, sigma, ground_m, offsets, kept_frames(trials, limit_s))


def _best_offset(
    trials: list[Trial], code: RobotCode, sigma: float, ground_m: float | None, offsets: np.ndarray, keep: list[int]
) -> float:
    costs = [code_cost([t.aligned(o) for t in trials], code, sigma, ground_m, keep) for o in offsets]
    return parabola_vertex(offsets, np.array(costs))


@dataclass(frozen=True)
class Clock:
    """How the pose stream's clock runs against the joints': offset_s late at row 0, and
    later by rate seconds every second after."""

    offset_s: float
    rate: float = 0.0

    def lateness_s(self, at_s: float) -> float:
        """How late the pose stream runs `at_s` after row 0."""
        return self.offset_s + self.rate * at_s


def refine_clock(
    trials: list[Trial],
    code: RobotCode,
    sigma: float,
    ground_m: float | None,
    around_s: float,
    limit_s: float,
    max_rate: float,
) -> Clock:
    """The offset and rate (within +-max_rate) that fit `code` best. The rate starts as the
    change of the lateness between the recording's two halves, each refined as one
    offset on a grid HALVES_STEP_S apart that reaches as far as the rate may take it; then the lateness at the middle and the rate, which do not trade against
    each other there, are fitted together by Nelder-Mead in steps of FINE_STEP_S and
    RATE_STEP. A search of one at a time along the valley the two make stopped 0.1% short
    (a clock 0.9% fast read as 0.78%). The rate is kept only where it earns
    RATE_EVIDENCE_NATS over the best single offset: a free rate on clocks that run
    together moved the offset at the start by 6 ms."""
    if max_rate == 0.0:
        return Clock(refine_offset(trials, code, sigma, ground_m, around_s, limit_s))
    half = clock_span_s(trials) / 2
    reach = limit_s + max_rate * 2 * half  # the lateness any clock searched reaches, either way
    offsets = offset_grid(around_s, FINE_SPAN_S + max_rate * half, HALVES_STEP_S, reach)
    keep = kept_frames(trials, reach)
    halves = [
        _best_offset([t.window(_half(t, which)) for t in trials], code, sigma, ground_m, offsets, keep)
        for which in (0, 1)
    ]

    def clock(x: np.ndarray) -> Clock:
        return Clock(float(x[0]) * FINE_STEP_S - float(x[1]) * RATE_STEP * half, float(x[1]) * RATE_STEP)

    def cost(x: np.ndarray) -> float:
        c = clock(x)
        return code_cost([t.aligned(c.offset_s, c.rate) for t in trials], code, sigma, ground_m, keep)

    bound = max_rate / RATE_STEP
    rate = float(np.clip((halves[1] - halves[0]) / half / RATE_STEP, 1.0 - bound, bound - 1.0))
    start = np.array([(halves[0] + halves[1]) / 2 / FINE_STEP_S, rate])
    simplex = start + np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0 if rate < 0 else -1.0]])  # the rate's step inward
    found = optimize.minimize(
        cost,
        start,
        method="Nelder-Mead",
        bounds=[(None, None), (-bound, bound)],
        options={"initial_simplex": simplex, **CLOCK_FIT},
    )
    one_rate = refine_offset(trials, code, sigma, ground_m, around_s, limit_s)
    if code_cost([t.aligned(one_rate) for t in trials], code, sigma, ground_m, keep) - found.fun < RATE_EVIDENCE_NATS:
        return Clock(one_rate)
    return clock(found.x)
