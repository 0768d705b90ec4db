"""Predictive coding of joint angles and orientations: lossless, bit for bit, for any finite float32."""

from __future__ import annotations

import numpy as np
import pytest
from morphid.schemas.constants import TARGET_SCALE_RAD
from morphid.schemas.recording_codec import (
    MAX_JOINT_MOVE_RAD,
    decode_joint_positions,
    decode_orientation,
    encode_joint_positions,
    encode_orientation,
)

T = 48
SPECIAL = np.array([0.0, -0.0, 1e-45, -1e-45, 1.2e-38, 3.4e38, -3.4e38, 1.0, -1.0, 7.0], np.float32)


def _bits(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, np.float32).view(np.uint32)


def _tracking(rng: np.random.Generator, trials: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joints that follow their targets as motors do: at most the top speed, a little noise."""
    rest = rng.uniform(-0.5, 0.5, (trials, 12)).astype(np.float32)
    targets = np.clip(rest[:, None] + rng.uniform(-0.6, 0.6, (trials, T, 12)), -1, 1).astype(np.float32)
    joints = np.empty((trials, T + 1, 12), np.float32)
    joints[:, 0] = rest * TARGET_SCALE_RAD + rng.normal(0, 1e-3, (trials, 12))
    for t in range(T):
        step = np.clip(targets[:, t] * TARGET_SCALE_RAD - joints[:, t], -MAX_JOINT_MOVE_RAD, MAX_JOINT_MOVE_RAD)
        joints[:, t + 1] = joints[:, t] + step + rng.normal(0, 1e-3, (trials, 12))
    return joints, targets, rest


def test_joints_round_trip_bit_for_bit_and_code_small() -> None:
    joints, targets, rest = _tracking(np.random.default_rng(0), 20)
    residuals = encode_joint_positions(joints, targets, rest)
    assert residuals.dtype == np.int64 and residuals.shape == joints.shape
    np.testing.assert_array_equal(_bits(decode_joint_positions(residuals, targets, rest)), _bits(joints))
    # 1e-3 rad of noise is ~2^14 float32 steps at these angles, where a float32 spends 2^30
    assert np.median(np.abs(residuals)) < 2**17


def test_any_finite_values_round_trip_even_far_from_the_prediction() -> None:
    rng = np.random.default_rng(1)
    joints = rng.choice(SPECIAL, (50, T + 1, 12))
    targets = rng.choice(SPECIAL, (50, T, 12))
    rest = rng.choice(SPECIAL, (50, 12))
    residuals = encode_joint_positions(joints, targets, rest)
    np.testing.assert_array_equal(_bits(decode_joint_positions(residuals, targets, rest)), _bits(joints))


def test_orientations_round_trip_through_sign_flips_and_unnormalised_quaternions() -> None:
    rng = np.random.default_rng(2)
    angle = np.cumsum(rng.normal(0, 0.4, (30, T + 1)), axis=1)  # turns past pi: w changes sign
    axis = rng.normal(size=(30, 1, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    quaternions = np.concatenate([np.sin(angle / 2)[..., None] * axis, np.cos(angle / 2)[..., None]], axis=-1)
    quaternions = quaternions.astype(np.float32)
    quaternions[0, 5] = [0.9, 0.9, 0.9, -0.0]  # off the unit sphere: the prediction clamps, the residual carries it
    xyz, w_residuals = encode_orientation(quaternions)
    assert xyz.shape == (30, T + 1, 3) and w_residuals.shape == (30, T + 1)
    assert (np.sign(quaternions[..., 3]) < 0).any()
    np.testing.assert_array_equal(_bits(decode_orientation(xyz, w_residuals)), _bits(quaternions))
    assert np.median(np.abs(w_residuals)) <= 4  # w is a few float32 steps from sqrt(1 - |xyz|^2)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_recording_that_is_not_finite_is_refused_by_name(bad: float) -> None:
    joints, targets, rest = _tracking(np.random.default_rng(3), 2)
    joints[1, 7, 4] = bad
    with pytest.raises(ValueError, match=r"joint_positions contains NaN or inf \(first at index \(1, 7, 4\)\)"):
        encode_joint_positions(joints, targets, rest)
    quaternions = np.tile(np.float32([0, 0, 0, 1]), (2, T + 1, 1))
    quaternions[0, 3, 1] = bad
    with pytest.raises(ValueError, match="base_orientation contains NaN or inf"):
        encode_orientation(quaternions)
