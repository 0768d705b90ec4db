"""The predict endpoint's binary body: an Arrow IPC stream holding one row per trial.

A timed recording (a robot's own logs, each stream at its own rate) has a layout of its
own, in Arrow and in Parquet alike: each stream a variable-length list of its samples
flattened row by row beside `<stream>_times_s`, and `start_s` (timed_table,
timed_trials); it is read into the JSON body's trials, so it is checked and resampled
as they are.

Its columns are the JSON recording's trial fields (`targets`, `base_position` (identify
goes without it), one of
`base_orientation` or `base_euler`, `joint_positions`), each a fixed-size list of floats
holding one trial's (rows, width) array flattened row by row: the layout of a dataset's
trial columns as morphid reads them (schemas.dataset_layout.read_trials), so a read
shard's recording columns can be sent as they are. Numbers travel
as IEEE floats, so the server copies buffers instead of parsing ~5,000 decimal numbers
per trial.

The reader trusts nothing in the body: the schema is checked against the model's window
before any batch is read, and each batch's row count is read from its header before
pyarrow decompresses it, so a small compressed body cannot expand into gigabytes.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
from morphid.schemas.constants import NUM_JOINTS
from morphid.schemas.dataset_format import SHAPE_KEY
from morphid.schemas.predict import MAX_TRIALS_PER_REQUEST, TIMED_STREAMS
from morphid.schemas.rotations import EULER_DIM, POSITION_DIM, QUATERNION_DIM

ARROW_STREAM = "application/vnd.apache.arrow.stream"
ORIENTATIONS = {"base_orientation": QUATERNION_DIM, "base_euler": EULER_DIM}  # one of them per body
WIDTHS = {"targets": NUM_JOINTS, "base_position": POSITION_DIM, **ORIENTATIONS, "joint_positions": NUM_JOINTS}
_RECORD_BATCH = 3  # MessageHeader.RecordBatch in Arrow's Message.fbs
_FILE_MAGIC = b"ARROW1"  # how the IPC file format, not the stream, begins
TIMES_SUFFIX = "_times_s"  # a timed recording's column of a stream's sample times


class ArrowBodyError(ValueError):
    """An Arrow body that is not a recording; the message names what is wrong."""


def trials_to_arrow(trials: Mapping[str, np.ndarray]) -> bytes:
    """The Arrow body of trials given as (K, rows, width) arrays by column name."""
    columns = {}
    for name, array in trials.items():
        values = np.ascontiguousarray(array, dtype=np.float32)
        size = int(np.prod(values.shape[1:]))
        list_type = pa.list_(pa.field("element", pa.float32(), nullable=False), size)
        field = pa.field(name, list_type, nullable=False, metadata={SHAPE_KEY: json.dumps(list(values.shape[1:]))})
        columns[field] = pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), type=list_type)
    table = pa.Table.from_arrays(list(columns.values()), schema=pa.schema(list(columns)))
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return sink.getvalue().to_pybytes()


def trials_from_arrow(
    body: bytes, window: int | None, max_trials: int = MAX_TRIALS_PER_REQUEST
) -> dict[str, np.ndarray]:
    """(K, rows, width) float32 arrays by column name of a body meant for a model that reads
    `window` sub-steps (None: trials of any one length, as identify takes them);
    ArrowBodyError naming the problem otherwise."""
    reader, schema = _open(body)
    window = _check_schema(schema, window)
    table = _table(reader, schema, max_trials, timed=False)
    return {name: _column(table, name, window) for name in schema.names}


def timed_trials_from_arrow(body: bytes, max_trials: int = MAX_TRIALS_PER_REQUEST) -> list[dict[str, Any]]:
    """A timed recording's Arrow body as the JSON body's trials (timed_trials). Its
    batches must be uncompressed: a list's length is not in the header, so a compressed
    batch could expand past any bound before it is read."""
    reader, schema = _open(body)
    check_timed_schema(schema)
    return timed_trials(_table(reader, schema, max_trials, timed=True))


def timed_trials(table: pa.Table) -> list[dict[str, Any]]:
    """A timed recording's table (one row per trial: each stream a list of its samples
    flattened row by row, `<stream>_times_s` a list of their times, `start_s` optional;
    check_timed_schema's) as the JSON body's trials (schemas.predict.TrialIn's fields),
    for the same checks and the same resampling."""
    trials = []
    for k in range(table.num_rows):
        trial: dict[str, Any] = {}
        for name in table.schema.names:
            value = table.column(name)[k].as_py()
            trial[name] = _timed_rows(name, k, value) if value is not None and name in WIDTHS else value
        trials.append(trial)
    return trials


def timed_table(trials: list[Mapping[str, Any]]) -> pa.Table:
    """Timed trials (TrialIn's fields: streams as (N, width) rows, their times, start_s) as
    the table timed_trials reads: what an Arrow or Parquet body of a robot's logs holds."""
    names = [name for name in (*WIDTHS, *(f"{n}{TIMES_SUFFIX}" for n in TIMED_STREAMS), "start_s") if name in trials[0]]
    columns = {}
    for name in names:
        values = [trial.get(name) for trial in trials]
        if name == "start_s":
            columns[name] = pa.array(values, pa.float64())
        elif name in WIDTHS:
            flat = [None if v is None else np.asarray(v, np.float64).reshape(-1) for v in values]
            columns[name] = pa.array(flat, pa.list_(pa.float64()))
        else:
            columns[name] = pa.array(values, pa.list_(pa.float64()))
    return pa.table(columns)


def timed_trials_to_arrow(trials: list[Mapping[str, Any]]) -> bytes:
    """The Arrow body of timed trials (timed_table's), uncompressed."""
    table = timed_table(trials)
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return sink.getvalue().to_pybytes()


def is_timed(body: bytes) -> bool:
    """Whether an Arrow body's schema is a timed recording's (a `*_times_s` column)."""
    try:
        _, schema = _open(body)
    except ArrowBodyError:
        return False  # the reader proper says what is wrong
    return any(name.endswith(TIMES_SUFFIX) for name in schema.names)


def _open(body: bytes) -> tuple[pa.ipc.MessageReader, pa.Schema]:
    """The stream's reader, past its schema."""
    if not body:
        raise ArrowBodyError("the body is empty")
    if body.startswith(_FILE_MAGIC):
        raise ArrowBodyError("the body is an Arrow IPC file; send the stream format (pyarrow.ipc.new_stream)")
    try:
        reader = pa.ipc.MessageReader.open_stream(pa.py_buffer(body))
        return reader, pa.ipc.read_schema(reader.read_next_message())
    except (pa.ArrowException, OSError, StopIteration) as e:
        raise ArrowBodyError(f"the body is not an Arrow IPC stream ({_reason(e)})") from None


def _table(reader: pa.ipc.MessageReader, schema: pa.Schema, max_trials: int, timed: bool) -> pa.Table:
    """The stream's record batches, each header read before its body."""
    batches, rows = [], 0
    while (message := _next_message(reader)) is not None:
        if message.type != "record batch":
            raise ArrowBodyError(f"the stream holds a {message.type} message; a recording holds record batches only")
        header = _batch_header(message.metadata.to_pybytes())
        rows += header.rows
        if rows > max_trials:
            raise ArrowBodyError(f"at most {max_trials} trials per request, the stream holds more")
        if timed and header.compressed:
            raise ArrowBodyError("a timed recording's record batches must be uncompressed")
        try:
            batches.append(pa.ipc.read_record_batch(message, schema))
        except (pa.ArrowException, OSError) as e:
            raise ArrowBodyError(f"a record batch does not read ({_reason(e)})") from None
    if rows == 0:
        raise ArrowBodyError("the recording holds no trial")
    return pa.Table.from_batches(batches, schema)


def check_timed_schema(schema: pa.Schema) -> None:
    """Every column a timed recording's: a stream as a list of floats, its times as one,
    start_s a float."""
    streams = {name for name in schema.names if name in WIDTHS}
    allowed = streams | {f"{name}{TIMES_SUFFIX}" for name in TIMED_STREAMS} | {"start_s"}
    unknown = sorted(set(schema.names) - allowed)
    if unknown:
        raise ArrowBodyError(f"unexpected columns {unknown} in a timed recording")
    if len(set(schema.names)) != len(schema.names):
        raise ArrowBodyError(f"a column appears twice: {schema.names}")
    for field in schema:
        if field.name == "start_s":
            if not pa.types.is_floating(field.type):
                raise ArrowBodyError(f"column start_s must be a float, got {field.type}")
        elif not (
            (pa.types.is_list(field.type) or pa.types.is_large_list(field.type))
            and pa.types.is_floating(field.type.value_type)
        ):
            raise ArrowBodyError(f"column {field.name} of a timed recording must be a list of floats, got {field.type}")


def _timed_rows(name: str, trial: int, values: list[float]) -> list[list[float]]:
    width = WIDTHS[name]
    if len(values) % width:
        raise ArrowBodyError(f"column {name}, trial {trial}: {len(values)} numbers are not whole rows of {width}")
    return [values[i : i + width] for i in range(0, len(values), width)]


def _check_schema(schema: pa.Schema, window: int | None) -> int:
    """The trials' sub-steps, once every column is a recording's."""
    names = set(schema.names)
    unknown = sorted(names - set(WIDTHS))
    if unknown:
        raise ArrowBodyError(f"unexpected columns {unknown}; a recording has {sorted(WIDTHS)}")
    missing = sorted({"targets", "joint_positions"} - names)  # base_position too, except for identify
    if missing:
        raise ArrowBodyError(f"missing columns {missing}")
    if len(names & set(ORIENTATIONS)) != 1:
        raise ArrowBodyError("give exactly one of base_orientation (quaternion) or base_euler")
    if len(names) != len(schema.names):
        raise ArrowBodyError(f"a column appears twice: {schema.names}")
    if window is None:
        targets = schema.field("targets").type
        window = targets.list_size // NUM_JOINTS if pa.types.is_fixed_size_list(targets) else 0
    for field in schema:
        rows = window if field.name == "targets" else window + 1
        expected = pa.list_(pa.float32(), rows * WIDTHS[field.name])
        if not (pa.types.is_fixed_size_list(field.type) and pa.types.is_floating(field.type.value_type)):
            raise ArrowBodyError(
                f"column {field.name} must be {expected} (each trial's ({rows}, {WIDTHS[field.name]}) "
                f"array, row by row), got {field.type}"
            )
        if field.type.list_size != rows * WIDTHS[field.name]:
            raise ArrowBodyError(
                f"column {field.name} holds {field.type.list_size} numbers per trial; this model reads "
                f"({rows}, {WIDTHS[field.name]}) = {rows * WIDTHS[field.name]}"
            )
    return window


def _column(table: pa.Table, name: str, window: int) -> np.ndarray:
    column = table.column(name).combine_chunks()
    if column.null_count or column.values.null_count:
        raise ArrowBodyError(f"column {name} holds nulls")
    values = column.flatten().to_numpy(zero_copy_only=False).astype(np.float32, copy=False)
    array = values.reshape(len(column), -1, WIDTHS[name])
    bad = ~np.isfinite(array)
    if bad.any():
        trial, row, col = (int(i) for i in np.argwhere(bad)[0])
        raise ArrowBodyError(f"column {name} contains NaN or inf (first in trial {trial}, row {row}, column {col})")
    return array


def _next_message(reader: pa.ipc.MessageReader) -> pa.ipc.Message | None:
    try:
        return reader.read_next_message()
    except StopIteration:
        return None
    except (pa.ArrowException, OSError) as e:
        raise ArrowBodyError(f"the stream breaks off ({_reason(e)})") from None


@dataclass(frozen=True)
class _BatchHeader:
    rows: int
    compressed: bool


def _batch_header(metadata: bytes) -> _BatchHeader:
    """RecordBatch.length and whether it is compressed, from a message's flatbuffer header
    (Arrow's Message.fbs: Message field 2 is the header, RecordBatch field 0 its length,
    field 3 its compression). pyarrow reads a batch only by decompressing it whole, and
    the header is what says how big that would be."""

    def field(table: int, index: int) -> int | None:
        vtable = table - _unpack("<i", metadata, table)
        slot = 4 + 2 * index
        if slot >= _unpack("<H", metadata, vtable):
            return None
        offset = _unpack("<H", metadata, vtable + slot)
        return table + offset if offset else None

    root = _unpack("<I", metadata, 0)
    kind, header = field(root, 1), field(root, 2)
    if kind is None or header is None or _unpack("<B", metadata, kind) != _RECORD_BATCH:
        raise ArrowBodyError("a record batch message without a record batch header")
    batch = header + _unpack("<I", metadata, header)
    length = field(batch, 0)
    rows = 0 if length is None else _unpack("<q", metadata, length)
    if rows < 0:
        raise ArrowBodyError(f"a record batch declares {rows} rows")
    return _BatchHeader(rows, field(batch, 3) is not None)


def _unpack(layout: str, data: bytes, offset: int) -> int:
    if offset < 0 or offset + struct.calcsize(layout) > len(data):
        raise ArrowBodyError("a record batch header points outside itself")
    return struct.unpack_from(layout, data, offset)[0]


def _reason(error: BaseException) -> str:
    return str(error).strip() or "it ends before its schema"
