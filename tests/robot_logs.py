"""A robot's own logs made from morphid's simulator, as its loggers would write them.

A trial recorded at every physics step (workers.physics_rate) is sampled the way a real
robot's loggers sample its motion: joint states at 100 Hz under the robot's own joint
names (shuffled, two signs flipped, one zero moved), a tracking camera's pose at 200 Hz
with 1 ms of jitter, 30 ms late, three frames dropped, the camera 5 cm off the body centre
and its origin where it started, an IMU at 200 Hz, the commands at 100 Hz, every stamp on
an epoch clock, and the loggers running half a second before the babble starts. Then it
is written as real logs: ROS 2 bags (MCAP and sqlite3) and ROS 1 bags with rosbags, and
CSV files. Tests and bench/identify.py's log rows use it.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from morphid.schemas.constants import TARGET_SCALE_RAD
from morphid.schemas.model_inputs import JOINT_NAMES
from morphid.schemas.noise import perturb_quaternions
from morphid.schemas.world import SUBSTEP_S
from morphid.workers.physics_rate import PhysicsTrace
from scipy.spatial.transform import Rotation, Slerp

EPOCH_S = 1_765_000_000.0  # the loggers' clock: seconds since 1970, as header stamps carry them
LEAD_S = 0.5  # the loggers run this long before the babble starts
ROBOT_NAMES = [f"motor_{k:02d}" for k in range(len(JOINT_NAMES))]  # the robot's own joint names
CAMERA_MOUNT_M = (0.05, 0.0, 0.0)  # the camera's origin on the body, m


@dataclass(frozen=True)
class Loggers:
    joint_rate_hz: float = 100.0
    pose_rate_hz: float = 200.0
    imu_rate_hz: float = 200.0
    pose_jitter_s: float = 0.001
    pose_delay_s: float = 0.03
    imu_delay_s: float = 0.0
    camera_world_tilt_rad: float = 0.0  # the camera's world turned about its x against gravity
    dropped_pose_frames: int = 3
    position_std_m: float = 0.002
    orientation_std_rad: float = math.radians(0.5)
    joint_std_rad: float = math.radians(0.1)
    joint_gap: tuple[float, float] | None = None  # (from, length) s after the babble's start: no joint states


@dataclass(frozen=True)
class Logs:
    """Each stream as the robot logged it: stamps (epoch s) and values."""

    names: list[str]  # the joint states' names, in their message order
    joint_times: np.ndarray
    joints: np.ndarray  # (N, 12) recorded angles, in `names` order
    command_times: np.ndarray
    commands: np.ndarray  # (M, 12) recorded commands, rad, in `names` order
    pose_times: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    imu_times: np.ndarray
    imu: np.ndarray
    joint_map: dict[str, dict]  # the stream map's joint names


def _conventions(rng: np.random.Generator) -> tuple[list[str], dict[str, dict]]:
    """The robot's names for the family's joints (shuffled), two signs flipped, one zero moved."""
    order = rng.permutation(len(JOINT_NAMES))
    mapping = {ROBOT_NAMES[i]: {"joint": JOINT_NAMES[int(j)], "sign": 1, "zero_rad": 0.0} for i, j in enumerate(order)}
    flipped = rng.choice(ROBOT_NAMES, 2, replace=False)
    for name in flipped:
        mapping[name]["sign"] = -1
    mapping[ROBOT_NAMES[int(rng.integers(len(ROBOT_NAMES)))]]["zero_rad"] = 0.3
    return list(rng.permutation(ROBOT_NAMES)), mapping


def _recorded(family: np.ndarray, names: list[str], mapping: dict[str, dict]) -> np.ndarray:
    """Family angles (N, 12) as the robot records them, in `names` order: sign x angle + zero."""
    columns = [JOINT_NAMES.index(mapping[n]["joint"]) for n in names]
    signs = np.array([mapping[n]["sign"] for n in names], np.float64)
    zeros = np.array([mapping[n]["zero_rad"] for n in names], np.float64)
    return signs * family[:, columns] + zeros


def _at(trace: PhysicsTrace, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trace's state at `times` (s after the babble's start; before it, the rest state)."""
    t = np.clip(times, 0.0, trace.times_s[-1])
    position = np.column_stack([np.interp(t, trace.times_s, trace.base_position[:, k]) for k in range(3)])
    orientation = Slerp(trace.times_s, Rotation.from_quat(trace.base_orientation))(t).as_quat()
    joints = np.column_stack([np.interp(t, trace.times_s, trace.joint_positions[:, k]) for k in range(12)])
    return position, orientation, joints


