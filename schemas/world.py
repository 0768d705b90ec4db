"""How a recording departs from the simulator: one model that every room uses.

A user's robot is never morphid's simulator. Its **dynamics** differ (ground and foot
friction, link masses, motor force and top speed) and so do its **sensors**: per-frame
noise (schemas.noise), a tracking camera whose pose stream runs late or early against the
encoders' clock, encoders with constant calibration offsets, and a pose that drifts slowly
over a trial. Benchmarks and tests make recordings in a changed world with these types,
generation draws a robot's dynamics from ranges of them, and identify tolerates what they
let differ and refuses to certify what they do not model, so all of them speak of the
same worlds.

Dynamics are factors on the spec's values (1.0 everywhere is the simulator's own world);
sensor artefacts are applied to a recording's arrays after the physics (`observe`), so
one recording, or one dataset, serves any sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from morphid.schemas.constants import NUM_JOINTS, NUM_LEGS, PHYSICS_STEPS_PER_SUBSTEP, TIME_STEP_S
from morphid.schemas.noise import NoiseModel, add_noise
from morphid.schemas.seeding import Purpose, rng_for
from pydantic import BaseModel, ConfigDict, Field, model_validator
from scipy.spatial.transform import Rotation, Slerp

SUBSTEP_S = PHYSICS_STEPS_PER_SUBSTEP * TIME_STEP_S  # 0.125 s between recorded frames
LEG_MASS_LINKS = ("mount", "module1", "module2", "link")  # per leg, chain order
NUM_MASS_LINKS = 1 + NUM_LEGS * len(LEG_MASS_LINKS)  # the body, then each leg's four links: 17
MAX_FACTOR = 10.0  # a dynamics factor beyond this is not a robot of this family
MAX_POSE_DELAY_S = 1.0  # 8 sub-steps either way
MAX_ENCODER_OFFSET_STD_RAD = math.radians(10.0)
MAX_POSE_DRIFT_M = 0.1
MAX_TILT_RAD = math.radians(10.0)  # an IMU further off than this is not mounted on the body


class Dynamics(BaseModel):
    """One world's physics as factors on the spec's (section 3); all 1.0 is the simulator's."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    ground_friction: float = Field(1.0, gt=0.0, le=MAX_FACTOR, description="factor on the ground's lateral friction")
    foot_friction: float = Field(1.0, gt=0.0, le=MAX_FACTOR, description="factor on the leg links' lateral friction")
    mass_scales: tuple[float, ...] = Field(
        (1.0,) * NUM_MASS_LINKS,
        description=f"{NUM_MASS_LINKS} factors on the links' masses and inertias: the body, then legs 1-4's mount, "
        "module 1, module 2 and leg link",
    )
    motor_force: float = Field(1.0, gt=0.0, le=MAX_FACTOR, description="factor on the motors' 1.8 N m")
    motor_speed: float = Field(1.0, gt=0.0, le=MAX_FACTOR, description="factor on the motors' 1.5 rad/s")

    @model_validator(mode="after")
    def _mass_scales_are_factors(self) -> Dynamics:
        if len(self.mass_scales) != NUM_MASS_LINKS:
            raise ValueError(f"mass_scales needs {NUM_MASS_LINKS} factors, got {len(self.mass_scales)}")
        if not all(0.0 < s <= MAX_FACTOR for s in self.mass_scales):
            raise ValueError(f"mass_scales must lie in (0, {MAX_FACTOR}]")
        return self

    @property
    def is_nominal(self) -> bool:
        return self == NOMINAL


NOMINAL = Dynamics()


class FactorRange(BaseModel):
    """A factor drawn uniformly from [low, high]; low == high fixes it."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    low: float = Field(1.0, gt=0.0, le=MAX_FACTOR)
    high: float = Field(1.0, gt=0.0, le=MAX_FACTOR)

    @model_validator(mode="after")
    def _ordered(self) -> FactorRange:
        if self.low > self.high:
            raise ValueError(f"low {self.low} is above high {self.high}")
        return self

    @classmethod
    def parse(cls, text: str) -> FactorRange:
        """'0.6:1.5' or one number ('0.8': fixed), the CLI's form."""
        return cls(**cls.parse_fields(text))

    @staticmethod
    def parse_fields(text: str) -> dict[str, float]:
        """The CLI's form as the fields, unchecked (ValueError when not numbers), for a spec
        that validates them where it can name the field they set."""
        low, _, high = text.partition(":")
        return {"low": float(low), "high": float(high or low)}

    @property
    def is_fixed_nominal(self) -> bool:
        return self.low == self.high == 1.0


