"""The check numeric inputs pass first, shared by the model inputs, the rotation maths, the
recording codec and the shard writer."""

from __future__ import annotations

import numpy as np


def as_finite(name: str, array: np.ndarray, dtype: type = np.float64) -> np.ndarray:
    """The input as `dtype` (float64: a copy); ValueError naming `name` and the first bad
    index for NaN or inf, which would silently poison every statistic."""
    values = np.asarray(array, dtype=dtype)
    bad = ~np.isfinite(values)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} contains NaN or inf (first at index {index})")
    return values
