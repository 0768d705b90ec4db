"""The replay evidence: does a candidate code reproduce the recording in physics?

A trial starts from a state the robot holds at rest (zero velocities), and the commanded
targets are in the recording, so the true robot, reset to the first recorded state and
driven by the recorded targets, retraces the recording almost exactly (RMS 1e-7 .. 8e-5
over the first gait cycles, float32 storage), while a code one joint step away strays by
1.7e-2 or more. The error is measured in units of what the recording's noise explains.
A replay only holds in the simulator's own world (settings' dynamics "simulator"), and
replays are short (DEFAULT_REPLAY_SUBSTEPS) because contact events make them chaotic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from morphid.schemas.constants import PHYSICS_STEPS_PER_SUBSTEP, TARGET_SCALE_RAD
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import RobotCode
from morphid.schemas.noise import NoiseModel
from morphid.schemas.rotations import euler_from_quaternion, wrap_angle
from morphid.workers.gait import rest_from_targets
from morphid.workers.identify.camera_search import ranked_codes
from morphid.workers.identify.prior import Prior
from morphid.workers.identify.recording import Trial
from morphid.workers.identify.search_result import SearchResult
from morphid.workers.sim import PhysicsSession

REPLAY_FLOOR_M = 1e-3  # the error a noise-free replay is measured against, m (and rad below)
REPLAY_FLOOR_RAD = 1e-3
CERTIFY_THRESHOLD = (
    2.0  # noise-free: above 95% of true replays (1.29), below every nearest wrong code (2.47; bench/identify.py)
)
NOISE_THRESHOLD = 3.0  # ... when the recording is noisy: its noise alone scores ~1
SETTLE_STEPS = 240  # physics steps (1 s) a noisy start pose is given to come to rest
CERTIFY_MARGIN = 1.5  # the next codes' replay error over the answer's, at least ...
CERTIFY_GAP = 1.0  # ... and this much more, in noise units: under heavy noise every code replays at ~1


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


@dataclass(frozen=True)
class ReplayEvidence:
    certified: bool
    error: float  # the answer's replay error, noise units
    threshold: float
    count: int  # replays run

    @property
    def strayed(self) -> bool:
        """The answer's own replay strays beyond the threshold."""
        return self.error > self.threshold


def replay_evidence(
    session: PhysicsSession,
    recorded: list[Trial],
    result: SearchResult,
    settings: IdentifySettings,
    certifiable: bool,
    prior: Prior | None,
) -> ReplayEvidence:
    """The best-ranked code replays within the threshold and is unique, the next-ranked
    codes (settings.max_replays in all) straying CERTIFY_MARGIN times as far and
    CERTIFY_GAP further or more. Under noise a wrong code can replay within the
    threshold, and a chaotic replay can push the true one out of it, so the geometry
    must rank the code first too. Nothing is replayed past the first where the noise is
    beyond what the evidence is sound at (not `certifiable`)."""
    threshold = certify_threshold(settings.noise)
    trial = recorded[0].pose_on_joint_clock(result.terms.time_offset_s)
    errors: list[float] = []
    for code, ground_m in ranked_codes(result.legs, prior):
        errors.append(replay_error(session, code, trial.lowered(ground_m), settings.replay_substeps, settings.noise))
        if (
            not certifiable
            or errors[0] > threshold
            or len(errors) >= settings.max_replays
            or (len(errors) > 1 and not _far(errors[-1], errors[0]))
        ):
            break
    certified = (
        certifiable
        and len(errors) == settings.max_replays
        and errors[0] <= threshold
        and all(_far(e, errors[0]) for e in errors[1:])
    )
    return ReplayEvidence(certified, errors[0], threshold, len(errors))


def _far(other: float, answer: float) -> bool:
    """Another code's replay error is clearly worse than the answer's."""
    return other >= CERTIFY_MARGIN * answer and other >= answer + CERTIFY_GAP
