"""A robot's own logs read as a timed recording: ROS 2 bags (MCAP, sqlite3), ROS 1 bags, CSV.

The stream map (schemas.stream_map) names each stream's topic or file. Each stream is
read with its message's header stamps (or the bag's receive times), in the family's
conventions: joint names mapped with their sign and zero, the camera's pose moved from
its mount to the body centre, the IMU's orientation turned to the body's. The result is
one timed trial, the JSON body `POST /v1/identify` and `morphid identify` take, whose
streams identify then puts onto the sub-step clock (schemas.streams). Bags are read with
`rosbags`, which needs no ROS installed.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from morphid.schemas.constants import TARGET_SCALE_RAD
from morphid.schemas.model_inputs import JOINT_NAMES
from morphid.schemas.stream_map import JointStream, Mount, Source, StreamMap
from pydantic import ValidationError
from scipy.spatial.transform import Rotation, Slerp

Samples = tuple[np.ndarray, np.ndarray]  # times (N,): a bag's ns (int64) or a CSV's s; values (N, width)


class LogError(ValueError):
    """A log that does not read as its stream map says; the message names the topic, file,
    joint name or time."""


def load_stream_map(path: Path) -> StreamMap:
    """The stream map in a YAML or JSON file; LogError naming the field that is wrong."""
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise LogError(f"{path}: not a readable YAML stream map ({e})") from None
    try:
        return StreamMap.model_validate(data)
    except ValidationError as e:
        first = e.errors(include_url=False)[0]
        where = ".".join(str(p) for p in first["loc"]) or "(the map)"
        raise LogError(f"{path}: {where}: {first['msg']}") from None


def timed_trial(log: Path, streams: StreamMap) -> dict[str, Any]:
    """The log as one timed trial (TrialIn's fields), times in s after the first joint state."""
    read = _read_bag(log, streams) if _is_bag(log, streams) else _read_csv(log, streams)
    origin = read["joint_positions"][0][0]
    trial: dict[str, Any] = {}
    for name, (times, values) in read.items():
        trial[name] = values.tolist()
        trial[f"{name}_times_s"] = _seconds(times - origin).tolist()
    trial["start_s"] = streams.start_s
    return trial


def _is_bag(log: Path, streams: StreamMap) -> bool:
    sources = [s for s in (streams.joints, streams.pose, streams.imu, streams.targets) if s is not None]
    if all(s.topic is not None for s in sources):
        return True
    if all(s.file is not None for s in sources):
        return False
    raise LogError("a stream map reads one bag's topics or CSV files, not both")


# --- bags --------------------------------------------------------------------------------


def _ros_type(name: str) -> str:
    """'sensor_msgs/JointState' as rosbags names it: 'sensor_msgs/msg/JointState'."""
    package, _, message = name.partition("/")
    return f"{package}/msg/{message}"


def _stamp(message: Any, received_ns: int, clock: str) -> int:
    """ns since the epoch, whole: a float of seconds since 1970 keeps only a quarter microsecond."""
    if clock == "log":
        return received_ns
    stamp = message.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _seconds(times: np.ndarray) -> np.ndarray:
    """Times relative to the first joint state in s: a bag's whole ns, or a CSV's seconds."""
    return times * 1e-9 if times.dtype.kind == "i" else times


def _read_bag(log: Path, streams: StreamMap) -> dict[str, Samples]:
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    try:
        reader = AnyReader([log], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except (AnyReaderError, OSError, ValueError) as e:
        raise LogError(f"{log}: not a readable ROS 1 or ROS 2 bag ({e})") from None
    try:
        wanted = {"joint_positions": streams.joints, "targets": streams.targets}
        wanted |= {"pose": streams.pose, "imu": streams.imu}
        messages = {
            name: _topic_messages(reader, log, source, streams.clock)
            for name, source in wanted.items()
            if source is not None
        }
    finally:
        reader.close()
    out = {"joint_positions": _joint_rows(messages["joint_positions"], streams.joints, streams.joints.topic)}
    if streams.targets is not None:
        times, angles = _joint_rows(messages["targets"], streams.joints, streams.targets.topic)
        out["targets"] = (times, angles / TARGET_SCALE_RAD)
    pose = None if streams.pose is None else _pose_rows(messages["pose"], streams.pose.type)
    imu = None if streams.imu is None else _imu_rows(messages["imu"])
    return out | _orientation_streams(pose, imu, streams)


def _topic_messages(reader: Any, log: Path, source: Source, clock: str) -> list[tuple[int, Any]]:
    """(time, message) of the source's topic in time order; LogError naming a topic that is
    not in the bag or holds another type."""
    connections = [c for c in reader.connections if c.topic == source.topic]
    if not connections:
        present = ", ".join(sorted({c.topic for c in reader.connections}))
        raise LogError(f"{log}: no topic {source.topic} (the bag has {present})")
    found = {c.msgtype for c in connections}
    if found != {_ros_type(source.type)}:
        raise LogError(f"{source.topic}: holds {', '.join(sorted(found))}, the stream map says {source.type}")
    out = []
    for connection, received, raw in reader.messages(connections=connections):
        message = reader.deserialize(raw, connection.msgtype)
        out.append((_stamp(message, received, clock), message))
    if not out:
        raise LogError(f"{source.topic}: no messages")
    return sorted(out, key=lambda item: item[0])


def _joint_rows(messages: list[tuple[int, Any]], joints: JointStream, topic: str | None) -> Samples:
    """(N,) times and (N, 12) family angles of JointState messages; a joint a message
    leaves out is NaN there (a dropped sample). LogError naming a mapped name the topic
    never carries, or a name a message carries twice."""
    column = {name: JOINT_NAMES.index(mapped.joint) for name, mapped in joints.names.items()}
    rows = np.full((len(messages), len(JOINT_NAMES)), np.nan)
    seen: set[str] = set()
    for i, (t, message) in enumerate(messages):
        names = list(message.name)
        twice = {n for n in names if names.count(n) > 1}
        if twice:
            raise LogError(f"{topic}: the message stamped {t * 1e-9:.6f} s names {', '.join(sorted(twice))} twice")
        for name, value in zip(names, message.position):
            if name in column:
                rows[i, column[name]] = value
                seen.add(name)
    never = sorted(set(column) - seen)
    if never:
        raise LogError(f"{topic}: no message carries the mapped joint name {', '.join(never)}")
    times = np.array([t for t, _ in messages], np.int64)
    return times, _family_angles(rows, joints)


def _family_angles(recorded: np.ndarray, joints: JointStream) -> np.ndarray:
    """(N, 12) recorded angles in family joint order as the family's: sign x (angle - zero)."""
    sign, zero = np.ones(len(JOINT_NAMES)), np.zeros(len(JOINT_NAMES))
    for mapped in joints.names.values():
        k = JOINT_NAMES.index(mapped.joint)
        sign[k], zero[k] = mapped.sign, mapped.zero_rad
    return sign * (recorded - zero)


def _pose_rows(messages: list[tuple[int, Any]], kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    def pose(message: Any) -> Any:
        return message.pose if kind == "geometry_msgs/PoseStamped" else message.pose.pose

    times = np.array([t for t, _ in messages], np.int64)
    positions = np.array([[p.position.x, p.position.y, p.position.z] for p in (pose(m) for _, m in messages)])
    orientations = np.array(
        [[q.orientation.x, q.orientation.y, q.orientation.z, q.orientation.w] for q in (pose(m) for _, m in messages)]
    )
    return times, positions, orientations


def _imu_rows(messages: list[tuple[int, Any]]) -> Samples:
    times = np.array([t for t, _ in messages], np.int64)
    return times, np.array([[m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w] for _, m in messages])


# --- the sensors' mounts -----------------------------------------------------------------


def _orientation_streams(
    pose: tuple[np.ndarray, np.ndarray, np.ndarray] | None, imu: Samples | None, streams: StreamMap
) -> dict[str, Samples]:
    """The body's position and orientation from the camera, or its orientation from the
    IMU where there is no camera; with gravity 'imu', the camera's world levelled by the
    IMU's gravity."""
    if pose is None:
        times, quaternions = imu
        return {"base_orientation": (times, _body_orientation(quaternions, streams.imu.mount))}
    body = _body_pose(*pose, streams.pose.mount)
    if streams.gravity == "imu":
        imu_times, quaternions = imu
        body = _levelled(body, imu_times, _body_orientation(quaternions, streams.imu.mount))
    return body


def _levelled(body: dict[str, Samples], imu_times: np.ndarray, imu_body: np.ndarray) -> dict[str, Samples]:
    """The camera's world turned so that the IMU's gravity is its z. The body's orientation
    in the camera's world and in the IMU's differ by the turn between the two worlds, the
    same in every frame: its mean over the frames both streams see, less its yaw (the
    IMU's heading is its own), levels the camera's world."""
    times, quaternions = body["base_orientation"]
    seen, imu_seen = np.isfinite(quaternions).all(axis=1), np.isfinite(imu_body).all(axis=1)
    t, imu_t = _seconds(times[seen]), _seconds(imu_times[imu_seen])
    both = (imu_t >= t[0]) & (imu_t <= t[-1])
    if both.sum() < 2:
        raise LogError("gravity 'imu': the IMU's messages and the camera's do not overlap in time")
    camera = Slerp(t, Rotation.from_quat(quaternions[seen]))(imu_t[both])
    between = (Rotation.from_quat(imu_body[imu_seen][both]) * camera.inv()).mean()  # camera world -> IMU world
    level, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [between.inv().apply([0.0, 0.0, 1.0])])
    turned = np.full_like(quaternions, np.nan)
    turned[seen] = (level * Rotation.from_quat(quaternions[seen])).as_quat()
    position_times, positions = body["base_position"]
    return {"base_position": (position_times, level.apply(positions)), "base_orientation": (times, turned)}


def _mount(mount: Mount) -> tuple[Rotation, np.ndarray]:
    return Rotation.from_quat(mount.rotation_xyzw), np.asarray(mount.translation_m, np.float64)


def _body_pose(times: np.ndarray, positions: np.ndarray, orientations: np.ndarray, mount: Mount) -> dict[str, Samples]:
    """The body centre's pose from the camera's: world_base = world_camera x inverse(base_camera)."""
    turn, offset = _mount(mount)
    finite = np.isfinite(orientations).all(axis=1) & (np.linalg.norm(orientations, axis=1) > 0)
    camera = Rotation.from_quat(np.where(finite[:, None], orientations, [0.0, 0.0, 0.0, 1.0]))
    body = camera * turn.inv()
    centre = positions - body.apply(offset)
    quaternions = np.where(finite[:, None], body.as_quat(), np.nan)
    return {
        "base_position": (times, np.where(finite[:, None], centre, np.nan)),
        "base_orientation": (times, quaternions),
    }


def _body_orientation(quaternions: np.ndarray, mount: Mount) -> np.ndarray:
    """The body's orientation from the IMU's: world_base = world_imu x inverse(base_imu)."""
    turn, _ = _mount(mount)
    finite = np.isfinite(quaternions).all(axis=1) & (np.linalg.norm(quaternions, axis=1) > 0)
    imu = Rotation.from_quat(np.where(finite[:, None], quaternions, [0.0, 0.0, 0.0, 1.0]))
    return np.where(finite[:, None], (imu * turn.inv()).as_quat(), np.nan)


# --- CSV ---------------------------------------------------------------------------------


def _csv_columns(folder: Path, source: Source, names: list[str]) -> Samples:
    """The time column and `names` of a CSV file; an empty cell is a missing sample (NaN),
    so one wide file can hold every stream. LogError naming the file or a missing column."""
    path = folder / source.file
    try:
        with path.open(newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as e:
        raise LogError(f"{path}: not readable ({e})") from None
    if not rows:
        raise LogError(f"{path}: no rows")
    header = set(rows[0])
    missing = [c for c in (source.time_column, *names) if c not in header]
    if missing:
        raise LogError(f"{path}: no column {', '.join(missing)}")

    def number(text: str, row: int, column: str) -> float:
        try:
            return float(text) if text.strip() else math.nan
        except ValueError:
            raise LogError(f"{path}: row {row + 2}, column {column}: {text!r} is not a number") from None

    times = np.array([number(r[source.time_column], i, source.time_column) for i, r in enumerate(rows)])
    values = np.array([[number(r[c], i, c) for c in names] for i, r in enumerate(rows)])
    keep = np.isfinite(times) & np.isfinite(values).any(axis=1)  # another stream's row of a wide file
    return times[keep], values[keep]


def _read_csv(log: Path, streams: StreamMap) -> dict[str, Samples]:
    folder = log if log.is_dir() else log.parent
    names = list(streams.joints.names)
    times, recorded = _csv_columns(folder, streams.joints, names)
    column = [JOINT_NAMES.index(streams.joints.names[n].joint) for n in names]
    angles = np.full_like(recorded, np.nan)
    angles[:, column] = recorded
    out = {"joint_positions": (times, _family_angles(angles, streams.joints))}
    if streams.targets is not None:
        times, recorded = _csv_columns(folder, streams.targets, names)
        commands = np.full_like(recorded, np.nan)
        commands[:, column] = recorded
        out["targets"] = (times, _family_angles(commands, streams.joints) / TARGET_SCALE_RAD)
    pose = imu = None
    if streams.pose is not None:
        times, values = _csv_columns(folder, streams.pose, list(streams.pose.columns))
        pose = times, values[:, :3], values[:, 3:]
    if streams.imu is not None:
        imu = _csv_columns(folder, streams.imu, list(streams.imu.columns))
    return out | _orientation_streams(pose, imu, streams)
