"""The validity filter: search a rest posture on which a configuration stands (spec 3.1).

Candidates are drawn at random (legs 3 and 4 copy legs 2 and 1), ranked cheaply by forward
kinematics (a level support plane under the feet, the centre of mass inside the support,
the body clear of the ground), and only the best few are simulated; the simulation is
the judge.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from morphid.schemas.constants import (
    GAIT_PARAMETER_RANGES,
    LEG_COM_M,
    LEG_MASS_KG,
    MODULE_COM_M,
    MODULE_MASS_KG,
    MOUNT_COM_M,
    MOUNT_MASS_KG,
    PHYSICS_STEPS_PER_SUBSTEP,
    TARGET_SCALE_RAD,
    UPRIGHT_LIMIT_RAD,
)
from morphid.schemas.gait import cycle_targets
from morphid.schemas.morphology import LegCode, RobotCode
from morphid.schemas.world import NOMINAL, Dynamics
from morphid.workers.body_mesh import body_radius
from morphid.workers.gait import draw_gait_parameters, has_fallen, walk_cycle
from morphid.workers.kinematics import leg_frames, mount_transform
from morphid.workers.sim import PhysicsSession, SimRobot

REJECTION_REASONS = ("self_collision", "fell", "no_support", "not_settled", "fell_moving")
CANDIDATES = 256  # random postures ranked by kinematics per robot
SIMULATED = 10  # best-ranked postures simulated before a robot is rejected
SETTLE_STEPS = 480  # physics steps from the start pose to rest (2 s)
STILL_STEPS = 4 * PHYSICS_STEPS_PER_SUBSTEP  # the window in which a settled robot must not move
STILL_DISTANCE_M = 0.003
STILL_ANGLE_RAD = 0.01
BODY_CLEARANCE_M = 0.01  # body above the ground, beyond its own radius
MIN_SUPPORT_MARGIN = 0.15  # centre of mass inside the support, as a fraction of its length
MIN_HALF_WIDTH_M = 0.04  # feet this far from the sagittal plane at least
PITCH_WEIGHT = 1.0
MOTION_PROBE_STEPS = 5  # gait cycles a rest posture must survive


@dataclass(frozen=True)
class RestPosture:
    angles: tuple[float, ...]  # 12 joint angles, rad, in JOINT_NAMES order
    base_position: tuple[float, float, float]  # settled, m
    base_orientation: tuple[float, float, float, float]  # settled, quaternion x y z w

    @property
    def normalised(self) -> np.ndarray:
        return np.asarray(self.angles) / TARGET_SCALE_RAD


@dataclass(frozen=True)
class FilterResult:
    code: RobotCode
    posture: RestPosture | None
    reason: str | None  # one of REJECTION_REASONS when rejected
    simulated: int  # candidate postures simulated
    seconds: float
    reasons: dict[str, int] = field(default_factory=dict)  # why each simulated candidate failed

    @property
    def accepted(self) -> bool:
        return self.posture is not None


def full_posture(right: np.ndarray) -> np.ndarray:
    """6 right-side angles (leg 1 then leg 2) -> 12, legs 3 and 4 copying legs 2 and 1."""
    right = np.asarray(right)
    return np.concatenate([right[..., :3], right[..., 3:], right[..., 3:], right[..., :3]], axis=-1)


def _side_com(leg: LegCode, frames: np.ndarray) -> np.ndarray:
    """Mass-weighted sum of one leg's link COMs in the body frame; frames from leg_frames."""
    mount = mount_transform(leg.face, leg.c1)
    total = MOUNT_MASS_KG * (mount[:3, :3] @ MOUNT_COM_M + mount[:3, 3])
    for index, mass, com in (
        (0, MODULE_MASS_KG, MODULE_COM_M),
        (1, MODULE_MASS_KG, MODULE_COM_M),
        (2, LEG_MASS_KG, LEG_COM_M),
    ):
        f = frames[..., index, :, :]
        total = total + mass * (np.einsum("...ij,j->...i", f[..., :3, :3], com) + f[..., :3, 3])
    return total


