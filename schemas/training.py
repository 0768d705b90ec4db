"""The training options: the one contract of what a user may ask of a training run.

The API's train job carries them typed (OpenAPI shows each option's description, default
and bounds; a bad value is a 422 naming it), `morphid train` makes its flags from them,
and the trainer's TrainConfig is these options plus where the data and the registry are.
No torch or Ray here, so a job spec is checked without loading the training stack. The
defaults are the paper's settings (spec 5), except the width H, which defaults to a size
that trains on a laptop CPU.
"""

from __future__ import annotations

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
from morphid.schemas.dataset_format import validate_folder_name
from morphid.schemas.world import SensorModel
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

ArchitectureName = Literal[
    "om",
    "om-rm_xyz",
    "om-pose",
    "stats-mlp",
    "bl-lstm",
    "bl-mlp",
    "mlstm-fcn",
    "legs",
    "legs-mix",
    "legs-faces",
    "legs-steps",
    "legs-noregress",
]
MonitorName = Literal["val_loss", "val_tot_acc"]
DEFAULT_WIDTH = 64  # H; RELEASE_WIDTH reproduces the authors' size
DEFAULT_EPOCHS = 30
DEFAULT_PATIENCE = 10  # epochs without a better monitored metric before stopping
TEST_FRACTION = round(1.0 - TRAIN_FRACTION, 10)  # the paper's 8:2, held-out robots
MAX_EPOCHS = 100_000
MAX_WORKERS = 1024  # Ray Train workers of one run


def validate_model_name(name: str) -> str:
    return validate_folder_name(name, "model name")


class TrainingOptions(BaseModel):
    """How to train: architecture, schedule, augmentations, split and execution. Unknown
    fields are errors, so a misspelt option is refused instead of silently ignored."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    architecture: ArchitectureName = Field("om", description="the classifier's architecture")
    name: str | None = Field(None, description="registered model name; none (JSON null): the architecture's")
    width: int = Field(
        DEFAULT_WIDTH, ge=4, le=4096, description="H, the encoder's and latent's width; the authors used 512"
    )
    epochs: int = Field(
        DEFAULT_EPOCHS, ge=1, le=MAX_EPOCHS, description="maximum epochs; early stopping may end sooner"
    )
    batch_size: int = Field(BATCH_SIZE, ge=1, le=65_536, description="windows per optimiser step")
    learning_rate: float = Field(LEARNING_RATE, gt=0.0, le=1.0, description="Adam learning rate")
    weight_decay: float = Field(WEIGHT_DECAY, ge=0.0, le=1.0, description="Adam weight decay")
    dropout: float = Field(DROPOUT, ge=0.0, lt=1.0, description="dropout probability")
    leg_loss_weight: float = Field(
        LEG_LOSS_WEIGHT, ge=0.0, le=1.0, description="lambda: the leg head's share of the loss"
    )
    noise_std: float = Field(
        0.0, ge=0.0, le=10.0, description="training-time Gaussian observation noise, in feature stds"
    )
    sensors: SensorModel | None = Field(
        None,
        description="train and evaluate on the recordings as these sensors would have made them (noise, a late "
        "pose stream, encoder offsets, drift; drawn per trial from the dataset's seed, the shards unchanged); "
        "none (JSON null): the physics' truth",
    )
    mirror: bool = Field(
        False, description="training-time mirror augmentation: legs 1<->4 and 2<->3 swapped, x, pitch and yaw negated"
    )
    rename_legs: bool = Field(
        False,
        description="training-time augmentation: legs 1 and 2 (and 4 and 3) renamed in half the windows, their "
        "joint labels exchanged and the face pair reversed, so each joint head learns from both right-side legs",
    )
    split_seed: int = Field(0, ge=0, le=2**63 - 1, description="seed of the train / validation / test split by robot")
    test_fraction: float = Field(TEST_FRACTION, gt=0.0, lt=1.0, description="robots held out for evaluation")
    val_fraction: float = Field(
        VALIDATION_FRACTION, gt=0.0, lt=1.0, description="of the other robots, those that pick the best epoch"
    )
    patience: int | None = Field(
        DEFAULT_PATIENCE,
        ge=1,
        le=MAX_EPOCHS,
        description="epochs without a better monitored metric before stopping; none (JSON null): never stop early",
    )
    monitor: MonitorName = Field(
        "val_loss",
        description="what early stopping and the best weights follow: the validation loss, or the "
        "validation 7-head accuracy (a wide model's loss turns up long before its accuracy stops rising)",
    )
    restore_best: bool = Field(True, description="register the weights of the best epoch by `monitor`, not the last")
    bf16: bool = Field(False, description="bfloat16 autocast (CPU or GPU)")
    stream: bool = Field(
        False,
        description="recompute the windows' features from the shards every epoch instead of keeping them in "
        "Ray's object store: for datasets whose windows (~2x the shards) outgrow the object stores and their "
        "spill disks; costs ~1 ms of CPU per window per epoch, and trains the same model",
    )
    workers: int = Field(1, ge=1, le=MAX_WORKERS, description="Ray Train workers")
    use_gpu: bool | None = Field(None, description="train on GPUs; none (JSON null): when the cluster has them")
    max_failures: int = Field(
        0, ge=-1, le=1000, description="worker-group restarts from the last checkpoint; -1 unlimited"
    )
    resume: bool = Field(True, description="continue an interrupted run of the same options on the same dataset")

    @field_validator("name")
    @classmethod
    def _name(cls, name: str | None) -> str | None:
        return None if name is None else validate_model_name(name)

    @model_validator(mode="after")
    def _fractions(self) -> TrainingOptions:
        if self.test_fraction + self.val_fraction * (1.0 - self.test_fraction) >= 1.0:
            raise ValueError("test_fraction and val_fraction leave no robots for training")
        return self