class DynamicsRanges(BaseModel):
    """Where a randomised world's dynamics are drawn from; the defaults fix the simulator's."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    ground_friction: FactorRange = Field(default_factory=FactorRange)
    foot_friction: FactorRange = Field(default_factory=FactorRange)
    mass_scale: FactorRange = Field(default_factory=FactorRange, description="each link draws its own factor")
    motor_force: FactorRange = Field(default_factory=FactorRange)
    motor_speed: FactorRange = Field(default_factory=FactorRange)

    @property
    def is_nominal(self) -> bool:
        return all(getattr(self, name).is_fixed_nominal for name in DynamicsRanges.model_fields)

    def draw(self, rng: np.random.Generator) -> Dynamics:
        """One world; the draws are made in a fixed order, so a seed gives the same world."""
        if self.is_nominal:
            return NOMINAL

        def uniform(r: FactorRange, size: int | None = None):
            return rng.uniform(r.low, r.high, size)

        return Dynamics(
            ground_friction=float(uniform(self.ground_friction)),
            foot_friction=float(uniform(self.foot_friction)),
            mass_scales=tuple(float(s) for s in uniform(self.mass_scale, NUM_MASS_LINKS)),
            motor_force=float(uniform(self.motor_force)),
            motor_speed=float(uniform(self.motor_speed)),
        )


def robot_dynamics(ranges: DynamicsRanges | None, seed: int, stream: int, draw: int) -> Dynamics:
    """The world of the robot drawn at (stream, draw) of a job: from its own generator
    rng_for(seed, WORLD, stream, draw), so the filter, the babbling and a retried task all
    meet the same world wherever they run. No ranges: the spec's fixed world."""
    if ranges is None:
        return NOMINAL
    return ranges.draw(rng_for(seed, Purpose.WORLD, stream, draw))


class ImuModel(BaseModel):
    """How an IMU's roll and pitch depart from the body's, beyond the white noise (the
    orientation_std_rad of the per-frame noise): a constant tilt, the IMU mounted a little
    off, and a slow drift of that tilt over a trial. An IMU's noise is mostly these, not
    independent per frame; its yaw drifts freely and nothing that identify reads sees it.
    The defaults are a perfectly mounted IMU."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    tilt_bias_std_rad: float = Field(
        0.0,
        ge=0.0,
        le=MAX_TILT_RAD,
        description="constant tilt of the IMU against the body, drawn N(0, std) about each horizontal body axis "
        "per recording, rad",
    )
    tilt_drift_rad: float = Field(
        0.0,
        ge=0.0,
        le=MAX_TILT_RAD,
        description="the tilt changes linearly, about a random horizontal body axis, by this much over a trial, rad",
    )
    yaw_drift_rad: float = Field(
        0.0, ge=0.0, le=math.pi, description="the heading drifts linearly by this much over a trial, rad"
    )

    @property
    def is_perfect(self) -> bool:
        return self.tilt_bias_std_rad == self.tilt_drift_rad == self.yaw_drift_rad == 0.0

    def tilted(self, base_orientation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Quaternions x y z w as this IMU reads them: the body's orientation turned by the
        drifting mount tilt in the body frame, and by the yaw drift about the world's z."""
        if self.is_perfect:
            return np.array(base_orientation, np.float64)
        frames = np.linspace(0.0, 1.0, len(base_orientation))[:, None]
        bias = np.append(rng.normal(0.0, self.tilt_bias_std_rad, 2), 0.0)
        heading = rng.uniform(0.0, 2 * math.pi)
        drift = self.tilt_drift_rad * np.array([math.cos(heading), math.sin(heading), 0.0])
        yaw = self.yaw_drift_rad * rng.choice((-1.0, 1.0)) * np.array([0.0, 0.0, 1.0])
        body = Rotation.from_quat(np.asarray(base_orientation, np.float64))
        return (Rotation.from_rotvec(frames * yaw) * body * Rotation.from_rotvec(bias + frames * drift)).as_quat()