def rank_candidates(code: RobotCode, right: np.ndarray) -> np.ndarray:
    """Indices of kinematically plausible candidates (shape (N, 6), rad), best first.

    By symmetry the four feet form a trapezoid mirrored in x; the robot rests pitched onto
    the plane through it. A candidate is plausible when that pitch is small, the centre of
    mass projects inside the support, and the body clears the ground.
    """
    leg1, leg2 = code.legs[0], code.legs[1]
    frames1, frames2 = leg_frames(leg1, right[:, :3]), leg_frames(leg2, right[:, 3:])
    f1, f2 = frames1[:, 3, :3, 3], frames2[:, 3, :3, 3]
    com = _side_com(leg1, frames1) + _side_com(leg2, frames2)  # x cancels with the mirror side
    along = f2[:, 1:] - f1[:, 1:]  # support direction in the (y, z) plane
    length = np.linalg.norm(along, axis=1)
    u = along / length[:, None]
    up = np.stack([-u[:, 1], u[:, 0]], axis=1)
    up *= np.sign(np.einsum("ij,ij->i", up, -f1[:, 1:]))[:, None]  # towards the body centre
    pitch = np.arctan2(np.abs(u[:, 1]), np.abs(u[:, 0]))
    com_yz = com[:, 1:] / 2  # per-side sum; the centre of the whole robot is proportional
    s = np.einsum("ij,ij->i", com_yz - f1[:, 1:], u) / length
    margin = np.minimum(s, 1 - s)
    body_height = np.einsum("ij,ij->i", -f1[:, 1:], up)
    half_width = np.minimum(np.abs(f1[:, 0]), np.abs(f2[:, 0]))
    plausible = (
        (pitch < UPRIGHT_LIMIT_RAD * 0.75)
        & (margin > MIN_SUPPORT_MARGIN)
        & (body_height > body_radius() + BODY_CLEARANCE_M)
        & (half_width > MIN_HALF_WIDTH_M)
    )
    score = margin - PITCH_WEIGHT * pitch
    order = np.argsort(-score, kind="stable")
    return order[plausible[order]]


def _keeps_standing(robot: SimRobot, posture: RestPosture, rng: np.random.Generator) -> bool:
    """The paper's generation filter also drops robots that slip over while they move:
    a short babble with the default gait ranges, from the settled pose."""
    robot.reset(np.asarray(posture.angles), posture.base_position, posture.base_orientation)
    for parameters in draw_gait_parameters(rng, GAIT_PARAMETER_RANGES, MOTION_PROBE_STEPS):
        walk_cycle(robot, cycle_targets(posture.normalised, parameters))
        if has_fallen(robot):
            return False
    return True


def _judge(robot: SimRobot, angles: np.ndarray, rng: np.random.Generator) -> tuple[str | None, RestPosture | None]:
    robot.reset(angles)
    if robot.self_collisions():
        return "self_collision", None
    robot.step(SETTLE_STEPS)
    before = robot.base_pose()
    robot.step(STILL_STEPS)
    after = robot.base_pose()
    if np.any(np.abs(after.euler[:2]) >= UPRIGHT_LIMIT_RAD):
        return "fell", None
    feet_z = robot.foot_positions()[:, 2]
    if robot.ground_contacts() - robot.contact_names or after.position[2] <= feet_z.max():
        return "no_support", None
    moved = np.linalg.norm(after.position - before.position)
    turned = np.abs(np.angle(np.exp(1j * (after.euler - before.euler)))).max()
    if moved > STILL_DISTANCE_M or turned > STILL_ANGLE_RAD:
        return "not_settled", None
    posture = RestPosture(
        tuple(float(a) for a in angles), tuple(after.position.tolist()), tuple(after.orientation.tolist())
    )
    if not _keeps_standing(robot, posture, rng):
        return "fell_moving", None
    return None, posture


def find_rest_posture(
    session: PhysicsSession,
    code: RobotCode,
    rng: np.random.Generator,
    candidates: int = CANDIDATES,
    simulated: int = SIMULATED,
    *,
    dynamics: Dynamics = NOMINAL,
) -> FilterResult:
    """The robot judged in the world of `dynamics`: one that cannot stand or keep standing
    in the world it will be babbled in is rejected there, as the paper's filter rejects
    it in the nominal one."""
    start = time.perf_counter()
    right = np.vstack([np.zeros(6), rng.uniform(-TARGET_SCALE_RAD, TARGET_SCALE_RAD, size=(candidates - 1, 6))])
    ranked = rank_candidates(code, right)[:simulated]
    if len(ranked) == 0:
        return FilterResult(code, None, "no_support", 0, time.perf_counter() - start, {"no_support": 1})
    robot = session.load(code, dynamics)
    reasons: dict[str, int] = {}
    first_reason = None
    for tried, index in enumerate(ranked, start=1):
        reason, posture = _judge(robot, full_posture(right[index]), rng)
        if posture is not None:
            return FilterResult(code, posture, None, tried, time.perf_counter() - start, reasons)
        reasons[reason] = reasons.get(reason, 0) + 1
        first_reason = first_reason or reason
    return FilterResult(code, None, first_reason, len(ranked), time.perf_counter() - start, reasons)
