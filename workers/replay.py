"""The identifier's replay stage: does a candidate code reproduce the recording in physics?

A trial starts from a state the robot holds at rest (zero velocities), and the commanded
targets are in the recording, so the true robot, reset to the first recorded state and
driven by the recorded targets, retraces the recording almost exactly (RMS 1e-7 .. 8e-5
over the first gait cycles, float32 storage), while a code one joint step away strays by
1.7e-2 or more. The error is measured in units of what the recording's noise explains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from morphid.schemas.constants import PHYSICS_STEPS_PER_SUBSTEP, TARGET_SCALE_RAD
from morphid.schemas.morphology import RobotCode
from morphid.schemas.noise import NoiseModel
from morphid.schemas.rotations import euler_from_quaternion, wrap_angle
from morphid.schemas.world import SUBSTEP_S, delayed_pose, delayed_stream
from morphid.workers.gait import rest_from_targets
from morphid.workers.sim import PhysicsSession

REPLAY_FLOOR_M = 1e-3  # the error a noise-free replay is measured against, m (and rad below)
REPLAY_FLOOR_RAD = 1e-3
CERTIFY_THRESHOLD = (
    2.0  # noise-free: above 95% of true replays (1.29), below every nearest wrong code (2.47; bench/identify.py)
)
NOISE_THRESHOLD = 3.0  # ... when the recording is noisy: its noise alone scores ~1
SETTLE_STEPS = 240  # physics steps (1 s) a noisy start pose is given to come to rest


@dataclass(frozen=True)
class Trial:
    """One recorded trial (spec 3.2): T targets, T + 1 state rows."""

    targets: np.ndarray  # (T, 12)
    base_position: np.ndarray | None  # (T + 1, 3) m; None: not recorded (an IMU and encoders only)
    base_orientation: np.ndarray  # (T + 1, 4) quaternion x y z w
    joint_positions: np.ndarray  # (T + 1, 12) rad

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
        joints = delayed_stream(self.joint_positions, offset_s)
        frames = len(joints) - math.ceil(max(-offset_s, 0.0) / SUBSTEP_S - 1e-9)
        return Trial(
            self.targets[: frames - 1], self.base_position[:frames], self.base_orientation[:frames], joints[:frames]
        )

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

    def lowered(self, height_m: float) -> Trial:
        """The same trial in a frame whose ground is at z = 0 (the simulator's)."""
        return Trial(
            self.targets,
            self.base_position - np.array([0.0, 0.0, height_m]),
            self.base_orientation,
            self.joint_positions,
        )


def certify_threshold(noise: NoiseModel) -> float:
    return CERTIFY_THRESHOLD if noise.is_exact else NOISE_THRESHOLD


def simulate(session: PhysicsSession, code: RobotCode, trial: Trial, substeps: int, settle: bool = False) -> Trial:
    """The recording `code` makes from the trial's first state under its first targets.

    The joints start at the rest posture the targets oscillate about (exact: commands carry
    no sensor noise), else at the first recorded angles. With `settle`, a noisy first base
    pose is let come to rest on the candidate's own legs, so the replay starts from a state
    the candidate can hold instead of one a few millimetres in the ground or the air.
    """
    robot = session.load(code)
    rest = rest_from_targets(trial.targets)
    angles = trial.joint_positions[0] if rest is None else rest * TARGET_SCALE_RAD
    robot.reset(angles, tuple(trial.base_position[0]), tuple(trial.base_orientation[0]))
    if settle:
        robot.step(SETTLE_STEPS)
    positions, orientations, joints = [trial.base_position[0]], [trial.base_orientation[0]], [trial.joint_positions[0]]
    for target in trial.targets[:substeps]:
        robot.command(target)
        robot.step(PHYSICS_STEPS_PER_SUBSTEP)
        pose = robot.base_pose()
        positions.append(pose.position)
        orientations.append(pose.orientation)
        joints.append(robot.joint_positions())
    return Trial(trial.targets[:substeps], np.array(positions), np.array(orientations), np.array(joints))


def _align_heading(
    replayed_xy: np.ndarray, replayed_yaw: np.ndarray, xy: np.ndarray, yaw: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The replay moved by the planar rigid motion (turn about the start, then shift) that
    best matches the recording. Where the robot stands and which way it faces on a flat
    floor change nothing physically, so noise in the first pose's x, y and yaw must not
    count against a candidate."""
    turn = float(np.angle(np.mean(np.exp(1j * (yaw - replayed_yaw)))))
    c, s = math.cos(turn), math.sin(turn)
    origin = replayed_xy[0]
    turned = (replayed_xy - origin) @ np.array([[c, s], [-s, c]]) + origin
    return turned + (xy - turned).mean(axis=0), replayed_yaw + turn


def replay_error(session: PhysicsSession, code: RobotCode, trial: Trial, substeps: int, noise: NoiseModel) -> float:
    """RMS over sub-steps 1..substeps of (simulated - recorded) base position, orientation
    (roll, pitch, yaw) and joints, each in units of sqrt(noise^2 + floor^2), after the
    replay is aligned to the recording in x, y and yaw."""
    substeps = min(substeps, trial.substeps)
    replayed = simulate(session, code, trial, substeps, settle=not noise.is_exact)
    rows = slice(1, substeps + 1)
    euler, replayed_euler = (
        euler_from_quaternion(trial.base_orientation[rows]),
        euler_from_quaternion(replayed.base_orientation[rows]),
    )
    xy, yaw = _align_heading(
        replayed.base_position[rows, :2], replayed_euler[:, 2], trial.base_position[rows, :2], euler[:, 2]
    )
    replayed_position = np.column_stack([xy, replayed.base_position[rows, 2]])
    replayed_euler = np.column_stack([replayed_euler[:, :2], yaw])
    position = (replayed_position - trial.base_position[rows]) / math.hypot(noise.position_std_m, REPLAY_FLOOR_M)
    orientation = wrap_angle(replayed_euler - euler) / math.hypot(noise.orientation_std_rad, REPLAY_FLOOR_RAD)
    joints = (replayed.joint_positions[rows] - trial.joint_positions[rows]) / math.hypot(
        noise.joint_std_rad, REPLAY_FLOOR_RAD
    )
    residual = np.concatenate([position, orientation, joints], axis=1)
    return float(np.sqrt(np.mean(residual**2)))
