"""How much the answer's residuals remember from one frame to the next, and what that costs its margin.

Every nat of a margin is a sum over frames that counts each frame as a fresh draw of the
declared noise. Residuals that wander slowly (a tracker that smooths its pose, a bias
that drifts, a bump under a foot, a clock that steps) are not fresh draws: n frames
whose errors are correlated carry the evidence of fewer, and a sum of per-frame
log-likelihoods over them overstates the evidence by the ratio of the residuals'
long-run variance to their variance (the magnitude adjustment of an independence
likelihood for dependent data: Chandler and Bate 2007, Varin et al. 2011). The noise
scale does the same for a recording noisier than declared; this is its time-domain half,
and it is a construction rather than a limit: whatever made the residuals remember, the
margin is divided by how much they do.

The ratio is Bartlett's estimate over a few sub-steps, pooled over trials. A white
recording's estimate scatters about 1, so only what lies beyond CHANCE_STDS of that
scatter counts: a white recording is charged nothing in all but ~2% of cases, and a
correlated one is charged at least most of what it shows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

BANDWIDTH_SUBSTEPS = 5  # lags of the Bartlett window: 0.625 s, the time a wandering residual is followed over
CHANCE_STDS = 2.0  # a white recording's estimate stays within this many of its own standard errors of 1


def variance_inflation(series: Sequence[np.ndarray], bandwidth: int = BANDWIDTH_SUBSTEPS) -> float:
    """The factor (>= 1) by which frame-by-frame nats overstate the evidence of residual
    `series` (one per trial, in time order, one value a frame). A series too short for the
    window says nothing and is left out."""
    demeaned = [s - s.mean() for s in (np.asarray(s, dtype=np.float64) for s in series) if len(s) > 2 * bandwidth]
    frames = sum(len(s) for s in demeaned)
    power = sum(float(s @ s) for s in demeaned)
    if frames == 0 or power == 0.0:
        return 1.0
    lags = np.arange(1, bandwidth + 1)
    correlation = np.array([sum(float(s[:-k] @ s[k:]) for s in demeaned) for k in lags]) / power
    weights = 1.0 - lags / (bandwidth + 1)
    estimate = 1.0 + 2.0 * float(weights @ correlation)
    white_std = 2.0 * math.sqrt(float(weights @ weights) / frames)  # the estimate's scatter were the series white
    return max(1.0, estimate - CHANCE_STDS * white_std)
