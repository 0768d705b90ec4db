"""The leg-set classifier: one predictor per leg, shared by the four legs, with the family's
symmetries built in rather than augmented.

A leg's three codes are a property of that leg: its chain, mounted on a face, moves the
body through its contacts. Legs 4 and 3 are the mirror images of legs 1 and 2, and legs 1
and 2 are only names, so the group of the four relabellings {identity, mirror, rename,
both} (the Klein group, which acts on the four legs by exchanging them) maps every
recording to a recording of the same body. Here each leg becomes a token: the motion
statistics of its own joints with the body's motion, the left legs' seen in the mirror
(where they are right legs with their partners' codes). One encoder reads every token, so
each robot teaches it four legs, not one, and the model's answer relabels exactly as its
input does, for every window. An optional layer across the tokens (GroupMix) mixes each
leg with the legs the mirror, the renaming and both map it to, by weights that depend
only on which relabelling relates them; it lowered the validation accuracy
(docs/results.md), so the chosen model reads each leg alone. The face decides which
contacts a joint's motion makes, so the joint head can be conditioned on the leg's face,
the joints' probabilities then the face posterior's mixture of them; that lowered the
validation accuracy too (each face's head learns from a sixth of the legs), so the chosen
model's joint head reads the token alone.

A leg's covariances with the body mix in every other leg's motion (the gait moves them
together), so a token also carries its leg's rows of a ridge regression of the body's
twist on all twelve joint velocities and of its pose on their angles: the leg's Jacobian
with the others' share taken out. That is the part the joints gain most from
(docs/results.md, the ablation).

Standardisation uses the training statistics averaged over the four relabellings, so it
commutes with them too; everything after it is built from relabelling-equivariant parts.
"""

from __future__ import annotations

import numpy as np
import torch
from morphid.schemas.constants import NUM_JOINT_CODES, NUM_JOINTS, NUM_LEGS, RIGHT_FACES, TARGET_SCALE_RAD
from morphid.schemas.model_inputs import LEG_RENAME_PERMUTATION, MIRROR_PERMUTATION, MIRROR_SIGN, POSE_COLUMNS
from morphid.schemas.morphology import LEG_PAIRS
from morphid.schemas.rotations import EULER_DIM
from morphid.trainer.statistics import motion_statistics
from torch import nn

JOINTS_PER_LEG = NUM_JOINTS // NUM_LEGS
NAMED_LEGS = 2  # legs 1 and 2: the code names them, 4 and 3 are their mirrors
TOKENS = NUM_LEGS  # token index = 2 * view + slot: leg 1, leg 2, leg 4 (mirrored), leg 3 (mirrored)
RELABELLINGS = 4  # token k relabelled by g is token k ^ g: 1 renames, 2 mirrors, 3 does both
RIGHT_FACE_COUNT = len(RIGHT_FACES)
_TWIST = slice(NUM_JOINTS, NUM_JOINTS + 2 * EULER_DIM)
_POSITIONS = slice(NUM_JOINTS + 2 * EULER_DIM, 2 * NUM_JOINTS + 2 * EULER_DIM)
_POSE = slice(POSE_COLUMNS[0], POSE_COLUMNS[-1] + 1)
TWIST_DIM, POSE_DIM = 2 * EULER_DIM, len(POSE_COLUMNS)
# Per token: the body's pose (mean, std, first) and twist (mean, std) as its view sees them;
# the leg's targets' mean, tracking error's mean and std; four covariances of the leg's
# joints with the body, as in trainer.statistics but for three joints.
TOKEN_DIM = (
    3 * POSE_DIM + 2 * TWIST_DIM + 3 * JOINTS_PER_LEG + JOINTS_PER_LEG * (TWIST_DIM + POSE_DIM + POSE_DIM + TWIST_DIM)
)
# Optionally, the body's twist and pose regressed on all twelve joints (ridge): a leg's rows
# of the coefficients, its Jacobian with the other legs' motion taken out.
REGRESSION_DIM = JOINTS_PER_LEG * (TWIST_DIM + POSE_DIM)
RIDGE = 1e-2  # the ridge, as a fraction of the mean variance of the regressors
STEP_WIDTH = 64  # the per-sub-step MLP of the optional learnt statistics
_PAIR_FACES = torch.tensor([[RIGHT_FACES.index(a), RIGHT_FACES.index(b)] for a, b in LEG_PAIRS], dtype=torch.long)


