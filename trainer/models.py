"""The classifiers of spec 5: an encoder, a 2-layer MLP to the latent z, seven linear heads.

Every architecture takes model inputs (B, T, 33: schemas.model_inputs.INPUT_NAMES) and returns 7 logits tensors, (B, 30) for
the leg pattern and (B, 12) for each joint head. Standardisation (and the column selection
of OM-rm_xyz) is the model's first layer, with the training split's statistics as buffers,
so a saved state dict is all a predictor needs. Encoders pool over time, so any T works
except for BL-MLP, whose first layer is sized for one T.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import get_args

import numpy as np
import torch
from morphid.schemas.constants import (
    CONV_KERNELS,
    CONV_WIDTH_FACTORS,
    LSTM_GRADIENT_CLIP,
    LSTM_LAYERS,
    NUM_FEATURES,
    NUM_JOINT_CODES,
    NUM_JOINT_HEADS,
    NUM_LEG_CLASSES,
    SE_REDUCTION,
)
from morphid.schemas.model_inputs import MIRROR_PERMUTATION, MIRROR_SIGN, POSE_COLUMNS, XYZ_COLUMNS
from morphid.schemas.training import ArchitectureName
from morphid.trainer.leg_set import LegSetClassifier
from morphid.trainer.statistics import MotionStatistics
from torch import nn

HEAD_SIZES: tuple[int, ...] = (NUM_LEG_CLASSES, *(NUM_JOINT_CODES,) * NUM_JOINT_HEADS)
ALL_COLUMNS: tuple[int, ...] = tuple(range(NUM_FEATURES))
MIN_WINDOW = sum(k - 1 for k in CONV_KERNELS) + 1  # shortest T the unpadded convolutions take
Logits = tuple[torch.Tensor, ...]


class Standardise(nn.Module):
    """Selects the model's input columns and maps them to zero mean, unit variance.

    In training mode it adds Gaussian noise of `noise_std` (in standardised units): the
    optional observation-noise augmentation, off at evaluation by construction.
    """

    def __init__(self, mean: np.ndarray, std: np.ndarray, columns: tuple[int, ...], noise_std: float = 0.0) -> None:
        super().__init__()
        columns_t = torch.as_tensor(columns, dtype=torch.long)
        std_t = torch.as_tensor(np.asarray(std, dtype=np.float32))
        self.register_buffer("columns", columns_t)
        self.register_buffer("mean", torch.as_tensor(np.asarray(mean, dtype=np.float32))[columns_t])
        self.register_buffer("scale", 1.0 / torch.where(std_t > 0, std_t, torch.ones_like(std_t))[columns_t])
        self.noise_std = noise_std

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (x.index_select(-1, self.columns) - self.mean) * self.scale
        if self.training and self.noise_std > 0:
            x = x + self.noise_std * torch.randn_like(x)
        return x


class MirrorAugment(nn.Module):
    """In training, replaces each window by its mirror image with probability 1/2: the
    family's left-right symmetry makes that a recording of the same robot, same labels."""

    def __init__(self, enabled: bool) -> None:
        super().__init__()
        self.enabled = enabled
        self.register_buffer("permutation", torch.as_tensor(MIRROR_PERMUTATION, dtype=torch.long), persistent=False)
        self.register_buffer("sign", torch.as_tensor(MIRROR_SIGN), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, T, inputs)
        if not (self.training and self.enabled):
            return x
        flip = torch.rand(x.shape[0], 1, 1, device=x.device) < 0.5
        return torch.where(flip, x.index_select(-1, self.permutation) * self.sign, x)