class SensorFields(BaseModel):
    """The sensor terms a recording may carry beyond the physics, each declared once:
    SensorModel draws them into a recording, schemas.identify.IdentifySettings declares
    them so that identify fits what the model lets differ and refuses what it does not."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    noise: NoiseModel = Field(default_factory=NoiseModel, description="independent per-frame noise of every stream")
    encoder_offset_std_rad: float = Field(
        0.0,
        ge=0.0,
        le=MAX_ENCODER_OFFSET_STD_RAD,
        description="constant calibration offset of each joint encoder, N(0, std) per joint and recording, rad",
    )
    pose_drift_m: float = Field(
        0.0,
        ge=0.0,
        le=MAX_POSE_DRIFT_M,
        description="the pose's position drifts linearly, in a random direction, by up to this much over a trial, m",
    )
    imu: ImuModel = Field(
        default_factory=ImuModel,
        description="how the orientation's roll and pitch depart from the body's beyond the white noise: an IMU "
        "mounted a little off (a constant tilt), and that tilt and the heading drifting over a trial",
    )


class SensorModel(SensorFields):
    """What the sensors add to the physics' truth; the defaults are perfect sensors."""

    pose_delay_s: float = Field(
        0.0,
        ge=-MAX_POSE_DELAY_S,
        le=MAX_POSE_DELAY_S,
        description="the pose stream is this late against the joint stream (negative: early), s",
    )

    def observe(
        self,
        base_position: np.ndarray,
        base_orientation: np.ndarray,
        joint_positions: np.ndarray,
        rng: np.random.Generator,
    ) -> Observation:
        """The arrays these sensors would have recorded of a trial (frames one sub-step
        apart); the draws are made in a fixed order, so a seed gives the same recording."""
        position, orientation = delayed_pose(base_position, base_orientation, self.pose_delay_s)
        offsets = rng.normal(0.0, self.encoder_offset_std_rad, NUM_JOINTS) if self.encoder_offset_std_rad else None
        joints = joint_positions + (0.0 if offsets is None else offsets)
        direction = rng.normal(size=3)
        drift = np.linspace(0.0, self.pose_drift_m, len(position))[:, None] * direction / np.linalg.norm(direction)
        orientation = self.imu.tilted(orientation, rng)  # draws nothing for a perfect IMU: old seeds hold
        noisy = add_noise(position + drift, orientation, joints, self.noise, rng)
        return Observation(
            *(a.astype(np.asarray(b).dtype) for a, b in zip(noisy, (base_position, base_orientation, joint_positions))),
            encoder_offsets_rad=np.zeros(NUM_JOINTS) if offsets is None else offsets,
        )


@dataclass(frozen=True)
class Observation:
    """A recording as the sensors saw it, and the calibration offsets they drew."""

    base_position: np.ndarray
    base_orientation: np.ndarray
    joint_positions: np.ndarray
    encoder_offsets_rad: np.ndarray  # (12,)


def delayed_pose(
    base_position: np.ndarray, base_orientation: np.ndarray, delay_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The pose stream sampled `delay_s` late at every frame: frame i holds the pose of
    time t_i - delay, interpolated (linear positions, slerp orientations) and held at the
    ends. identify undoes the same shift with the opposite delay."""
    if delay_s == 0.0:
        return np.array(base_position, np.float64), np.array(base_orientation, np.float64)
    frames, at = _delayed_times(len(base_position), delay_s)
    orientation = Slerp(frames, Rotation.from_quat(np.asarray(base_orientation, np.float64)))(at).as_quat()
    return delayed_stream(base_position, delay_s), orientation


def delayed_stream(values: np.ndarray, delay_s: float) -> np.ndarray:
    """A stream of vectors (T, k) sampled `delay_s` late at every frame, interpolated
    linearly and held at the ends."""
    frames, at = _delayed_times(len(values), delay_s)
    values = np.asarray(values, np.float64)
    return np.column_stack([np.interp(at, frames, values[:, k]) for k in range(values.shape[1])])


def _delayed_times(count: int, delay_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The frames' indices and the (fractional) frames `delay_s` earlier, within the stream."""
    frames = np.arange(count, dtype=np.float64)
    return frames, np.clip(frames - delay_s / SUBSTEP_S, 0.0, frames[-1])
