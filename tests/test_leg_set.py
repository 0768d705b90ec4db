"""The leg-set classifier holds the family's symmetries for every window, not on average."""

import numpy as np
import pytest
import torch
from morphid.schemas.model_inputs import LEG_RENAME_PERMUTATION, NUM_INPUTS, mirror_inputs
from morphid.schemas.morphology import RENAMED_LEG_CLASS
from morphid.trainer.leg_set import relabellings, symmetric_moments
from morphid.trainer.models import build_model

RNG = np.random.default_rng(7)
MEAN, STD = RNG.normal(size=NUM_INPUTS), RNG.uniform(0.5, 2.0, NUM_INPUTS)
WINDOWS = (RNG.normal(size=(6, 48, NUM_INPUTS)) * STD + MEAN).astype(np.float32)
LEG_SET = ["legs", "legs-mix", "legs-faces", "legs-steps", "legs-noregress"]


def _outputs(name: str, windows: np.ndarray) -> list[torch.Tensor]:
    torch.manual_seed(0)
    model = build_model(name, 32, 48, MEAN, STD, dropout=0.3).eval()
    with torch.no_grad():
        return list(model(torch.from_numpy(windows)))


def _renamed(outputs: list[torch.Tensor]) -> list[torch.Tensor]:
    """What the outputs become when legs 1 and 2 swap names: the face pair reversed, the
    joint groups exchanged."""
    leg, *joints = outputs
    return [leg[:, list(RENAMED_LEG_CLASS)], *joints[3:], *joints[:3]]


@pytest.mark.parametrize("name", LEG_SET)
def test_a_mirrored_window_gets_the_same_answer(name):
    for a, b in zip(_outputs(name, WINDOWS), _outputs(name, mirror_inputs(WINDOWS).astype(np.float32))):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-5)


@pytest.mark.parametrize("name", LEG_SET)
def test_renaming_legs_1_and_2_renames_the_answer(name):
    renamed = _outputs(name, np.ascontiguousarray(WINDOWS[..., LEG_RENAME_PERMUTATION]))
    for a, b in zip(_renamed(_outputs(name, WINDOWS)), renamed):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-5)


def test_a_model_that_only_augments_does_not_hold_them():
    """The check above can fail: the statistics MLP, which learns the symmetries from
    augmented windows, answers a mirrored or renamed window differently."""
    plain = _outputs("stats-mlp", WINDOWS)
    mirrored = _outputs("stats-mlp", mirror_inputs(WINDOWS).astype(np.float32))
    renamed = _outputs("stats-mlp", np.ascontiguousarray(WINDOWS[..., LEG_RENAME_PERMUTATION]))
    assert not torch.allclose(plain[1], mirrored[1], atol=1e-3)
    assert not torch.allclose(_renamed(plain)[1], renamed[1], atol=1e-3)


@pytest.mark.parametrize("name", LEG_SET)
def test_every_head_is_a_distribution(name):
    for head in _outputs(name, WINDOWS):
        torch.testing.assert_close(head.exp().sum(dim=1), torch.ones(len(WINDOWS)), rtol=0, atol=1e-5)


def test_pooled_moments_commute_with_every_relabelling():
    mean, std = symmetric_moments(MEAN, STD)
    for permutation, sign in relabellings():
        np.testing.assert_allclose(sign * mean[permutation], mean, atol=1e-12)
        np.testing.assert_allclose(std[permutation], std, atol=1e-12)
    assert not np.allclose(mean, MEAN)  # the raw moments do not


def test_pooled_moments_are_those_of_the_symmetrised_data():
    """Pooling the moments equals taking them on the data with its three relabelled copies."""
    data = WINDOWS.reshape(-1, NUM_INPUTS).astype(np.float64)
    copies = np.concatenate([sign * data[:, permutation] for permutation, sign in relabellings()])
    mean, std = symmetric_moments(data.mean(axis=0), data.std(axis=0))
    np.testing.assert_allclose(mean, copies.mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(std, copies.std(axis=0), atol=1e-9)