def relabellings() -> list[tuple[np.ndarray, np.ndarray]]:
    """(column permutation, sign) of each relabelling g of the model inputs, in token-XOR
    order: input g(x)[c] = sign[c] * x[permutation[c]]."""
    identity = np.arange(len(MIRROR_PERMUTATION))
    ones = np.ones(len(MIRROR_SIGN), np.float32)
    rename = np.asarray(LEG_RENAME_PERMUTATION)
    return [
        (identity, ones),
        (rename, ones),
        (MIRROR_PERMUTATION, MIRROR_SIGN),
        (rename[MIRROR_PERMUTATION], MIRROR_SIGN),
    ]


def symmetric_moments(mean: np.ndarray, std: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The training split's per-column mean and std pooled over the four relabellings (each
    an equal share of a symmetric data set), so standardising commutes with them."""
    mean, var = np.asarray(mean, np.float64), np.asarray(std, np.float64) ** 2
    images = [(sign * mean[perm], var[perm]) for perm, sign in relabellings()]
    pooled_mean = np.mean([m for m, _ in images], axis=0)
    pooled_var = np.mean([v + (m - pooled_mean) ** 2 for m, v in images], axis=0)
    return pooled_mean, np.sqrt(pooled_var)


class GroupMix(nn.Module):
    """h'_k = sum over relabellings g of W_g h_{k ^ g}: the general linear map that commutes
    with relabelling the legs; a residual block around it."""

    def __init__(self, width: int, dropout: float) -> None:
        super().__init__()
        self.mix = nn.Linear(RELABELLINGS * width, width)
        self.norm = nn.BatchNorm1d(width)
        self.dropout = nn.Dropout(dropout)
        self.register_buffer("related", torch.tensor([[k ^ g for g in range(RELABELLINGS)] for k in range(TOKENS)]))

    def forward(self, h: torch.Tensor) -> torch.Tensor:  # (B, tokens, H)
        related = h[:, self.related].flatten(2)  # (B, tokens, relabellings * H)
        mixed = self.norm(self.mix(related).flatten(0, 1)).unflatten(0, h.shape[:2])
        return h + self.dropout(torch.relu(mixed))


class LegSetClassifier(nn.Module):
    """Model inputs (B, T, 33) -> the 7 heads' log-probabilities (leg class, then c1..c3 of
    legs 1 and 2), from four leg tokens through one shared encoder.

    mix: the layer across legs (off: each leg is read alone); faces: joints conditioned on
    the leg's face (off: one joint head per leg, blind to the face); regress: the
    body-on-joints regression in each token; sequence: statistics learnt per sub-step
    (StepEncoder) beside the chosen ones."""

    def __init__(
        self,
        architecture: str,
        width: int,
        mean: np.ndarray,
        std: np.ndarray,
        dropout: float,
        noise_std: float,
        *,
        mix: bool,
        faces: bool,
        regress: bool,
        sequence: bool,
    ) -> None:
        super().__init__()
        self.architecture = architecture
        self.noise_std = noise_std
        pooled_mean, pooled_std = symmetric_moments(mean, std)
        pooled_std = np.where(pooled_std > 0, pooled_std, 1.0)
        self.register_buffer("mean", torch.as_tensor(pooled_mean, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(1.0 / pooled_std, dtype=torch.float32))
        self.register_buffer("mirror_permutation", torch.as_tensor(MIRROR_PERMUTATION, dtype=torch.long))
        self.register_buffer("mirror_sign", torch.as_tensor(MIRROR_SIGN))
        ratio = TARGET_SCALE_RAD * pooled_std[:JOINTS_PER_LEG] / pooled_std[_POSITIONS][:JOINTS_PER_LEG]
        self.register_buffer("target_to_position", torch.as_tensor(ratio, dtype=torch.float32))
        self.regress = regress
        token_dim = TOKEN_DIM + (REGRESSION_DIM if regress else 0)
        self.norm = nn.BatchNorm1d(token_dim)
        self.steps = StepEncoder(STEP_WIDTH) if sequence else None
        self.encode = nn.Sequential(
            nn.Linear(token_dim + (self.steps.out_features if self.steps else 0), width),
            nn.ReLU(inplace=True),
            nn.Dropout(dropout),
            nn.Linear(width, width),
            nn.ReLU(inplace=True),
        )
        self.mix = GroupMix(width, dropout) if mix else None
        self.faces = faces
        self.face_head = nn.Linear(width, RIGHT_FACE_COUNT)
        conditions = RIGHT_FACE_COUNT if faces else 1
        self.joint_head = nn.Linear(width, conditions * JOINTS_PER_LEG * NUM_JOINT_CODES)
        self.register_buffer("pair_faces", _PAIR_FACES.clone(), persistent=False)
        self.register_buffer("face_of_class", _face_of_class(), persistent=False)

    def tokens(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, 33) -> (B, 4, H): each leg's statistics, encoded."""
        z = (x - self.mean) * self.scale
        if self.training and self.noise_std > 0:
            z = z + self.noise_std * torch.randn_like(z)
        views = torch.stack([z, z.index_select(-1, self.mirror_permutation) * self.mirror_sign], dim=1)
        series = leg_series(views, self.target_to_position)
        stats = leg_statistics(series)  # (B, 4, TOKEN_DIM)
        if self.regress:
            stats = torch.cat([stats, leg_regression(views)], dim=-1)
        stats = self.norm(stats.flatten(0, 1)).unflatten(0, stats.shape[:2])
        if self.steps is not None:
            stats = torch.cat([stats, self.steps(series)], dim=-1)
        h = self.encode(stats)
        return self.mix(h) if self.mix is not None else h

    def get_latent(self, x: torch.Tensor) -> torch.Tensor:
        """(B, H): the tokens' mean, unchanged by relabelling the legs."""
        return self.tokens(x).mean(dim=1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        h = self.tokens(x)
        named = h.shape[0], NAMED_LEGS  # a named leg's evidence: its own token and its mirror's
        face = self.face_head(h).unflatten(1, (2, NAMED_LEGS)).sum(dim=1)  # (B, 2, faces)
        pair = face[:, 0, self.pair_faces[:, 0]] + face[:, 1, self.pair_faces[:, 1]]
        leg_log_p = torch.log_softmax(pair, dim=1)  # (B, 30)
        joints = self.joint_head(h).unflatten(1, (2, NAMED_LEGS)).sum(dim=1)
        joints = torch.log_softmax(joints.reshape(*named, -1, JOINTS_PER_LEG, NUM_JOINT_CODES), dim=-1)
        if self.faces:
            face_log_p = torch.logsumexp(leg_log_p[:, None, :, None] + self.face_of_class, dim=2)  # (B, 2, faces)
            joints = torch.logsumexp(face_log_p[..., None, None] + joints, dim=2)  # (B, 2, 3, codes)
        else:
            joints = joints[:, :, 0]
        return (leg_log_p, *joints.flatten(1, 2).unbind(1))


def _face_of_class() -> torch.Tensor:
    """(2, 30, 6): 0 where leg class k puts named leg s on right face f, else -inf; a
    logsumexp over k against it is each leg's face marginal."""
    mask = torch.full((NAMED_LEGS, len(LEG_PAIRS), RIGHT_FACE_COUNT), -torch.inf)
    for k, pair in enumerate(_PAIR_FACES.tolist()):
        for slot, face in enumerate(pair):
            mask[slot, k, face] = 0.0
    return mask


SERIES_DIM = 4 * JOINTS_PER_LEG + TWIST_DIM + POSE_DIM  # per sub-step: a leg's joints and the body


def leg_series(views: torch.Tensor, target_to_position: torch.Tensor) -> torch.Tensor:
    """Standardised views (B, 2, T, 33) (the recording and its mirror) -> (B, 4, T, SERIES_DIM),
    token 2 * view + slot: legs 1 and 2 of each view, per sub-step their joints' targets,
    angles, tracking errors and velocities, then the view's body twist and pose."""
    legs = (*views.shape[:3], NUM_LEGS, JOINTS_PER_LEG)
    targets = views[..., :NUM_JOINTS].reshape(legs)[..., :NAMED_LEGS, :].movedim(3, 2)  # (B, 2, slot, T, 3)
    positions = views[..., _POSITIONS].reshape(legs)[..., :NAMED_LEGS, :].movedim(3, 2)
    body = views[..., NUM_JOINTS : NUM_JOINTS + TWIST_DIM].unsqueeze(2)  # the twist
    body = torch.cat([body, views[..., _POSE].unsqueeze(2)], dim=-1).expand(-1, -1, NAMED_LEGS, -1, -1)
    error = positions - target_to_position * targets
    velocity = torch.diff(positions, dim=3, prepend=positions[:, :, :, :1])
    return torch.cat([targets, positions, error, velocity, body], dim=-1).flatten(1, 2)


def leg_statistics(series: torch.Tensor) -> torch.Tensor:
    """(B, 4, T, SERIES_DIM) -> (B, 4, TOKEN_DIM): each token's moments and covariances."""
    targets, positions, error, velocity, twist, pose = series.split((JOINTS_PER_LEG,) * 4 + (TWIST_DIM, POSE_DIM), -1)
    return motion_statistics(targets, positions, error, velocity, twist, pose)


class StepEncoder(nn.Module):
    """A token's sub-steps through one small MLP, then its mean and max over time: statistics
    of the motion learnt rather than chosen."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.step = nn.Sequential(
            nn.Linear(SERIES_DIM, width), nn.ReLU(inplace=True), nn.Linear(width, width), nn.ReLU(inplace=True)
        )
        self.out_features = 2 * width

    def forward(self, series: torch.Tensor) -> torch.Tensor:  # (B, 4, T, SERIES_DIM) -> (B, 4, 2 * width)
        steps = self.step(series)
        return torch.cat([steps.mean(dim=2), steps.amax(dim=2)], dim=-1)


def leg_regression(views: torch.Tensor) -> torch.Tensor:
    """Standardised views (B, 2, T, 33) -> (B, 4, REGRESSION_DIM): per view, the body's twist
    regressed on the twelve joints' velocities and its pose on their angles; each token
    takes its leg's rows."""
    positions = views[..., _POSITIONS].float()
    velocity = torch.diff(positions, dim=2, prepend=positions[:, :, :1])
    coefficients = torch.cat(
        [_ridge(velocity, views[..., _TWIST].float()), _ridge(positions, views[..., _POSE].float())], -1
    )
    legs = coefficients.unflatten(2, (NUM_LEGS, JOINTS_PER_LEG))[:, :, :NAMED_LEGS]  # (B, 2, slot, 3, 9)
    return legs.flatten(-2).flatten(1, 2).to(views.dtype)


def _ridge(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(..., T, i), (..., T, j) -> (..., i, j): ridge least squares of y on x over time."""
    x = x - x.mean(dim=-2, keepdim=True)
    y = y - y.mean(dim=-2, keepdim=True)
    gram = x.transpose(-1, -2) @ x / x.shape[-2]
    scale = gram.diagonal(dim1=-2, dim2=-1).mean(dim=-1)[..., None, None] + 1e-12
    eye = torch.eye(x.shape[-1], device=x.device, dtype=x.dtype)
    return torch.linalg.solve(gram + RIDGE * scale * eye, x.transpose(-1, -2) @ y / x.shape[-2])
