"""The model input of spec 4, checked against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from morphid.schemas.constants import NUM_FEATURES, NUM_JOINTS
from morphid.schemas.model_inputs import (
    FEATURE_NAMES,
    XYZ_COLUMNS,
    trial_features,
    trial_features_from_euler,
)
from morphid.schemas.rotations import euler_from_quaternion, wrap_angle


def yaw_quaternion(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> list[float]:
    """R = Rz(yaw) Ry(pitch) Rx(roll), x y z w, written out (PyBullet's convention)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]


def test_names_and_columns() -> None:
    assert len(FEATURE_NAMES) == NUM_FEATURES == 30
    assert FEATURE_NAMES[0] == "target_leg1_joint1"
    assert FEATURE_NAMES[29] == "position_leg4_joint3"
    assert [FEATURE_NAMES[c] for c in XYZ_COLUMNS] == ["dx_heading", "dy_heading", "dz"]
    assert FEATURE_NAMES[15:18] == ("droll", "dpitch", "dyaw")


def test_two_substeps_by_hand() -> None:
    targets = np.arange(24, dtype=np.float64).reshape(2, 12) / 24
    position = np.array([[0.0, 0.0, 0.30], [1.0, 0.0, 0.30], [1.0, 2.0, 0.25]])
    orientation = np.array([yaw_quaternion(0.0), yaw_quaternion(math.pi / 2), yaw_quaternion(math.pi / 2 + 0.1)])
    joints = np.arange(36, dtype=np.float64).reshape(3, 12) / 100

    features = trial_features(targets, position, orientation, joints)

    # Sub-step 1: heading 0, moved +1 in x; turned +pi/2.
    # Sub-step 2: heading pi/2, moved +2 in world y = +2 ahead; dropped 0.05; turned +0.1.
    expected = np.zeros((2, 30))
    expected[:, 0:12] = targets
    expected[0, 12:15] = [1.0, 0.0, 0.0]
    expected[1, 12:15] = [2.0, 0.0, -0.05]
    expected[0, 15:18] = [0.0, 0.0, math.pi / 2]
    expected[1, 15:18] = [0.0, 0.0, 0.1]
    expected[:, 18:30] = joints[1:]
    assert features.dtype == np.float32
    assert features.shape == (2, 30)
    np.testing.assert_allclose(features, expected, atol=1e-6)


def test_sideways_step_in_heading_frame() -> None:
    """Heading pi/2 and a step of +1 in world x is a step to the right: dyL = -1."""
    targets = np.zeros((1, 12))
    position = np.array([[0.0, 0.0, 0.3], [1.0, 0.0, 0.3]])
    orientation = np.array([yaw_quaternion(math.pi / 2)] * 2)
    features = trial_features(targets, position, orientation, np.zeros((2, 12)))
    np.testing.assert_allclose(features[0, 12:15], [0.0, -1.0, 0.0], atol=1e-6)


def test_euler_from_quaternion_matches_the_zyx_convention() -> None:
    angles = [(0.3, 0.0, 0.0), (0.0, -0.4, 0.0), (0.0, 0.0, 2.5), (0.2, -0.3, -3.0), (-0.5, 1.2, 1.0)]
    q = np.array([quaternion_from_euler(*a) for a in angles])
    np.testing.assert_allclose(euler_from_quaternion(q), angles, atol=1e-12)
    np.testing.assert_allclose(euler_from_quaternion(3.0 * q), angles, atol=1e-12)  # normalised


def test_quaternion_and_euler_forms_agree() -> None:
    rng = np.random.default_rng(0)
    steps = 5
    euler = np.column_stack(
        [rng.uniform(-0.5, 0.5, steps + 1), rng.uniform(-0.5, 0.5, steps + 1), rng.uniform(-3.1, 3.1, steps + 1)]
    )
    q = np.array([quaternion_from_euler(*e) for e in euler])
    args = (rng.normal(size=(steps, 12)), rng.normal(size=(steps + 1, 3)))
    joints = rng.normal(size=(steps + 1, 12))
    np.testing.assert_allclose(
        trial_features(*args, q, joints), trial_features_from_euler(*args, euler, joints), atol=1e-6
    )


@pytest.mark.parametrize(("start", "end", "turn"), [(3.1, -3.1, 2 * math.pi - 6.2), (-3.1, 3.1, 6.2 - 2 * math.pi)])
def test_yaw_change_wraps_across_pi(start: float, end: float, turn: float) -> None:
    targets = np.zeros((1, 12))
    orientation = np.array([yaw_quaternion(start), yaw_quaternion(end)])
    features = trial_features(targets, np.zeros((2, 3)), orientation, np.zeros((2, 12)))
    assert features[0, 17] == pytest.approx(turn, abs=1e-6)


def test_wrap_angle_interval_is_half_open() -> None:
    np.testing.assert_allclose(
        wrap_angle(np.array([math.pi, -math.pi, 3 * math.pi, 0.5])), [math.pi, math.pi, math.pi, 0.5]
    )


def test_leading_batch_dims() -> None:
    rng = np.random.default_rng(1)
    batch, steps = (2, 3), 4
    targets = rng.normal(size=(*batch, steps, 12))
    position = rng.normal(size=(*batch, steps + 1, 3))
    q = rng.normal(size=(*batch, steps + 1, 4))
    joints = rng.normal(size=(*batch, steps + 1, 12))
    features = trial_features(targets, position, q, joints)
    assert features.shape == (*batch, steps, 30)
    one = trial_features(targets[1, 2], position[1, 2], q[1, 2], joints[1, 2])
    np.testing.assert_array_equal(features[1, 2], one)


def test_shape_errors_name_the_array() -> None:
    ok = dict(
        targets=np.zeros((4, NUM_JOINTS)),
        base_position=np.zeros((5, 3)),
        base_orientation=np.tile([0.0, 0.0, 0.0, 1.0], (5, 1)),
        joint_positions=np.zeros((5, NUM_JOINTS)),
    )
    with pytest.raises(ValueError, match=r"targets must have shape \(\.\.\., T, 12\)"):
        trial_features(**{**ok, "targets": np.zeros((4, 11))})
    with pytest.raises(ValueError, match=r"base_position must have shape \(5, 3\).*got \(4, 3\)"):
        trial_features(**{**ok, "base_position": np.zeros((4, 3))})
    with pytest.raises(ValueError, match=r"base_orientation must have shape \(5, 4\)"):
        trial_features(**{**ok, "base_orientation": np.zeros((5, 3))})
    with pytest.raises(ValueError, match=r"joint_positions must have shape \(5, 12\)"):
        trial_features(**{**ok, "joint_positions": np.zeros((2, 5, 12))})


def test_nan_and_inf_are_rejected() -> None:
    ok = dict(
        targets=np.zeros((4, NUM_JOINTS)),
        base_position=np.zeros((5, 3)),
        base_orientation=np.tile([0.0, 0.0, 0.0, 1.0], (5, 1)),
        joint_positions=np.zeros((5, NUM_JOINTS)),
    )
    joints = ok["joint_positions"].copy()
    joints[3, 7] = np.nan
    with pytest.raises(ValueError, match=r"joint_positions contains NaN or inf \(first at index \(3, 7\)\)"):
        trial_features(**{**ok, "joint_positions": joints})
    orientation = ok["base_orientation"].copy()
    orientation[0, 0] = np.inf
    with pytest.raises(ValueError, match="base_orientation contains NaN or inf"):
        trial_features(**{**ok, "base_orientation": orientation})


def test_model_inputs_are_the_features_then_the_absolute_pose():
    from morphid.schemas.model_inputs import NUM_INPUTS, trial_inputs

    rng = np.random.default_rng(3)
    targets, position, joints = rng.normal(size=(2, 5, 12)), rng.normal(size=(2, 6, 3)), rng.normal(size=(2, 6, 12))
    q = rng.normal(size=(2, 6, 4))
    inputs = trial_inputs(targets, position, q, joints)
    assert inputs.shape == (2, 5, NUM_INPUTS)
    np.testing.assert_array_equal(inputs[..., :30], trial_features(targets, position, q, joints))
    np.testing.assert_allclose(inputs[..., 30], position[:, 1:, 2], rtol=1e-6)
    np.testing.assert_allclose(inputs[..., 31:], euler_from_quaternion(q)[:, 1:, :2], rtol=1e-5, atol=1e-6)


def test_mirroring_in_input_space_equals_mirroring_the_raw_recording():
    from morphid.schemas.model_inputs import mirror_inputs, mirror_trial, trial_inputs

    rng = np.random.default_rng(4)
    raw = (
        rng.uniform(-1, 1, (3, 16, 12)),
        rng.normal(size=(3, 17, 3)),
        rng.normal(size=(3, 17, 4)),
        rng.normal(size=(3, 17, 12)),
    )
    inputs = trial_inputs(*raw)
    np.testing.assert_allclose(mirror_inputs(inputs), trial_inputs(*mirror_trial(*raw)), atol=2e-6)
    np.testing.assert_array_equal(mirror_inputs(mirror_inputs(inputs)), inputs)
