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
from morphid.schemas.world import SUBSTEP_S, delayed_pose, delayed_stream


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

    def aligned(self, offset_s: float) -> Trial:
        """The trial's two streams paired on one clock, for a pose stream `offset_s` late:
        frame i pairs the pose recorded at t_i with the joint angles of t_i - offset
        (interpolated). The joints move, not the pose: the pose is the noisy stream, and
        interpolating it averages its noise over neighbouring frames, which made offsets
        between frames fit better than the true one (a true offset of 0 came out 8 ms off
        at the median and 43 ms at p95, bench/identify.py --world). Frames whose angles
        would come after the recording ends are dropped; before it starts, the robot
        stood at rest, so the first angles are held."""
        if offset_s == 0.0:
            return self
        joints = self._joints_late(offset_s)
        frames = len(joints) - math.ceil(max(-offset_s, 0.0) / SUBSTEP_S - 1e-9)
        return Trial(
            self.targets[: frames - 1], self.base_position[:frames], self.base_orientation[:frames], joints[:frames]
        )

    def _joints_late(self, offset_s: float) -> np.ndarray:
        """(T + 1, 12) the angles at each row's time less offset_s: from the joints as
        logged where the recording was timed (a 100 Hz stream is 12 times finer than the
        rows), else between the rows."""
        if self.joint_stream is None:
            return delayed_stream(self.joint_positions, offset_s)
        at = SUBSTEP_S * np.arange(len(self.joint_positions)) - offset_s
        times, values = self.joint_stream.times_s, self.joint_stream.values
        return np.column_stack([np.interp(at, times, values[:, k]) for k in range(values.shape[1])])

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
