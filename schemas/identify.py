"""The identify API: a robot's recording in, its exact configuration out, with no model.

The body is the predict endpoint's recording (trials; feature windows do not carry the
absolute pose the identifier needs) plus how the recording was made: its noise and
whether the ground's height is known.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any, Literal

from morphid.schemas.predict import RecordingIn
from morphid.schemas.world import MAX_POSE_DELAY_S, SUBSTEP_S, SensorFields
from pydantic import BaseModel, Field, model_validator

MAX_REPLAYS = 64
MAX_REPLAY_SUBSTEPS = 160
DEFAULT_MAX_REPLAYS = 3  # the answer and the two codes ranked next
DEFAULT_REPLAY_SUBSTEPS = 4  # a quarter gait cycle: contact events make longer replays chaotic (bench/identify.py)
GROUND_LIMIT_M = 100.0
DEFAULT_MAX_TIME_OFFSET_S = 1.2 * SUBSTEP_S  # one sub-step either way, and a little more
DEFAULT_MAX_CLOCK_RATE = 0.01  # a clock 1% fast or slow: a crystal's tenths of a percent, and more
MAX_CLOCK_RATE = 0.05
Evidence = Literal["geometry", "replay", "proprioception"]


class Stopped(StrEnum):
    """Why identify stopped where it did: certified, or the first reason it was not."""

    CERTIFIED = "certified"
    INCONSISTENT = "inconsistent"  # the answer does not fit the recording as the model says a true code must
    NOISE_TOO_HIGH = "noise_too_high"  # more height noise than the evidence was measured sound at
    OVER_THRESHOLD = "over_threshold"  # the answer's replay strays (dynamics "simulator")
    NOT_UNIQUE = "not_unique"  # another code comes too close


class IdentifySettings(SensorFields):
    """How to identify; shared by the endpoint, the CLI and identify jobs. The sensor terms
    the recording may carry (noise, encoder offsets, drift, the IMU) are SensorFields',
    declared once; the pose stream's lateness is time_offset_s, estimated unless given."""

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
    time_offset_s: float | None = Field(
        None,
        ge=-MAX_POSE_DELAY_S,
        le=MAX_POSE_DELAY_S,
        description="how late the pose stream runs against the joint stream, s (negative: early); null: estimated "
        "within +-max_time_offset_s",
    )
    max_time_offset_s: float = Field(
        DEFAULT_MAX_TIME_OFFSET_S,
        ge=0.0,
        le=MAX_POSE_DELAY_S,
        description="the largest offset between the two streams searched when time_offset_s is null, s",
    )
    max_clock_rate: float = Field(
        DEFAULT_MAX_CLOCK_RATE,
        ge=0.0,
        le=MAX_CLOCK_RATE,
        description="the largest rate the pose clock may gain (or lose) on the joints' clock, estimated with the "
        "offset when time_offset_s is null (0.01: 10 ms a second); an answer that needs more is not certified; "
        "0: the two clocks run at one rate",
    )
    ignore_base_position: bool = Field(
        False,
        description="identify from orientation and joint angles alone, as for a robot with an IMU and no camera, "
        "even where the recording holds base positions; a recording without them is always identified so",
    )
    dynamics: Literal["differs", "simulator"] = Field(
        "differs",
        description="'differs': the robot's friction, masses and motors are not the simulator's, so only geometry "
        "certifies; 'simulator': they are, so a physics replay may certify too",
    )

    @classmethod
    def declaring(cls, sensors: SensorFields, **settings: Any) -> IdentifySettings:
        """Settings that declare these sensors' terms (their shared fields), and `settings`
        besides (which win over them)."""
        return cls(**({name: getattr(sensors, name) for name in SensorFields.model_fields} | settings))


class IdentifyRequest(RecordingIn, IdentifySettings):
    model: str | None = Field(None, description="a registered model whose head probabilities order the candidates")
    version: int | None = Field(None, ge=1, description="of `model`; default: its latest")
    clearance: bool = Field(False, description="answer with the evidence's curves too (IdentifyResponse.clearance)")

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


class StreamReportOut(BaseModel):
    """A timed recording's stream, as logged and as used (schemas.streams.StreamReport)."""

    name: str
    samples: int
    rate_hz: float
    jitter_ms: float = Field(description="the spacings' standard deviation, gaps left out")
    gaps_bridged: int = Field(description="gaps bridged by interpolation (at most 0.25 s each)")
    longest_gap_s: float = Field(description="the longest spacing within the span used")
    first_s: float
    last_s: float
    used_from_s: float = Field(description="where the span used begins: the babble's start, or where every stream has")
    used_to_s: float = Field(description="where it ends: where the first stream to stop stops, whole sub-steps")


class CodeClearanceOut(BaseModel):
    name: Literal["answer", "runner-up"]
    code: str
    heights_mm: list[list[float]] = Field(
        description="(frames, 4) each leg's lowest point above the answer's ground, mm; every trial's frames one "
        "after another, SUBSTEP_S apart"
    )


class ClearanceOut(BaseModel):
    """What the certificate read, to be drawn: a true code has at least two legs on the
    ground in every frame and none through it (services.evidence_plot draws the same)."""

    noise_mm: float = Field(description="the height noise the legs were scored with, mm")
    stance_stds: float = Field(description="a leg within this many noise stds of the ground stands, in the picture")
    substep_s: float
    codes: list[CodeClearanceOut] = Field(description="the answer, then the code that came nearest it")


