"""Recording bodies in two encodings: JSON, parsed with orjson, or an Arrow IPC stream.

FastAPI's own body parsing knows JSON only and parses it with the standard library, which
spends 1.2 ms on a single trial's ~5,000 numbers (orjson: 0.29); these endpoints read the raw body and
parse it themselves, raising the errors FastAPI would, and document both encodings in
the OpenAPI document with `openapi_body`.
"""

from __future__ import annotations

from typing import Any, TypeVar

import orjson
import pyarrow as pa
import pyarrow.parquet as pq
from fastapi import HTTPException, Request, status
from fastapi.exceptions import RequestValidationError
from morphid.schemas.recording_arrow import ARROW_STREAM, WIDTHS
from pydantic import BaseModel, ValidationError

JSON = "application/json"
PARQUET = "application/vnd.apache.parquet"
PARQUET_EXPANSION = 64  # how much larger than its body a Parquet body may read: floats compress ~2x
_NOT_JSON_NUMBERS = (b"NaN", b"Infinity", b"-Infinity")
Body = TypeVar("Body", bound=BaseModel)


def is_arrow(request: Request, arrow_too: bool = True) -> bool:
    """Whether the body is an Arrow stream (else JSON); 415 for any other content type."""
    return media_type(request, (JSON, ARROW_STREAM) if arrow_too else (JSON,)) == ARROW_STREAM


def media_type(request: Request, accepted: tuple[str, ...]) -> str:
    """The body's media type, one of `accepted`; 415 for any other."""
    found = request.headers.get("content-type", "").partition(";")[0].strip().lower()
    if found not in accepted:
        raise HTTPException(
            status.HTTP_415_UNSUPPORTED_MEDIA_TYPE, f"Content-Type {found or '(none)'!r}: send {' or '.join(accepted)}"
        )
    return found


def parquet_table(body: bytes) -> pa.Table:
    """A Parquet body's rows; ValueError when it is not Parquet or would read into more than
    PARQUET_EXPANSION times its size (the footer says, before anything is decompressed)."""
    try:
        file = pq.ParquetFile(pa.BufferReader(body))
    except (pa.ArrowException, OSError) as e:
        raise ValueError(f"the body is not a Parquet file ({e})") from None
    expanded = sum(file.metadata.row_group(i).total_byte_size for i in range(file.metadata.num_row_groups))
    if expanded > PARQUET_EXPANSION * max(len(body), 1):
        raise ValueError(f"the Parquet body reads into {expanded} bytes, over {PARQUET_EXPANSION} times its size")
    try:
        return file.read()
    except (pa.ArrowException, OSError) as e:
        raise ValueError(f"the Parquet body does not read ({e})") from None


def json_body(body: bytes, model: type[Body]) -> Body:
    """The body as `model`, or the 422 FastAPI gives a body that is not JSON or not valid."""
    try:
        value = orjson.loads(body)
    except orjson.JSONDecodeError as e:
        hint = " (NaN and Infinity are not JSON numbers)" if body[e.pos :].startswith(_NOT_JSON_NUMBERS) else ""
        raise RequestValidationError(
            [{"type": "json_invalid", "loc": ["body", e.pos], "msg": f"JSON decode error: {e}{hint}", "input": {}}]
        ) from None
    try:
        return model.model_validate(value)
    except ValidationError as e:
        raise RequestValidationError(
            [{**error, "loc": ["body", *error["loc"]]} for error in e.errors(include_url=False)]
        ) from None


def openapi_body(model: type[BaseModel], arrow: str | None = None) -> dict[str, Any]:
    """`openapi_extra` declaring the request body: `model` as JSON, and where `arrow` says
    what it holds, an Arrow stream. The JSON schema is written out in place because
    FastAPI lists in its components only the models it parses itself."""
    schema = model.model_json_schema()
    definitions = schema.pop("$defs", {})

    def inline(node: Any) -> Any:
        if isinstance(node, dict):
            if "$ref" in node:
                return inline(definitions[node["$ref"].rsplit("/", 1)[1]])
            return {key: inline(value) for key, value in node.items()}
        return [inline(value) for value in node] if isinstance(node, list) else node

    content: dict[str, Any] = {JSON: {"schema": inline(schema)}}
    if arrow is not None:
        columns = ", ".join(f"{name} ({width} per row)" for name, width in WIDTHS.items())
        content[ARROW_STREAM] = {
            "schema": {
                "type": "string",
                "format": "binary",
                "description": (
                    f"{arrow} One row per trial; columns {columns}, each a fixed-size list of float32 holding the trial's "
                    "array row by row (a dataset shard's layout), exactly one of base_orientation or base_euler; identify "
                    "takes a body without base_position (an IMU and encoders, no camera)."
                ),
            }
        }
    return {"requestBody": {"required": True, "content": content}}