class SqueezeExcite(nn.Module):
    """Channel attention (Hu et al. 2018): rescale channels by a gate from their time mean."""

    def __init__(self, channels: int, reduction: int = SE_REDUCTION) -> None:
        super().__init__()
        hidden = max(1, channels // reduction)
        self.gate = nn.Sequential(
            nn.Linear(channels, hidden, bias=False),
            nn.ReLU(inplace=True),
            nn.Linear(hidden, channels, bias=False),
            nn.Sigmoid(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, C, T)
        return x * self.gate(x.mean(dim=2)).unsqueeze(2)


class ConvSEEncoder(nn.Module):
    """OM's encoder: 3 x (Conv1d, BatchNorm, ReLU, Dropout, SE), then the mean over time."""

    def __init__(self, inputs: int, width: int, dropout: float) -> None:
        super().__init__()
        widths = [inputs, *(f * width for f in CONV_WIDTH_FACTORS)]
        self.blocks = nn.Sequential(
            *(
                nn.Sequential(
                    nn.Conv1d(c_in, c_out, kernel),
                    nn.BatchNorm1d(c_out),
                    nn.ReLU(inplace=True),
                    nn.Dropout(dropout),
                    SqueezeExcite(c_out),
                )
                for c_in, c_out, kernel in zip(widths, widths[1:], CONV_KERNELS)
            )
        )
        self.out_features = widths[-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, T, C) -> (B, H)
        return self.blocks(x.transpose(1, 2)).mean(dim=2)


class LSTMEncoder(nn.Module):
    """BL-LSTM's encoder: 2 LSTM layers; the last layer's final hidden state."""

    def __init__(self, inputs: int, width: int) -> None:
        super().__init__()
        self.lstm = nn.LSTM(inputs, width, num_layers=LSTM_LAYERS, batch_first=True)
        self.out_features = width

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """On a CPU the recurrence runs in fp32 even under bf16 autocast: oneDNN has no bf16
        LSTM primitive on every CPU ("could not create a primitive descriptor" on some)."""
        if x.device.type == "cpu":
            with torch.autocast("cpu", enabled=False):
                _, (hidden, _) = self.lstm(x.float())
        else:
            _, (hidden, _) = self.lstm(x)
        return hidden[-1]


class MLPEncoder(nn.Module):
    """BL-MLP's encoder: dense layers on the flattened (T x C) window, widths 2H then H."""

    def __init__(self, inputs: int, width: int, window: int, dropout: float) -> None:
        super().__init__()
        self.window = window
        self.layers = nn.Sequential(
            nn.Flatten(),
            nn.Linear(window * inputs, 2 * width),
            nn.ReLU(inplace=True),
            nn.Dropout(dropout),
            nn.Linear(2 * width, width),
            nn.ReLU(inplace=True),
        )
        self.out_features = width

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[1] != self.window:
            raise ValueError(f"BL-MLP was built for windows of {self.window} sub-steps, got {x.shape[1]}")
        return self.layers(x)


class LSTMConvEncoder(nn.Module):
    """The release's MLSTM-FCN: the LSTM and the conv-SE encoders side by side, concatenated."""

    def __init__(self, inputs: int, width: int, dropout: float) -> None:
        super().__init__()
        self.lstm = LSTMEncoder(inputs, width)
        self.conv = ConvSEEncoder(inputs, width, dropout)
        self.out_features = self.lstm.out_features + self.conv.out_features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.lstm(x), self.conv(x)], dim=1)


@dataclass(frozen=True)
class Architecture:
    """One entry of the registry: how to build the encoder and how to train it."""

    label: str  # as the paper names it
    columns: tuple[int, ...]  # model input columns of INPUT_NAMES
    build_encoder: Callable[[int, int, int, float], nn.Module] | None  # (inputs, width, window, dropout)
    gradient_clip: float | None = None  # max gradient norm, for recurrent encoders
    statistics: bool = False  # a MotionStatistics branch beside the encoder (needs all inputs)
    # a whole classifier of its own instead of encoder -> latent -> heads:
    # (architecture, width, mean, std, dropout, noise_std) -> module
    classifier: Callable[[str, int, np.ndarray, np.ndarray, float, float], nn.Module] | None = None


LEG_SET_PARTS = {"mix": False, "faces": False, "regress": True, "sequence": False}  # trainer.leg_set as chosen


def _leg_set(label: str, **changed: bool) -> Architecture:
    """A leg-set classifier with `changed` parts of LEG_SET_PARTS switched."""
    parts = {**LEG_SET_PARTS, **changed}
    return Architecture(
        label,
        ALL_COLUMNS + POSE_COLUMNS,
        None,
        classifier=lambda a, h, m, s, p, n: LegSetClassifier(a, h, m, s, p, n, **parts),
    )