def make_logs(trace: PhysicsTrace, loggers: Loggers, rng: np.random.Generator) -> Logs:
    """The trace as the robot's loggers log it."""
    names, mapping = _conventions(rng)
    end = trace.times_s[-1]
    joint_times = np.arange(-LEAD_S, end + 1e-9, 1.0 / loggers.joint_rate_hz)
    if loggers.joint_gap is not None:
        start, length = loggers.joint_gap
        joint_times = joint_times[(joint_times < start) | (joint_times >= start + length)]
    _, _, family = _at(trace, joint_times)
    family = family + rng.normal(0.0, loggers.joint_std_rad, family.shape)
    command_times = np.arange(-LEAD_S, end + 1e-9, 1.0 / loggers.joint_rate_hz)
    row = np.clip(np.floor(command_times / SUBSTEP_S).astype(int), 0, len(trace.targets) - 1)
    commands = trace.targets[row] * TARGET_SCALE_RAD
    pose_times = np.arange(-LEAD_S, end + 1e-9, 1.0 / loggers.pose_rate_hz)
    pose_times = pose_times + rng.uniform(-loggers.pose_jitter_s, loggers.pose_jitter_s, len(pose_times))
    keep = np.ones(len(pose_times), bool)
    keep[rng.choice(np.arange(10, len(pose_times) - 10), loggers.dropped_pose_frames, replace=False)] = False
    pose_times = np.sort(pose_times[keep])
    position, orientation, _ = _at(trace, pose_times - loggers.pose_delay_s)
    body = Rotation.from_quat(orientation)
    camera_position = position + body.apply(CAMERA_MOUNT_M)  # the camera's origin is 5 cm off the centre
    start_position, start_yaw = camera_position[0], body[0].as_euler("xyz")[2]
    level = Rotation.from_euler("x", loggers.camera_world_tilt_rad) * Rotation.from_euler("z", -start_yaw)
    positions = level.apply(camera_position - start_position) + rng.normal(
        0.0, loggers.position_std_m, (len(pose_times), 3)
    )
    orientations = perturb_quaternions((level * body).as_quat(), loggers.orientation_std_rad, rng)
    imu_times = np.arange(-LEAD_S, end + 1e-9, 1.0 / loggers.imu_rate_hz)
    imu = perturb_quaternions(_at(trace, imu_times - loggers.imu_delay_s)[1], loggers.orientation_std_rad, rng)
    return Logs(
        names,
        EPOCH_S + joint_times,
        _recorded(family, names, mapping),
        EPOCH_S + command_times,
        _recorded(commands, names, mapping),
        EPOCH_S + pose_times,
        positions,
        orientations,
        EPOCH_S + imu_times,
        imu,
        mapping,
    )


def gaining(logs: Logs, rate: float) -> Logs:
    """The logs with the camera's clock gaining `rate` seconds a second on the encoders'."""
    return replace(logs, pose_times=EPOCH_S + (logs.pose_times - EPOCH_S) / (1.0 - rate))


def stream_map(logs: Logs, bag: bool = True, pose: bool = True, gravity: str = "pose") -> dict:
    """The stream map of these logs (a bag's topics, or the CSV files write_csv writes);
    without `pose`, the IMU alone; with gravity 'imu', the camera and the IMU's gravity."""

    def where(topic: str, file: str) -> dict:
        return {"topic": topic} if bag else {"file": file}

    out = {
        "joints": {**where("/joint_states", "joints.csv"), "names": logs.joint_map},
        "targets": where("/joint_commands", "commands.csv"),
        "start_s": LEAD_S,
    }
    if pose:
        out["pose"] = {**where("/camera/pose", "pose.csv"), "mount": {"translation_m": list(CAMERA_MOUNT_M)}}
    if not pose or gravity == "imu":
        out["imu"] = where("/imu/data", "imu.csv")
    if gravity == "imu":
        out["gravity"] = "imu"
    return out


# --- writing them ------------------------------------------------------------------------


