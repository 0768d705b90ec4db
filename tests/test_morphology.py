import numpy as np
import pytest
from morphid.schemas.morphology import (
    FAMILY_SIZE,
    LEG_PAIRS,
    InvalidCodeError,
    Labels,
    LegCode,
    RobotCode,
    joint_distance,
    sample_code,
    unordered_leg_class,
)

PAPER_EXAMPLE = "10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1"


def test_paper_example_round_trips():
    code = RobotCode.parse(PAPER_EXAMPLE)
    assert str(code) == PAPER_EXAMPLE
    assert code.legs[0] == LegCode(10, 9, 3, 11)
    assert code.legs[3] == LegCode(14, 3, 9, 1)


def test_random_codes_round_trip_through_text_values_and_labels():
    rng = np.random.default_rng(7)
    for _ in range(500):
        code = sample_code(rng)
        assert RobotCode.parse(str(code)) == code
        assert RobotCode.from_values(code.values) == code
        assert RobotCode.from_labels(code.labels) == code


def test_family_size_and_leg_classes():
    assert FAMILY_SIZE == 89_579_520
    assert len(LEG_PAIRS) == 30
    assert LEG_PAIRS[0] == (6, 7) and LEG_PAIRS[1] == (6, 10) and LEG_PAIRS[5] == (7, 6)
    assert LEG_PAIRS[29] == (16, 15)
    assert {unordered_leg_class(i) for i in range(30)} == set(range(15))
    assert unordered_leg_class(LEG_PAIRS.index((7, 6))) == unordered_leg_class(LEG_PAIRS.index((6, 7)))


def test_mirror_rule():
    leg = LegCode(6, 0, 1, 11)
    assert leg.mirrored() == LegCode(9, 0, 11, 1)
    assert leg.mirrored().mirrored() == leg


@pytest.mark.parametrize(
    "text, rule",
    [
        ("10_9_3_11_6_0_1_0_9_0_11_0_14_3_9", "16 integers"),
        ("10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_x", "16 integers"),
        ("20_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1", "face must be in 0..19"),
        ("10_12_3_11_6_0_1_0_9_0_11_0_14_3_9_1", "c1 must be in 0..11"),
        ("10_9_3_11_6_0_1_-1_9_0_11_0_14_3_9_1", "c3 must be in 0..11"),
        ("9_3_9_1_6_0_1_0_9_0_11_0_10_9_3_11", "leg 1: face must be one of"),
        ("10_9_3_11_5_0_1_0_5_0_11_0_14_3_9_1", "leg 2: face must be one of"),
        ("10_9_3_11_10_0_1_0_14_0_11_0_14_3_9_1", "distinct faces"),
        ("10_9_3_11_6_0_1_0_9_0_11_1_14_3_9_1", "leg 3 must mirror leg 2"),
        ("10_9_3_11_6_0_1_0_9_0_11_0_13_3_9_1", "leg 4 must mirror leg 1"),
    ],
)
def test_invalid_codes_name_the_rule(text, rule):
    with pytest.raises(InvalidCodeError, match=rule):
        RobotCode.parse(text)


def test_labels_out_of_range_are_rejected():
    with pytest.raises(InvalidCodeError, match="leg class"):
        RobotCode.from_labels(Labels(30, (0, 0, 0, 0, 0, 0)))


def test_circular_joint_distance():
    assert joint_distance(0, 11) == 1
    assert joint_distance(11, 0) == 1
    assert joint_distance(0, 6) == 6
    assert joint_distance(3, 3) == 0
    all_pairs = joint_distance(np.arange(12)[:, None], np.arange(12)[None, :])
    assert all_pairs.max() == 6 and all_pairs.min() == 0


def test_sampling_is_seeded_and_covers_the_leg_classes():
    a = [sample_code(np.random.default_rng(3)) for _ in range(3)]
    assert a[0] == a[1] == a[2]
    rng = np.random.default_rng(0)
    assert {sample_code(rng).labels.leg for _ in range(2000)} == set(range(30))
