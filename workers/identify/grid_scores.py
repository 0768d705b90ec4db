"""The camera path's kinematic stage: every candidate leg's likelihood over the frames.

Each right leg's 10,368 candidates (heights) are placed in every frame of every trial
with its mirror leg, and scored by the stance/swing likelihood (likelihood) of their
lowest points against a known ground, or one fitted per candidate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from morphid.workers.identify.heights import CODE_SHAPE, Frames, right_leg_heights
from morphid.workers.identify.likelihood import fitted_ground, height_nll
from morphid.workers.identify.recording import Trial


@dataclass(frozen=True)
class LegScores:
    """Negative log-likelihood per candidate (lower is better), indexed [face, c1, c2, c3]
    with faces in RIGHT_FACES order, and the ground height each candidate was scored at."""

    nll: np.ndarray  # (6, 12, 12, 12)
    ground_m: np.ndarray  # (6, 12, 12, 12)


def score_heights(heights: np.ndarray, sigma: float, ground_m: float | None) -> LegScores:
    """Scores of (T, ...) heights against a known ground, or one fitted per candidate."""
    ground = np.full(heights.shape[1:], ground_m, np.float32) if ground_m is not None else fitted_ground(heights)
    return LegScores(height_nll(heights, ground, sigma), ground)


def leg_scores(trials: list[Trial], sigma_m: float, ground_m: float | None) -> tuple[LegScores, LegScores]:
    """The kinematic stage for legs 1 and 2, each pooled with its mirror and every trial."""
    frames = Frames.placed(trials)
    scores = []
    for leg in (0, 1):
        heights = np.concatenate(
            [right_leg_heights(z, q, leg).reshape(-1, *CODE_SHAPE) for z, q in zip(frames.z_rows, frames.joints)]
        )
        scores.append(score_heights(heights, sigma_m, ground_m))
    return scores[0], scores[1]
