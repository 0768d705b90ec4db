"""What a training run asks for: one validated object the CLI and the coordinator both build.

No torch or Ray import here, so a job spec can be checked (and an API can document it)
without loading the training stack. The defaults are the paper's settings (spec 5), except
the width H, which defaults to a size that trains on a laptop CPU.
"""

from __future__ import annotations

import hashlib
import json
from typing import Literal

from morphid.schemas.constants import (
    BATCH_SIZE,
    DROPOUT,
    LEARNING_RATE,
    LEG_LOSS_WEIGHT,
    TRAIN_FRACTION,
    VALIDATION_FRACTION,
    WEIGHT_DECAY,
)
from morphid.schemas.dataset_format import DATASET_ID_PATTERN, NAME_MAX_LENGTH
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

ArchitectureName = Literal["om", "om-rm_xyz", "om-pose", "stats-mlp", "bl-lstm", "bl-mlp", "mlstm-fcn"]
MonitorName = Literal["val_loss", "val_tot_acc"]
DEFAULT_WIDTH = 64  # H; RELEASE_WIDTH reproduces the authors' size
DEFAULT_EPOCHS = 30
DEFAULT_PATIENCE = 10  # epochs without a better monitored metric before stopping
TEST_FRACTION = round(1.0 - TRAIN_FRACTION, 10)  # the paper's 8:2, held-out robots
# Fields that change where or how fast a run executes, not what it computes: a rerun that
# differs only in these resumes the same run.
_EXECUTION_FIELDS = frozenset({"workers", "use_gpu", "max_failures", "resume"})


def validate_model_name(name: str) -> str:
    """The name itself if it is safe as a folder (models/<name>/), else ValueError.

    Same rule as dataset ids: lower-case letters, digits, '.', '_', '-', no '..'.
    """
    if len(name) > NAME_MAX_LENGTH or not DATASET_ID_PATTERN.fullmatch(name):
        raise ValueError(
            f"model name {name!r} must be 1-64 characters of a-z, 0-9, '.', '_', '-', "
            "start with a letter or digit and contain no '..'"
        )
    return name


class TrainConfig(BaseModel):
    """One training run: dataset in, a registered model version out. Unknown fields are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    dataset: str = Field(description="dataset root: a local path or a pyarrow URI")
    registry: str = Field(description="model registry root folder, e.g. $MORPHID_HOME/models")
    architecture: ArchitectureName = "om"
    name: str | None = Field(None, description="registered model name (default: the architecture)")
    width: int = Field(DEFAULT_WIDTH, ge=4, le=4096, description="H: encoder and latent width")
    epochs: int = Field(DEFAULT_EPOCHS, ge=1, le=100_000)
    batch_size: int = Field(BATCH_SIZE, ge=1, le=65_536)
    learning_rate: float = Field(LEARNING_RATE, gt=0.0)
    weight_decay: float = Field(WEIGHT_DECAY, ge=0.0)
    dropout: float = Field(DROPOUT, ge=0.0, lt=1.0)
    leg_loss_weight: float = Field(LEG_LOSS_WEIGHT, ge=0.0, le=1.0, description="lambda")
    noise_std: float = Field(0.0, ge=0.0, description="training-time Gaussian noise, in feature stds")
    mirror: bool = Field(
        False, description="training-time mirror augmentation: legs 1<->4 and 2<->3 swapped, x, pitch and yaw negated"
    )
    split_seed: int = Field(0, ge=0)
    test_fraction: float = Field(TEST_FRACTION, gt=0.0, lt=1.0, description="robots held out for evaluation")
    val_fraction: float = Field(VALIDATION_FRACTION, gt=0.0, lt=1.0, description="of the rest, for early stopping")
    patience: int | None = Field(DEFAULT_PATIENCE, ge=1, description="None: never stop early")
    monitor: MonitorName = Field(
        "val_loss",
        description="what early stopping and the best weights follow: the validation loss, or the "
        "validation 7-head accuracy (a wide model's loss turns up long before its accuracy stops rising)",
    )
    restore_best: bool = Field(True, description="register the weights of the best epoch by `monitor`, not the last")
    bf16: bool = Field(False, description="bfloat16 autocast (CPU or GPU)")
    workers: int = Field(1, ge=1, le=1024, description="Ray Train workers")
    use_gpu: bool | None = Field(None, description="None: use GPUs when the cluster has them")
    max_failures: int = Field(0, ge=-1, description="worker-group restarts from the last checkpoint; -1 unlimited")
    resume: bool = Field(True, description="continue an interrupted run of the same config")

    @field_validator("name")
    @classmethod
    def _name(cls, name: str | None) -> str | None:
        return None if name is None else validate_model_name(name)

    @model_validator(mode="after")
    def _fractions(self) -> TrainConfig:
        if self.test_fraction + self.val_fraction * (1.0 - self.test_fraction) >= 1.0:
            raise ValueError("test_fraction and val_fraction leave no robots for training")
        return self

    @property
    def model_name(self) -> str:
        return self.name or self.architecture

    @property
    def run_id(self) -> str:
        """A folder name for the run's checkpoints, the same for every rerun of this config,
        so a run interrupted by a crash is found and resumed by simply running it again."""
        semantic = self.model_dump(mode="json", exclude=set(_EXECUTION_FIELDS))
        digest = hashlib.sha256(json.dumps(semantic, sort_keys=True).encode()).hexdigest()
        return f"{self.model_name}-{digest[:16]}"
