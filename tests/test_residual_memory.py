"""The margin's charge for residuals that remember: nothing for white residuals (but by
chance), most of what a correlated series shows, less scatter the more frames there are."""

import numpy as np
import pytest
from morphid.workers.identify.residual_memory import BANDWIDTH_SUBSTEPS, variance_inflation

FRAMES = 161  # one trial of the spec's babble, sub-steps


def _ar1(rho: float, frames: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-variance residuals each of which keeps `rho` of the one before."""
    e = np.empty(frames)
    e[0] = rng.normal()
    for t in range(1, frames):
        e[t] = rho * e[t - 1] + np.sqrt(1.0 - rho**2) * rng.normal()
    return e


def test_white_residuals_are_charged_nothing_but_by_chance():
    rng = np.random.default_rng(0)
    charges = np.array([variance_inflation([rng.normal(size=FRAMES)]) for _ in range(400)])
    assert np.mean(charges > 1.0) < 0.05 and charges.max() < 1.25
    pooled = np.array([variance_inflation([rng.normal(size=FRAMES) for _ in range(3)]) for _ in range(400)])
    assert np.mean(pooled - 1.0) < np.mean(charges - 1.0)  # three trials' residuals scatter less than one's


@pytest.mark.parametrize("rho", [0.6, 0.8, 0.95])
def test_correlated_residuals_are_charged_most_of_what_the_window_shows(rho):
    rng = np.random.default_rng(1)
    charges = [variance_inflation([_ar1(rho, FRAMES, rng)]) for _ in range(50)]
    weights = 1.0 - np.arange(1, BANDWIDTH_SUBSTEPS + 1) / (BANDWIDTH_SUBSTEPS + 1)
    window = 1.0 + 2.0 * float(weights @ rho ** np.arange(1, BANDWIDTH_SUBSTEPS + 1))  # what the window can see
    assert 0.6 * window < np.median(charges) <= window


def test_a_slow_wander_is_charged_and_a_constant_or_short_series_is_not():
    t = np.arange(FRAMES)
    wander = 0.7 * np.sin(2 * np.pi * t / 32) + np.random.default_rng(2).normal(0.0, 0.6, FRAMES)
    assert variance_inflation([wander]) > 2.0
    assert variance_inflation([np.ones(FRAMES)]) == 1.0
    assert variance_inflation([np.sin(t[: 2 * BANDWIDTH_SUBSTEPS])]) == 1.0
    assert variance_inflation([]) == 1.0
