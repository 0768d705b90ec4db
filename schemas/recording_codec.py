"""Lossless predictive coding of a trial's joint angles and body orientation: how format 3
stored them. Readers decode format 3 shards with it; nothing writes it any more (format 4
stores the recording plain), and bench/scale_bytes.py encodes with it to measure format 3
beside format 4.

A recording's float32 samples are mostly simulation noise in their low mantissa bits, so
general-purpose compression leaves ~26 of their 32 bits. Two recordings are predictable
from what a reader already has, and a shard stores only how far each sample is from its
prediction, counted in float32 steps:

- a joint goes to its commanded target, no further from where it was than the motor's top
  speed allows in one sub-step (the settled start state: the rest posture);
- a unit quaternion's w is sqrt(1 - x^2 - y^2 - z^2), with the sign it had a sub-step
  before.

Decoding repeats the prediction in IEEE-754 operations that are correctly rounded on every
machine (float32 multiply, add and clip; float64 sqrt), from the previous decoded sample,
so the values read back are the recorded bits, NaN payloads aside, which the encoder
refuses. A residual is an int64 whose zigzag form keeps small distances of either sign
small: 20 bits a joint sample where a float32 takes 26 compressed.
"""

from __future__ import annotations

import numpy as np
from morphid.schemas.constants import (
    MOTOR_MAX_VELOCITY_RAD_S,
    PHYSICS_STEPS_PER_SUBSTEP,
    TARGET_SCALE_RAD,
    TIME_STEP_S,
)
from morphid.schemas.finite import as_finite

MAX_JOINT_MOVE_RAD = np.float32(MOTOR_MAX_VELOCITY_RAD_S * PHYSICS_STEPS_PER_SUBSTEP * TIME_STEP_S)  # in a sub-step
_TARGET_SCALE = np.float32(TARGET_SCALE_RAD)
_SIGN_BIT = np.int64(0x80000000)


def _ordered(values: np.ndarray) -> np.ndarray:
    """float32 values as int64 that count float32 steps: a sign-magnitude bit pattern
    turned two's complement (-0.0 one step below +0.0), so the difference of two is about
    their distance in steps."""
    bits = np.ascontiguousarray(values, dtype=np.float32).view(np.int32).astype(np.int64)
    return np.where(bits < 0, -(bits & 0x7FFFFFFF) - 1, bits)


def _from_ordered(ordered: np.ndarray) -> np.ndarray:
    bits = np.where(ordered < 0, (-ordered - 1) | _SIGN_BIT, ordered)
    return bits.astype(np.uint32).view(np.float32)


def _zigzag(values: np.ndarray) -> np.ndarray:
    return (values << 1) ^ (values >> 63)


def _unzigzag(values: np.ndarray) -> np.ndarray:
    return (values >> 1) ^ -(values & 1)


def _residuals(actual: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    return _zigzag(_ordered(actual) - _ordered(predicted))


def _corrected(predicted: np.ndarray, residuals: np.ndarray) -> np.ndarray:
    return _from_ordered(_ordered(predicted) + _unzigzag(residuals))


def _radians(normalised: np.ndarray) -> np.ndarray:
    """Normalised targets in rad, float32; a target far outside [-1, 1] may overflow to inf,
    which the clip to the reachable range then bounds."""
    with np.errstate(over="ignore"):
        return np.asarray(normalised, np.float32) * _TARGET_SCALE


def _predicted_joints(previous: np.ndarray, target_rad: np.ndarray) -> np.ndarray:
    return np.clip(target_rad, previous - MAX_JOINT_MOVE_RAD, previous + MAX_JOINT_MOVE_RAD)


def encode_joint_positions(joints: np.ndarray, targets: np.ndarray, rest_targets: np.ndarray) -> np.ndarray:
    """Residuals (..., T+1, 12) int64 of joint angles (..., T+1, 12) rad, recorded under
    the normalised targets (..., T, 12) about the rest posture (..., 12)."""
    joints = as_finite("joint_positions", joints, np.float32)
    target_rad = _radians(targets)
    first = _radians(rest_targets)[..., None, :]
    predicted = np.concatenate([first, _predicted_joints(joints[..., :-1, :], target_rad)], axis=-2)
    return _residuals(joints, predicted)


def decode_joint_positions(residuals: np.ndarray, targets: np.ndarray, rest_targets: np.ndarray) -> np.ndarray:
    """The joint angles (..., T+1, 12) float32 that encode_joint_positions coded."""
    residuals = np.asarray(residuals, np.int64)
    target_rad = _radians(targets)
    joints = np.empty(residuals.shape, np.float32)
    joints[..., 0, :] = _corrected(_radians(rest_targets), residuals[..., 0, :])
    for t in range(1, residuals.shape[-2]):
        predicted = _predicted_joints(joints[..., t - 1, :], target_rad[..., t - 1, :])
        joints[..., t, :] = _corrected(predicted, residuals[..., t, :])
    return joints


def _predicted_w(xyz: np.ndarray, sign: np.ndarray) -> np.ndarray:
    x, y, z = np.moveaxis(xyz.astype(np.float64), -1, 0)
    magnitude = np.sqrt(np.maximum(0.0, 1.0 - ((x * x + y * y) + z * z)))
    return np.copysign(magnitude, sign).astype(np.float32)


def encode_orientation(quaternions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, y, z (..., T+1, 3) float32, residuals of w (..., T+1) int64) of quaternions
    (..., T+1, 4) x y z w."""
    quaternions = as_finite("base_orientation", quaternions, np.float32)
    xyz, w = quaternions[..., :3], quaternions[..., 3]
    sign = np.concatenate([np.ones_like(w[..., :1]), w[..., :-1]], axis=-1)
    return np.ascontiguousarray(xyz), _residuals(w, _predicted_w(xyz, sign))


def decode_orientation(xyz: np.ndarray, w_residuals: np.ndarray) -> np.ndarray:
    """The quaternions (..., T+1, 4) float32 that encode_orientation coded."""
    xyz = np.asarray(xyz, np.float32)
    w_residuals = np.asarray(w_residuals, np.int64)
    w = np.empty(w_residuals.shape, np.float32)
    sign = np.ones(w.shape[:-1], np.float32)
    for t in range(w.shape[-1]):
        w[..., t] = _corrected(_predicted_w(xyz[..., t, :], sign), w_residuals[..., t])
        sign = w[..., t]
    return np.concatenate([xyz, w[..., None]], axis=-1)
