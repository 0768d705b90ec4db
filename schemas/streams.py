"""A robot's streams at their own rates, put onto the sub-step clock every reader of a recording uses.

A real robot logs each sensor at its own rate, each message stamped by its own clock:
joint states at 50-100 Hz, a tracking camera's pose or an IMU at 200 Hz, with jitter, and
frames that drop. morphid's recordings have one row per sub-step (SUBSTEP_S apart, row 0
where the babble starts), so a timed recording is resampled onto that clock first, each
stream as what it measures asks:

- joint angles and positions are **interpolated** linearly between the two samples
  around each sub-step's time, and orientations by slerp: the sensors sample a smooth
  motion far faster than the sub-step, so interpolation adds nothing the noise does not;
- commanded targets are **held**: a command stays in force until the next, so row k is
  the command in force at the middle of sub-step k + 1 (the sub-step it drives): a servo
  loop at 100 Hz switches a few ms after the sub-step's start, never half a sub-step.

A gap (samples further apart than GAP_FACTOR times the stream's median spacing) is bridged
by the same interpolation when it is at most MAX_BRIDGED_GAP_S long, and counted; a longer
one inside the span used refuses the recording, naming the stream and the time, as does a
clock that runs backwards. The span used is where every stream has samples (or from a
given start), whole sub-steps of it, and every stream's report says where it is: a stream
that stops early ends it there, which the reports show beside where each stream ended.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from morphid.schemas.world import SUBSTEP_S
from scipy.spatial.transform import Rotation, Slerp

GAP_FACTOR = 3.0  # samples further apart than this many median spacings are a gap
MAX_BRIDGED_GAP_S = 0.25  # two sub-steps: longer gaps in a stream that is read refuse the recording
HELD_STREAMS = ("targets",)  # commands, held until the next; every other stream is interpolated
ORIENTATION_STREAMS = ("base_orientation",)  # quaternions x y z w, by slerp


class StreamError(ValueError):
    """A stream that cannot be put onto the sub-step clock; the message names the stream
    and the time."""


@dataclass(frozen=True)
class Stream:
    """One stream as logged: a time per sample (s, on the recording's reference clock) and
    its values, (N, width)."""

    times_s: np.ndarray
    values: np.ndarray


@dataclass(frozen=True)
class StreamReport:
    """What a stream was like, and what of it the recording used."""

    name: str
    samples: int
    rate_hz: float  # 1 / the median spacing
    jitter_ms: float  # the spacings' standard deviation, gaps left out
    gaps_bridged: int
    longest_gap_s: float  # the longest spacing within the span used
    first_s: float
    last_s: float
    used_from_s: float  # the span the recording used, every stream's the same
    used_to_s: float


@dataclass(frozen=True)
class OnClock:
    """Streams resampled onto the sub-step clock: row k at start_s + k SUBSTEP_S."""

    arrays: dict[str, np.ndarray]  # by stream name; targets one row fewer than the rest
    start_s: float
    substeps: int
    reports: list[StreamReport]
    sources: dict[str, Stream]  # each stream's usable samples, times from start_s: a reader may resample anew


def _checked(name: str, stream: Stream) -> tuple[np.ndarray, np.ndarray]:
    """The stream's finite samples (a row with NaN is a dropped sample), times ascending."""
    times = np.asarray(stream.times_s, np.float64)
    values = np.asarray(stream.values, np.float64)
    if times.ndim != 1 or values.ndim != 2 or len(times) != len(values):
        raise StreamError(f"{name}: {len(times)} times for {len(values)} samples")
    if not np.isfinite(times).all():
        raise StreamError(f"{name}: a time is NaN or inf")
    backwards = np.flatnonzero(np.diff(times) <= 0.0)
    if len(backwards):
        i = int(backwards[0])
        raise StreamError(f"{name}: time runs backwards at {times[i + 1]:.6f} s (after {times[i]:.6f} s)")
    kept = np.isfinite(values).all(axis=1)
    if kept.sum() < 2:
        raise StreamError(f"{name}: fewer than 2 samples")
    return times[kept], values[kept]


def on_substep_clock(streams: Mapping[str, Stream], start_s: float | None = None) -> OnClock:
    """Every stream resampled onto the sub-step clock from start_s (default: where every
    stream has begun) to where the first stream ends; StreamError when a stream has a gap
    longer than MAX_BRIDGED_GAP_S in that span, or too little of it is covered."""
    checked = {name: _checked(name, s) for name, s in streams.items()}
    first = max(t[0] for t, _ in checked.values())
    start = first if start_s is None else float(start_s)
    if start < first - 1e-9:
        late = max(checked, key=lambda n: checked[n][0][0])
        raise StreamError(f"{late}: starts at {checked[late][0][0]:.6f} s, after the babble's start {start:.6f} s")
    end = min(t[-1] for t, _ in checked.values())
    substeps = math.floor((end - start) / SUBSTEP_S + 1e-9)
    if substeps < 1:
        raise StreamError(f"the streams overlap for {max(end - start, 0.0):.3f} s, less than one sub-step")
    clock = start + SUBSTEP_S * np.arange(substeps + 1)
    arrays, reports = {}, []
    for name, (times, values) in checked.items():
        reports.append(_report(name, times, clock[0], clock[-1]))
        arrays[name] = _resampled(name, times, values, clock)
    sources = {name: Stream(times - start, values) for name, (times, values) in checked.items()}
    return OnClock(arrays, start, substeps, reports, sources)


def _report(name: str, times: np.ndarray, start: float, end: float) -> StreamReport:
    spacing = np.diff(times)
    median = float(np.median(spacing))
    spans = (times[1:] > start) & (times[:-1] < end)  # the spacings that meet the span used
    inside = spacing[spans]
    gaps = inside[inside > GAP_FACTOR * median]
    if len(gaps) and gaps.max() > MAX_BRIDGED_GAP_S:
        at = float(times[:-1][spans][np.argmax(inside)])
        raise StreamError(
            f"{name}: no sample for {gaps.max():.3f} s from {at:.6f} s (at most {MAX_BRIDGED_GAP_S} s is bridged)"
        )
    regular = spacing[spacing <= GAP_FACTOR * median]
    return StreamReport(
        name=name,
        samples=len(times),
        rate_hz=1.0 / median,
        jitter_ms=1000.0 * float(np.std(regular)),
        gaps_bridged=len(gaps),
        longest_gap_s=float(inside.max()) if len(inside) else 0.0,
        first_s=float(times[0]),
        last_s=float(times[-1]),
        used_from_s=float(start),
        used_to_s=float(end),
    )


def _resampled(name: str, times: np.ndarray, values: np.ndarray, clock: np.ndarray) -> np.ndarray:
    if name in HELD_STREAMS:
        index = np.searchsorted(times, clock[:-1] + SUBSTEP_S / 2, side="right") - 1
        return values[np.maximum(index, 0)]
    if name in ORIENTATION_STREAMS:
        return Slerp(times, Rotation.from_quat(values))(clock).as_quat()
    return np.column_stack([np.interp(clock, times, values[:, k]) for k in range(values.shape[1])])
