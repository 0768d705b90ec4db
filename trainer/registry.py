"""The model registry: models/<name>/<version>/ folders that are complete or absent.

```
<root>/<name>/<version>/model.json   ModelCard: architecture, features, normalisation,
                                     label tables, dataset id and sha, split, metrics
<root>/<name>/<version>/weights.pt   state dict (load with weights_only=True)
<root>/<name>/<version>/splits.json  the codes of each split
<root>/<name>/<version>/history.json per-epoch metrics
<root>/<name>/<version>/report.*     evaluation on the held-out robots, with plots
```
A version is written into a staging folder next to it and renamed into place, so readers
never see half a model, and two publishers racing for the same number cannot both win:
the loser's rename fails on the winner's (non-empty) folder and it takes the next number.
Names are checked before they touch a path. No torch here: listing models is cheap.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Literal

from morphid.schemas.training import validate_model_name
from morphid.trainer.splits import RobotSplit
from pydantic import BaseModel, ConfigDict, Field

CARD_FORMAT_VERSION = 1
MODEL_FILE = "model.json"
SPLITS_FILE = "splits.json"
HISTORY_FILE = "history.json"
_STAGING_PREFIX = ".staging-"
PUBLISHED_MODE = 0o755


class ModelNotFoundError(LookupError):
    """No such model name, or no such version of it."""


class _Card(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ArchitectureCard(_Card):
    name: str  # registry key, e.g. "om"
    label: str  # as the paper names it, e.g. "OM"
    width: int
    window: int  # T the model was trained on (and the only one BL-MLP takes)
    dropout: float
    columns: list[int]  # the feature columns it reads


class FeatureCard(_Card):
    names: list[str]  # the 30 model-input columns, spec 4
    window: int
    steps: int
    substeps_per_step: int


class NormalisationCard(_Card):
    mean: list[float]
    std: list[float]
    count: int  # training sub-steps the moments came from


class LabelCard(_Card):
    heads: list[str]
    head_sizes: list[int]
    leg_pairs: list[tuple[int, int]]  # class k = (face of leg 1, face of leg 2)
    unordered_leg_pairs: list[tuple[int, int]]


class DatasetRef(_Card):
    id: str
    sha256: str  # of the dataset's meta/info.json, which lists every shard's sha256
    root: str
    robots: int
    trials: int


class SplitCard(_Card):
    seed: int
    test_fraction: float
    val_fraction: float
    robots: dict[str, int]  # distinct codes per split; the codes are in splits.json


class TrainingCard(_Card):
    config: dict[str, Any]  # the TrainConfig as run
    epochs_run: int
    best_epoch: int
    best_val_loss: float
    stopped_early: bool
    # why it ended: "early_stopping" (patience ran out before the last epoch) or "epochs";
    # None in cards written before it was recorded
    stopped: Literal["early_stopping", "epochs"] | None = None
    resumed_at: list[int]
    seconds: float


class ModelCard(_Card):
    """model.json: everything needed to rebuild and use the model, and where it came from."""

    format_version: int = CARD_FORMAT_VERSION
    name: str
    version: int = Field(ge=1)
    created_at: datetime
    package_version: str
    architecture: ArchitectureCard
    features: FeatureCard
    normalisation: NormalisationCard
    labels: LabelCard
    dataset: DatasetRef
    split: SplitCard
    training: TrainingCard
    # "val" at the best epoch; spec 6 on the held-out robots ("test_windows", "test_robots")
    # and on the training robots ("train_windows", "train_robots")
    metrics: dict[str, Any]


@dataclass(frozen=True)
class RegisteredModel:
    name: str
    version: int
    path: Path
    card: ModelCard

    def history(self) -> list[dict[str, float]]:
        """Per-epoch metrics of the run that made it."""
        return json.loads((self.path / HISTORY_FILE).read_text())

    def split(self) -> RobotSplit:
        """The codes it trained, validated and was tested on."""
        return RobotSplit.from_dict(self.card.split.seed, json.loads((self.path / SPLITS_FILE).read_text()))


class ModelRegistry:
    """The models under one root folder (e.g. $MORPHID_HOME/models)."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)

    def names(self) -> list[str]:
        if not self.root.is_dir():
            return []
        return sorted(
            p.name for p in self.root.iterdir() if p.is_dir() and _is_model_name(p.name) and self.versions(p.name)
        )

    def versions(self, name: str) -> list[int]:
        """Published versions, ascending; staging folders are not versions."""
        folder = self._folder(name)
        if not folder.is_dir():
            return []
        return sorted(int(p.name) for p in folder.iterdir() if p.name.isdigit() and (p / MODEL_FILE).is_file())

    def get(self, name: str, version: int | None = None) -> RegisteredModel:
        """A version (the latest when None); ModelNotFoundError if there is none."""
        versions = self.versions(name)
        if not versions:
            raise ModelNotFoundError(f"no model named {name!r} is registered")
        version = versions[-1] if version is None else version
        if version not in versions:
            raise ModelNotFoundError(f"model {name!r} has no version {version}; it has {versions}")
        path = self._folder(name) / str(version)
        return RegisteredModel(name, version, path, ModelCard.model_validate_json((path / MODEL_FILE).read_text()))

    def resolve(self, reference: str) -> RegisteredModel:
        """'name' (latest) or 'name:version', as users write it."""
        name, _, version = reference.partition(":")
        if version and not version.isdigit():
            raise ModelNotFoundError(f"model reference {reference!r}: the version must be an integer, e.g. {name}:1")
        return self.get(name, int(version) if version else None)

    def publish(self, name: str, write: Callable[[Path, int], ModelCard]) -> RegisteredModel:
        """Allocate the next version, let `write(folder, version)` fill a staging folder
        (everything but model.json, whose card it returns) and rename it into place."""
        folder = self._folder(name)
        folder.mkdir(parents=True, exist_ok=True)
        while True:
            version = max(self.versions(name), default=0) + 1
            staging = Path(tempfile.mkdtemp(prefix=f"{_STAGING_PREFIX}{version}-", dir=folder))
            try:
                card = write(staging, version)
                if (card.name, card.version) != (name, version):
                    raise ValueError(f"card names {card.name} v{card.version}, expected {name} v{version}")
                (staging / MODEL_FILE).write_text(card.model_dump_json(indent=2))
                staging.chmod(PUBLISHED_MODE)  # mkdtemp makes it private to us
                target = folder / str(version)
                try:
                    os.rename(staging, target)
                except OSError as error:
                    if error.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                        raise
                    shutil.rmtree(staging)
                    continue  # another publisher took this number
            except BaseException:
                shutil.rmtree(staging, ignore_errors=True)
                raise
            return RegisteredModel(name, version, target, card)

    def _folder(self, name: str) -> Path:
        return self.root / validate_model_name(name)


def _is_model_name(name: str) -> bool:
    """Folders under the root that cannot be model names (e.g. the trainer's .runs) are
    not models."""
    try:
        validate_model_name(name)
    except ValueError:
        return False
    return True
