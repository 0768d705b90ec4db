"""Spec 6 metrics on hand-made predictions, window combination, and the robot split."""

import numpy as np
import pytest
from morphid.schemas.morphology import LEG_PAIRS, joint_distance
from morphid.trainer.metrics import Metrics, combine_windows, leg_confusion, robot_probabilities, score
from morphid.trainer.splits import held_out, split_robots


def test_circular_joint_distance():
    assert joint_distance(0, 11) == 1 and joint_distance(11, 0) == 1
    assert joint_distance(0, 6) == 6 and joint_distance(3, 9) == 6
    assert joint_distance(np.arange(12), np.zeros(12, dtype=int)).max() == 6


def test_metrics_on_hand_made_predictions():
    swapped = LEG_PAIRS.index(tuple(reversed(LEG_PAIRS[0])))  # (7, 6): same faces, legs 1 and 2 swapped
    true = np.array(
        [
            [0, 0, 0, 0, 0, 0, 0],
            [0, 1, 2, 3, 4, 5, 6],
            [1, 11, 11, 11, 11, 11, 11],
            [2, 5, 5, 5, 5, 5, 5],
        ]
    )
    predicted = np.array(
        [
            [0, 0, 0, 0, 0, 0, 0],  # exact
            [swapped, 1, 2, 3, 4, 5, 0],  # leg swapped, joint 6 off by 6 (the maximum)
            [1, 0, 11, 11, 11, 11, 11],  # joint 1: 0 vs 11 is 1 step
            [3, 5, 5, 5, 5, 5, 5],  # wrong leg pattern, different faces
        ]
    )
    m = score(predicted, true)
    assert m.count == 4
    assert m.leg_acc == pytest.approx(2 / 4)
    assert m.leg_acc_unordered == pytest.approx(3 / 4)  # the swap counts in the 15-class view
    assert m.jnt_acc == pytest.approx((3 / 4, 1, 1, 1, 1, 3 / 4))
    assert m.jnt_acc_mean == pytest.approx((6 - 0.5) / 6)
    assert m.tot_acc == pytest.approx((2 / 4 + 6 - 0.5) / 7)
    assert m.exact_rate == pytest.approx(1 / 4)
    # Err-Dist is d / 6: joint 1 has d = 0, 0, 1, 0; joint 6 has d = 0, 6, 0, 0
    assert m.err_dist_mean[0] == pytest.approx(1 / 6 / 4)
    assert m.err_dist_mean[5] == pytest.approx(1 / 4)
    assert m.err_dist_std[5] == pytest.approx(np.std([0, 1, 0, 0]))
    assert m.err_dist_mean[1:5] == (0, 0, 0, 0)
    assert m.err_dist_mean_all == pytest.approx((1 / 6 + 1) / 24)
    assert m.leg_class_count[:3] == (2, 1, 1) and m.leg_class_acc[:3] == (0.5, 1.0, 0.0)
    assert m.leg_class_acc[10] is None  # a class that never occurs has no accuracy
    assert Metrics.from_dict(m.to_dict()) == m


def test_score_refuses_bad_shapes():
    with pytest.raises(ValueError):
        score(np.zeros((3, 6), dtype=int), np.zeros((3, 6), dtype=int))
    with pytest.raises(ValueError):
        score(np.zeros((0, 7), dtype=int), np.zeros((0, 7), dtype=int))


def test_leg_confusion_counts_true_rows_predicted_columns():
    matrix = leg_confusion(np.array([0, 1, 1]), np.array([0, 0, 1]))
    assert matrix.shape == (30, 30) and matrix.sum() == 3
    assert matrix[0, 0] == 1 and matrix[0, 1] == 1 and matrix[1, 1] == 1


def test_combining_windows_sums_the_evidence():
    # robot 7: two windows weakly for class 0, one strongly for class 1 -> class 1 wins on summed log-prob
    leg = np.log(np.array([[0.6, 0.4], [0.6, 0.4], [0.05, 0.95], [0.9, 0.1]]))
    joint = np.log(np.array([[0.5, 0.5], [0.2, 0.8], [0.5, 0.5], [0.3, 0.7]]))
    ids, predicted = combine_windows([leg, joint], np.array([7, 7, 7, 3]))
    assert ids.tolist() == [3, 7]
    assert predicted.tolist() == [[0, 1], [1, 1]]
    leg_p, joint_p = robot_probabilities([leg[:3], joint[:3]])  # robot 7 alone, as a predict request
    assert [leg_p.argmax(), joint_p.argmax()] == predicted[1].tolist()
    expected = 0.6 * 0.6 * 0.05 / (0.6 * 0.6 * 0.05 + 0.4 * 0.4 * 0.95)  # the product of experts, renormalised
    assert leg_p.sum() == pytest.approx(1) and leg_p[0] == pytest.approx(expected)


def test_split_is_by_code_deterministic_and_disjoint():
    codes = [f"code{k}" for k in range(50)] + ["code3", "code3"]  # a code shared by three robots
    split = split_robots(codes, seed=5, test_fraction=0.2, val_fraction=0.1)
    again = split_robots(list(reversed(codes)), seed=5, test_fraction=0.2, val_fraction=0.1)
    assert split == again  # the draw depends on the set of codes, not their order
    assert (len(split.test), len(split.val), len(split.train)) == (10, 4, 36)
    assert not (split.train & split.val or split.train & split.test or split.val & split.test)
    assert split.train | split.val | split.test == set(codes)
    assert split_robots(codes, seed=6, test_fraction=0.2, val_fraction=0.1).test != split.test
    assert held_out(codes, split) == split.test
    assert held_out(["new", *codes], split) == split.test | {"new"}


def test_a_split_needs_three_robots():
    split = split_robots(["a", "b", "c"], 0, 0.2, 0.1)
    assert (len(split.train), len(split.val), len(split.test)) == (1, 1, 1)
    with pytest.raises(ValueError, match="at least 3"):
        split_robots(["a", "b", "a"], 0, 0.2, 0.1)
