"""identify on recordings from a world that is not the simulator (schemas.world): changed
friction and motors with the camera late, encoder offsets, and departures the world
model does not cover, which must be refused rather than certified."""

import math
from dataclasses import replace

import numpy as np
import pytest
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.noise import NoiseModel
from morphid.schemas.world import SUBSTEP_S, Dynamics, SensorModel
from morphid.workers.babbling import babble_in_world
from morphid.workers.identify import Trial, camera_search, identify
from morphid.workers.identify.certificate import (
    CAMERA_SUPPORT_RMS_LIMIT,
    GEOMETRY_MARGIN_NATS,
    IMU_LIMITS,
    IMU_TILT_CHI2_LIMIT,
    OFFSETS_CHI2_LIMIT,
    TILT_NATS_LIMIT,
    Consistency,
    camera_consistency,
)
from morphid.workers.identify.encoder_offsets import TermPriors
from morphid.workers.identify.freed_rivals import EVERY_TERM, FreedFit
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.sampling import take_accepted
from scipy.spatial.transform import Rotation

SEED = 23
CAMERA = NoiseModel.camera_and_encoders()
CHANGED = Dynamics(ground_friction=0.6, foot_friction=0.6, motor_force=0.7, motor_speed=0.8)


@pytest.fixture(scope="module")
def robot(session):
    (draw, result), *_ = take_accepted(session, 1, SEED)[0]
    return draw, result


def _recorded(session, robot, dynamics=Dynamics(), sensors=SensorModel(), steps=4):
    draw, result = robot
    recording = babble_in_world(
        session,
        result.code,
        result.posture,
        BabblingSettings(trials=1, steps=steps),
        SEED,
        (0, draw),
        dynamics,
        sensors,
    )
    assert not recording.truth.dropped
    seen = recording.observed[0]
    truth = recording.truth.trials[0]
    return Trial(truth.targets, seen.base_position, seen.base_orientation, seen.joint_positions), seen


def test_a_changed_world_with_a_late_camera_is_identified_and_certified_by_geometry(session, robot):
    delay = 0.09  # s, most of a sub-step
    trial, _ = _recorded(session, robot, CHANGED, SensorModel(noise=CAMERA, pose_delay_s=delay), steps=10)
    result = identify(session, [trial], IdentifySettings(noise=CAMERA))
    assert str(result.code) == str(robot[1].code)
    assert abs(result.time_offset_s - delay) < 0.01
    assert result.certified and result.evidence == ("geometry",) and result.consistency.consistent


def test_without_the_time_offset_the_late_camera_loses_the_robot(session, robot):
    """The failing case the estimate fixes: the same recording paired frame by frame."""
    trial, _ = _recorded(session, robot, CHANGED, SensorModel(noise=CAMERA, pose_delay_s=SUBSTEP_S), steps=10)
    blind = identify(session, [trial], IdentifySettings(noise=CAMERA, max_time_offset_s=0.0))
    aligned = identify(session, [trial], IdentifySettings(noise=CAMERA))
    assert not blind.certified and str(blind.code) != str(robot[1].code)
    assert str(aligned.code) == str(robot[1].code) and abs(aligned.time_offset_s - SUBSTEP_S) < 0.015


def test_encoder_offsets_are_fitted_and_reported(session, robot):
    sensors = SensorModel(noise=CAMERA, encoder_offset_std_rad=math.radians(1.0))
    trial, seen = _recorded(session, robot, sensors=sensors, steps=10)
    result = identify(session, [trial], IdentifySettings(noise=CAMERA, encoder_offset_std_rad=math.radians(1.0)))
    assert str(result.code) == str(robot[1].code) and result.consistency.consistent
    fitted = np.array(result.encoder_offsets_rad)
    assert fitted.shape == (12,)
    assert np.corrcoef(fitted, seen.encoder_offsets_rad)[0, 1] > 0.5  # the offsets drawn, seen through the noise


def _tilted(trial: Trial, degrees: float) -> Trial:
    turn = Rotation.from_rotvec(math.radians(degrees) * np.array([1.0, 0.0, 0.0]))
    orientation = (turn * Rotation.from_quat(trial.base_orientation)).as_quat()
    return Trial(trial.targets, turn.apply(trial.base_position), orientation, trial.joint_positions)


def test_a_tilted_camera_frame_is_refused_not_certified(session, robot):
    """Not in the world model: the camera's frame turned 6 deg, so the ground is a slope.
    The least-bad code is answered, and refused as inconsistent."""
    trial, _ = _recorded(session, robot, sensors=SensorModel(noise=CAMERA), steps=10)
    level = identify(session, [trial], IdentifySettings(noise=CAMERA))
    result = identify(session, [_tilted(trial, 6.0)], IdentifySettings(noise=CAMERA))
    assert level.certified and level.consistency.support_rms < 1.5
    assert not result.certified and result.stopped == "inconsistent"
    assert result.consistency.support_rms > 2.0


