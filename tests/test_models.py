"""The architectures and the training step, on random tensors (no Ray, no dataset)."""

import numpy as np
import pytest
import torch
from morphid.schemas.constants import NUM_JOINT_CODES, NUM_LEG_CLASSES, RELEASE_WIDTH
from morphid.schemas.model_inputs import NUM_INPUTS, XYZ_COLUMNS
from morphid.trainer.models import ARCHITECTURES, MIN_WINDOW, build_model
from morphid.trainer.steps import morphology_loss, train_epoch, validate_epoch

EXPECTED_SIZES = [NUM_LEG_CLASSES] + [NUM_JOINT_CODES] * 6
MEAN, STD = np.linspace(-1, 1, NUM_INPUTS), np.linspace(0.5, 2, NUM_INPUTS)
MEAN_INPUTS, STD_INPUTS = MEAN, STD


def _model(name, width=16, window=160, **kwargs):
    torch.manual_seed(0)
    return build_model(name, width, window, MEAN, STD, **kwargs)


@pytest.mark.parametrize("name", sorted(ARCHITECTURES))
@pytest.mark.parametrize("window", [160, 32])
def test_each_architecture_maps_windows_to_seven_logits(name, window):
    model = _model(name, window=window).eval()
    x = torch.randn(5, window, NUM_INPUTS)
    logits = model(x)
    assert [tuple(t.shape) for t in logits] == [(5, size) for size in EXPECTED_SIZES]
    assert tuple(model.get_latent(x).shape) == (5, 16)
    assert all(torch.isfinite(t).all() for t in logits)


def test_release_width_builds():
    model = _model("om", width=RELEASE_WIDTH)
    assert sum(p.numel() for p in model.parameters()) > 4_000_000  # the authors' size, H = 512
    assert [tuple(t.shape) for t in model.eval()(torch.randn(2, 160, NUM_INPUTS))] == [(2, s) for s in EXPECTED_SIZES]


def test_rm_xyz_ignores_the_displacement_columns_and_om_does_not():
    x = torch.randn(4, 32, NUM_INPUTS)
    moved = x.clone()
    moved[:, :, list(XYZ_COLUMNS)] += 5.0
    blind, full = _model("om-rm_xyz", window=32).eval(), _model("om", window=32).eval()
    for a, b in zip(blind(x), blind(moved)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.allclose(full(x)[0], full(moved)[0])


def test_standardise_uses_the_statistics_and_noise_only_in_training():
    model = _model("om", window=32, noise_std=0.5)
    x = torch.from_numpy(np.tile(MEAN.astype(np.float32), (3, 32, 1)))
    model.eval()
    assert torch.count_nonzero(model.input(x)) == 0  # the mean maps to zero
    model.train()
    assert torch.count_nonzero(model.input(x)) > 0


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="unknown architecture"):
        build_model("transformer", 16, 160, MEAN, STD)
    with pytest.raises(ValueError, match="at least"):
        build_model("om", 16, MIN_WINDOW - 1, MEAN, STD)
    with pytest.raises(ValueError, match="built for windows of 160"):
        _model("bl-mlp").eval()(torch.randn(2, 32, NUM_INPUTS))


def test_loss_weights_leg_and_joint_heads():
    torch.manual_seed(1)
    logits = tuple(torch.randn(6, size) for size in EXPECTED_SIZES)
    labels = torch.stack([torch.randint(size, (6,)) for size in EXPECTED_SIZES], dim=1)
    leg = torch.nn.functional.cross_entropy(logits[0], labels[:, 0])
    joints = torch.stack(
        [torch.nn.functional.cross_entropy(x, labels[:, h + 1]) for h, x in enumerate(logits[1:])]
    ).mean()
    torch.testing.assert_close(morphology_loss(logits, labels, 1.0), leg)
    torch.testing.assert_close(morphology_loss(logits, labels, 0.75), 0.75 * leg + 0.25 * joints)


@pytest.mark.parametrize("bf16", [False, True])
@pytest.mark.parametrize("name", ["om", "bl-lstm", "legs"])
def test_a_few_steps_lower_the_loss_in_fp32_and_bf16(name, bf16):
    model = _model(name, width=16, window=32)
    torch.manual_seed(2)
    x = torch.randn(16, 32, NUM_INPUTS) * torch.from_numpy(STD).float() + torch.from_numpy(MEAN).float()
    y = torch.stack([torch.randint(size, (16,)) for size in EXPECTED_SIZES], dim=1)
    batches = [(x[:8], y[:8]), (x[8:], y[8:])]
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    device = torch.device("cpu")
    before = validate_epoch(model, batches, leg_weight=0.75, device=device, bf16=bf16).loss
    for _ in range(15):
        totals = train_epoch(
            model,
            batches,
            optimizer,
            leg_weight=0.75,
            gradient_clip=ARCHITECTURES[name].gradient_clip,
            device=device,
            bf16=bf16,
        )
    after = validate_epoch(model, batches, leg_weight=0.75, device=device, bf16=bf16).loss
    assert totals.count == 16 and np.isfinite(after) and after < before


def test_single_window_batches_are_skipped():
    model = _model("om", window=32)
    x, y = torch.randn(1, 32, NUM_INPUTS), torch.zeros(1, 7, dtype=torch.int64)
    totals = train_epoch(
        model,
        [(x, y)],
        torch.optim.Adam(model.parameters()),
        leg_weight=0.75,
        gradient_clip=None,
        device=torch.device("cpu"),
    )
    assert totals.count == 0


def test_mirror_augmentation_mirrors_about_half_of_a_batch_in_training_only():
    from morphid.schemas.model_inputs import mirror_inputs

    model = build_model("om-pose", 16, 32, MEAN_INPUTS, STD_INPUTS, mirror=True)
    x = torch.randn(400, 32, NUM_INPUTS)
    mirrored = torch.from_numpy(mirror_inputs(x.numpy()))
    out = model.mirror.train()(x)
    flipped = (out == mirrored).all(dim=(1, 2)) & ~(out == x).all(dim=(1, 2))
    kept = (out == x).all(dim=(1, 2))
    assert bool((flipped | kept).all()) and 150 < int(flipped.sum()) < 250
    assert torch.equal(model.mirror.eval()(x), x)
