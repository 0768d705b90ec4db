"""Is the camera's frame level? A test the consistency check asks of the answer.

A tracking camera whose frame is turned about a horizontal axis puts the ground on a
slope in the recording, which the world model does not cover. Fitted encoder offsets can
bend a robot's legs to follow a slope of a few degrees (a 3 deg tilt read like 1.5 deg
offsets on every joint, inside their declared spread), so the offsets' size alone lets
it through, and a wrong code certified that way (bench/identify.py --world). The test
fits the answer twice, its 12 offsets and the drift either way, once with the frame level
and once with a tilt of its own: a level frame explains a true recording as well as a
tilted one does, within what two more parameters buy by chance, while a tilted frame
pays many nats for being levelled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from morphid.schemas.morphology import LegCode, RobotCode
from morphid.workers.identify.encoder_offsets import TermPriors, with_shared_terms
from morphid.workers.identify.heights import Frames, base_rows, leg_height
from morphid.workers.identify.recording import Trial

TILT_STEP_RAD = 1e-3
TILT_PRIOR_STD_RAD = math.radians(10.0)  # wide: any way a camera could be mounted


@dataclass(frozen=True)
class TiltTest:
    nats: float  # the tilted fit's negative log-likelihood below the level one's
    tilt_rad: tuple[float, float]  # the fitted tilt about the frame's x and y


def tilt_columns(rows: list[np.ndarray], trials: list[Trial], leg: int, code: LegCode) -> np.ndarray:
    """(F, 2) derivatives of the heights of leg `leg` (0..3) as `code` by the frame turned
    about its x and y axes: the third row of Rx(a) Ry(b) is (-b, a, 1) to first order.
    rows: each trial's base_rows."""
    columns = []
    for (x_row, y_row, z_row), trial in zip(rows, trials):
        angles = trial.joint_positions[:, 3 * leg : 3 * leg + 3]
        turned = np.concatenate([z_row, z_row + TILT_STEP_RAD * y_row, z_row - TILT_STEP_RAD * x_row])
        level, about_x, about_y = leg_height(turned, np.tile(angles, (3, 1)), code).reshape(3, -1)
        columns.append(np.stack([about_x - level, about_y - level], axis=1) / TILT_STEP_RAD)
    return np.concatenate(columns).astype(np.float64)


def tilt_test(trials: list[Trial], code: RobotCode, priors: TermPriors) -> TiltTest:
    """The answer's four legs fitted level and tilted; trials on the joints' clock."""
    rows = [base_rows(t.base_position, t.base_orientation) for t in trials]
    frames = Frames([r[2] for r in rows], [t.joint_positions for t in trials])
    tilts = [tilt_columns(rows, trials, k, leg) for k, leg in enumerate(code.legs)]
    nats, tilt = with_shared_terms(frames, code, priors, tilts, np.full(2, 1.0 / TILT_PRIOR_STD_RAD**2))
    return TiltTest(nats, (float(tilt[0]), float(tilt[1])))
