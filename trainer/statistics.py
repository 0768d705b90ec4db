"""Second-order motion statistics of a window: the joint codes' fingerprint, as model inputs.

While a foot stands, the body's motion is tied to that leg's joint motion through the leg's
Jacobian, and the Jacobian is what the joint codes set; the covariance of the joint
velocities with the body's per-sub-step twist estimates it. Which joints carry the weight
shows in the motors' tracking error (measured minus commanded angle) and how it moves with
the base's height and tilt. A convolution over 160 sub-steps has to discover these products
from a few thousand robots and does not (its joint heads stay at chance, docs/results.md);
computed here, a small MLP reads them. Every statistic pools over time, so any window
length works, and all are taken on standardised inputs so that no product underflows the
BatchNorm that follows.
"""

from __future__ import annotations

import numpy as np
import torch
from morphid.schemas.constants import NUM_JOINTS, TARGET_SCALE_RAD
from morphid.schemas.model_inputs import POSE_COLUMNS
from morphid.schemas.rotations import EULER_DIM
from torch import nn

TARGETS = slice(0, NUM_JOINTS)
TWIST = slice(NUM_JOINTS, NUM_JOINTS + 2 * EULER_DIM)  # dx, dy, dz, droll, dpitch, dyaw
POSITIONS = slice(NUM_JOINTS + 2 * EULER_DIM, 2 * NUM_JOINTS + 2 * EULER_DIM)
POSE = slice(POSE_COLUMNS[0], POSE_COLUMNS[-1] + 1)  # base z, roll, pitch
TWIST_DIM, POSE_DIM = 2 * EULER_DIM, len(POSE_COLUMNS)

# Means and spreads: pose (mean, std, first frame), rest posture (targets' mean), tracking
# error (mean, std), twist (mean, std); then the four covariance blocks.
MOMENT_DIM = 3 * POSE_DIM + NUM_JOINTS + 2 * NUM_JOINTS + 2 * TWIST_DIM
COVARIANCE_DIM = NUM_JOINTS * TWIST_DIM + NUM_JOINTS * POSE_DIM + NUM_JOINTS * POSE_DIM + NUM_JOINTS * TWIST_DIM
STATISTICS_DIM = MOMENT_DIM + COVARIANCE_DIM
HIDDEN_FACTOR = 4  # the statistics MLP is HIDDEN_FACTOR * H wide


def covariance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., T, i), (..., T, j) -> (..., i * j): covariance over time, flattened."""
    a = a - a.mean(dim=-2, keepdim=True)
    b = b - b.mean(dim=-2, keepdim=True)
    return torch.einsum("...ti,...tj->...ij", a, b).flatten(-2) / a.shape[-2]


class MotionStatistics(nn.Module):
    """Standardised model inputs (B, T, 33) -> (B, HIDDEN_FACTOR * H) through the statistics
    above, a BatchNorm and one dense layer.

    `std` is the training split's input spread: it converts standardised targets back to
    the joint-angle scale of the standardised positions, so the tracking error is
    `q - (pi/3) target` exactly (up to a constant the covariances remove).
    """

    def __init__(self, std: np.ndarray, width: int, dropout: float) -> None:
        super().__init__()
        std_t = torch.as_tensor(np.asarray(std, dtype=np.float32))
        std_t = torch.where(std_t > 0, std_t, torch.ones_like(std_t))
        self.register_buffer("target_to_position", TARGET_SCALE_RAD * std_t[TARGETS] / std_t[POSITIONS])
        self.norm = nn.BatchNorm1d(STATISTICS_DIM)
        self.dense = nn.Sequential(
            nn.Linear(STATISTICS_DIM, HIDDEN_FACTOR * width),
            nn.ReLU(inplace=True),
            nn.Dropout(dropout),
        )
        self.out_features = HIDDEN_FACTOR * width

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.dense(self.norm(self.statistics(x)))

    def statistics(self, x: torch.Tensor) -> torch.Tensor:
        targets, twist, positions, pose = x[..., TARGETS], x[..., TWIST], x[..., POSITIONS], x[..., POSE]
        error = positions - self.target_to_position * targets
        velocity = torch.diff(positions, dim=1, prepend=positions[:, :1])
        return motion_statistics(targets, positions, error, velocity, twist, pose)


def motion_statistics(
    targets: torch.Tensor,
    positions: torch.Tensor,
    error: torch.Tensor,
    velocity: torch.Tensor,
    twist: torch.Tensor,
    pose: torch.Tensor,
) -> torch.Tensor:
    """The vector above from joint series (..., T, joints) and body series (..., T, 6 | 3),
    time second to last: for all twelve joints here, for one leg's three in trainer.leg_set."""
    return torch.cat(
        [
            pose.mean(dim=-2),
            pose.std(dim=-2),
            pose.select(-2, 0),
            targets.mean(dim=-2),
            error.mean(dim=-2),
            error.std(dim=-2),
            twist.mean(dim=-2),
            twist.std(dim=-2),
            covariance(velocity, twist),
            covariance(positions, pose),
            covariance(error, pose),
            covariance(error, twist),
        ],
        dim=-1,
    )
