"""`morphid identify RECORDING`: the exact configuration, from a file, with no model.

RECORDING is what `morphid predict` reads: a JSON request body, or Parquet trial rows
grouped by robot; base_position may be absent or null (an IMU and encoders, no camera),
and --no-position ignores it where it is there. One JSON line per robot; `true_code`
where the rows carry one.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from morphid.schemas.identify import (
    DEFAULT_MAX_CLOCK_RATE,
    DEFAULT_MAX_REPLAYS,
    DEFAULT_MAX_TIME_OFFSET_S,
    DEFAULT_REPLAY_SUBSTEPS,
)
from morphid.services.cli.errors import UsageError, validation_message
from morphid.services.cli.logs import log_request
from morphid.services.cli.predict import recording_requests


def _ground(text: str) -> float | None:
    if text == "unknown":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a height in m or 'unknown', got {text!r}") from None


def _request(body: dict, args: argparse.Namespace):
    from morphid.schemas.identify import IdentifyRequest

    noise = {
        "position_std_m": args.position_noise_m,
        "orientation_std_rad": math.radians(args.orientation_noise_deg),
        "joint_std_rad": math.radians(args.joint_noise_deg),
    }
    options = {
        "noise": noise,
        "ground_height_m": args.ground,
        "max_replays": args.max_replays,
        "replay_substeps": args.replay_substeps,
        "time_offset_s": args.time_offset_s,
        "max_time_offset_s": args.max_time_offset_s,
        "max_clock_rate": args.max_clock_rate,
        "encoder_offset_std_rad": math.radians(args.encoder_offset_deg),
        "pose_drift_m": args.pose_drift_m,
        "dynamics": args.dynamics,
        "imu": {
            "tilt_bias_std_rad": math.radians(args.imu_tilt_deg),
            "tilt_drift_rad": math.radians(args.imu_drift_deg),
        },
        "ignore_base_position": args.no_position,
        "model": args.model,
    }
    return IdentifyRequest(**{**body, **options})


def cmd_identify(args: argparse.Namespace) -> int:
    from morphid.services.console import progress_bar
    from morphid.services.evidence_plot import plot_evidence
    from morphid.services.identification import model_prior, recording_trials
    from morphid.services.prediction import ModelCache, RecordingError
    from morphid.services.settings import Settings
    from morphid.trainer.registry import ModelNotFoundError, ModelRegistry
    from morphid.workers.identify import check_trials, identify
    from morphid.workers.sim import PhysicsSession
    from pydantic import ValidationError

    try:
        robots = (
            [(None, log_request(args.recording, args.streams))] if args.streams else recording_requests(args.recording)
        )
        requests = [(true_code, _request(body, args)) for true_code, body in robots]
        predictor = None
        if args.model:
            name, _, version = args.model.partition(":")
            cache = ModelCache(ModelRegistry((args.home or Settings().home) / "models"))
            _, predictor = cache.get(name, int(version) if version else None)
        work = [(true_code, request, *recording_trials(request)) for true_code, request in requests]
        for _, request, trials, _ in work:
            check_trials(trials, request.settings())
        priors = [model_prior(predictor, request) if predictor else None for _, request, _, _ in work]
    except (ModelNotFoundError, RecordingError, ValueError) as e:
        message = validation_message(e) if isinstance(e, ValidationError) else str(e).strip("'\"")
        raise UsageError(message) from None
    with PhysicsSession() as session:
        for k, ((true_code, request, trials, streams), prior) in enumerate(
            progress_bar(len(work), "robots", "identify", zip(work, priors), disable=len(work) < 2)
        ):
            answer = identify(session, trials, request.settings(), prior)
            out = answer.response(len(trials), args.model, streams).model_dump(exclude_none=True)
            if args.plot is not None:
                picture = args.plot if len(work) == 1 else args.plot.with_stem(f"{args.plot.stem}-{k}")
                out["plot"] = str(plot_evidence(answer, request.settings(), picture))
            if true_code is not None:
                out["true_code"] = true_code
            print(json.dumps(out), flush=True)
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "identify", help="the exact configuration from a recording, no trained model (JSON or Parquet)"
    )
    p.add_argument(
        "recording",
        type=Path,
        help="a predict request body (.json), Parquet trial rows with a code column, or with --streams a robot's "
        "log (a ROS 1 or ROS 2 bag, or a folder of CSV files)",
    )
    p.add_argument("--streams", type=Path, help="the stream map (YAML) of a log: topics, joint names, mounts")
    p.add_argument(
        "--position-noise-m", type=float, default=0.0, help="std of the recorded base position, m (default 0)"
    )
    p.add_argument(
        "--orientation-noise-deg", type=float, default=0.0, help="std of the recorded base orientation, deg (default 0)"
    )
    p.add_argument(
        "--joint-noise-deg", type=float, default=0.0, help="std of the recorded joint angles, deg (default 0)"
    )
    p.add_argument(
        "--ground",
        type=_ground,
        default=0.0,
        help="ground height in the recording's frame, m, or 'unknown' (default 0)",
    )
    p.add_argument(
        "--time-offset-s",
        type=float,
        help="how late the pose stream runs against the joints, s, when known (default: estimated)",
    )
    p.add_argument(
        "--max-time-offset-s",
        type=float,
        default=DEFAULT_MAX_TIME_OFFSET_S,
        help=f"the largest offset searched, s (default {DEFAULT_MAX_TIME_OFFSET_S:.3f}; 0: the streams are in step)",
    )
    p.add_argument(
        "--max-clock-rate",
        type=float,
        default=DEFAULT_MAX_CLOCK_RATE,
        help="the largest rate the camera's clock may gain or lose on the encoders', estimated with the offset "
        f"(default {DEFAULT_MAX_CLOCK_RATE}: 1%%; 0: one rate)",
    )
    p.add_argument(
        "--encoder-offset-deg",
        type=float,
        default=0.0,
        help="std of constant calibration offsets the joint encoders may carry, deg (default 0)",
    )
    p.add_argument(
        "--pose-drift-m", type=float, default=0.0, help="how far the pose may drift over a trial, m (default 0)"
    )
    p.add_argument(
        "--no-position",
        action="store_true",
        help="identify from orientation and joints alone, as a robot with an IMU and no camera records them "
        "(a recording without base_position always is)",
    )
    p.add_argument(
        "--imu-tilt-deg",
        type=float,
        default=0.0,
        help="std of the IMU's constant tilt against the body, per axis, deg; fitted without positions (default 0)",
    )
    p.add_argument(
        "--imu-drift-deg",
        type=float,
        default=0.0,
        help="how far the IMU's tilt may drift over a trial, deg (default 0)",
    )
    p.add_argument(
        "--dynamics",
        choices=("differs", "simulator"),
        default="differs",
        help="'simulator': the recording comes from morphid's own physics, so a replay may certify too "
        "(default: differs, geometry alone certifies)",
    )
    p.add_argument(
        "--max-replays",
        type=int,
        default=DEFAULT_MAX_REPLAYS,
        help=f"physics replays at most (default {DEFAULT_MAX_REPLAYS})",
    )
    p.add_argument(
        "--replay-substeps",
        type=int,
        default=DEFAULT_REPLAY_SUBSTEPS,
        help=f"sub-steps replayed (default {DEFAULT_REPLAY_SUBSTEPS})",
    )
    p.add_argument(
        "--model", help="NAME or NAME:VERSION of a registered model whose probabilities order the candidates"
    )
    p.add_argument("--home", type=Path, help="MORPHID_HOME holding models/ (default: the setting)")
    p.add_argument(
        "--plot",
        type=Path,
        help="draw the evidence (each leg's lowest point against the ground, answer and runner-up) to this PNG; "
        "FILE-1.png ... for the second robot on",
    )
    p.set_defaults(func=cmd_identify)
