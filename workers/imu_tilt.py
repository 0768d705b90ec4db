"""An IMU's tilt against the body, fitted on one code (schemas.world.ImuModel).

An IMU mounted a degree off reads every frame's roll and pitch a degree off, which tilts
every candidate's legs the same way: the true code's legs no longer meet one ground, and
at 1 deg that is enough to lose it (the probe of issue #26: 7 of 20 robots). The tilt is
two angles about the body's horizontal axes (and, with a declared drift, their change
over a trial), so for one code it is fitted cheaply: the code's pair score at the
corrected orientation plus the tilt's Gaussian prior, minimised by Nelder-Mead.
"""

from __future__ import annotations

import numpy as np
from morphid.schemas.morphology import RobotCode
from morphid.schemas.world import ImuModel
from morphid.workers.contact_scoring import height_nll, robot_heights
from morphid.workers.proprioceptive_search import body_heights
from scipy import optimize
from scipy.spatial.transform import Rotation

FIT_TOLERANCE_RAD = 1e-4


def untilted(z_rows: np.ndarray, tilt_rad: np.ndarray) -> np.ndarray:
    """z_rows (T, 4) of an IMU tilted by tilt_rad, (2,) constant or (4,) constant then its
    change over the trial, about the body's x and y, corrected to the body's."""
    tilt = np.asarray(tilt_rad, np.float64)
    ramp = np.linspace(0.0, 1.0, len(z_rows))[:, None]
    turn = np.zeros((len(z_rows), 3))
    turn[:, :2] = tilt[:2] + (ramp * tilt[2:4] if len(tilt) == 4 else 0.0)
    rows = np.einsum("ti,tji->tj", z_rows[:, :3].astype(np.float64), Rotation.from_rotvec(turn).as_matrix())
    return np.column_stack([rows, z_rows[:, 3]]).astype(np.float32)


def code_score(z_rows: list[np.ndarray], joints: list[np.ndarray], code: RobotCode, sigma_m: float) -> float:
    """The pair score of one code (proprioceptive_search.PairScorer's, untabulated)."""
    cost = 0.0
    for z, q in zip(z_rows, joints):
        heights = robot_heights(z, q, code).astype(np.float64)
        ground = np.minimum(heights.min(axis=1), body_heights(z))
        cost += float(height_nll((heights - ground[:, None]).T, 0.0, sigma_m).sum())
    return cost


def _spread(imu: ImuModel) -> np.ndarray:
    constant = np.full(2, imu.tilt_bias_std_rad)
    return np.concatenate([constant, np.full(2, imu.tilt_drift_rad)]) if imu.tilt_drift_rad > 0 else constant


def fit_tilt(
    z_rows: list[np.ndarray], joints: list[np.ndarray], code: RobotCode, sigma_m: float, imu: ImuModel
) -> tuple[np.ndarray, float]:
    """The tilt that best explains the recording as `code` under the IMU's declared
    spread, and its score: the code's pair score plus the tilt's prior."""
    spread = np.maximum(_spread(imu), 1e-9)

    def cost(tilt: np.ndarray) -> float:
        rows = [untilted(z, tilt) for z in z_rows]
        return code_score(rows, joints, code, sigma_m) + 0.5 * float(np.sum((tilt / spread) ** 2))

    start = np.zeros(len(spread))
    simplex = np.vstack([start, np.diag(spread)])
    fit = optimize.minimize(
        cost, start, method="Nelder-Mead", options={"initial_simplex": simplex, "xatol": FIT_TOLERANCE_RAD}
    )
    return fit.x, float(fit.fun)


def tilt_chi2(tilt_rad: np.ndarray, imu: ImuModel) -> float:
    """The fitted tilt in units of its declared spread, summed in squares."""
    return float(np.sum((tilt_rad / np.maximum(_spread(imu), 1e-9)) ** 2))
