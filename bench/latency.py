"""p50 and p99 of latency samples, as every benchmark here reports them."""

from __future__ import annotations

import statistics


def percentiles_ms(samples: list[float]) -> tuple[float, float]:
    """(p50, p99) in ms of samples in seconds; p99 is the nearest-rank sample below."""
    ordered = sorted(samples)
    return statistics.median(ordered) * 1000, ordered[int(0.99 * (len(ordered) - 1))] * 1000
