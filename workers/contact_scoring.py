"""The identifier's kinematic stage: how well each candidate leg meets the ground.

A right leg (1 or 2) has 6 faces x 12^3 joint codes = 10,368 candidates, and its mirror leg
(4 or 3) follows from it. For every recorded frame, every candidate is placed in the world
with the recorded base pose and that leg's recorded joint angles, and the height of the
lowest point of its collision shapes (leg_shapes) is computed; only the third row of each
transform is needed for that, so the whole candidate grid is a few array products.

A true leg stands on the ground in part of the frames and never goes through it; a wrong
one floats or sinks. The score is a noise-aware likelihood of the heights: each frame is a
stance frame (height at the ground, Gaussian with the height noise) or a swing frame
(anywhere above it), so extreme frames of noisy data cost no more than the noise explains.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from morphid.schemas.constants import FACE_MIRROR, NUM_JOINT_CODES, RIGHT_FACES
from morphid.schemas.morphology import LegCode, RobotCode
from morphid.schemas.noise import NoiseModel
from morphid.workers.kinematics import joint1_origin, leg_frames, mount_transform, twist_origin
from morphid.workers.leg_shapes import LEG_LINKS, LEG_SHAPES, lowest_height
from morphid.workers.replay import Trial
from scipy import special

CODE_SHAPE = (len(RIGHT_FACES), NUM_JOINT_CODES, NUM_JOINT_CODES, NUM_JOINT_CODES)  # a right leg's candidates
CANDIDATES_PER_LEG = len(RIGHT_FACES) * NUM_JOINT_CODES**3  # 10,368
HEIGHT_FLOOR_M = 0.002  # contact penetration and float32 storage: the spread of a true stance
ORIENTATION_LEVER_M = 0.3  # distance from the body centre at which a tilt error moves a foot
JOINT_LEVER_M = 0.2  # distance from a joint at which its angle error moves the foot
SWING_RANGE_M = 0.15  # heights a leg in the air spreads over
STANCE_WEIGHT = 0.5  # prior share of frames a leg stands
NLL_TABLE_SPAN_STDS = 40.0  # the mixture's table covers heights this many noise stds either side of the ground
NLL_TABLE_STEP_STDS = 1 / 128
GROUND_FRACTION = 0.2  # an unknown ground is the median of a candidate's lowest fifth of frames
_MIRROR_CODE = (NUM_JOINT_CODES - np.arange(NUM_JOINT_CODES)) % NUM_JOINT_CODES


@dataclass(frozen=True)
class LegScores:
    """Negative log-likelihood per candidate (lower is better), indexed [face, c1, c2, c3]
    with faces in RIGHT_FACES order, and the ground height each candidate was scored at."""

    nll: np.ndarray  # (6, 12, 12, 12)
    ground_m: np.ndarray  # (6, 12, 12, 12)


def base_rows(base_position: np.ndarray, base_orientation: np.ndarray) -> np.ndarray:
    """(3, T, 4) the three rows of the base's world transform from positions (T, 3) and
    quaternions (T, 4) x y z w."""
    q = np.asarray(base_orientation, np.float64)
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    p = np.asarray(base_position)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y), p[..., 0]],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x), p[..., 1]],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y), p[..., 2]],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows]).astype(np.float32)


def base_z_rows(base_position: np.ndarray, base_orientation: np.ndarray) -> np.ndarray:
    """(T, 4) third rows of the base's world transform: all a height needs."""
    return base_rows(base_position, base_orientation)[2]


@functools.cache
def _mount_transforms(faces: tuple[int, ...]) -> np.ndarray:
    """(F, 12, 4, 4) body -> mount for each face and c1, followed by joint 1's origin."""
    j1 = joint1_origin()
    return np.array([[mount_transform(f, c1) @ j1 for c1 in range(NUM_JOINT_CODES)] for f in faces], np.float32)


Rows = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # third-row entries, one array each


def _turn(rows: Rows, angle: np.ndarray) -> Rows:
    """rows @ Rz(angle): a revolute joint's rotation."""
    c, s = np.cos(angle), np.sin(angle)
    r0, r1, r2, r3 = rows
    return (r0 * c + r1 * s, r1 * c - r0 * s, r2, r3)


def _twist(rows: Rows) -> Rows:
    """rows @ twist_origin(k) for every code k, on a new last axis: one module length
    along x, then the twist about x."""
    r0, r1, r2, r3 = (r[..., None] for r in rows)
    origin = np.array([twist_origin(k) for k in range(NUM_JOINT_CODES)], np.float32)
    cos, sin, length = origin[:, 1, 1], origin[:, 2, 1], origin[0, 0, 3]
    return (
        np.broadcast_to(r0, (*r1.shape[:-1], NUM_JOINT_CODES)),
        r1 * cos + r2 * sin,
        r2 * cos - r1 * sin,
        r0 * length + r3,
    )


def _lowest(rows: Rows, link: str) -> np.ndarray:
    shapes = LEG_SHAPES[link]
    low = lowest_height(rows, shapes[0])
    for shape in shapes[1:]:
        np.minimum(low, lowest_height(rows, shape), out=low)
    return low


