"""`morphid predict --model M RECORDING`: the predict endpoint's answer, from a file.

RECORDING is JSON in the endpoint's request format, or Parquet trial rows (a shard, or
any file with the dataset's trial columns); rows are grouped by robot code and each robot
is predicted from all its trials.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from morphid.services.cli.errors import UsageError, validation_message


def recording_requests(path: Path) -> list[tuple[str | None, dict]]:
    """(true code if known, request body) per robot in the file."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        from morphid.schemas.dataset_format import column_array
        from morphid.services.recordings import RAW_COLUMNS, recording_json

        table = pq.read_table(path)
        missing = [c for c in ("code", *RAW_COLUMNS) if c not in table.column_names]
        if missing:
            raise UsageError(f"{path}: Parquet rows need the columns {missing}")
        codes = table.column("code").to_pylist()
        arrays = {name: column_array(table, name) for name in RAW_COLUMNS}
        return [(code, recording_json({n: a[[i for i, c in enumerate(codes) if c == code]] for n, a in arrays.items()}))
                for code in dict.fromkeys(codes)]
    try:
        return [(None, json.loads(path.read_text()))]
    except (OSError, json.JSONDecodeError) as e:
        raise UsageError(f"{path}: not a readable JSON recording ({e})") from None


def cmd_predict(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from morphid.schemas.predict import PredictRequest
    from morphid.services.prediction import ModelCache, RecordingError, predict
    from morphid.services.settings import Settings
    from morphid.trainer.registry import ModelNotFoundError, ModelRegistry

    home = args.home or Settings().home
    name, _, version = args.model.partition(":")
    try:
        model, predictor = ModelCache(ModelRegistry(home / "models")).get(name, int(version) if version else None)
        for true_code, body in recording_requests(args.recording):
            answer = predict(model, predictor, PredictRequest(**body, top_k=args.top_k))
            out = answer.model_dump(exclude_none=True)
            if true_code is not None:
                out["true_code"] = true_code
            print(json.dumps(out))
    except (ModelNotFoundError, RecordingError, ValueError) as e:
        message = validation_message(e) if isinstance(e, ValidationError) else str(e).strip("'\"")
        raise UsageError(message) from None
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("predict", help="predict a robot's configuration from a recording (JSON or Parquet)")
    p.add_argument("recording", type=Path)
    p.add_argument("--model", required=True, help="NAME or NAME:VERSION in the registry")
    p.add_argument("--home", type=Path, help="MORPHID_HOME holding models/ (default: the setting)")
    p.add_argument("--top-k", type=int, default=3)
    p.set_defaults(func=cmd_predict)
