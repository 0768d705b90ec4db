"""Training-time augmentation that changes the labels: renaming the right-side legs.

The mirror augmentation keeps a window's labels, so it lives in the model; renaming legs 1
and 2 moves each leg's channels to the other leg's heads and reverses the face pair, so it
acts on a batch's windows and labels together. It makes each joint head learn from both
right-side legs, mounted on every face of either: the reading of a leg's joint codes from
its motion does not depend on which leg slot the leg has.
"""

from __future__ import annotations

import torch
from morphid.schemas.constants import NUM_JOINT_HEADS
from morphid.schemas.model_inputs import LEG_RENAME_PERMUTATION
from morphid.schemas.morphology import RENAMED_LEG_CLASS

_JOINTS_PER_LEG = NUM_JOINT_HEADS // 2
# Label columns: the leg class, then c1..c3 of leg 1 and of leg 2; renaming swaps the groups.
_LABEL_PERMUTATION = torch.tensor(
    [0, *range(1 + _JOINTS_PER_LEG, 1 + NUM_JOINT_HEADS), *range(1, 1 + _JOINTS_PER_LEG)], dtype=torch.long
)
_INPUT_PERMUTATION = torch.as_tensor(LEG_RENAME_PERMUTATION, dtype=torch.long)
_LEG_CLASS = torch.tensor(RENAMED_LEG_CLASS, dtype=torch.long)


def rename_legs(features: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Windows (B, T, inputs) and labels (B, 7) of the same robots with legs 1 <-> 2 and 4 <-> 3 renamed."""
    renamed = labels.index_select(1, _LABEL_PERMUTATION.to(labels.device))
    renamed[:, 0] = _LEG_CLASS.to(labels.device)[labels[:, 0]].to(labels.dtype)
    return features.index_select(-1, _INPUT_PERMUTATION.to(features.device)), renamed


def rename_half(features: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Each window renamed with probability 1/2, drawn from torch's global generator (which
    the training loop seeds per epoch, so runs stay reproducible)."""
    flip = torch.rand(len(labels), device=features.device) < 0.5
    renamed_features, renamed_labels = rename_legs(features, labels)
    return (
        torch.where(flip[:, None, None], renamed_features, features),
        torch.where(flip[:, None], renamed_labels, labels),
    )