def leg_heights(z_rows: np.ndarray, angles: np.ndarray, faces: tuple[int, ...]) -> np.ndarray:
    """(T, F, 12, 12, 12) height of the leg's lowest point for every face and code.

    z_rows (T, 4) from base_z_rows; angles (T, 3) the leg's joint angles in rad.
    """
    angles = np.asarray(angles, np.float32)
    per_frame = [angles[(slice(None),) + (None,) * (2 + k) + (k,)] for k in range(3)]  # (T, 1, ...)
    mount = np.einsum("ti,fcij->jtfc", z_rows, _mount_transforms(faces))
    module1 = _turn(tuple(mount), per_frame[0])
    low = np.minimum(_lowest(tuple(mount), "mount"), _lowest(module1, "module1"))
    module2 = _turn(_twist(module1), per_frame[1])
    low = np.minimum(low[..., None], _lowest(module2, "module2"))
    link = _turn(_twist(module2), per_frame[2])
    return np.minimum(low[..., None], _lowest(link, "link"))


def height_noise_m(noise: NoiseModel, encoder_offset_std_rad: float = 0.0) -> float:
    """Standard deviation of a leg point's recorded height, floor included; constant
    encoder offsets, counted as if they were per-frame noise of the same size, widen it."""
    return math.sqrt(
        HEIGHT_FLOOR_M**2
        + noise.position_std_m**2
        + (ORIENTATION_LEVER_M * noise.orientation_std_rad) ** 2
        + 3 * JOINT_LEVER_M**2 * (noise.joint_std_rad**2 + encoder_offset_std_rad**2)
    )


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


def fitted_ground(heights: np.ndarray) -> np.ndarray:
    """Per candidate, where its stance frames cluster: the median of its lowest fifth.

    A true leg stands in more than a fifth of the frames, so that median is the ground
    seen through the noise; refining it on a grid of +-2 noise stds changed no ranking
    (50 legs at camera noise) for 6x the cost.
    """
    low_count = max(1, int(heights.shape[0] * GROUND_FRACTION))
    return np.median(np.partition(heights, low_count - 1, axis=0)[:low_count], axis=0)


def score_heights(heights: np.ndarray, sigma: float, ground_m: float | None) -> LegScores:
    """Scores of (T, ...) heights against a known ground, or one fitted per candidate."""
    ground = np.full(heights.shape[1:], ground_m, np.float32) if ground_m is not None else fitted_ground(heights)
    return LegScores(height_nll(heights, ground, sigma), ground)


def mirrored_faces() -> tuple[int, ...]:
    return tuple(FACE_MIRROR[f] for f in RIGHT_FACES)


def right_leg_heights(z_rows: np.ndarray, joints: np.ndarray, leg: int) -> np.ndarray:
    """(2, T, 6, 12, 12, 12) heights of right leg `leg` (0: leg 1, 1: leg 2) and of its
    mirror leg (4 or 3), both indexed by the right leg's candidate code."""
    mirror = 3 - leg  # leg 1 -> leg 4 (index 3), leg 2 -> leg 3 (index 2)
    own = leg_heights(z_rows, joints[:, 3 * leg : 3 * leg + 3], RIGHT_FACES)
    other = leg_heights(z_rows, joints[:, 3 * mirror : 3 * mirror + 3], mirrored_faces())
    m = _MIRROR_CODE
    return np.stack([own, other[:, :, m][:, :, :, m][:, :, :, :, m]])


def leg_height(z_rows: np.ndarray, angles: np.ndarray, leg: LegCode) -> np.ndarray:
    """(T,) height of one leg's lowest point for one code: the per-code twin of
    leg_heights' grid, for checking an answer and aligning clocks on it. angles (T, 3)."""
    frames = leg_frames(leg, angles)[:, :3]  # module 1, module 2, link
    mount = mount_transform(leg.face, leg.c1) @ joint1_origin()
    link_frames = np.concatenate([np.broadcast_to(mount, (len(z_rows), 1, 4, 4)), frames], axis=1)
    rows = np.einsum("ti,tlij->ltj", np.asarray(z_rows, np.float64), link_frames).astype(np.float32)
    return np.min(
        [lowest_height(tuple(rows[i].T), shape) for i, link in enumerate(LEG_LINKS) for shape in LEG_SHAPES[link]],
        axis=0,
    )


def robot_heights(z_rows: np.ndarray, joints: np.ndarray, code: RobotCode) -> np.ndarray:
    """(T, 4) height of each leg's lowest point, legs in code order."""
    return np.stack([leg_height(z_rows, joints[:, 3 * k : 3 * k + 3], leg) for k, leg in enumerate(code.legs)], axis=1)


def right_leg_height(z_rows: np.ndarray, joints: np.ndarray, leg: int, code: LegCode) -> np.ndarray:
    """(2, T) heights of right leg `leg` (0 or 1) with `code` and of its mirror leg: the
    per-code twin of right_leg_heights."""
    mirror = 3 - leg
    return np.stack(
        [
            leg_height(z_rows, joints[:, 3 * leg : 3 * leg + 3], code),
            leg_height(z_rows, joints[:, 3 * mirror : 3 * mirror + 3], code.mirrored()),
        ]
    )


def leg_scores(trials: list[Trial], sigma_m: float, ground_m: float | None) -> tuple[LegScores, LegScores]:
    """The kinematic stage for legs 1 and 2, each pooled with its mirror and every trial."""
    z_rows = [base_z_rows(t.base_position, t.base_orientation) for t in trials]
    scores = []
    for leg in (0, 1):
        heights = np.concatenate(
            [right_leg_heights(z, t.joint_positions, leg).reshape(-1, *CODE_SHAPE) for z, t in zip(z_rows, trials)]
        )
        scores.append(score_heights(heights, sigma_m, ground_m))
    return scores[0], scores[1]
