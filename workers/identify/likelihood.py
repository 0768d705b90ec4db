"""The likelihood of a leg's heights: each frame stance or swing, seen through the noise.

A true leg stands on the ground in part of the frames and never goes through it; a wrong
one floats or sinks. Each frame is a stance frame (at the ground, Gaussian with the height
noise) or a swing frame (anywhere above it, uniform over SWING_RANGE_M, seen through the
same noise), so extreme frames of noisy data cost no more than the noise explains. Both
paths score with it: the camera path from a table of its bounded part on a fine grid of
noise stds, the IMU path from a table on whole steps that heights are held in.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy import special

STANCE_WEIGHT = 0.5  # prior share of frames a leg stands
SWING_RANGE_M = 0.15  # heights a leg in the air spreads over
NLL_TABLE_SPAN_STDS = 40.0  # the mixture's table covers heights this many noise stds either side of the ground
NLL_TABLE_STEP_STDS = 1 / 128
TABLE_STEPS_PER_STD = 32  # the IMU path's table: heights this fine, in noise stds ...
TABLE_SPAN_STDS = 12.0  # ... up to this far above the ground; beyond, a leg is in the air
GROUND_FRACTION = 0.2  # an unknown ground is the median of a candidate's lowest fifth of frames


def _mixture_logs(u: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """log densities of a height u noise stds above the ground: stance, swing."""
    log_stance = math.log(STANCE_WEIGHT / (sigma * math.sqrt(2 * math.pi))) - 0.5 * u * u
    return log_stance, math.log((1 - STANCE_WEIGHT) / SWING_RANGE_M) + special.log_ndtr(u)


def stance_responsibility(u: np.ndarray, sigma: float) -> np.ndarray:
    """Each height's posterior probability of being a stance frame."""
    log_stance, log_swing = _mixture_logs(u, sigma)
    return np.exp(log_stance - np.logaddexp(log_stance, log_swing))


@functools.cache
def _mixture_table(sigma: float) -> np.ndarray:
    """The mixture's -log less its Gaussian growth under the ground, 0.5 min(u, 0)^2, on a
    grid of u: what is left is bounded and smooth, so linear interpolation holds it within
    float32 rounding (3e-4 nats a frame), and it is constant past NLL_TABLE_SPAN_STDS
    either side."""
    u = np.arange(-NLL_TABLE_SPAN_STDS, NLL_TABLE_SPAN_STDS + NLL_TABLE_STEP_STDS, NLL_TABLE_STEP_STDS)
    return (-np.logaddexp(*_mixture_logs(u, sigma)) - 0.5 * np.minimum(u, 0.0) ** 2).astype(np.float32)


def height_nll(heights: np.ndarray, ground: np.ndarray | float, sigma: float) -> np.ndarray:
    """Summed over frames (axis 0): -log of the stance/swing mixture of each height.

    Stance: N(ground, sigma). Swing: uniform over SWING_RANGE_M above the ground, seen
    through the same noise, so a frame below the ground costs its Gaussian tail. Read
    from a table (_mixture_table): the log of the normal CDF, element by element, was
    most of identify's CPU.
    """
    table = _mixture_table(float(sigma))
    u = (heights - ground) * np.float32(1.0 / sigma)
    position = (np.clip(u, -NLL_TABLE_SPAN_STDS, NLL_TABLE_SPAN_STDS) + np.float32(NLL_TABLE_SPAN_STDS)) * np.float32(
        1.0 / NLL_TABLE_STEP_STDS
    )
    index = np.minimum(position.astype(np.int32), len(table) - 2)
    low = table[index]
    below = np.minimum(u, np.float32(0.0))
    value = low + (position - index) * (table[index + 1] - low) + np.float32(0.5) * below * below
    return value.sum(axis=0, dtype=np.float64)


def nll_table(sigma_m: float) -> np.ndarray:
    """-log of the stance/swing mixture at heights 0, 1/TABLE_STEPS_PER_STD, ... noise stds
    above the ground."""
    u = np.arange(0.0, TABLE_SPAN_STDS + 0.5 / TABLE_STEPS_PER_STD, 1.0 / TABLE_STEPS_PER_STD)
    return height_nll(sigma_m * u[None, :], 0.0, sigma_m).astype(np.float32)


def fitted_ground(heights: np.ndarray) -> np.ndarray:
    """Per candidate, where its stance frames cluster: the median of its lowest fifth.

    A true leg stands in more than a fifth of the frames, so that median is the ground
    seen through the noise; refining it on a grid of +-2 noise stds changed no ranking
    (50 legs at camera noise) for 6x the cost.
    """
    low_count = max(1, int(heights.shape[0] * GROUND_FRACTION))
    return np.median(np.partition(heights, low_count - 1, axis=0)[:low_count], axis=0)