ARCHITECTURES: dict[str, Architecture] = {
    "om": Architecture("OM", ALL_COLUMNS, lambda c, h, t, p: ConvSEEncoder(c, h, p)),
    "om-rm_xyz": Architecture(
        "OM-rm_xyz",
        tuple(c for c in ALL_COLUMNS if c not in XYZ_COLUMNS),
        lambda c, h, t, p: ConvSEEncoder(c, h, p),
    ),
    "om-pose": Architecture("OM-pose", ALL_COLUMNS + POSE_COLUMNS, lambda c, h, t, p: ConvSEEncoder(c, h, p)),
    "stats-mlp": Architecture("Stats-MLP", ALL_COLUMNS + POSE_COLUMNS, None, statistics=True),
    "bl-lstm": Architecture("BL-LSTM", ALL_COLUMNS, lambda c, h, t, p: LSTMEncoder(c, h), LSTM_GRADIENT_CLIP),
    "bl-mlp": Architecture("BL-MLP", ALL_COLUMNS, lambda c, h, t, p: MLPEncoder(c, h, t, p)),
    "mlstm-fcn": Architecture(
        "MLSTM-FCN", ALL_COLUMNS, lambda c, h, t, p: LSTMConvEncoder(c, h, p), LSTM_GRADIENT_CLIP
    ),
    "legs": _leg_set("Leg-Set"),
    "legs-mix": _leg_set("Leg-Set+mix", mix=True),  # with the layer across legs (GroupMix)
    "legs-faces": _leg_set("Leg-Set+faces", faces=True),  # with joint heads conditioned on the face
    "legs-steps": _leg_set("Leg-Set+steps", mix=True, faces=True, sequence=True),  # all that and learnt statistics
    "legs-noregress": _leg_set("Leg-Set-noregress", regress=False),  # ablation: no body-on-joints regression
}
if set(ARCHITECTURES) != set(get_args(ArchitectureName)):  # the config's names must be buildable
    raise AssertionError(f"registry {sorted(ARCHITECTURES)} != config names {get_args(ArchitectureName)}")


class MorphologyClassifier(nn.Module):
    """Standardise -> encoder and/or motion statistics -> latent MLP (z) -> 7 linear heads."""

    def __init__(
        self,
        architecture: str,
        width: int,
        window: int,
        mean: np.ndarray,
        std: np.ndarray,
        dropout: float = 0.0,
        noise_std: float = 0.0,
        mirror: bool = False,
    ) -> None:
        super().__init__()
        spec = ARCHITECTURES[architecture]
        self.architecture = architecture
        self.mirror = MirrorAugment(mirror)
        self.input = Standardise(mean, std, spec.columns, noise_std)
        self.encoder = spec.build_encoder(len(spec.columns), width, window, dropout) if spec.build_encoder else None
        self.statistics = MotionStatistics(std, width, dropout) if spec.statistics else None
        encoded = sum(m.out_features for m in (self.encoder, self.statistics) if m is not None)
        self.latent = nn.Sequential(  # dropout on the first MLP layer only (spec 5)
            nn.Linear(encoded, width),
            nn.Dropout(dropout),
            nn.BatchNorm1d(width),
            nn.ReLU(inplace=True),
            nn.Linear(width, width),
            nn.BatchNorm1d(width),
            nn.ReLU(inplace=True),
        )
        self.heads = nn.ModuleList(nn.Linear(width, size) for size in HEAD_SIZES)

    def get_latent(self, x: torch.Tensor) -> torch.Tensor:
        """z (B, H): the morphology embedding the heads decode."""
        x = self.input(self.mirror(x))
        encoded = [m(x) for m in (self.encoder, self.statistics) if m is not None]
        return self.latent(torch.cat(encoded, dim=1) if len(encoded) > 1 else encoded[0])

    def forward(self, x: torch.Tensor) -> Logits:
        z = self.get_latent(x)
        return tuple(head(z) for head in self.heads)


Classifier = MorphologyClassifier | LegSetClassifier


def build_model(
    architecture: str,
    width: int,
    window: int,
    mean: np.ndarray,
    std: np.ndarray,
    dropout: float = 0.0,
    noise_std: float = 0.0,
    mirror: bool = False,
) -> Classifier:
    """A fresh classifier; raises ValueError for an unknown name or a too-short window.
    `mirror` augments the models that do not hold the mirror symmetry by construction."""
    if architecture not in ARCHITECTURES:
        raise ValueError(f"unknown architecture {architecture!r}; known: {', '.join(ARCHITECTURES)}")
    if window < MIN_WINDOW:
        raise ValueError(f"windows must have at least {MIN_WINDOW} sub-steps, got {window}")
    spec = ARCHITECTURES[architecture]
    if spec.classifier is not None:
        return spec.classifier(architecture, width, mean, std, dropout, noise_std)
    return MorphologyClassifier(architecture, width, window, mean, std, dropout, noise_std, mirror)
