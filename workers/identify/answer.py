"""The answer: one record of what identify found and why it certified it or not.

The API's response (schemas.identify.IdentifyResponse) and an identify job's results row
and its Arrow schema are all derived from this one record, so a field added to the answer
reaches all three.
"""

from __future__ import annotations

import json
import types
import typing
from dataclasses import asdict, dataclass
from enum import Enum
from typing import Any

import pyarrow as pa
from morphid.schemas.identify import Evidence, IdentifyResponse, LegCandidateOut, Stopped, StreamReportOut
from morphid.schemas.morphology import RobotCode
from morphid.schemas.streams import StreamReport
from morphid.workers.identify.certificate import Consistency, Verdict
from morphid.workers.identify.freed_rivals import FreedMargin
from morphid.workers.identify.redeclared import Redeclaration
from morphid.workers.identify.replay import ReplayEvidence
from morphid.workers.identify.search_result import REPORTED_PER_LEG, LegCandidate, SearchResult

RESULTS_KEYS = ("robot_index", "code", "identified_code", "correct")  # a results row's first columns
_RESULTS_RENAMED = {"code": "identified_code", "legs": "legs_top5"}  # response field -> results column
_RESULTS_LEFT_OUT = ("model", "streams", "clearance")  # the job's summary names the model; a dataset's trials have
# no times; the curves are a picture's


@dataclass(frozen=True)
class Identification:
    search: SearchResult
    consistency: Consistency
    verdict: Verdict
    replay: ReplayEvidence | None  # with dynamics "simulator" on the camera path
    kinematic_s: float  # CPU seconds of the search and the consistency checks
    replay_s: float  # CPU seconds of the replays
    freed: FreedMargin | None  # the camera path's freed ranking, where the declared margin would certify
    redeclared: Redeclaration | None = None  # what the recording was declared again with (redeclared)

    @property
    def code(self) -> RobotCode:
        return self.search.code

    @property
    def certified(self) -> bool:
        return self.verdict.stopped is Stopped.CERTIFIED

    @property
    def evidence(self) -> tuple[Evidence, ...]:
        return self.verdict.evidence

    @property
    def stopped(self) -> Stopped:
        return self.verdict.stopped

    @property
    def margin_nats(self) -> float:
        return self.search.margin_nats

    @property
    def time_offset_s(self) -> float:
        return self.search.terms.time_offset_s

    @property
    def clock_rate(self) -> float:
        return self.search.terms.clock_rate

    @property
    def encoder_offsets_rad(self) -> tuple[float, ...] | None:
        return self.search.terms.encoder_offsets_rad

    @property
    def imu_tilt_rad(self) -> tuple[float, ...] | None:
        tilt = self.search.terms.imu_mount_tilt_rad
        return None if tilt is None else tuple(float(t) for t in tilt)

    @property
    def legs(self) -> tuple[list[LegCandidate], list[LegCandidate]]:
        """The best REPORTED_PER_LEG candidates of legs 1 and 2."""
        return self.search.legs[0][:REPORTED_PER_LEG], self.search.legs[1][:REPORTED_PER_LEG]

    @property
    def replay_error(self) -> float | None:
        """The answer's replay error in noise units; None where nothing was replayed."""
        return None if self.replay is None else self.replay.error

    @property
    def threshold(self) -> float | None:
        """The replay error the replay evidence certifies at or below."""
        return None if self.replay is None else self.replay.threshold

    @property
    def replays(self) -> int:
        return 0 if self.replay is None else self.replay.count

    @property
    def seconds(self) -> float:
        return self.kinematic_s + self.replay_s

    def response(
        self, trials: int, model: str | None = None, streams: list[list[StreamReport]] | None = None
    ) -> IdentifyResponse:
        """The API's answer; `streams`, a timed recording's stream reports, per trial."""
        error = self.consistency.mount_error_m
        return IdentifyResponse(
            code=str(self.code),
            certified=self.certified,
            evidence=list(self.evidence),
            stopped=self.stopped,
            time_offset_s=self.time_offset_s,
            clock_rate=self.clock_rate,
            encoder_offsets_rad=None if self.encoder_offsets_rad is None else list(self.encoder_offsets_rad),
            margin_nats=self.margin_nats,
            support_rms=self.consistency.support_rms,
            below_fraction=self.consistency.below_fraction,
            tilt_nats=self.consistency.tilt_nats,
            mount_nats=self.consistency.mount_nats,
            encoder_nats=self.consistency.encoder_nats,
            noise_scale=self.consistency.noise_scale,
            residual_inflation=self.consistency.residual_inflation,
            freed_margin_nats=None if self.freed is None else self.freed.nats,
            freed_rival=None if self.freed is None or self.freed.rival is None else str(self.freed.rival),
            camera_mount_error_m=None if error is None else list(error),
            redeclared_tilt_rad=None if self.redeclared is None else list(self.redeclared.tilt_rad),
            redeclared_mount_m=None if self.redeclared is None else list(self.redeclared.lever_m),
            replay_error=self.replay_error,
            threshold=self.threshold,
            replays=self.replays,
            legs=[
                [LegCandidateOut(face=c.leg.face, c1=c.leg.c1, c2=c.leg.c2, c3=c.leg.c3, score=c.score) for c in leg]
                for leg in self.legs
            ],
            trials=trials,
            seconds=self.seconds,
            kinematic_s=self.kinematic_s,
            replay_s=self.replay_s,
            imu_tilt_rad=None if self.imu_tilt_rad is None else list(self.imu_tilt_rad),
            streams=None if streams is None else [[StreamReportOut(**asdict(r)) for r in trial] for trial in streams],
            model=model,
        )

    def results_row(self, robot_index: int, true_code: str, trials: int) -> dict[str, Any]:
        """The identify job's results row (results_schema) for a robot whose code is known."""
        answer = self.response(trials).model_dump(mode="json")
        row = {
            _RESULTS_RENAMED.get(name, name): value for name, value in answer.items() if name not in _RESULTS_LEFT_OUT
        }
        row["legs_top5"] = json.dumps(row["legs_top5"])
        return {"robot_index": robot_index, "code": true_code, "correct": row["identified_code"] == true_code} | row


