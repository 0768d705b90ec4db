"""A dataset's trials as a sensor model would have recorded them, made when they are read.

The shards keep the physics' truth; training, evaluation and benchmarks that want a
particular sensor (noise, a late pose stream, encoder offsets, drift: schemas.world's
SensorModel) pass its model when they read, so one dataset serves any sensor. Trial k of
robot r draws its artefacts from rng_for(seed, SENSORS, r, k): the same trial is seen the
same way by every reader, in any order, on any worker.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from morphid.schemas.dataset_format import array_field, column_array
from morphid.schemas.seeding import Purpose, rng_for
from morphid.schemas.world import SensorModel

SENSED_COLUMNS = ("base_position", "base_orientation", "joint_positions")  # SensorModel.observe's arrays
KEY_COLUMNS = ("robot_index", "trial")


def sensed_trials(table: pa.Table, sensors: SensorModel, seed: int) -> pa.Table:
    """`table` (trial rows holding KEY_COLUMNS and SENSED_COLUMNS) with the recording
    replaced by what `sensors` would have seen of it; every other column as it was."""
    robots, trials = (column_array(table, name) for name in KEY_COLUMNS)
    truth = [column_array(table, name) for name in SENSED_COLUMNS]
    observed = [
        sensors.observe(*(a[i] for a in truth), rng_for(seed, Purpose.SENSORS, robots[i], trials[i]))
        for i in range(table.num_rows)
    ]
    for name, column in zip(SENSED_COLUMNS, truth):
        values = np.stack([getattr(o, name) for o in observed]) if observed else column
        field = array_field(name, pa.float32(), column.shape[1:])
        flat = pa.array(values.astype(np.float32).reshape(-1))
        table = table.set_column(
            table.schema.get_field_index(name), field, pa.FixedSizeListArray.from_arrays(flat, type=field.type)
        )
    return table
