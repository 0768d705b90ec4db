"""The predict and verify API: a robot's recording in, its configuration out.

A recording is one or more trials as a robot or a simulator records them (spec 3.2): per
sub-step the commanded normalised targets, and per state row (the trial start, then each
sub-step) the base position, the base orientation (a quaternion x y z w, or Euler roll
pitch yaw in rad) and the joint positions in rad. Already computed 160 x 30 feature
windows are accepted instead.

A trial may instead carry its streams as a robot logged them, each with a time per sample
(`<stream>_times_s`, s, any rate, jitter and dropped samples allowed): the streams are then
put onto the sub-step clock (schemas.streams) from `start_s`, where the babble starts.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator

Row = list[float]
MAX_TRIALS_PER_REQUEST = 100


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


TIMED_STREAMS = ("targets", "base_position", "base_orientation", "joint_positions")  # base_orientation's times
# serve base_euler too


class TrialIn(_Strict):
    targets: list[Row] | None = Field(
        None,
        description="(T, 12) commanded normalised targets; identify's geometry reads none, a replay and the "
        "classifier need them",
    )
    base_position: list[Row] | None = Field(
        None, description="(T + 1, 3) m; identify takes a recording without it (an IMU and encoders, no camera)"
    )
    base_orientation: list[Row] | None = Field(None, description="(T + 1, 4) quaternion x y z w")
    base_euler: list[Row] | None = Field(None, description="(T + 1, 3) roll, pitch, yaw in rad")
    joint_positions: list[Row] = Field(description="(T + 1, 12) rad")
    targets_times_s: list[float] | None = Field(None, description="a timed trial: each target's time, s")
    base_position_times_s: list[float] | None = Field(None, description="a timed trial: each position's time, s")
    base_orientation_times_s: list[float] | None = Field(
        None, description="a timed trial: each orientation's time (quaternion or Euler), s"
    )
    joint_positions_times_s: list[float] | None = Field(
        None, description="a timed trial: each joint-angle row's time, s (the reference clock)"
    )
    start_s: float | None = Field(
        None, description="a timed trial: where the babble starts, s; default: where every stream has begun"
    )

    @model_validator(mode="after")
    def _one_orientation(self) -> TrialIn:
        if (self.base_orientation is None) == (self.base_euler is None):
            raise ValueError("give exactly one of base_orientation (quaternion) or base_euler")
        return self

    @model_validator(mode="after")
    def _timed_throughout(self) -> TrialIn:
        """A trial is timed in every stream it holds, or in none."""
        held = {"targets": self.targets, "base_position": self.base_position, "joint_positions": self.joint_positions}
        held["base_orientation"] = self.base_orientation if self.base_orientation is not None else self.base_euler
        timed = {name for name in TIMED_STREAMS if getattr(self, f"{name}_times_s") is not None}
        if not timed and self.start_s is None:
            return self
        untimed = sorted(name for name, value in held.items() if value is not None and name not in timed)
        if untimed:
            raise ValueError(f"a timed trial times every stream it holds: {', '.join(untimed)} without *_times_s")
        unheld = sorted(name for name in timed if held[name] is None)
        if unheld:
            raise ValueError(f"times for streams the trial does not hold: {', '.join(unheld)}")
        return self

    @property
    def timed(self) -> bool:
        return self.joint_positions_times_s is not None


class RecordingIn(_Strict):
    """Trials of one robot, or feature windows of one robot; several are combined."""

    trials: Annotated[list[TrialIn], Field(max_length=MAX_TRIALS_PER_REQUEST)] | None = None
    features: Annotated[list[list[Row]], Field(max_length=MAX_TRIALS_PER_REQUEST)] | None = Field(
        None, description="(K, T, 30) feature windows (spec 4)"
    )

    @model_validator(mode="after")
    def _one_input(self) -> RecordingIn:
        if (self.trials is None) == (self.features is None):
            raise ValueError("give exactly one of trials or features")
        if not (self.trials or self.features):
            raise ValueError("the recording holds no trial")
        return self


class PredictOptions(_Strict):
    """What to answer: fields of a JSON body, query parameters beside an Arrow body."""

    version: int | None = Field(None, ge=1, description="default: the latest version")
    top_k: int = Field(3, ge=1, le=30, description="alternatives listed per head, most probable first")
    include_urdf: bool = Field(False, description="add the predicted robot's URDF")
    include_latent: bool = Field(False, description="add the mean latent vector z over the windows")


class PredictRequest(RecordingIn, PredictOptions):
    """A JSON predict body: the recording and the options."""


class VerifyRequest(RecordingIn):
    version: int | None = Field(None, ge=1)
    expected_code: str


class Alternative(BaseModel):
    value: int
    probability: float


class HeadPrediction(BaseModel):
    head: str  # "leg" or "leg1_c1", ...
    value: int  # class index (leg) or joint code
    probability: float
    top_k: list[Alternative]


class PredictResponse(BaseModel):
    model: str
    version: int
    code: str
    leg_faces: tuple[int, int]
    leg: HeadPrediction
    joints: list[HeadPrediction]
    confidence: float = Field(description="product of the 7 heads' probabilities")
    windows: int
    urdf: str | None = None
    latent: list[float] | None = Field(None, description="mean latent z over the windows")


class Disagreement(BaseModel):
    head: str
    expected: int
    predicted: int
    probability_of_expected: float


class VerifyResponse(BaseModel):
    model: str
    version: int
    expected_code: str
    predicted_code: str
    same: bool = Field(description="every head's most likely class is the expected one")
    probability_same: float = Field(description="product over heads of the expected class's probability")
    disagreements: list[Disagreement]
    windows: int
