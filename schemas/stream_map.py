"""How a robot's own logs map onto a recording: topics, joint names, sensor mounts, the clock.

A robot logs its joint states, a tracking camera's pose or an IMU's orientation, and
perhaps its commands, each on a topic of its own (a ROS 1 or ROS 2 bag) or in a CSV file,
under its own names and conventions. The stream map says, once per robot, which topic or
file holds each stream and how it reads in the family's conventions: each recorded joint's
family joint with its sign and zero, where the camera and the IMU sit on the body, and
where the babble starts. It is YAML (or JSON) validated by these models;
`StreamMap.model_json_schema()` is its JSON schema, docs/real-robot.md a commented example.
"""

from __future__ import annotations

from typing import Literal

from morphid.schemas.model_inputs import JOINT_NAMES
from pydantic import BaseModel, ConfigDict, Field, model_validator

JOINT_TYPES = ("sensor_msgs/JointState",)
POSE_TYPES = ("geometry_msgs/PoseStamped", "geometry_msgs/PoseWithCovarianceStamped", "nav_msgs/Odometry")
IMU_TYPES = ("sensor_msgs/Imu",)
MAX_MOUNT_OFFSET_M = 1.0  # a sensor further from the body centre is not on this robot


class _Part(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Mount(_Part):
    """Where a sensor sits on the body: its frame's pose in the body's frame (the family's:
    z up through the top face, x the mirror axis)."""

    translation_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="the sensor's origin in the body frame, m"
    )
    rotation_xyzw: tuple[float, float, float, float] = Field(
        (0.0, 0.0, 0.0, 1.0), description="the sensor frame's orientation in the body frame, quaternion x y z w"
    )

    @model_validator(mode="after")
    def _on_the_body(self) -> Mount:
        if sum(t * t for t in self.translation_m) > MAX_MOUNT_OFFSET_M**2:
            raise ValueError(f"translation_m puts the sensor more than {MAX_MOUNT_OFFSET_M} m from the body centre")
        if sum(q * q for q in self.rotation_xyzw) < 1e-12:
            raise ValueError("rotation_xyzw is a zero-length quaternion")
        return self


class JointName(_Part):
    """A recorded joint as the family's: angle = sign x (recorded - zero_rad)."""

    joint: Literal[JOINT_NAMES] = Field(description="the family's joint, leg1_joint1 .. leg4_joint3")  # type: ignore[valid-type]
    sign: Literal[1, -1] = 1
    zero_rad: float = Field(0.0, ge=-7.0, le=7.0, description="the recorded angle at the family's zero, rad")


class Source(_Part):
    """Where a stream is: a bag's topic, or a CSV file with a time column."""

    topic: str | None = Field(None, description="the bag's topic")
    file: str | None = Field(None, description="a CSV file, relative to the log's folder")
    time_column: str = Field("time_s", description="a CSV file's column of sample times, s")

    @model_validator(mode="after")
    def _one_place(self) -> Source:
        if (self.topic is None) == (self.file is None):
            raise ValueError("give exactly one of topic (a bag) or file (CSV)")
        return self


class JointStream(Source):
    type: Literal[JOINT_TYPES] = "sensor_msgs/JointState"  # type: ignore[valid-type]
    names: dict[str, JointName] = Field(
        description="each recorded joint name (a CSV column) as the family's joint; all 12 family joints once each"
    )

    @model_validator(mode="after")
    def _every_joint_once(self) -> JointStream:
        named = [n.joint for n in self.names.values()]
        twice = sorted({j for j in named if named.count(j) > 1})
        if twice:
            raise ValueError(f"names: {', '.join(twice)} named more than once")
        missing = [j for j in JOINT_NAMES if j not in named]
        if missing:
            raise ValueError(f"names: no recorded joint is {', '.join(missing)}")
        return self


class PoseStream(Source):
    type: Literal[POSE_TYPES] = "geometry_msgs/PoseStamped"  # type: ignore[valid-type]
    mount: Mount = Field(default_factory=Mount, description="where the tracking camera sits on the body")
    columns: tuple[str, str, str, str, str, str, str] = Field(
        ("x", "y", "z", "qx", "qy", "qz", "qw"), description="a CSV file's position and quaternion columns"
    )


class ImuStream(Source):
    type: Literal[IMU_TYPES] = "sensor_msgs/Imu"  # type: ignore[valid-type]
    mount: Mount = Field(default_factory=Mount, description="how the IMU is turned on the body (its rotation)")
    columns: tuple[str, str, str, str] = Field(("qx", "qy", "qz", "qw"), description="a CSV file's quaternion")


class TargetStream(Source):
    """The commanded joint positions (rad, the recorded joints' names and conventions)."""

    type: Literal[JOINT_TYPES] = "sensor_msgs/JointState"  # type: ignore[valid-type]


class StreamMap(_Part):
    joints: JointStream
    pose: PoseStream | None = Field(None, description="a tracking camera; leave it out for an IMU alone")
    imu: ImuStream | None = Field(
        None, description="the orientation where there is no pose; beside a pose, its gravity (gravity 'imu')"
    )
    targets: TargetStream | None = Field(None, description="the commands, for a replay or the classifier")
    clock: Literal["header", "log"] = Field(
        "header", description="'header': each message's header stamp; 'log': when the bag received it"
    )
    gravity: Literal["pose", "imu"] = Field(
        "pose",
        description="'pose': the tracking camera's world has gravity along its z; 'imu': it may not, and the IMU's "
        "gravity levels it (give both pose and imu)",
    )
    start_s: float | None = Field(
        None,
        ge=0.0,
        description="where the babble starts, s after the first joint state; default: where every stream has begun",
    )

    @model_validator(mode="after")
    def _an_orientation(self) -> StreamMap:
        if self.pose is None and self.imu is None:
            raise ValueError("give a pose (a tracking camera) or an imu: identify needs the body's orientation")
        if self.gravity == "imu" and (self.pose is None or self.imu is None):
            raise ValueError("gravity 'imu' levels the tracking camera's world by the IMU's: give both pose and imu")
        return self
