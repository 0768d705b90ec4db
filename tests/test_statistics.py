"""The motion statistics branch: the tracking error it reads is the motors' true error."""

import numpy as np
import torch
from morphid.schemas.constants import TARGET_SCALE_RAD
from morphid.schemas.model_inputs import NUM_INPUTS
from morphid.trainer.models import build_model
from morphid.trainer.statistics import MOMENT_DIM, POSITIONS, STATISTICS_DIM, TARGETS, MotionStatistics

MEAN, STD = np.linspace(-1, 1, NUM_INPUTS), np.linspace(0.5, 2, NUM_INPUTS)


def _standardised(raw: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(((raw - MEAN) / STD).astype(np.float32))


def test_tracking_error_is_measured_minus_commanded_angle_in_position_units():
    rng = np.random.default_rng(0)
    raw = rng.normal(size=(2, 40, NUM_INPUTS))
    error = np.zeros((2, 40, 12))
    error[0, 20:, 3] = 0.2  # one joint lags its target by 0.2 rad for half the window
    raw[..., POSITIONS] = TARGET_SCALE_RAD * raw[..., TARGETS] + error
    stats = MotionStatistics(STD, width=4, dropout=0.0).statistics(_standardised(raw))
    assert stats.shape == (2, STATISTICS_DIM)
    error_std = stats[:, 9 + 12 + 12 : 9 + 12 + 24].numpy()  # pose (9), rest (12), error mean (12), error std
    expected = 0.1 / STD[POSITIONS][3]  # a 0/0.2 step's spread, in standardised position units
    np.testing.assert_allclose(error_std[0, 3], expected * np.sqrt(40 / 39), rtol=1e-4)
    np.testing.assert_allclose(np.delete(error_std[0], 3), 0.0, atol=1e-5)
    np.testing.assert_allclose(error_std[1], 0.0, atol=1e-5)


def test_the_joint_velocity_twist_covariance_finds_a_coupled_joint():
    rng = np.random.default_rng(1)
    raw = rng.normal(size=(1, 2000, NUM_INPUTS))
    joint = POSITIONS.start + 4
    raw[0, :, 12] = np.diff(raw[0, :, joint], prepend=raw[0, 0, joint])  # dx follows joint 5's velocity
    stats = MotionStatistics(STD, width=4, dropout=0.0).statistics(_standardised(raw))[0].numpy()
    velocity_dx = stats[MOMENT_DIM : MOMENT_DIM + 72].reshape(12, 6)[:, 0]  # joints x twist, the dx column
    assert np.argmax(np.abs(velocity_dx)) == 4
    assert abs(velocity_dx[4]) > 10 * np.abs(np.delete(velocity_dx, 4)).max()


def test_the_statistics_model_takes_any_window():
    x = torch.randn(6, 50, NUM_INPUTS)
    model = build_model("stats-mlp", 8, 50, MEAN, STD).eval()
    assert [tuple(t.shape) for t in model(x[:, :30])] == [(6, 30)] + [(6, 12)] * 6
