"""Formats 1-3, still read: how an older shard's stored columns become format 4's.

Format 1 stored the targets but no rest posture; format 2 left the commanded targets out,
for a reader to recompute from the rest posture and the gait parameters (schemas.gait);
format 3 also stored the joint angles and the orientation's w as residuals against a
prediction (schemas.recording_codec). Nothing writes them any more (bench/scale_bytes.py
re-encodes format 4 trials as formats 2 and 3 in memory, to measure them).

Every reader goes through here once: it reads the stored columns `columns_to_read` names
for the ones it wants, and `with_derived_columns` turns what it read into format 4's
columns. A format 4 table comes back as it is.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyarrow as pa
from morphid.schemas.dataset_format import array_field, column_array, trial_schema
from morphid.schemas.gait import trial_targets
from morphid.schemas.recording_codec import decode_joint_positions, decode_orientation

LEGACY_FORMAT_VERSIONS = (1, 2, 3)  # 2: targets recomputed; 3: also joints and orientation's w predicted

# Columns a reader computes instead of reading when a shard of an older format lacks
# them, from the stored columns named here: the commanded targets from the trial's rest
# posture and gait parameters (schemas.gait; formats 2 and 3), the joint angles and the
# orientation from their residuals (schemas.recording_codec; format 3). Formats 1 and 4
# store all three, and a column a file holds is read as it is.
DERIVED_COLUMNS = {
    "targets": ("rest_targets", "gait_parameters"),
    "base_orientation": ("base_orientation_xyz", "base_orientation_w_residuals"),
    "joint_positions": ("joint_position_residuals", "rest_targets", "gait_parameters"),
}
ENCODED_COLUMNS = ("base_orientation_xyz", "base_orientation_w_residuals", "joint_position_residuals")  # format 3's
_READ_ORDER = {name: k for k, name in enumerate(trial_schema().names)}  # of a whole read


def derived_to_compute(columns: Sequence[str] | None, stored: Sequence[str]) -> list[str]:
    """The derived columns a read of `columns` (None: all) from a file that stores `stored`
    must compute: those asked for that the file lacks. Empty (a file of format 4 or 1,
    or a read of columns the file stores): with_derived_columns has nothing to do."""
    return [d for d in DERIVED_COLUMNS if d not in stored and (columns is None or d in columns)]


def columns_to_read(columns: Sequence[str] | None, stored: Sequence[str]) -> list[str]:
    """The columns to read from a file that stores `stored` to give `columns` (None: all of
    them and every derived one): a derived column the file lacks is read as its inputs."""
    computed = derived_to_compute(columns, stored)
    wanted = list(stored) + computed if columns is None else list(columns)
    read: list[str] = []
    for name in wanted:
        read.extend(n for n in (DERIVED_COLUMNS[name] if name in computed else (name,)) if n not in read)
    return read


def _decoded(table: pa.Table, name: str, targets: np.ndarray | None) -> np.ndarray:
    if name == "base_orientation":
        return decode_orientation(
            column_array(table, "base_orientation_xyz"), column_array(table, "base_orientation_w_residuals")
        )
    rest = column_array(table, "rest_targets")
    targets = trial_targets(rest, column_array(table, "gait_parameters")) if targets is None else targets
    return (
        targets
        if name == "targets"
        else decode_joint_positions(column_array(table, "joint_position_residuals"), targets, rest)
    )


def with_derived_columns(table: pa.Table, columns: Sequence[str] | None = None) -> pa.Table:
    """The entry point: `table`, as read from a shard of any format (with columns_to_read),
    with format 4's columns. The derived columns of `columns` (None: all, and the coded
    columns they replace dropped) are computed where it lacks them and holds their inputs;
    only `columns`, in their order, when given. A format 4 table holds every column already
    and comes back as it is (or selected)."""
    present = table.column_names
    targets = None
    for name in derived_to_compute(columns, present):
        if not set(DERIVED_COLUMNS[name]) <= set(present):
            continue
        values = _decoded(table, name, targets)
        targets = values if name == "targets" else targets
        field = array_field(name, pa.float32(), values.shape[1:])
        table = table.append_column(
            field, pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), type=field.type)
        )
    if columns is None:
        decoded = [c for c in table.column_names if c not in ENCODED_COLUMNS]
        return table.select(sorted(decoded, key=lambda c: _READ_ORDER.get(c, len(_READ_ORDER))))
    return table.select(list(columns))
