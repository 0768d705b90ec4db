"""The IMU's mount tilt against the body: scanned for, and fitted on one code (schemas.world.ImuModel).

An IMU mounted a degree off reads every frame's roll and pitch a degree off, which tilts
every candidate's legs the same way: the true code's legs no longer meet one ground, and
at 1 deg that is enough to lose it (the probe of issue #26: 7 of 20 robots). The tilt is
two angles about the body's horizontal axes (and, with a declared drift, their change
over a trial), so for one code it is fitted cheaply: the code's pair score at the
corrected orientation plus the tilt's Gaussian prior, minimised by Nelder-Mead.

Which code is the robot depends on the tilt, and a wrong code fits a tilt of its own: fitted
from the answer at the measured orientation, the tilt stays that wrong code's (bench/identify.py
--no-position: 0.69 of robots exact at 1 deg). So the tilt is scanned first: a grid over its
declared spread (TiltSecant, tilt_grid), a short pair search at each point, and only then
the fit, on the codes the best points found. The search finds the true code from within
about 0.5 deg of its tilt (12 of 12 robots at 0.25 deg off, 11 at 0.5, 10 at 0.75), so
the grid's points are TILT_SCAN_STEP_RAD apart, and an answer is only vouched for at a
tilt the scan came that near (within_scan).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from morphid.schemas.morphology import RobotCode
from morphid.schemas.world import ImuModel
from morphid.workers.identify.heights import Frames, body_heights, robot_heights
from morphid.workers.identify.imu_pair_search import PairScorer, scaled_heights
from morphid.workers.identify.likelihood import height_nll
from scipy import optimize
from scipy.spatial.transform import Rotation

FIT_TOLERANCE_RAD = 5e-4  # a fit stops once its simplex is this small ...
FIT_TOLERANCE_NATS = 0.01  # ... and its scores this close
TILT_SCAN_STEP_RAD = math.radians(1.0)  # between the scan's grid points: at most 0.71 deg from any tilt
TILT_SCAN_RADIUS_STDS = 2.2  # the scan's reach, in declared spreads: 91% of a 2-d Gaussian tilt
SCAN_CAPTURE_RAD = math.radians(0.5)  # the search finds the true code from within about this of its tilt
MAX_SCAN_POINTS = 25  # a wider declared spread spaces the grid further apart instead
SECANT_STEP_RAD = math.radians(1.0)  # the tilt about each axis the heights' slopes are taken over
POLISH_SIMPLEX = 0.1  # the exact fit's first simplex, in declared spreads: the secant fit is that close


def _frame_tilts(tilt_rad: np.ndarray, frames: int) -> np.ndarray:
    """(T, 2) each frame's tilt: the constant, plus its change over the trial where given."""
    ramp = np.linspace(0.0, 1.0, frames)[:, None]
    return tilt_rad[:2] + ramp * (tilt_rad[2:4] if len(tilt_rad) == 4 else np.zeros(2))


def untilted(z_rows: np.ndarray, tilt_rad: np.ndarray) -> np.ndarray:
    """z_rows (T, 4) of an IMU tilted by tilt_rad, (2,) constant or (4,) constant then its
    change over the trial, about the body's x and y, corrected to the body's."""
    turn = np.zeros((len(z_rows), 3))
    turn[:, :2] = _frame_tilts(np.asarray(tilt_rad, np.float64), len(z_rows))
    rows = np.einsum("ti,tji->tj", z_rows[:, :3].astype(np.float64), Rotation.from_rotvec(turn).as_matrix())
    return np.column_stack([rows, z_rows[:, 3]]).astype(np.float32)


def untilted_frames(frames: Frames, tilt_rad: np.ndarray) -> Frames:
    """The frames of an IMU tilted by tilt_rad (untilted's), corrected to the body's."""
    return frames.with_rows([untilted(z, tilt_rad) for z in frames.z_rows])


Heights = tuple[list[np.ndarray], np.ndarray]  # each side's (2, T, 10,368) and the body's (T,), table steps


