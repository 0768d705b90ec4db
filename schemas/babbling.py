"""Settings of motor babbling (spec 3.2), validated before any work starts."""

from __future__ import annotations

import math

from morphid.schemas.constants import (
    DEFAULT_STEPS,
    DEFAULT_TRIALS,
    GAIT_PARAMETER_RANGES,
    MAX_ABORTED_TRIALS,
    SUBSTEPS_PER_STEP,
)
from pydantic import BaseModel, ConfigDict, Field, field_validator

NUM_GAIT_PARAMETERS = len(GAIT_PARAMETER_RANGES)
GAIT_PARAMETER_LIMIT = (
    2 * math.pi
)  # |bound|: a phase past a full turn, or an amplitude past the +-1 target range, means nothing more


class BabblingSettings(BaseModel):
    """How each robot babbles. Unknown fields are errors, so a typo cannot pass unnoticed."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    trials: int = Field(DEFAULT_TRIALS, ge=1, le=1000, description="recorded trials per robot")
    steps: int = Field(DEFAULT_STEPS, ge=1, le=1000, description="gait cycles per trial")
    max_aborted_trials: int = Field(MAX_ABORTED_TRIALS, ge=1, le=100, description="falls before a robot is dropped")
    gait_ranges: tuple[tuple[float, float], ...] = Field(
        GAIT_PARAMETER_RANGES, description="(low, high) of the 10 gait parameters p0..p9"
    )

    @field_validator("gait_ranges")
    @classmethod
    def _ranges_are_ordered(cls, ranges: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float], ...]:
        if len(ranges) != NUM_GAIT_PARAMETERS:
            raise ValueError(f"needs {NUM_GAIT_PARAMETERS} (low, high) pairs, got {len(ranges)}")
        for i, (low, high) in enumerate(ranges):
            if not (abs(low) <= GAIT_PARAMETER_LIMIT and abs(high) <= GAIT_PARAMETER_LIMIT):
                raise ValueError(
                    f"p{i}: ({low}, {high}) must lie in +-{GAIT_PARAMETER_LIMIT:.4f} "
                    "(amplitudes are normalised targets, phases radians)"
                )
            if not low <= high:
                raise ValueError(f"p{i}: low {low} is above high {high}")
        return ranges

    @property
    def substeps(self) -> int:
        """Recorded sub-steps per trial (T)."""
        return self.steps * SUBSTEPS_PER_STEP