def _stamp(typestore, t: float):
    time = typestore.types["builtin_interfaces/msg/Time"]
    sec = math.floor(t)
    return time(sec=sec, nanosec=math.floor((t - sec) * 1e9 + 0.5) % 1_000_000_000)


def _header(typestore, t: float, ros1: bool):
    header = typestore.types["std_msgs/msg/Header"]
    return (
        header(seq=0, stamp=_stamp(typestore, t), frame_id="")
        if ros1
        else header(stamp=_stamp(typestore, t), frame_id="")
    )


def _messages(logs: Logs, typestore, ros1: bool, pose: bool = True):
    """(topic, type, stamp, message) of every stream, in stamp order."""
    types = typestore.types
    joint_state = types["sensor_msgs/msg/JointState"]
    out = []
    for topic, times, values in (
        ("/joint_states", logs.joint_times, logs.joints),
        ("/joint_commands", logs.command_times, logs.commands),
    ):
        for t, v in zip(times, values):
            message = joint_state(
                header=_header(typestore, t, ros1),
                name=list(logs.names),
                position=np.ascontiguousarray(v, np.float64),
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            out.append((topic, "sensor_msgs/msg/JointState", t, message))
    point, quaternion = types["geometry_msgs/msg/Point"], types["geometry_msgs/msg/Quaternion"]
    if pose:
        stamped, pose_type = types["geometry_msgs/msg/PoseStamped"], types["geometry_msgs/msg/Pose"]
        for t, p, q in zip(logs.pose_times, logs.positions, logs.orientations):
            message = stamped(
                header=_header(typestore, t, ros1),
                pose=pose_type(
                    position=point(x=p[0], y=p[1], z=p[2]), orientation=quaternion(x=q[0], y=q[1], z=q[2], w=q[3])
                ),
            )
            out.append(("/camera/pose", "geometry_msgs/msg/PoseStamped", t, message))
    imu_type, vector = types["sensor_msgs/msg/Imu"], types["geometry_msgs/msg/Vector3"]
    for t, q in zip(logs.imu_times, logs.imu):
        message = imu_type(
            header=_header(typestore, t, ros1),
            orientation=quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
            orientation_covariance=np.zeros(9),
            angular_velocity=vector(x=0.0, y=0.0, z=0.0),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=vector(x=0.0, y=0.0, z=9.81),
            linear_acceleration_covariance=np.zeros(9),
        )
        out.append(("/imu/data", "sensor_msgs/msg/Imu", t, message))
    return sorted(out, key=lambda m: m[2])


def write_ros2(logs: Logs, path: Path, storage: str = "mcap") -> Path:
    """A ROS 2 bag (a folder) of the logs, in MCAP or sqlite3 storage; log times = stamps."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        _write(writer, typestore, logs, ros1=False)
    return path


def _write(writer, typestore, logs: Logs, ros1: bool) -> None:
    """Every message into an open bag writer, a connection per topic, log time = stamp."""
    serialize = typestore.serialize_ros1 if ros1 else typestore.serialize_cdr
    connections = {}
    for topic, kind, t, message in _messages(logs, typestore, ros1=ros1):
        if topic not in connections:
            connections[topic] = writer.add_connection(topic, kind, typestore=typestore)
        writer.write(connections[topic], math.floor(t * 1e9 + 0.5), serialize(message, kind))


def write_ros1(logs: Logs, path: Path) -> Path:
    """A ROS 1 bag of the logs."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC)
    with Writer(path) as writer:
        _write(writer, typestore, logs, ros1=True)
    return path


def write_csv(logs: Logs, folder: Path) -> Path:
    """One CSV file per stream, a time_s column each, in `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    tables = {
        "joints.csv": (logs.names, logs.joint_times, logs.joints),
        "commands.csv": (logs.names, logs.command_times, logs.commands),
        "pose.csv": (
            ["x", "y", "z", "qx", "qy", "qz", "qw"],
            logs.pose_times,
            np.hstack([logs.positions, logs.orientations]),
        ),
        "imu.csv": (["qx", "qy", "qz", "qw"], logs.imu_times, logs.imu),
    }
    for file, (columns, times, values) in tables.items():
        with (folder / file).open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["time_s", *columns])
            writer.writerows([[repr(float(t)), *map(repr, map(float, v))] for t, v in zip(times, values)])
    return folder