@dataclass(frozen=True)
class TiltSecant:
    """Every candidate's heights at any small IMU tilt, without their kinematics again: the
    heights at the measured orientation plus the tilt times their slopes, taken as secants
    over SECANT_STEP_RAD about each body axis (a height is linear in the z-row but for
    which point of a link is lowest). Three scorers' kinematics serve the whole scan; each
    of its points then costs a few array passes."""

    level: Heights
    slopes: list[Heights]  # per body axis, table steps per rad
    sigma_m: float

    @classmethod
    def measured(cls, frames: Frames, sigma_m: float) -> TiltSecant:
        """The secants of the frames (relative to the base), trials concatenated."""
        level = scaled_heights(frames, sigma_m)
        slopes = []
        for axis in np.eye(2):
            heights, body = scaled_heights(untilted_frames(frames, SECANT_STEP_RAD * axis), sigma_m)
            step = np.float32(SECANT_STEP_RAD)
            slopes.append(([(a - b) / step for a, b in zip(heights, level[0])], (body - level[1]) / step))
        return cls(level, slopes, sigma_m)

    def at(self, tilt_rad: np.ndarray) -> PairScorer:
        """The scorer of the recording corrected by a constant tilt (2,), in rad."""
        (heights, body), ((hx, bx), (hy, by)) = self.level, self.slopes
        tx, ty = (np.float32(t) for t in tilt_rad[:2])
        tilted = [h + tx * x + ty * y for h, x, y in zip(heights, hx, hy)]
        return PairScorer(tilted, body + tx * bx + ty * by, self.sigma_m)

    def level_scorer(self, sigma_m: float) -> PairScorer:
        """The scorer of the recording as measured, at a wider height noise sigma_m."""
        heights, body = self.level
        scale = np.float32(self.sigma_m / sigma_m)
        return PairScorer([h * scale for h in heights], body * scale, sigma_m)


