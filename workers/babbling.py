"""Motor babbling (spec 3.2): sine gaits around the rest posture, recorded per sub-step.

Trial attempt a of the robot sampled at address (stream, draw) draws its gait parameters
from rng_for(seed, BABBLING, stream, draw, a), so a robot's recording depends only on the
job seed and where the robot was drawn, wherever it runs. As in the
paper's algorithm, the fall test is made after each gait cycle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.constants import NUM_JOINTS, SUBSTEPS_PER_STEP
from morphid.schemas.dataset_format import TrialRecord
from morphid.schemas.gait import trial_targets
from morphid.schemas.morphology import RobotCode
from morphid.schemas.seeding import Purpose, rng_for
from morphid.schemas.world import NOMINAL, Dynamics, Observation, SensorModel
from morphid.workers.gait import draw_gait_parameters, has_fallen, walk_cycle
from morphid.workers.posture import RestPosture
from morphid.workers.sim import PhysicsSession, SimRobot


@dataclass(frozen=True)
class RobotRecording:
    trials: list[TrialRecord]  # state rows are the trial start followed by each sub-step
    aborted_trials: int

    @property
    def dropped(self) -> bool:
        """A robot that kept falling has no usable recording."""
        return not self.trials


def trial_plan(
    rest_normalised: np.ndarray, settings: BabblingSettings, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One trial's gait parameters (steps, 10), its rest posture (12,) and its commanded
    targets (T, 12), normalised: what the motors are told, drawn from `rng`. The first two
    are rounded to float32, what a shard stores, before the targets are computed from them
    (schemas.gait), so the targets follow from the two bit for bit."""
    parameters = draw_gait_parameters(rng, settings.gait_ranges, settings.steps).astype(np.float32)
    rest = np.asarray(rest_normalised).astype(np.float32)
    return parameters, rest, trial_targets(rest, parameters)


def babble_trial(
    robot: SimRobot,
    posture: RestPosture,
    settings: BabblingSettings,
    rng: np.random.Generator,
    on_physics_step: Callable[[], None] | None = None,
) -> tuple[np.ndarray, ...] | None:
    """One trial from the settled rest posture, the arrays of a TrialRecord in its field
    order (gait parameters, rest targets, base position, base orientation, joint
    positions); None when the robot falls, or when the simulation blew up (a recording
    that is not finite, which a shard cannot store): both are rerun from the rest posture.

    The gait parameters and the rest posture are rounded to float32, what the shard
    stores, before the targets are computed from them (schemas.gait), so the targets a
    shard stores are the ones commanded and follow from the two bit for bit.
    """
    T = settings.substeps
    positions, orientations = np.empty((T + 1, 3), np.float32), np.empty((T + 1, 4), np.float32)
    joints = np.empty((T + 1, NUM_JOINTS), np.float32)
    parameters, rest, targets = trial_plan(posture.normalised, settings, rng)

    def record(row: int) -> None:
        pose = robot.base_pose()
        positions[row], orientations[row], joints[row] = pose.position, pose.orientation, robot.joint_positions()

    robot.reset(np.asarray(posture.angles), posture.base_position, posture.base_orientation)
    record(0)
    for first in range(0, T, SUBSTEPS_PER_STEP):
        walk_cycle(
            robot,
            targets[first : first + SUBSTEPS_PER_STEP],
            on_substep=lambda sub, first=first: record(first + sub + 1),
            on_physics_step=on_physics_step,
        )
        if has_fallen(robot):
            return None
    if not all(np.isfinite(a).all() for a in (positions, orientations, joints)):
        return None
    return parameters, rest, positions, orientations, joints


def babble_robot(
    robot: SimRobot,
    posture: RestPosture,
    settings: BabblingSettings,
    seed: int,
    address: tuple[int, ...],
    *,
    code: RobotCode,
    robot_index: int,
) -> RobotRecording:
    """settings.trials recorded trials of the robot `code` (index `robot_index` in its
    dataset), rerunning fallen ones; dropped after too many falls."""
    trials: list[TrialRecord] = []
    aborted = attempt = 0
    while len(trials) < settings.trials:
        arrays = babble_trial(robot, posture, settings, rng_for(seed, Purpose.BABBLING, *address, attempt))
        attempt += 1
        if arrays is not None:
            trials.append(TrialRecord(str(code), robot_index, len(trials), *arrays))
            continue
        aborted += 1
        if aborted >= settings.max_aborted_trials:
            return RobotRecording([], aborted)
    return RobotRecording(trials, aborted)


@dataclass(frozen=True)
class WorldRecording:
    """A robot babbled in a changed world: the physics' truth and what the sensors saw."""

    truth: RobotRecording
    observed: list[Observation]  # one per recorded trial


def babble_in_world(
    session: PhysicsSession,
    code: RobotCode,
    posture: RestPosture,
    settings: BabblingSettings,
    seed: int,
    address: tuple[int, ...],
    dynamics: Dynamics = NOMINAL,
    sensors: SensorModel = SensorModel(),
) -> WorldRecording:
    """babble_robot with the robot's friction, masses and motors from `dynamics`, its
    trials then seen through `sensors` (drawn from rng_for(seed, SENSORS, *address, trial)):
    what a user's robot that is not the simulator would record."""
    truth = babble_robot(session.load(code, dynamics), posture, settings, seed, address, code=code, robot_index=0)
    observed = [
        sensors.observe(
            t.base_position, t.base_orientation, t.joint_positions, rng_for(seed, Purpose.SENSORS, *address, i)
        )
        for i, t in enumerate(truth.trials)
    ]
    return WorldRecording(truth, observed)
