"""PyBullet session: one DIRECT client per process, robots loaded with the spec's physics.

The client is created on first use, never at import, and replaced after a bounded number
of robots because PyBullet keeps ~10-20 KB per distinct robot loaded in one client.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from morphid.schemas.constants import (
    GRAVITY_M_S2,
    LATERAL_FRICTION,
    MOTOR_FORCE_NM,
    MOTOR_MAX_VELOCITY_RAD_S,
    SOLVER_ITERATIONS,
    START_POSITION_M,
    TARGET_SCALE_RAD,
    TIME_STEP_S,
)
from morphid.schemas.model_inputs import JOINT_NAMES
from morphid.schemas.morphology import RobotCode
from morphid.schemas.world import NOMINAL, Dynamics
from morphid.workers.bullet import BulletClient, pybullet, pybullet_data, quiet_stdout
from morphid.workers.urdf import (
    BASE_LINK,
    contact_links,
    foot_links,
    mass_links,
    urdf_sha256,
    urdf_xml,
    write_urdf,
)

ROBOTS_PER_CLIENT = 300
UPRIGHT_QUATERNION = (0.0, 0.0, 0.0, 1.0)
_LOAD_FLAGS = (
    pybullet.URDF_USE_INERTIA_FROM_FILE
    | pybullet.URDF_USE_SELF_COLLISION
    | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
)


@dataclass(frozen=True)
class BasePose:
    position: np.ndarray  # (3,) m
    orientation: np.ndarray  # (4,) quaternion x, y, z, w
    euler: np.ndarray  # (3,) roll, pitch, yaw in rad


class SimRobot:
    """A loaded robot: position-controlled joints, base pose, contacts."""

    def __init__(
        self, client: BulletClient, body: int, plane: int, urdf_sha256: str, dynamics: Dynamics = NOMINAL
    ) -> None:
        self.client = self._p = client
        self.body, self.plane = body, plane
        self.motor_force_nm = MOTOR_FORCE_NM * dynamics.motor_force
        self.motor_max_velocity_rad_s = MOTOR_MAX_VELOCITY_RAD_S * dynamics.motor_speed
        self.urdf_sha256 = urdf_sha256  # of the URDF it was loaded from, for the dataset's robot table
        links = {client.getJointInfo(body, j)[12].decode(): j for j in range(client.getNumJoints(body))}
        joints = {client.getJointInfo(body, j)[1].decode(): j for j in range(client.getNumJoints(body))}
        links[BASE_LINK] = -1
        self.link_names = {index: name for name, index in links.items()}
        self.joint_indices = [joints[n] for n in JOINT_NAMES]
        self.foot_indices = [links[n] for n in foot_links()]
        self.contact_indices = {links[n] for n in contact_links()}
        self.contact_names = set(contact_links())
        self.mass_indices = [links[n] for n in mass_links()]

    def reset(self, angles: np.ndarray, position=START_POSITION_M, orientation=UPRIGHT_QUATERNION) -> None:
        """Teleport: base pose, joint angles (rad), zero velocities, motors holding the angles."""
        self._p.resetBasePositionAndOrientation(self.body, position, orientation)
        self._p.resetBaseVelocity(self.body, (0, 0, 0), (0, 0, 0))
        for j, a in zip(self.joint_indices, angles):
            self._p.resetJointState(self.body, j, float(a), 0.0)
        self.hold(angles)

    def hold(self, angles: np.ndarray) -> None:
        """Position targets in rad for the 12 joints (per joint: the array call has no max velocity)."""
        for j, a in zip(self.joint_indices, angles):
            self._p.setJointMotorControl2(
                self.body,
                j,
                pybullet.POSITION_CONTROL,
                targetPosition=float(a),
                force=self.motor_force_nm,
                maxVelocity=self.motor_max_velocity_rad_s,
            )

    def command(self, normalised: np.ndarray) -> None:
        self.hold(np.asarray(normalised, dtype=np.float64) * TARGET_SCALE_RAD)

    def step(self, n: int) -> None:
        for _ in range(n):
            self._p.stepSimulation()

    def base_pose(self) -> BasePose:
        position, orientation = self._p.getBasePositionAndOrientation(self.body)
        return BasePose(
            np.array(position), np.array(orientation), np.array(self._p.getEulerFromQuaternion(orientation))
        )

    def base_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        linear, angular = self._p.getBaseVelocity(self.body)
        return np.array(linear), np.array(angular)

    def joint_positions(self) -> np.ndarray:
        return np.array([s[0] for s in self._p.getJointStates(self.body, self.joint_indices)])

    def foot_positions(self) -> np.ndarray:
        return np.array([s[4] for s in self._p.getLinkStates(self.body, self.foot_indices)])

    def self_collisions(self) -> set[tuple[str, str]]:
        """Touching pairs of non-adjacent links (adjacent pairs are excluded at load)."""
        self._p.performCollisionDetection()
        points = self._p.getContactPoints(self.body, self.body)
        return {tuple(sorted((self.link_names[c[3]], self.link_names[c[4]]))) for c in points}

    def ground_contacts(self) -> set[str]:
        return {self.link_names[c[3]] for c in self._p.getContactPoints(self.body, self.plane)}


def _scale_masses(p: BulletClient, body: int, links: list[int], scales: tuple[float, ...]) -> None:
    """Each link's mass and inertia times its factor: the same shape, denser or lighter."""
    for link, scale in zip(links, scales):
        mass, _, inertia = p.getDynamicsInfo(body, link)[:3]
        p.changeDynamics(body, link, mass=mass * scale, localInertiaDiagonal=[i * scale for i in inertia])