def tilt_grid(imu: ImuModel) -> list[np.ndarray]:
    """The scan's constant tilts (2,): a square grid inside TILT_SCAN_RADIUS_STDS declared
    spreads, TILT_SCAN_STEP_RAD apart, or further where that would be more than
    MAX_SCAN_POINTS points."""
    radius = TILT_SCAN_RADIUS_STDS * imu.tilt_bias_std_rad
    step = max(TILT_SCAN_STEP_RAD, 2 * radius / math.sqrt(MAX_SCAN_POINTS))
    reach = int(radius // step)
    points = (step * np.array((a, b)) for a in range(-reach, reach + 1) for b in range(-reach, reach + 1))
    return [p for p in points if p @ p <= radius**2 + 1e-12]


def within_scan(tilt_rad: np.ndarray, imu: ImuModel) -> bool:
    """Whether a fitted tilt (its constant part) lies where the scan searched: within its
    reach, TILT_SCAN_RADIUS_STDS declared spreads, and the SCAN_CAPTURE_RAD beyond it that
    the search finds the true code from. The scan's codes are the certificate's rivals, so
    past that no rival was looked for near the answer's tilt: a wrong code that had
    absorbed a tilt of 3.5 spreads was certified there at 72 nats (bench/identify.py
    --no-position, seed 2718281828), its tilt's chi^2 inside every check the answer met."""
    reach = TILT_SCAN_RADIUS_STDS * imu.tilt_bias_std_rad + SCAN_CAPTURE_RAD
    return math.hypot(float(tilt_rad[0]), float(tilt_rad[1])) <= reach


def tilt_prior_nats(tilt_rad: np.ndarray, imu: ImuModel) -> float:
    """-log of the tilt's declared Gaussian prior, up to a constant."""
    return 0.5 * tilt_chi2(tilt_rad, imu)


def _code_heights(z_rows: np.ndarray, joints: np.ndarray, code: RobotCode) -> np.ndarray:
    """(T, 5) heights of one code's four legs and its body relative to the base."""
    return np.column_stack([robot_heights(z_rows, joints, code), body_heights(z_rows)]).astype(np.float64)


def _score_heights(heights: np.ndarray, sigma_m: float) -> float:
    """The pair score of (T, 5) heights: the legs' above the lowest of legs and body."""
    ground = heights.min(axis=1)
    return float(height_nll((heights[:, :4] - ground[:, None]).T, 0.0, sigma_m).sum())


def code_score(frames: Frames, code: RobotCode, sigma_m: float) -> float:
    """The pair score of one code (imu_pair_search.PairScorer's, untabulated)."""
    return sum(_score_heights(_code_heights(z, q, code), sigma_m) for z, q in zip(frames.z_rows, frames.joints))


def _spread(imu: ImuModel) -> np.ndarray:
    constant = np.full(2, imu.tilt_bias_std_rad)
    return np.concatenate([constant, np.full(2, imu.tilt_drift_rad)]) if imu.tilt_drift_rad > 0 else constant


def fit_tilt(
    frames: Frames,
    code: RobotCode,
    sigma_m: float,
    imu: ImuModel,
    start_rad: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """The tilt that best explains the recording as `code` under the IMU's declared
    spread, and its score: the code's pair score plus the tilt's prior. The fit starts
    from `start_rad` (a constant tilt, (2,); default level): where the scan found the code.
    It runs on the code's heights taken from secants (TiltSecant's, for one code: three
    kinematics passes instead of one an evaluation), then is polished, and scored, on the
    exact heights from a simplex POLISH_SIMPLEX of the spread across."""
    near = secant_tilt(frames, code, sigma_m, imu, start_rad)
    polish = POLISH_SIMPLEX * np.maximum(_spread(imu), 1e-9)
    fit = _nelder_mead(lambda tilt: tilted_score(frames, code, sigma_m, imu, tilt), near, polish)
    return fit.x, float(fit.fun)


def tilted_score(frames: Frames, code: RobotCode, sigma_m: float, imu: ImuModel, tilt_rad: np.ndarray) -> float:
    """The code's pair score with the recording corrected by tilt_rad, plus the tilt's prior."""
    return code_score(untilted_frames(frames, tilt_rad), code, sigma_m) + tilt_prior_nats(tilt_rad, imu)


def secant_tilt(
    frames: Frames, code: RobotCode, sigma_m: float, imu: ImuModel, start_rad: np.ndarray | None = None
) -> np.ndarray:
    """fit_tilt's first stage: the tilt that minimises the code's score on heights taken
    from secants (three kinematics passes), from start_rad (default level)."""
    spread = np.maximum(_spread(imu), 1e-9)
    level = [_code_heights(z, q, code) for z, q in zip(frames.z_rows, frames.joints)]
    slopes = [
        [(_code_heights(untilted(z, SECANT_STEP_RAD * axis), q, code) - h) / SECANT_STEP_RAD for axis in np.eye(2)]
        for z, q, h in zip(frames.z_rows, frames.joints, level)
    ]

    def secant_cost(tilt: np.ndarray) -> float:
        cost = tilt_prior_nats(tilt, imu)
        for h, (sx, sy) in zip(level, slopes):
            turn = _frame_tilts(tilt, len(h))
            cost += _score_heights(h + turn[:, :1] * sx + turn[:, 1:] * sy, sigma_m)
        return cost

    start = np.zeros(len(spread))
    if start_rad is not None:
        start[:2] = start_rad[:2]
    return _nelder_mead(secant_cost, start, spread).x


def _nelder_mead(cost, start: np.ndarray, size: np.ndarray) -> optimize.OptimizeResult:
    simplex = np.vstack([start, start + np.diag(size)])
    return optimize.minimize(
        cost,
        start,
        method="Nelder-Mead",
        options={"initial_simplex": simplex, "xatol": FIT_TOLERANCE_RAD, "fatol": FIT_TOLERANCE_NATS},
    )


def tilt_chi2(tilt_rad: np.ndarray, imu: ImuModel) -> float:
    """The tilt in units of its declared spread, summed in squares: its constant part
    alone where tilt_rad is (2,)."""
    spread = _spread(imu)[: len(tilt_rad)]
    return float(np.sum((np.asarray(tilt_rad) / np.maximum(spread, 1e-9)) ** 2))
