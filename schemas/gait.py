"""The sine gait's commanded targets (spec 3.2), computed to the same bits on every machine.

Shards of formats 2 and 3 stored each trial's gait parameters and rest posture (float32)
instead of its T x 12 commanded targets: the targets are this module's function of those
two, the generator commands exactly what it returns, and a reader of those shards
recomputes them bit for bit (format 4 stores them as well). That needs a function whose bits do not depend on
the CPU. np.sin gives no such promise (numpy picks SIMD kernels per machine and they are
not correctly rounded, so two machines can differ in the last bit), so the sine here is a
fixed polynomial evaluated with IEEE-754 double additions, multiplications and divisions
only, each of which is correctly rounded, hence identical, on every float64 machine
(x86-64, aarch64). Its distance from the true sine is below 1e-15.
"""

from __future__ import annotations

import math

import numpy as np
from morphid.schemas.constants import SUBSTEPS_PER_STEP

# Which gait parameter drives each of the 12 joints (leg-major, joints 1..3 per leg):
# amplitudes p0/p1 (joint 1), p6/p7 (joint 2), p8/p9 (joint 3) for legs 1 and 4 / 2 and 3,
# and the phase of leg j is p(j + 1).
AMPLITUDE_INDEX = np.array([0, 6, 8, 1, 7, 9, 1, 7, 9, 0, 6, 8])
PHASE_INDEX = np.repeat([2, 3, 4, 5], 3)
SUBSTEP_ANGLES = 2 * np.pi * np.arange(1, SUBSTEPS_PER_STEP + 1) / SUBSTEPS_PER_STEP  # rad, t = 1..16

# Taylor coefficients of sin x / x in x^2, highest first; on |x| <= pi/2 the first term
# left out, x^25 / 25!, is below 1e-20.
_SINE_COEFFICIENTS = tuple((-1) ** k / math.factorial(2 * k + 1) for k in reversed(range(12)))


def reproducible_sine(x: np.ndarray) -> np.ndarray:
    """sin(x) in float64, the same bits on every IEEE-754 machine; within 1e-15 of the
    true sine for |x| < 100 rad (a gait's angles stay within +-4 pi).

    The argument is reduced to [-pi, pi] by whole turns, folded onto [-pi/2, pi/2] by
    sin(pi - r) = sin(r), and the polynomial evaluated by Horner's rule.
    """
    x = np.asarray(x, dtype=np.float64)
    r = x - (2 * np.pi) * np.rint(x / (2 * np.pi))
    r = np.where(r > np.pi / 2, np.pi - r, np.where(r < -np.pi / 2, -np.pi - r, r))
    r2 = r * r
    p = np.full_like(r, _SINE_COEFFICIENTS[0])
    for coefficient in _SINE_COEFFICIENTS[1:]:
        p = p * r2 + coefficient
    return r * p


def cycle_targets(rest: np.ndarray, parameters: np.ndarray) -> np.ndarray:
    """(..., 16, 12) float64 normalised targets of gait cycles: clip(theta + A sin(2 pi t / 16 + phi), -1, 1).

    rest (..., 12) is the normalised rest posture theta, parameters (..., 10) one cycle's
    p0..p9; leading axes broadcast, and each value is the same whichever batch it is in.
    """
    rest = np.asarray(rest, dtype=np.float64)
    parameters = np.asarray(parameters, dtype=np.float64)
    amplitude = parameters[..., None, AMPLITUDE_INDEX]
    phase = parameters[..., None, PHASE_INDEX]
    angles = SUBSTEP_ANGLES[:, None] + phase
    return np.clip(rest[..., None, :] + amplitude * reproducible_sine(angles), -1.0, 1.0)


def trial_targets(rest: np.ndarray, parameters: np.ndarray) -> np.ndarray:
    """(..., steps * 16, 12) float32: the targets a trial commands and records, from its
    float32 rest posture (..., 12) and gait parameters (..., steps, 10)."""
    rest = np.asarray(rest, dtype=np.float32)
    parameters = np.asarray(parameters, dtype=np.float32)
    cycles = cycle_targets(rest[..., None, :], parameters)  # (..., steps, 16, 12)
    return cycles.reshape(*cycles.shape[:-3], -1, cycles.shape[-1]).astype(np.float32)
