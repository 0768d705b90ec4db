"""The time offset between a recording's pose stream and its joint stream.

A tracking camera and motor encoders are two clocks, and the kinematic stage pairs the
pose and the joint angles frame by frame: half a sub-step out of step and it loses most
robots. The offset is found in two passes. The coarse pass scores the whole candidate
grid at offsets half a sub-step apart on COARSE_FRAMES frames of each trial: the best legs'
likelihood peaks at the grid point nearest the true offset, and a parabola through it
and its neighbours interpolates. The fine pass scores only the answer's own code on a
FINE_STEP_S grid around that, which costs milliseconds.

Every offset is scored on the same frames (those no offset in the range crops), so the
costs compare.
"""

from __future__ import annotations

import math

import numpy as np
from morphid.schemas.morphology import RobotCode
from morphid.schemas.world import SUBSTEP_S
from morphid.workers.identify.grid_scores import leg_scores, score_heights
from morphid.workers.identify.heights import base_z_rows, right_leg_height
from morphid.workers.identify.recording import Trial

COARSE_STEP_S = SUBSTEP_S / 2
COARSE_FRAMES = 20  # frames of each trial the coarse pass reads, evenly spaced (every 8th of 161)
FINE_STEP_S = 0.005
FINE_SPAN_S = COARSE_STEP_S  # either side of the coarse estimate


def _grid(centre: float, span: float, step: float, limit: float) -> np.ndarray:
    """Offsets `step` apart from `centre` out to `span` either side, within +-limit."""
    half = math.ceil(span / step - 1e-9)
    return np.unique(np.clip(centre + step * np.arange(-half, half + 1), -limit, limit))


def _vertex(offsets: np.ndarray, costs: np.ndarray) -> float:
    """The parabola's minimum through the best grid point and its neighbours."""
    i = int(np.argmin(costs))
    if i == 0 or i == len(costs) - 1:
        return float(offsets[i])
    left, mid, right = costs[i - 1 : i + 2]
    curvature = left - 2 * mid + right
    shift = 0.5 * (left - right) / curvature if curvature > 0 else 0.0
    return float(offsets[i] + shift * (offsets[i + 1] - offsets[i]))


def _frames(trials: list[Trial], limit_s: float) -> list[int]:
    """Per trial, the frames every offset within limit_s keeps."""
    return [len(t.base_position) - math.ceil(limit_s / SUBSTEP_S) for t in trials]


def _rows(trial: Trial, rows: slice) -> Trial:
    return Trial(trial.targets, trial.base_position[rows], trial.base_orientation[rows], trial.joint_positions[rows])


def coarse_offset(trials: list[Trial], sigma: float, ground_m: float | None, limit_s: float) -> float:
    """The offset in [-limit_s, limit_s] whose aligned frames the best legs fit best."""
    offsets = _grid(0.0, limit_s, COARSE_STEP_S, limit_s)
    keep = _frames(trials, limit_s)
    costs = []
    for offset in offsets:
        strided = [_rows(t.aligned(offset), slice(0, n, max(1, n // COARSE_FRAMES))) for t, n in zip(trials, keep)]
        costs.append(sum(float(s.nll.min()) for s in leg_scores(strided, sigma, ground_m)))
    return _vertex(offsets, np.array(costs))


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
    offsets = _grid(around_s, FINE_SPAN_S, FINE_STEP_S, limit_s)
    keep = _frames(trials, limit_s)
    costs = [code_cost([t.aligned(o) for t in trials], code, sigma, ground_m, keep) for o in offsets]
    return _vertex(offsets, np.array(costs))
