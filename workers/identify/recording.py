"""A recording as identify reads it: one trial's streams and the clocks that pair them.

A tracking camera and motor encoders are two clocks. A trial holds the commanded
targets and the three recorded streams one sub-step apart; pairing the pose with the
joint angles at an offset (aligned: the joints moved onto the pose's clock, for the
kinematic stage; pose_on_joint_clock: the pose moved onto the joints', for a replay,
whose targets drive the joints there) is the recording's own business, so every stage
reads the same pairing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from morphid.schemas.streams import Stream
from morphid.schemas.world import SUBSTEP_S, delayed_pose


@dataclass(frozen=True)
class Trial:
    """One recorded trial (spec 3.2): T targets, T + 1 state rows."""

    targets: np.ndarray  # (T, 12)
    base_position: np.ndarray | None  # (T + 1, 3) m; None: not recorded (an IMU and encoders only)
    base_orientation: np.ndarray  # (T + 1, 4) quaternion x y z w
    joint_positions: np.ndarray  # (T + 1, 12) rad
    joint_stream: Stream | None = None  # the joints as logged (times from row 0, s), where the recording was timed

    @property
    def substeps(self) -> int:
        return len(self.targets)

    def aligned(self, offset_s: float, rate: float = 0.0) -> Trial:
        """The trial's two streams paired on one clock, for a pose stream `offset_s` late
        at row 0 whose lateness grows by `rate` seconds a second (a pose clock that gains
        on the joints' clock): frame i pairs the pose recorded at t_i with the joint angles
        of t_i - offset - rate t_i (interpolated). The joints move, not the pose: the pose
        is the noisy stream, and interpolating it averages its noise over neighbouring
        frames, which made offsets between frames fit better than the true one (a true
        offset of 0 came out 8 ms off at the median and 43 ms at p95, bench/identify.py
        --world). Frames whose angles would come after the recording ends are dropped;
        before it starts, the robot stood at rest, so the first angles are held."""
        if offset_s == 0.0 and rate == 0.0:
            return self
        rows = SUBSTEP_S * np.arange(len(self.joint_positions))
        at = rows * (1.0 - rate) - offset_s
        joints = self._joints_at(rows, at)
        frames = int(np.count_nonzero(at <= rows[-1] + 1e-9))
        position = None if self.base_position is None else self.base_position[:frames]
        return Trial(self.targets[: frames - 1], position, self.base_orientation[:frames], joints[:frames])

    def _joints_at(self, rows: np.ndarray, at: np.ndarray) -> np.ndarray:
        """(T + 1, 12) the angles at times `at` (s from row 0): from the joints as logged
        where the recording was timed (a 100 Hz stream is 12 times finer than the rows),
        else between the rows (`rows`: their times), held at either end."""
        stream = self.joint_stream
        times, values = (rows, self.joint_positions) if stream is None else (stream.times_s, stream.values)
        return np.column_stack([np.interp(at, times, values[:, k]) for k in range(values.shape[1])])

    def window(self, rows: slice) -> Trial:
        """The trial's rows `rows` (a step of 1) as a trial of their own, row 0 the first of them."""
        stream = self.joint_stream
        if stream is not None:
            stream = Stream(stream.times_s - SUBSTEP_S * (rows.start or 0), stream.values)
        position = None if self.base_position is None else self.base_position[rows]
        targets = self.targets[rows.start : None if rows.stop is None else rows.stop - 1]
        return Trial(targets, position, self.base_orientation[rows], self.joint_positions[rows], stream)

    def pose_on_joint_clock(self, offset_s: float) -> Trial:
        """The streams paired the other way: the pose moved onto the joints' clock
        (interpolated positions, slerp orientations). What a replay compares against, as
        the targets drive the joints on their own clock; frames whose pose would come
        after the recording ends are dropped, and before it starts the first is held."""
        if offset_s == 0.0:
            return self
        position, orientation = delayed_pose(self.base_position, self.base_orientation, -offset_s)
        frames = len(position) - math.ceil(max(offset_s, 0.0) / SUBSTEP_S - 1e-9)
        return Trial(self.targets[: frames - 1], position[:frames], orientation[:frames], self.joint_positions[:frames])

    def corrected(self, corrections_rad: np.ndarray) -> Trial:
        """The same trial with (12,) corrections added to the joint angles: fitted encoder
        offsets taken out."""
        stream = self.joint_stream
        if stream is not None:
            stream = Stream(stream.times_s, stream.values + corrections_rad)
        return Trial(
            self.targets, self.base_position, self.base_orientation, self.joint_positions + corrections_rad, stream
        )

    def lowered(self, height_m: float) -> Trial:
        """The same trial in a frame whose ground is at z = 0 (the simulator's)."""
        return Trial(
            self.targets,
            self.base_position - np.array([0.0, 0.0, height_m]),
            self.base_orientation,
            self.joint_positions,
            self.joint_stream,
        )
