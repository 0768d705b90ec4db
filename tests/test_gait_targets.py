"""The commanded targets are recomputed by readers, so their function must give the same
bits on every machine and for every batch shape (schemas.gait)."""

import numpy as np
import pytest
from morphid.schemas.gait import cycle_targets, reproducible_sine, trial_targets

# sin at these angles, as float64 bit patterns: what this implementation gave on the
# machine it was written on. Another CPU, numpy or OS must give the same bits, or shards
# written on one machine would read back with different targets on another.
GOLDEN = {
    0.1: 0x3FB98EAECB8BCB2C,
    1.0: 0x3FEAED548F090CEE,
    -2.5: 0xBFE326AF0DCFCAAF,
    3.0: 0x3FC210386DB6D557,
    7.5: 0x3FEE041886FCAE31,
    -12.25: 0x3FD3E96127B2FAC0,
}


def test_the_sine_gives_the_same_bits_as_where_it_was_written() -> None:
    x = np.array(list(GOLDEN))
    assert reproducible_sine(x).view(np.uint64).tolist() == list(GOLDEN.values())


def test_the_sine_is_the_sine() -> None:
    x = np.random.default_rng(0).uniform(-4 * np.pi, 4 * np.pi, 100_000)
    assert np.abs(reproducible_sine(x) - np.sin(x)).max() < 1e-15
    assert reproducible_sine(np.array([0.0, np.pi / 2, -np.pi / 2])).tolist() == pytest.approx(
        [0.0, 1.0, -1.0], abs=1e-16
    )


def test_a_trial_in_a_batch_gets_the_bits_it_gets_alone() -> None:
    rng = np.random.default_rng(1)
    rest = rng.uniform(-0.6, 0.6, (5, 12)).astype(np.float32)
    parameters = rng.uniform(-np.pi, np.pi, (5, 3, 10)).astype(np.float32)
    batch = trial_targets(rest, parameters)
    assert batch.shape == (5, 3 * 16, 12) and batch.dtype == np.float32
    for k in range(5):
        alone = np.concatenate([cycle_targets(rest[k], p) for p in parameters[k]]).astype(np.float32)
        assert alone.view(np.int32).tolist() == batch[k].view(np.int32).tolist()
    assert np.abs(batch).max() <= 1.0  # clipped to the normalised range
