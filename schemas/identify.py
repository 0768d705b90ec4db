"""The identify API: a robot's recording in, its exact configuration out, with no model.

The body is the predict endpoint's recording (trials; feature windows do not carry the
absolute pose the identifier needs) plus how the recording was made: its noise and
whether the ground's height is known.
"""

from __future__ import annotations

from morphid.schemas.noise import NoiseModel
from morphid.schemas.predict import RecordingIn
from pydantic import BaseModel, ConfigDict, Field, model_validator

MAX_REPLAYS = 64
MAX_REPLAY_SUBSTEPS = 160
DEFAULT_MAX_REPLAYS = 3  # the answer and the two codes ranked next
DEFAULT_REPLAY_SUBSTEPS = 4  # a quarter gait cycle: contact events make longer replays chaotic (bench/identify.py)
GROUND_LIMIT_M = 100.0


class IdentifySettings(BaseModel):
    """How to identify; shared by the endpoint, the CLI and identify jobs."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    noise: NoiseModel = Field(default_factory=NoiseModel, description="the recording's observation noise")
    ground_height_m: float | None = Field(
        0.0,
        ge=-GROUND_LIMIT_M,
        le=GROUND_LIMIT_M,
        description="height of the ground in the recording's frame; null: unknown, fitted per candidate",
    )
    max_replays: int = Field(
        DEFAULT_MAX_REPLAYS,
        ge=2,
        le=MAX_REPLAYS,
        description="physics replays: the answer, then the next-ranked codes it must be unique against",
    )
    replay_substeps: int = Field(
        DEFAULT_REPLAY_SUBSTEPS, ge=1, le=MAX_REPLAY_SUBSTEPS, description="sub-steps of the first trial replayed"
    )


class IdentifyRequest(RecordingIn, IdentifySettings):
    model: str | None = Field(None, description="a registered model whose head probabilities order the candidates")
    version: int | None = Field(None, ge=1, description="of `model`; default: its latest")

    def settings(self) -> IdentifySettings:
        """How to identify, without the recording and the model."""
        return IdentifySettings(**{name: getattr(self, name) for name in IdentifySettings.model_fields})

    @model_validator(mode="after")
    def _trials_only(self) -> IdentifyRequest:
        if self.trials is None:
            raise ValueError("identify needs raw trials (base pose and joints), not feature windows")
        return self


class LegCandidateOut(BaseModel):
    face: int
    c1: int
    c2: int
    c3: int
    score: float = Field(description="negative log-likelihood of the kinematic stage; lower is better")


class IdentifyResponse(BaseModel):
    code: str
    certified: bool = Field(description="the replay matches the recording within what its noise explains")
    replay_error: float = Field(description="RMS replay residual in units of the noise (floor 1 mm / 1 mrad)")
    threshold: float = Field(description="certified at or below this replay error")
    replays: int
    stopped: str = Field(
        description="'certified', 'over_threshold' (the answer's replay strays), 'not_unique' (a next-ranked code replays as well) or 'noise_too_high' (above ~2x camera noise nothing is certified)"
    )
    legs: list[list[LegCandidateOut]] = Field(
        description="the best 5 candidates of legs 1 and 2 (legs 4 and 3 mirror them)"
    )
    trials: int
    seconds: float = Field(description="CPU seconds: kinematic stage plus replays")
    kinematic_s: float
    replay_s: float
    model: str | None = None
