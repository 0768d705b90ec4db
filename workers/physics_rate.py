"""A babbling trial recorded at every physics step (1/240 s): what a robot's loggers sample from.

A real robot's sensors sample its motion at their own rates and clocks (joint states at
100 Hz, a camera at 200 Hz), each with jitter and dropped frames. The simulator's state at
every physics step is the motion those sensors sample, so benchmarks and tests make a
robot's logs by sampling this trace, and the same trial at sub-step rate (what a dataset
stores) comes with it, from the same physics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.constants import TIME_STEP_S
from morphid.schemas.gait import trial_targets
from morphid.schemas.morphology import RobotCode
from morphid.schemas.seeding import Purpose, rng_for
from morphid.schemas.world import NOMINAL, SUBSTEP_S, Dynamics
from morphid.workers.babbling import babble_trial
from morphid.workers.posture import RestPosture
from morphid.workers.sim import PhysicsSession


@dataclass(frozen=True)
class PhysicsTrace:
    """One trial's state at every physics step from its start (row 0, t = 0), its commands,
    and the same trial at sub-step rate."""

    times_s: np.ndarray  # (N,)
    base_position: np.ndarray  # (N, 3) m
    base_orientation: np.ndarray  # (N, 4) x y z w
    joint_positions: np.ndarray  # (N, 12) rad
    targets: np.ndarray  # (T, 12) normalised, each commanded from target_times_s on
    target_times_s: np.ndarray  # (T,)
    substep_rows: tuple[np.ndarray, ...]  # babble_trial's arrays: the trial as a dataset stores it


def babble_at_physics_rate(
    session: PhysicsSession,
    code: RobotCode,
    posture: RestPosture,
    settings: BabblingSettings,
    seed: int,
    address: tuple[int, ...],
    dynamics: Dynamics = NOMINAL,
) -> PhysicsTrace | None:
    """The first trial babbling would record for this robot (the same draws, reruns after
    a fall included), sampled at every physics step; None when the robot kept falling."""
    robot = session.load(code, dynamics)
    states: list[tuple[np.ndarray, ...]] = []

    def record() -> None:
        pose = robot.base_pose()
        states.append((pose.position, pose.orientation, robot.joint_positions()))

    for attempt in range(settings.max_aborted_trials):
        states.clear()
        rng = rng_for(seed, Purpose.BABBLING, *address, attempt)
        arrays = babble_trial(robot, posture, settings, rng, on_physics_step=record)
        if arrays is None:
            continue
        parameters, rest, *start = arrays  # the sub-step rows; their row 0 is the state the trial starts from
        position, orientation, joints = (
            np.concatenate([first[:1].astype(np.float64), np.array(a)]) for first, a in zip(start, zip(*states))
        )
        targets = trial_targets(rest, parameters)
        return PhysicsTrace(
            TIME_STEP_S * np.arange(len(joints)),
            position,
            orientation,
            joints,
            targets,
            SUBSTEP_S * np.arange(len(targets)),
            arrays,
        )
    return None
