"""What each column of a shard means: unit and dimension names, for meta/info.json.

A user who opens a dataset in DuckDB or pandas sees flat lists of numbers; info.json's
`features` say, as LeRobot's do, which number is which: every column's dtype and shape
(from the Arrow schema, schemas.dataset_format), its unit, and the names of its axes and
of their entries where they have names (the joints of a 12-vector, x y z, qx qy qz qw).
"""

from __future__ import annotations

from typing import Any

from morphid.schemas.babbling import NUM_GAIT_PARAMETERS
from morphid.schemas.constants import (
    LATERAL_FRICTION,
    MOTOR_FORCE_NM,
    MOTOR_MAX_VELOCITY_RAD_S,
    NUM_LEGS,
    TARGET_SCALE_RAD,
)
from morphid.schemas.model_inputs import JOINT_NAMES
from morphid.schemas.morphology import HEAD_NAMES
from morphid.schemas.world import LEG_MASS_LINKS
from pydantic import BaseModel, ConfigDict

NORMALISED_TARGET_UNIT = f"pi/3 rad (1.0 = {TARGET_SCALE_RAD:.6f} rad)"
AxisNames = dict[str, list[str] | None]  # axis name -> the names of its entries (None: just indices)


class Feature(BaseModel):
    """One column of the shards, as LeRobot's info.json `features` describe one."""

    model_config = ConfigDict(extra="forbid")

    dtype: str  # of the values: numpy's name (float32, int8, int64) or "string"
    shape: list[int]  # of one row's value, row-major as the FixedSizeList holds it; [] for a scalar
    unit: str | None  # None: a label, an index or a count
    names: AxisNames | None  # one entry per axis of `shape`, in order; None for a scalar


def _over_time(entry_axis: str, entries: tuple[str, ...]) -> AxisNames:
    return {"substep": None, entry_axis: list(entries)}


_GAIT_PARAMETERS = tuple(f"p{k}" for k in range(NUM_GAIT_PARAMETERS))
_DESCRIPTIONS: dict[str, dict[str, Any]] = {
    "robot_index": {"unit": None, "names": None},
    "code": {"unit": None, "names": None},
    "trial": {"unit": None, "names": None},
    "leg_class": {"unit": None, "names": None},
    "leg_class_unordered": {"unit": None, "names": None},
    "joint_codes": {"unit": "pi/6 rad", "names": {"head": list(HEAD_NAMES[1:])}},
    "gait_parameters": {
        "unit": f"amplitudes p0 p1 p6-p9 in {NORMALISED_TARGET_UNIT}, phases p2-p5 in rad",
        "names": {"step": None, "parameter": list(_GAIT_PARAMETERS)},
    },
    "rest_targets": {"unit": NORMALISED_TARGET_UNIT, "names": {"joint": list(JOINT_NAMES)}},
    "base_position": {"unit": "m", "names": _over_time("axis", ("x", "y", "z"))},
    "base_orientation": {"unit": None, "names": _over_time("component", ("qx", "qy", "qz", "qw"))},
    "joint_positions": {"unit": "rad", "names": _over_time("joint", JOINT_NAMES)},
    "targets": {"unit": NORMALISED_TARGET_UNIT, "names": _over_time("joint", JOINT_NAMES)},
}


_MASS_LINKS = ["base"] + [f"leg{k}_{link}" for k in range(1, NUM_LEGS + 1) for link in LEG_MASS_LINKS]
_WORLD_DESCRIPTIONS: dict[str, dict[str, Any]] = {  # meta/robots.parquet of a randomised dataset
    "ground_friction": {"unit": f"factor on the ground's lateral friction {LATERAL_FRICTION}", "names": None},
    "foot_friction": {"unit": f"factor on the leg links' lateral friction {LATERAL_FRICTION}", "names": None},
    "mass_scales": {"unit": "factor on the link's mass and inertia", "names": {"link": _MASS_LINKS}},
    "motor_force": {"unit": f"factor on the motors' {MOTOR_FORCE_NM} N m", "names": None},
    "motor_speed": {"unit": f"factor on the motors' {MOTOR_MAX_VELOCITY_RAD_S} rad/s", "names": None},
}


def world_column_description(name: str) -> dict[str, Any]:
    """The unit and names of a world column of meta/robots.parquet (a robot's drawn dynamics)."""
    return _WORLD_DESCRIPTIONS[name]


def column_description(name: str) -> dict[str, Any]:
    """The unit and dimension names of column `name`: the keyword arguments of Feature
    besides dtype and shape."""
    if name not in _DESCRIPTIONS:
        raise KeyError(f"column {name!r} has no description in schemas.dataset_features")
    return _DESCRIPTIONS[name]
