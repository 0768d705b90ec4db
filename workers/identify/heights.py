"""Every candidate leg placed in the recording's frames: the heights of its lowest points.

A right leg (1 or 2) has 6 faces x 12^3 joint codes = 10,368 candidates, and its mirror leg
(4 or 3) follows from it. For every recorded frame, every candidate is placed in the frame
with the recorded base pose (or, without a position, the base at height 0) and that leg's
recorded joint angles, and the height of the lowest point of its collision shapes
(leg_shapes) is computed; only the third row of each transform is needed for that, so the
whole candidate grid is a few array products. One code's heights (leg_height,
robot_heights) are the grid's per-code twin, for checking an answer.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from morphid.schemas.constants import FACE_MIRROR, NUM_JOINT_CODES, RIGHT_FACES
from morphid.schemas.morphology import LegCode, RobotCode
from morphid.workers.body_mesh import body_mesh
from morphid.workers.identify.recording import Trial
from morphid.workers.kinematics import joint1_origin, leg_frames, mount_transform, twist_origin
from morphid.workers.leg_shapes import LEG_LINKS, LEG_SHAPES, lowest_height

CODE_SHAPE = (len(RIGHT_FACES), NUM_JOINT_CODES, NUM_JOINT_CODES, NUM_JOINT_CODES)  # a right leg's candidates
CANDIDATES_PER_LEG = len(RIGHT_FACES) * NUM_JOINT_CODES**3  # 10,368
FACE_OF = np.repeat(np.arange(len(RIGHT_FACES)), CANDIDATES_PER_LEG // len(RIGHT_FACES))  # each candidate's face
_MIRROR_CODE = (NUM_JOINT_CODES - np.arange(NUM_JOINT_CODES)) % NUM_JOINT_CODES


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


def level_rows(base_orientation: np.ndarray) -> np.ndarray:
    """(T, 4) third rows of the base's transform with the base at height 0, from
    quaternions x y z w: heights relative to the base."""
    return base_z_rows(np.zeros((len(base_orientation), 3)), base_orientation)


@functools.cache
def _body_vertices() -> np.ndarray:
    return np.asarray(body_mesh().vertices, np.float32)


def body_heights(z_rows: np.ndarray) -> np.ndarray:
    """(T,) height of the body's lowest vertex relative to the base."""
    return (z_rows[:, :3] @ _body_vertices().T).min(axis=1) + z_rows[:, 3]


def candidate_leg(index: int) -> LegCode:
    """A right leg's candidate by its flat index into CODE_SHAPE."""
    f, c1, c2, c3 = np.unravel_index(int(index), CODE_SHAPE)
    return LegCode(RIGHT_FACES[f], int(c1), int(c2), int(c3))


def code_legs(code: RobotCode) -> tuple[int, int]:
    """A code's candidate indices of legs 1 and 2 (candidate_leg's inverse)."""
    leg1, leg2 = (
        int(np.ravel_multi_index((RIGHT_FACES.index(leg.face), *leg.joints), CODE_SHAPE)) for leg in code.legs[:2]
    )
    return leg1, leg2


@dataclass(frozen=True)
class Frames:
    """A recording's trials as heights read them: per trial, the base transform's third
    rows (T, 4) and the joint angles (T, 12). With the camera's pose the rows place the
    base in the world; without a position (Frames.relative) at height 0, so every height
    is relative to the base."""

    z_rows: list[np.ndarray]
    joints: list[np.ndarray]

    @classmethod
    def placed(cls, trials: list[Trial]) -> Frames:
        """In the recording's world, from its base positions and orientations."""
        return cls(
            [base_z_rows(t.base_position, t.base_orientation) for t in trials], [t.joint_positions for t in trials]
        )

    @classmethod
    def relative(cls, trials: list[Trial]) -> Frames:
        """Relative to the base, from the orientations alone (yaw moves nothing vertically)."""
        return cls(
            [level_rows(t.base_orientation) for t in trials],
            [np.asarray(t.joint_positions, np.float32) for t in trials],
        )

    def strided(self, stride: int) -> Frames:
        """Every stride-th frame of each trial."""
        return Frames([z[::stride] for z in self.z_rows], [q[::stride] for q in self.joints])

    def with_rows(self, z_rows: list[np.ndarray]) -> Frames:
        """The same angles under other base rows (an orientation corrected, say)."""
        return Frames(z_rows, self.joints)

    @property
    def count(self) -> int:
        """Frames over every trial."""
        return sum(len(z) for z in self.z_rows)
