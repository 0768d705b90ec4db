"""The model input of spec 4: 30 numbers per sub-step, computed from one recorded trial.

One pure numpy function serves every room (the trainer, the predict service, the
identifier), so a model always sees the features it was trained on. The per-sub-step
changes it feeds are invariant to where the robot stands and which way it faces. The
rotation maths they use lives in schemas.rotations.
"""

from __future__ import annotations

import numpy as np
from morphid.schemas.constants import NUM_FEATURES, NUM_JOINTS, NUM_LEGS
from morphid.schemas.finite import as_finite
from morphid.schemas.rotations import EULER_DIM, POSITION_DIM, QUATERNION_DIM, euler_from_quaternion, wrap_angle

# The 12 joints in the order of every 12-vector in morphid (leg-major, joints 1..3).
JOINT_NAMES: tuple[str, ...] = tuple(
    f"leg{k}_joint{i}" for k in range(1, NUM_LEGS + 1) for i in range(1, NUM_JOINTS // NUM_LEGS + 1)
)
FEATURE_NAMES: tuple[str, ...] = (
    *(f"target_{j}" for j in JOINT_NAMES),
    "dx_heading",
    "dy_heading",
    "dz",
    "droll",
    "dpitch",
    "dyaw",
    *(f"position_{j}" for j in JOINT_NAMES),
)
XYZ_COLUMNS = tuple(range(NUM_JOINTS, NUM_JOINTS + POSITION_DIM))  # dropped by OM-rm_xyz
if len(FEATURE_NAMES) != NUM_FEATURES:  # the layout below must add up to the spec's count
    raise AssertionError(f"{len(FEATURE_NAMES)} feature names for {NUM_FEATURES} features")


def trial_features(
    targets: np.ndarray,
    base_position: np.ndarray,
    base_orientation: np.ndarray,
    joint_positions: np.ndarray,
) -> np.ndarray:
    """Features (..., T, 30) float32 of trials recorded with a quaternion orientation.

    targets (..., T, 12) are the commanded normalised targets of sub-steps 1..T; the other
    arrays have T+1 rows, row 0 the state at the start of the trial and row t the state
    after sub-step t: base_position (..., T+1, 3) m, base_orientation (..., T+1, 4)
    quaternion x y z w, joint_positions (..., T+1, 12) rad.
    """
    batch, steps = _trial_shape(targets)
    _check_shape("base_orientation", base_orientation, (*batch, steps + 1, QUATERNION_DIM))
    orientation = as_finite("base_orientation", base_orientation)
    return trial_features_from_euler(targets, base_position, euler_from_quaternion(orientation), joint_positions)


def trial_features_from_euler(
    targets: np.ndarray,
    base_position: np.ndarray,
    base_euler: np.ndarray,
    joint_positions: np.ndarray,
) -> np.ndarray:
    """As `trial_features`, with the orientation given as roll, pitch, yaw (..., T+1, 3).

    This is the one implementation; the quaternion form converts and calls it.
    """
    batch, steps = _trial_shape(targets)
    rows = (*batch, steps + 1)
    _check_shape("base_position", base_position, (*rows, POSITION_DIM))
    _check_shape("base_euler", base_euler, (*rows, EULER_DIM))
    _check_shape("joint_positions", joint_positions, (*rows, NUM_JOINTS))
    targets = as_finite("targets", targets)
    position = as_finite("base_position", base_position)
    euler = as_finite("base_euler", base_euler)
    joints = as_finite("joint_positions", joint_positions)

    dx, dy, dz = np.moveaxis(np.diff(position, axis=-2), -1, 0)
    heading = euler[..., :-1, 2]  # yaw before the sub-step
    cos, sin = np.cos(heading), np.sin(heading)
    displacement = np.stack([cos * dx + sin * dy, -sin * dx + cos * dy, dz], axis=-1)
    turn = wrap_angle(np.diff(euler, axis=-2))
    columns = [targets, displacement, turn, joints[..., 1:, :]]
    return np.concatenate(columns, axis=-1).astype(np.float32)


def _trial_shape(targets: np.ndarray) -> tuple[tuple[int, ...], int]:
    """(batch dims, T) from the targets array, which fixes the shape of all the others."""
    shape = np.shape(targets)
    if len(shape) < 2 or shape[-1] != NUM_JOINTS or shape[-2] < 1:
        raise ValueError(f"targets must have shape (..., T, {NUM_JOINTS}) with T >= 1, got {shape}")
    return tuple(shape[:-2]), shape[-2]


def _check_shape(name: str, array: np.ndarray, expected: tuple[int, ...]) -> None:
    if np.shape(array) != expected:
        raise ValueError(
            f"{name} must have shape {expected} (batch dims and T+1 rows taken from targets), got {np.shape(array)}"
        )


# --- Model inputs: the spec's 30 features, then the base's absolute pose ---------------------
# The spec's features are changes, blind to how the body sits; a robot's height and tilt
# at rest and in stance are set by its legs' geometry. Every model reads INPUT_NAMES and
# keeps its own columns (OM the spec's 30, OM-pose all of them).
POSE_NAMES: tuple[str, ...] = ("base_z", "roll", "pitch")
INPUT_NAMES: tuple[str, ...] = FEATURE_NAMES + POSE_NAMES
NUM_INPUTS = len(INPUT_NAMES)
POSE_COLUMNS = tuple(range(NUM_FEATURES, NUM_INPUTS))


def trial_inputs_from_euler(
    targets: np.ndarray, base_position: np.ndarray, base_euler: np.ndarray, joint_positions: np.ndarray
) -> np.ndarray:
    """Model inputs (..., T, 33) float32: trial_features_from_euler, then base z, roll and
    pitch after each sub-step (m, rad; the ground at z = 0)."""
    features = trial_features_from_euler(targets, base_position, base_euler, joint_positions)
    pose = np.concatenate([np.asarray(base_position)[..., 1:, 2:3], np.asarray(base_euler)[..., 1:, :2]], axis=-1)
    return np.concatenate([features, pose.astype(np.float32)], axis=-1)


def trial_inputs(
    targets: np.ndarray, base_position: np.ndarray, base_orientation: np.ndarray, joint_positions: np.ndarray
) -> np.ndarray:
    """As trial_inputs_from_euler, with the orientation as quaternions x y z w."""
    _, steps = _trial_shape(targets)
    _check_shape("base_orientation", base_orientation, (*np.shape(targets)[:-2], steps + 1, QUATERNION_DIM))
    return trial_inputs_from_euler(targets, base_position, euler_from_quaternion(base_orientation), joint_positions)


def widen_features(features: np.ndarray) -> np.ndarray:
    """Feature windows (..., T, 30) as model inputs with unknown (zero) pose columns, for
    models that do not read them."""
    pose = np.zeros((*np.shape(features)[:-1], len(POSE_COLUMNS)), np.float32)
    return np.concatenate([np.asarray(features, np.float32), pose], axis=-1)


# --- The family's mirror symmetry -------------------------------------------------------------
# Legs 4 and 3 mirror legs 1 and 2 in x (spec 1), at equal joint angles (spec 2.1). Seen in
# a mirror x -> -x, a robot is therefore itself with legs 1 <-> 4 and 2 <-> 3 swapped: its
# code is unchanged, x flips, and so do pitch and yaw (R -> M R M with M = diag(-1, 1, 1)
# keeps rotations about x, reverses those about y and z). A mirrored recording is a valid
# recording of the same robot: free training data.
_JOINTS_PER_LEG = NUM_JOINTS // NUM_LEGS


def _joints_of_legs(legs: tuple[int, ...]) -> np.ndarray:
    """The 12-vector order that puts leg legs[k]'s joints in leg k's place (legs 0-based)."""
    return np.concatenate([np.arange(_JOINTS_PER_LEG * leg, _JOINTS_PER_LEG * (leg + 1)) for leg in legs])


def _input_permutation(joints: np.ndarray) -> np.ndarray:
    """The model-input column order that reorders the targets' and the joint positions'
    12 columns by `joints` and keeps the base's motion and pose columns."""
    positions = FEATURE_NAMES.index("position_leg1_joint1")
    base = np.arange(NUM_JOINTS, positions)
    return np.concatenate([joints, base, positions + joints, np.array(POSE_COLUMNS)])


_LEG_SWAP = _joints_of_legs(tuple(reversed(range(NUM_LEGS))))
MIRROR_PERMUTATION = _input_permutation(_LEG_SWAP)
MIRROR_SIGN = np.ones(NUM_INPUTS, np.float32)
MIRROR_SIGN[[FEATURE_NAMES.index(n) for n in ("dx_heading", "dpitch", "dyaw")] + [INPUT_NAMES.index("pitch")]] = -1.0


# --- Renaming the right-side legs ---------------------------------------------------------------
# Legs 1 and 2 are only names: the robot with legs 1 and 2 (and so 4 and 3) swapped is the
# same body, whose code has the two right-side groups exchanged (a different family member
# unless they are equal). Its recording is this one with the leg channels renamed; only
# the gait it was babbled with lies outside the spec's per-leg ranges.
LEG_RENAME_PERMUTATION = _input_permutation(_joints_of_legs((1, 0, 3, 2)))


def mirror_inputs(inputs: np.ndarray) -> np.ndarray:
    """Model inputs (..., 33) of the mirrored recording."""
    return np.asarray(inputs)[..., MIRROR_PERMUTATION] * MIRROR_SIGN


def mirror_trial(
    targets: np.ndarray, base_position: np.ndarray, base_orientation: np.ndarray, joint_positions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The raw recording of the mirrored trial: legs swapped, x negated, quaternions
    (x, y, z, w) -> (x, -y, -z, w)."""
    position = np.asarray(base_position) * np.array([-1.0, 1.0, 1.0], dtype=np.asarray(base_position).dtype)
    orientation = np.asarray(base_orientation) * np.array(
        [1.0, -1.0, -1.0, 1.0], dtype=np.asarray(base_orientation).dtype
    )
    return np.asarray(targets)[..., _LEG_SWAP], position, orientation, np.asarray(joint_positions)[..., _LEG_SWAP]