class IdentifyResponse(BaseModel):
    code: str
    certified: bool = Field(
        description="the answer fits the recording as the world model says the true code must, and the evidence "
        "rules out every other code"
    )
    evidence: list[Evidence] = Field(
        description="what certified it: 'geometry' (its likelihood margin over every other code), 'replay' (a "
        "physics replay in the simulator's world), 'proprioception' (without a base position: its margin over "
        "every code the search scored); empty when not certified"
    )
    stopped: Stopped = Field(
        description="'certified'; 'inconsistent' (the answer does not fit the recording as the model says it "
        "must: the recording departs from the model in a way it does not cover); 'noise_too_high' (more height "
        "noise than certificates were measured sound at, 8 mm); 'not_unique' (another code comes too close); with "
        "dynamics 'simulator' also 'over_threshold' (the answer's replay strays)"
    )
    time_offset_s: float = Field(
        description="how late the pose stream ran against the joints at the start, s: estimated or given"
    )
    clock_rate: float = Field(
        0.0,
        description="how much later the pose stream ran every second after (its clock's gain on the joints'), s/s: "
        "estimated with the offset",
    )
    encoder_offsets_rad: list[float] | None = Field(
        None,
        description="the 12 calibration offsets the answer fitted to the encoders (a reading is the angle plus its "
        "offset; joint order leg1_joint1 .. leg4_joint3), rad; with encoder_offset_std_rad > 0",
    )
    margin_nats: float = Field(description="the next-best code's kinematic score less the answer's")
    support_rms: float = Field(
        description="RMS of the robot's lowest point from the ground over the frames, in height-noise stds"
    )
    below_fraction: float = Field(description="share of leg-frames deeper under the ground than the noise explains")
    tilt_nats: float = Field(
        description="how much better the recording fits in a tilted frame (the camera's frame turned about a "
        "horizontal axis, which the model does not cover), nats"
    )
    mount_nats: float = Field(
        0.0,
        description="how much better the recording fits with the tracking camera mounted elsewhere on the body "
        "than the stream map declares, nats; above 15 the answer is inconsistent",
    )
    encoder_nats: float = Field(
        0.0,
        description="how much better the recording fits with every encoder's offset freed (15 deg) than as "
        "declared, nats: one joint reading wrong shows here; reported, not yet a limit (camera path)",
    )
    noise_scale: float = Field(
        1.0,
        description="how many times margin_nats overstates the evidence the recording holds: the support "
        "residuals' mean square in declared noise units (at least 1) times residual_inflation; each path certifies "
        "margin_nats divided by it",
    )
    residual_inflation: float = Field(
        1.0,
        description="how much the support residuals remember from one frame to the next (their long-run variance "
        "over their variance, Bartlett's window of 5 sub-steps, beyond what white residuals read by chance; at "
        "least 1): frames whose errors are correlated carry the evidence of fewer",
    )
    freed_margin_nats: float | None = Field(
        None,
        description="the best near rival's score less the answer's with every sensor term freed for each alike "
        "(camera: each encoder's offset and gain, the camera frame's tilt, its lever arm, its clock; IMU: the IMU's "
        "tilt), nats; the answer certifies only where it is >= -ln 3 (no rival ahead by 3:1 odds); None where the "
        "declared margin could not certify",
    )
    freed_rival: str | None = Field(None, description="that rival's code")
    camera_mount_error_m: list[float] | None = Field(
        None,
        description="where the camera fits best less where it was declared, along the body's x and y, m: add it to "
        "the stream map's pose.mount.translation_m",
    )
    redeclared_tilt_rad: list[float] | None = Field(
        None,
        description="where the answer was certified on the recording declared again: the camera frame turned by "
        "this about its x and y levels it (the tilt test measured it on a first answer it refused), rad; None: "
        "certified as declared, or not certified",
    )
    redeclared_mount_m: list[float] | None = Field(
        None,
        description="and the camera this far from the stream map's mount along the body's x and y (the mount test "
        "measured it), m: add it to pose.mount.translation_m; zeros where only the tilt was redeclared",
    )
    replay_error: float | None = Field(
        None, description="RMS replay residual in units of the noise (floor 1 mm / 1 mrad); with dynamics 'simulator'"
    )
    threshold: float | None = Field(None, description="the replay certifies at or below this replay error")
    replays: int
    legs: list[list[LegCandidateOut]] = Field(
        description="the best 5 candidates of legs 1 and 2 (legs 4 and 3 mirror them)"
    )
    trials: int
    seconds: float = Field(description="CPU seconds: kinematic stage plus replays")
    kinematic_s: float
    replay_s: float
    imu_tilt_rad: list[float] | None = Field(
        None,
        description="without a base position and with a declared IMU tilt: the tilt fitted about the body's x and "
        "y, then (with a declared drift) its change over the trial, rad",
    )
    streams: list[list[StreamReportOut]] | None = Field(
        None, description="a timed recording: each trial's streams, their rates, jitter and gaps"
    )
    clearance: ClearanceOut | None = Field(None, description="the evidence's curves, where the request asked")
    model: str | None = None
