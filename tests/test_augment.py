"""Renaming legs 1 and 2: the windows and labels of the same body under the other names."""

from __future__ import annotations

import numpy as np
import torch
from morphid.schemas.model_inputs import INPUT_NAMES, trial_inputs
from morphid.schemas.morphology import RobotCode, sample_code
from morphid.trainer.augment import rename_half, rename_legs


def _renamed_code(code: RobotCode) -> RobotCode:
    leg1, leg2, _, _ = code.legs
    return RobotCode.from_right_legs(leg2, leg1)


def _labels(code: RobotCode) -> list[int]:
    labels = code.labels
    return [labels.leg, *labels.joints]


def test_renamed_labels_are_the_labels_of_the_renamed_code() -> None:
    rng = np.random.default_rng(0)
    codes = [sample_code(rng) for _ in range(64)]
    labels = torch.tensor([_labels(code) for code in codes])
    _, renamed = rename_legs(torch.zeros(len(codes), 2, len(INPUT_NAMES)), labels)
    assert renamed.tolist() == [_labels(_renamed_code(code)) for code in codes]


def test_renamed_inputs_are_the_inputs_of_the_renamed_recording() -> None:
    rng = np.random.default_rng(1)
    steps = 5
    targets = rng.uniform(-1, 1, (steps, 12))
    position = rng.normal(size=(steps + 1, 3))
    orientation = rng.normal(size=(steps + 1, 4))
    joints = rng.normal(size=(steps + 1, 12))
    legs_renamed = np.r_[3:6, 0:3, 9:12, 6:9]  # joint order of the robot with legs 1<->2, 4<->3
    plain = trial_inputs(targets, position, orientation, joints)
    expected = trial_inputs(targets[:, legs_renamed], position, orientation, joints[:, legs_renamed])
    labels = torch.zeros(1, 7, dtype=torch.long)
    renamed, _ = rename_legs(torch.from_numpy(plain)[None], labels)
    np.testing.assert_array_equal(renamed[0].numpy(), expected)


def test_renaming_twice_is_the_identity_and_half_are_renamed() -> None:
    torch.manual_seed(0)
    features = torch.randn(400, 3, len(INPUT_NAMES))
    labels = torch.tensor([_labels(sample_code(np.random.default_rng(i))) for i in range(400)])
    twice = rename_legs(*rename_legs(features, labels))
    assert torch.equal(twice[0], features) and torch.equal(twice[1], labels)
    some, some_labels = rename_half(features, labels)
    changed = (some_labels != labels).any(dim=1)
    assert 150 < int(changed.sum()) < 250  # faces always differ, so a renamed window's class changes
    assert torch.equal(some[~changed], features[~changed])
