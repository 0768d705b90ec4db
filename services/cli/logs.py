"""`morphid import LOG --streams map.yaml -o recording.json`: a robot's own logs as a recording.

LOG is a ROS 2 bag (a folder, or its .mcap or .db3 file), a ROS 1 .bag, or the folder of
the CSV files the stream map names. The streams are put onto the sub-step clock and
written as today's recording (a JSON body, or Parquet trial rows), which predict, identify
and verify read as they are; each stream's rate, jitter and gaps go to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from morphid.services.cli.errors import UsageError


def log_request(log: Path, streams: Path) -> dict:
    """The log as a request body of one timed trial; UsageError naming what does not read."""
    from morphid.services.robot_logs import LogError, load_stream_map, timed_trial

    try:
        return {"trials": [timed_trial(log, load_stream_map(streams))]}
    except LogError as e:
        raise UsageError(str(e)) from None


def cmd_import(args: argparse.Namespace) -> int:
    from morphid.schemas.files import write_atomic
    from morphid.schemas.predict import RecordingIn
    from morphid.services.prediction import RecordingError, trial_arrays
    from morphid.services.recordings import recording_json, write_trial_rows
    from pydantic import ValidationError

    body = log_request(args.log, args.streams)
    try:
        trial = RecordingIn.model_validate(body).trials[0]
        arrays, resampled = trial_arrays("trials[0]", trial)
    except (ValidationError, RecordingError) as e:
        raise UsageError(str(e).splitlines()[0]) from None
    for r in resampled.reports:
        print(
            f"{r.name}: {r.samples} samples at {r.rate_hz:.1f} Hz, jitter {r.jitter_ms:.2f} ms, "
            f"{r.gaps_bridged} gaps bridged (longest {r.longest_gap_s * 1000:.0f} ms), {r.first_s:.3f}..{r.last_s:.3f} s",
            file=sys.stderr,
        )
    span = resampled.reports[0]
    print(
        f"used {span.used_from_s:.3f}..{span.used_to_s:.3f} s ({resampled.substeps} sub-steps): where every stream has samples",
        file=sys.stderr,
    )
    trials = {name: array[None] for name, array in arrays.items()}
    if "targets" not in trials:
        print(
            "no targets in the log: the recording serves identify's geometry, not a replay or a classifier",
            file=sys.stderr,
        )
    if args.out.suffix == ".parquet":
        try:
            write_trial_rows(args.out, trials, args.code)
        except ValueError as e:
            raise UsageError(str(e)) from None
    else:
        write_atomic(args.out, json.dumps(recording_json(trials)).encode())
    print(f"wrote {args.out}: {len(arrays['joint_positions']) - 1} sub-steps", file=sys.stderr)
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("import", help="a robot's logs (ROS 1/2 bag, CSV) as a recording, on the sub-step clock")
    p.add_argument("log", type=Path, help="a ROS 2 bag (folder, .mcap, .db3), a ROS 1 .bag, or a folder of CSV files")
    p.add_argument("--streams", type=Path, required=True, help="the stream map (YAML): topics, joint names, mounts")
    p.add_argument("-o", "--out", type=Path, required=True, help="the recording to write: .json or .parquet")
    p.add_argument("--code", default="", help="the robot's code, where known (a Parquet row's code column)")
    p.set_defaults(func=cmd_import)