class PhysicsSession:
    """Owns this process's PyBullet client and the folder the URDFs are written to.

    Without a folder the session makes a private one, removed when the session closes or
    the process exits, and deletes each URDF once PyBullet has parsed it, so a long-lived
    worker leaves at most the body mesh behind even when it is killed.
    """

    def __init__(self, urdf_dir: str | Path | None = None, robots_per_client: int = ROBOTS_PER_CLIENT) -> None:
        self._private = tempfile.TemporaryDirectory(prefix="morphid-urdf-") if urdf_dir is None else None
        self._urdf_dir = Path(self._private.name if self._private else urdf_dir)
        self._robots_per_client = robots_per_client
        self._client: BulletClient | None = None
        self._loaded = 0

    @property
    def urdf_dir(self) -> Path:
        return self._urdf_dir

    def load(self, code: RobotCode, dynamics: Dynamics = NOMINAL) -> SimRobot:
        """A fresh world (ground plane, gravity) holding only this robot at the start pose,
        its friction, masses and motors those of `dynamics` (default: the spec's)."""
        p = self._fresh_client()
        p.resetSimulation()
        p.setGravity(*GRAVITY_M_S2)
        p.setPhysicsEngineParameter(fixedTimeStep=TIME_STEP_S, numSolverIterations=SOLVER_ITERATIONS)
        plane = p.loadURDF(str(Path(pybullet_data.getDataPath()) / "plane.urdf"))
        p.changeDynamics(plane, -1, lateralFriction=LATERAL_FRICTION * dynamics.ground_friction)
        xml = urdf_xml(code)
        path = write_urdf(code, self._urdf_dir, xml)
        body = p.loadURDF(str(path), START_POSITION_M, UPRIGHT_QUATERNION, flags=_LOAD_FLAGS)
        if self._private is not None:
            path.unlink()
        robot = SimRobot(p, body, plane, urdf_sha256(xml), dynamics)
        for link in robot.contact_indices:
            p.changeDynamics(body, link, lateralFriction=LATERAL_FRICTION * dynamics.foot_friction)
        if dynamics.mass_scales != NOMINAL.mass_scales:
            _scale_masses(p, body, robot.mass_indices, dynamics.mass_scales)
        self._loaded += 1
        return robot

    def _fresh_client(self) -> BulletClient:
        if self._client is not None and self._loaded >= self._robots_per_client:
            self._disconnect()
        if self._client is None:
            with quiet_stdout():
                self._client = BulletClient(connection_mode=pybullet.DIRECT)
            self._loaded = 0
        return self._client

    def close(self) -> None:
        self._disconnect()
        if self._private is not None:
            self._private.cleanup()

    def _disconnect(self) -> None:
        if self._client is not None:
            self._client.disconnect()
            self._client = None

    def __enter__(self) -> PhysicsSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