def results_schema() -> pa.Schema:
    """The identify job's results table: the robot, its true code and whether the answer
    is right, then every field of the answer (IdentifyResponse's, the legs as JSON)."""
    keys = [
        pa.field("robot_index", pa.int64(), nullable=False),
        pa.field("code", pa.string(), nullable=False),  # the true code
        pa.field("identified_code", pa.string(), nullable=False),
        pa.field("correct", pa.bool_(), nullable=False),
    ]
    fields = [
        pa.field(_RESULTS_RENAMED.get(name, name), *_arrow_type(info.annotation))
        for name, info in IdentifyResponse.model_fields.items()
        if name not in _RESULTS_LEFT_OUT and name != "code"
    ]
    return pa.schema(keys + fields)


def _arrow_type(annotation: Any) -> tuple[pa.DataType, bool]:
    """The Arrow type of a response field's annotation, and whether it may be null;
    nested models (the legs) are stored as JSON text."""
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) in (typing.Union, types.UnionType) and type(None) in args:
        (inner,) = (a for a in args if a is not type(None))
        return _arrow_type(inner)[0], True
    if typing.get_origin(annotation) is list:
        item = args[0]
        return (pa.string() if typing.get_origin(item) is list else pa.list_(_arrow_type(item)[0])), False
    scalar = {bool: pa.bool_(), int: pa.int32(), float: pa.float64(), str: pa.string()}
    if annotation in scalar:
        return scalar[annotation], False
    if typing.get_origin(annotation) is typing.Literal or (
        isinstance(annotation, type) and issubclass(annotation, Enum)
    ):
        return pa.string(), False
    raise TypeError(f"no Arrow type for the answer's field type {annotation!r}")