def test_a_camera_that_jumps_is_refused_even_when_the_answer_is_right(session, robot):
    """A relocalising camera: the pose jumps 1 cm mid-trial. The geometry still names the
    robot, but the recording is not what the model says, so nothing is certified."""
    trial, _ = _recorded(session, robot)
    position = trial.base_position.copy()
    position[len(position) // 2 :, 2] += 0.01
    jumped = Trial(trial.targets, position, trial.base_orientation, trial.joint_positions)
    assert identify(session, [trial]).certified
    result = identify(session, [jumped])
    assert str(result.code) == str(robot[1].code)
    assert not result.certified and result.stopped == "inconsistent"


def test_a_slope_the_offsets_can_follow_is_refused_by_the_tilt_test_then_certified_levelled(session, robot):
    """The failing case first: a frame tilted 1 deg with 1 deg encoder offsets declared.
    The offsets bend the answer's legs to the slope within their spread and its support
    looks fine, so those checks alone would let it through; the tilt test refuses it as
    declared. The tilt it measured is then declared (redeclared): levelled, the recording
    is one the model covers, and the answer is certified there, saying so."""
    trial, _ = _recorded(session, robot, sensors=SensorModel(noise=CAMERA), steps=10)
    settings = IdentifySettings(noise=CAMERA, encoder_offset_std_rad=math.radians(1.0), pose_drift_m=0.01)
    level = identify(session, [trial], settings)
    assert level.certified and level.consistency.tilt_nats < TILT_NATS_LIMIT and level.redeclared is None
    tilted = [_tilted(trial, 1.0)]
    noise = HeightNoise.of(settings)
    declared = camera_consistency(camera_search.search(tilted, settings, noise), settings, noise)
    assert declared.offsets_chi2 <= OFFSETS_CHI2_LIMIT and declared.support_rms <= CAMERA_SUPPORT_RMS_LIMIT
    assert declared.tilt_nats > TILT_NATS_LIMIT and not declared.consistent
    result = identify(session, tilted, settings)
    assert result.certified and str(result.code) == str(robot[1].code)
    about_x, about_y = result.redeclared.tilt_rad
    assert -1.3 < math.degrees(about_x) < -0.7 and abs(math.degrees(about_y)) < 0.3  # it levels the 1 deg turn
    assert result.redeclared.lever_m == (0.0, 0.0) and result.consistency.tilt_nats < TILT_NATS_LIMIT


@pytest.mark.parametrize(
    "departure, sizes",
    [("tilt_deg", (0.5, 2.0, 4.0)), ("mount_cm", (1.0, 3.0))],
)
def test_a_frame_tilted_or_a_mount_moved_from_small_to_large_is_right_or_refused(session, robot, departure, sizes):
    """Each size of the two departures a redeclaration takes out: every certified answer
    is the robot, and where the declared answer was refused and the redeclared one
    certified, the redeclaration measured the departure it took out."""
    trial, _ = _recorded(session, robot, sensors=SensorModel(noise=CAMERA), steps=10)
    turned = Rotation.from_quat(trial.base_orientation)
    redeclared = 0
    for size in sizes:
        if departure == "tilt_deg":
            changed = _tilted(trial, size)
        else:  # the base as a camera mounted `size` cm further along x than declared puts it
            changed = replace(trial, base_position=trial.base_position + turned.apply([size / 100, 0.0, 0.0]))
        result = identify(session, [changed], IdentifySettings(noise=CAMERA))
        assert not result.certified or str(result.code) == str(robot[1].code), (size, result.stopped)
        if result.redeclared is not None:
            redeclared += 1
            measured = (
                -math.degrees(result.redeclared.tilt_rad[0])
                if departure == "tilt_deg"
                else 100 * result.redeclared.lever_m[0]
            )
            assert abs(measured - size) < 0.3 * size, (size, result.redeclared)
    assert redeclared >= 1  # the construction certifies, not only refuses


def test_noise_beyond_what_certificates_were_measured_at_certifies_nothing(session, robot):
    """At 4x the camera's noise geometry certified a wrong code (bench/identify.py
    --world), so above 8 mm of height noise nothing is certified, right or wrong."""
    heavy = NoiseModel(
        position_std_m=4 * CAMERA.position_std_m,
        orientation_std_rad=4 * CAMERA.orientation_std_rad,
        joint_std_rad=4 * CAMERA.joint_std_rad,
    )
    trial, _ = _recorded(session, robot, sensors=SensorModel(noise=CAMERA), steps=10)
    result = identify(session, [trial], IdentifySettings(noise=heavy))
    assert not result.certified and result.stopped == "noise_too_high"


def _remembering(trial: Trial, rho: float, seed: int = 0) -> Trial:
    """The trial as a tracker that smooths its pose records it: each frame's error, of the
    camera's declared size, keeps `rho` of the one before (0: white, as declared)."""
    rng = np.random.default_rng(seed)
    frames = len(trial.base_position)
    errors = np.empty((frames, 6))
    errors[0] = rng.normal(size=6)
    for t in range(1, frames):
        errors[t] = rho * errors[t - 1] + math.sqrt(1.0 - rho**2) * rng.normal(size=6)
    position = trial.base_position + CAMERA.position_std_m * errors[:, :3]
    turn = Rotation.from_rotvec(CAMERA.orientation_std_rad * errors[:, 3:])
    orientation = (turn * Rotation.from_quat(trial.base_orientation)).as_quat()
    joints = trial.joint_positions + rng.normal(0.0, CAMERA.joint_std_rad, trial.joint_positions.shape)
    return Trial(trial.targets, position, orientation, joints)


def test_a_camera_whose_noise_remembers_is_charged_for_it(session, robot):
    """The failing case first: a tracker that smooths its pose, each frame's error keeping
    90% of the one before at the declared size. Every per-frame statistic reads as
    declared, and a margin summed frame by frame counts 161 fresh draws where the recording
    holds the evidence of far fewer; the residuals' memory shows it, and the margin
    certifies divided by it."""
    truth, _ = _recorded(session, robot, steps=10)
    settings = IdentifySettings(noise=CAMERA)
    white = identify(session, [_remembering(truth, 0.0)], settings)
    smooth = identify(session, [_remembering(truth, 0.9)], settings)
    assert white.certified and white.consistency.residual_inflation < 1.1
    said = smooth.consistency
    assert said.support_rms < CAMERA_SUPPORT_RMS_LIMIT and said.residual_inflation > 2.5
    assert said.noise_scale >= said.residual_inflation
    assert str(smooth.code) == str(robot[1].code) or not smooth.certified
    assert not smooth.certified or smooth.margin_nats / said.noise_scale >= GEOMETRY_MARGIN_NATS
    assert smooth.response(1).residual_inflation == said.residual_inflation


def test_each_rival_is_freed_on_a_clock_of_its_own(session, robot):
    """The failing case first: the freed ranking scored every rival at the answer's pairing
    of the two streams, so a code whose own best pairing differs was denied its clock. The
    true code paired 40 ms off loses about a hundred nats with every other term freed; with
    its clock freed too it gets most of them back, and where the pairing is right freeing
    the clock buys next to nothing."""
    trial, _ = _recorded(session, robot, sensors=SensorModel(noise=CAMERA), steps=10)
    settings = IdentifySettings(noise=CAMERA)
    priors = TermPriors.of(settings, HeightNoise.of(settings))
    code = robot[1].code
    kept = replace(EVERY_TERM, clock_std_s=0.0, rate_std=0.0)

    def nll(late_s: float, freed) -> float:
        return FreedFit([trial.aligned(late_s)], priors, freed).nll(code)

    lost_kept, lost_freed = nll(0.04, kept) - nll(0.0, kept), nll(0.04, EVERY_TERM) - nll(0.0, EVERY_TERM)
    assert lost_kept > 50.0 and lost_freed < 0.4 * lost_kept
    assert 0.0 <= nll(0.0, kept) - nll(0.0, EVERY_TERM) < 5.0


def test_each_statistic_beyond_its_limit_is_inconsistent():
    fitting = Consistency(support_rms=0.8, below_fraction=0.0, offsets_chi2=OFFSETS_CHI2_LIMIT - 1, tilt_nats=1.0)
    assert fitting.consistent
    for departure in (
        {"offsets_chi2": OFFSETS_CHI2_LIMIT + 1},
        {"tilt_nats": TILT_NATS_LIMIT + 1},
        {"support_rms": CAMERA_SUPPORT_RMS_LIMIT + 0.1},
        {"imu_tilt_chi2": IMU_TILT_CHI2_LIMIT + 1},
        {"imu_tilt_within_scan": False},
        {"limits": IMU_LIMITS},  # 0.5 is inside the camera path's support limit, not the IMU path's
    ):
        assert not replace(fitting, **departure).consistent, departure
