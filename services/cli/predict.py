"""`morphid predict --model M RECORDING`: the predict endpoint's answer, from a file.

RECORDING is JSON in the endpoint's request format, or Parquet trial rows (a shard, or
any file with the dataset's trial columns); rows are grouped by robot code and each robot
is predicted from all its trials.
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Iterator
from pathlib import Path

from morphid.services.cli.errors import UsageError, validation_message

TOKEN_ENV = "MORPHID_API_TOKEN"


def recording_requests(path: Path) -> list[tuple[str | None, dict]]:
    """(true code if known, request body) per robot in the file."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq
        from morphid.services.recordings import recording_json, robots_of_rows

        try:
            robots = robots_of_rows(pq.read_table(path))
        except ValueError as e:
            raise UsageError(f"{path}: {e}") from None
        return [(code, recording_json(arrays)) for code, arrays in robots.items()]
    try:
        return [(None, json.loads(path.read_text()))]
    except (OSError, json.JSONDecodeError) as e:
        raise UsageError(f"{path}: not a readable JSON recording ({e})") from None


def _answers_here(
    args: argparse.Namespace, name: str, version: int | None, robots: list[tuple[str | None, dict]]
) -> Iterator[dict]:
    """Answers of the model loaded from the local registry, as the endpoint gives them."""
    from morphid.schemas.predict import PredictRequest
    from morphid.services.prediction import ModelCache, predict
    from morphid.services.settings import Settings
    from morphid.trainer.registry import ModelRegistry

    model, predictor = ModelCache(ModelRegistry((args.home or Settings().home) / "models")).get(name, version)
    for _, body in robots:
        yield predict(model, predictor, PredictRequest(**body, top_k=args.top_k)).model_dump(exclude_none=True)


def _answers_from_server(
    args: argparse.Namespace, name: str, version: int | None, robots: list[tuple[str | None, dict]]
) -> Iterator[dict]:
    """Answers of a coordinator's predict endpoint: raw trials travel as an Arrow stream,
    feature windows (which Arrow bodies do not carry) as JSON."""
    from morphid.services.client import Client
    from morphid.services.recordings import recording_arrays

    client = Client(args.server, args.token or os.environ.get(TOKEN_ENV))
    for _, body in robots:
        if "features" in body:
            yield client.post(f"/v1/models/{name}/predict", {**body, "top_k": args.top_k, "version": version})
        else:
            yield client.predict(name, recording_arrays(body), top_k=args.top_k, version=version)


def cmd_predict(args: argparse.Namespace) -> int:
    from morphid.services.client import ApiError
    from morphid.services.prediction import RecordingError
    from morphid.trainer.registry import ModelNotFoundError
    from pydantic import ValidationError

    name, _, version = args.model.partition(":")
    answers = _answers_from_server if args.server else _answers_here
    try:
        robots = recording_requests(args.recording)
        for (true_code, _), out in zip(robots, answers(args, name, int(version) if version else None, robots)):
            if true_code is not None:
                out["true_code"] = true_code
            print(json.dumps(out))
    except (ModelNotFoundError, RecordingError, ValueError, ApiError) as e:
        message = validation_message(e) if isinstance(e, ValidationError) else str(e).strip("'\"")
        raise UsageError(message) from None
    return 0


LEGEND = """output: one JSON line per robot. code: the predicted configuration; leg: the leg head
(which faces legs 1 and 2 are mounted on, as a class of 30) and joints: the 6 joint heads,
each with its value, its probability and the top-k alternatives; confidence: the product of
the 7 heads' probabilities, the model's belief that the whole code is right; windows: the
trials combined; true_code: the robot's code where Parquet rows carry one."""


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "predict", help="predict a robot's configuration from a recording (JSON or Parquet)", epilog=LEGEND
    )
    p.add_argument(
        "recording",
        type=Path,
        help="a predict request body (.json), or Parquet trial rows (a dataset "
        "shard) with a code column, predicted robot by robot",
    )
    p.add_argument("--model", required=True, help="NAME or NAME:VERSION in the registry (default version: the latest)")
    p.add_argument("--home", type=Path, help="MORPHID_HOME holding models/ (default: the setting)")
    p.add_argument("--top-k", type=int, default=3, help="alternatives listed per head")
    p.add_argument(
        "--server",
        help="ask this coordinator (e.g. http://127.0.0.1:8000) instead of loading the model "
        "here; raw trials travel as an Arrow IPC stream",
    )
    p.add_argument("--token", help="bearer token for --server (default: $MORPHID_API_TOKEN)")
    p.set_defaults(func=cmd_predict)
