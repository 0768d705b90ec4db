"""What a training run computes from: the user's training options plus where the data is.

No torch or Ray import here, so a job spec can be turned into a config (and an API can
document it) without loading the training stack.
"""

from __future__ import annotations

import hashlib
import json

from morphid.schemas.training import TrainingOptions
from pydantic import Field

# Fields that change where or how fast a run executes, not what it computes: a rerun that
# differs only in these resumes the same run.
_EXECUTION_FIELDS = frozenset({"workers", "use_gpu", "max_failures", "resume", "stream"})


class TrainConfig(TrainingOptions):
    """One training run: dataset in, a registered model version out. Unknown fields are errors."""

    dataset: str = Field(description="dataset root: a local path or a pyarrow URI")
    registry: str = Field(description="model registry root folder, e.g. $MORPHID_HOME/models")

    @classmethod
    def of(cls, options: TrainingOptions, dataset: str, registry: str) -> TrainConfig:
        """The run of `options` on `dataset`: the one place a config is built from options.
        The options were validated where they came in (the API's body, the CLI's flags), so
        they are not checked again; the two locations are the caller's own."""
        return cls.model_construct(**dict(options), dataset=dataset, registry=registry)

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
