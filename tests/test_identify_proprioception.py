"""identify from roll, pitch and joints alone (a robot with an IMU and encoders, no
camera): a recording with its positions removed identified exactly, white IMU noise fitted
frame by frame, a tilted IMU fitted, noise and a tilt the model does not cover refused, and the endpoint and the CLI taking recordings
without base_position."""

import json
import math
from dataclasses import replace
from pathlib import Path

import httpx
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.noise import NoiseModel
from morphid.schemas.recording_arrow import ARROW_STREAM, trials_to_arrow
from morphid.schemas.world import ImuModel, SensorModel
from morphid.services.cli import main
from morphid.services.recordings import recording_json
from morphid.workers.babbling import babble_in_world
from morphid.workers.identify import Trial, identify
from morphid.workers.identify.certificate import IMU_SUPPORT_RMS_LIMIT, PROPRIOCEPTIVE_MARGIN_NATS
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.heights import FACE_OF, Frames, code_legs
from morphid.workers.identify.imu_mount_tilt import code_score, fit_tilt, untilted_frames, within_scan
from morphid.workers.identify.imu_pair_search import PairScorer, search
from morphid.workers.identify.imu_white_noise import scorers
from morphid.workers.sampling import take_accepted
from scipy.spatial.transform import Rotation

from tests.server import Server

SEED = 23
TOKEN = "proprioception-token"
IMU = NoiseModel(orientation_std_rad=math.radians(0.5), joint_std_rad=math.radians(0.1))
ABSORBED = Path(__file__).parent / "data" / "imu_tilt_absorbed.npz"  # bench/identify.py --no-position's robot
JITTER = NoiseModel(orientation_std_rad=math.radians(1.0), joint_std_rad=math.radians(0.1))


@pytest.fixture(scope="module")
def robot(session):
    """(code, the truth's trial, positions included) of one robot
    babbled one trial of the spec's 10 gait cycles."""
    (draw, result), *_ = take_accepted(session, 1, SEED)[0]
    recording = babble_in_world(session, result.code, result.posture, BabblingSettings(trials=1), SEED, (0, draw))
    assert not recording.truth.dropped
    truth = recording.truth.trials[0]
    return result.code, Trial(truth.targets, truth.base_position, truth.base_orientation, truth.joint_positions)


def _seen(trial: Trial, sensors: SensorModel, seed: int = 0) -> Trial:
    """The trial as an IMU and encoders record it: no position."""
    seen = sensors.observe(
        trial.base_position, trial.base_orientation, trial.joint_positions, np.random.default_rng(seed)
    )
    return Trial(trial.targets, None, seen.base_orientation, seen.joint_positions)


def test_a_recording_with_its_positions_removed_is_identified_and_certified(session, robot):
    code, trial = robot
    result = identify(session, [_seen(trial, SensorModel(noise=IMU))], IdentifySettings(noise=IMU))
    assert str(result.code) == str(code)
    assert result.certified and result.evidence == ("proprioception",) and result.stopped == "certified"
    assert abs(result.time_offset_s) < 0.01  # estimated: the IMU and the encoders in step
    assert result.replay_error is None and result.imu_tilt_rad is None
    assert [str(c.leg) for c in result.legs[0][:1]] == [str(code.legs[0])] and len(result.legs[1]) == 5


def test_ignore_base_position_takes_the_proprioceptive_path_with_positions_there(session, robot):
    code, trial = robot
    result = identify(session, [trial], IdentifySettings(ignore_base_position=True))
    assert str(result.code) == str(code) and result.evidence == ("proprioception",)


def test_white_imu_noise_is_fitted_frame_by_frame_where_independent_legs_rank_a_wrong_code_first(session, robot):
    """The failing case first: at 1 deg of white IMU noise, the score that counts the
    orientation's share in each leg's noise as if the legs erred apart ranks a wrong code
    above the truth (the truth scores worse: the score misses, not the search). A frame's
    orientation error tilts all legs as one plane; fitted so, the truth ranks first."""
    code, trial = robot
    seen = _seen(trial, SensorModel(noise=JITTER))
    frames = Frames.relative([seen])
    noise = HeightNoise.of(IdentifySettings(noise=JITTER))
    independent = search(PairScorer.measured(frames, noise.relative_m)).answer
    assert str(independent.code) != str(code)
    assert code_score(frames, independent.code, noise.relative_m) < code_score(frames, code, noise.relative_m)

    result = identify(session, [seen], IdentifySettings(noise=JITTER))
    assert str(result.code) == str(code) and result.consistency.consistent
    _, fine = scorers(frames, noise)
    assert fine.score(code_legs(code)) < fine.score(independent.legs)


def test_the_fine_responses_score_every_candidate_as_the_code_scores_do(robot):
    """The margin's claim that every code differing in one leg was scored: a response,
    whole or over a pool, is each code's own score, the answer's to the last bit."""
    code, trial = robot
    frames = Frames.relative([_seen(trial, SensorModel(noise=JITTER))])
    _, fine = scorers(frames, HeightNoise.of(IdentifySettings(noise=JITTER)))
    legs = code_legs(code)
    for side in (0, 1):
        other = legs[1 - side]
        whole = fine.responses(side, other)
        pool = np.array([c for c in (legs[side], 17, 5000, 10367) if FACE_OF[c] != FACE_OF[other]])
        pairs = [(int(c), other) if side == 0 else (other, int(c)) for c in pool]
        assert np.allclose(whole[pool], fine.scores(pairs), rtol=1e-6)
        assert whole[legs[side]] == fine.score(legs) and np.isinf(whole[FACE_OF[other] == FACE_OF]).all()
        pooled = fine.responses(side, other, pool)
        assert np.array_equal(pooled[pool], whole[pool]) and np.isinf(np.delete(pooled, pool)).all()


def test_imu_noise_beyond_its_declared_spread_is_not_certified(session, robot):
    """Not in the model: white IMU noise at 3 deg where 1 deg was declared. The frames'
    tilts cost far more than their prior allows the truth, and codes that bend to them
    fit no better; no answer may be certified."""
    _, trial = robot
    loud = NoiseModel(orientation_std_rad=math.radians(3.0), joint_std_rad=JITTER.joint_std_rad)
    result = identify(session, [_seen(trial, SensorModel(noise=loud))], IdentifySettings(noise=JITTER))
    assert not result.certified and result.stopped in ("inconsistent", "not_unique") and result.evidence == ()


def test_a_declared_imu_tilt_is_fitted(session, robot):
    code, trial = robot
    imu = ImuModel(tilt_bias_std_rad=math.radians(1.0))
    tilted = _tilted_imu(_seen(trial, SensorModel(noise=IMU)), 1.0)
    result = identify(session, [tilted], IdentifySettings(noise=IMU, imu=imu))
    assert str(result.code) == str(code) and result.consistency.consistent
    assert result.imu_tilt_rad is not None and len(result.imu_tilt_rad) == 2


def test_a_tilt_a_wrong_code_absorbs_is_scanned_for_not_fitted_on_the_level_answer(session, robot):
    """The failing case first: at 1.5 deg about x, the code that fits the recording at the
    measured orientation is wrong, and a tilt fitted on it and searched at again keeps a
    wrong code (the first design). The scan over the declared spread finds the robot."""
    code, trial = robot
    imu = ImuModel(tilt_bias_std_rad=math.radians(1.0))
    tilted = _tilted_imu(_seen(trial, SensorModel(noise=IMU)), 1.5)
    frames = Frames.relative([tilted])
    sigma = HeightNoise.of(IdentifySettings(noise=IMU)).relative_m
    level = search(PairScorer.measured(frames, sigma)).answer
    tilt, _ = fit_tilt(frames, level.code, sigma, imu)
    refitted = search(PairScorer.measured(untilted_frames(frames, tilt), sigma)).answer
    assert str(level.code) != str(code) and str(refitted.code) != str(code)

    result = identify(session, [tilted], IdentifySettings(noise=IMU, imu=imu))
    assert str(result.code) == str(code) and result.certified
    assert abs(math.degrees(result.imu_tilt_rad[0]) - 1.5) < 0.3 and abs(math.degrees(result.imu_tilt_rad[1])) < 0.3


def test_a_wrong_code_that_absorbed_a_tilt_beyond_the_scan_is_not_certified(session):
    """The failing case first: a recording of the bench's (seed 2718281828, its 100th kept
    robot, the tilt row's IMU as drawn) where a wrong code absorbed a tilt of 3.5 declared
    spreads and met every other check: 72 nats over every rival the scan found, its tilt's
    chi^2 (12) inside the consistency check's. The scan looked for rivals within 2.2
    spreads and the search finds the truth from 0.5 deg; past that, nothing vouches."""
    saved = np.load(ABSORBED)
    trial = Trial(saved["targets"], None, saved["base_orientation"], saved["joint_positions"])
    settings = IdentifySettings(noise=IMU, imu=ImuModel(tilt_bias_std_rad=math.radians(1.0)))
    result = identify(session, [trial], settings)
    assert str(result.code) != str(saved["code"]) and result.margin_nats >= PROPRIOCEPTIVE_MARGIN_NATS
    assert result.consistency.support_rms <= IMU_SUPPORT_RMS_LIMIT
    assert replace(result.consistency, imu_tilt_within_scan=True).consistent  # every other check passes
    assert not within_scan(np.array(result.imu_tilt_rad), settings.imu) and not result.consistency.consistent
    assert not result.certified and result.stopped == "inconsistent" and result.evidence == ()


def _tilted_imu(trial: Trial, degrees: float, from_frame: int = 0) -> Trial:
    """An IMU turned `degrees` off about the body's x axis from `from_frame` on."""
    turn = Rotation.from_rotvec([math.radians(degrees), 0.0, 0.0])
    orientation = np.array(trial.base_orientation)
    orientation[from_frame:] = (Rotation.from_quat(orientation[from_frame:]) * turn).as_quat()
    return Trial(trial.targets, None, orientation, trial.joint_positions)


def test_an_imu_knocked_askew_mid_trial_is_refused_as_inconsistent(session, robot):
    """Not in the model: the IMU's tilt jumps 15 deg halfway through (knocked on its
    mount). No code stands on one ground before and after at the measured tilt, so the
    least-bad code is answered and refused as inconsistent."""
    _, trial = robot
    level = _seen(trial, SensorModel(noise=IMU))
    result = identify(session, [_tilted_imu(level, 15.0, len(trial.joint_positions) // 2)], IdentifySettings(noise=IMU))
    assert not result.certified and result.stopped == "inconsistent" and result.evidence == ()
    assert result.consistency.support_rms > 1.0


def test_an_undeclared_imu_tilt_is_not_certified(session, robot):
    """A 6 deg tilt where none was declared: a neighbouring code absorbs much of it, so
    the answer may be wrong; it must not be certified."""
    _, trial = robot
    result = identify(session, [_tilted_imu(_seen(trial, SensorModel(noise=IMU)), 6.0)], IdentifySettings(noise=IMU))
    assert not result.certified and result.stopped in ("inconsistent", "not_unique")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("proprioception-home"), MORPHID_API_TOKEN=TOKEN).start()
    yield s
    s.stop()


def _arrays(trial: Trial) -> dict:
    return {
        "targets": trial.targets[None],
        "base_orientation": trial.base_orientation[None],
        "joint_positions": trial.joint_positions[None],
    }


def _post(server, content: bytes, media_type: str) -> httpx.Response:
    headers = {"Authorization": f"Bearer {TOKEN}", "Content-Type": media_type}
    return httpx.post(f"{server.url}/v1/identify", content=content, headers=headers, timeout=120)


def test_endpoint_takes_absent_or_null_base_position_in_json_and_arrow(server, robot):
    code, trial = robot
    body = recording_json(_arrays(trial))
    assert "base_position" not in body["trials"][0]
    answers = [_post(server, json.dumps(body).encode(), "application/json")]
    body["trials"][0]["base_position"] = None
    answers.append(_post(server, json.dumps(body).encode(), "application/json"))
    answers.append(_post(server, trials_to_arrow(_arrays(trial)), ARROW_STREAM))
    for answer in answers:
        assert answer.status_code == 200, answer.text
        assert answer.json()["code"] == str(code) and answer.json()["evidence"] == ["proprioception"]


def test_endpoint_refuses_a_bad_proprioceptive_body_with_a_4xx_naming_it(server, robot):
    _, trial = robot
    body = recording_json(_arrays(trial))
    body["trials"][0]["base_orientation"] = body["trials"][0]["base_orientation"][:-1]
    answer = _post(server, json.dumps(body).encode(), "application/json")
    assert answer.status_code == 422 and "base_orientation must have shape" in answer.text
    body = recording_json(_arrays(trial)) | {"imu": {"tilt_bias_std_rad": 1.0}}
    answer = _post(server, json.dumps(body).encode(), "application/json")
    assert answer.status_code == 422 and "tilt_bias_std_rad" in answer.text


def test_cli_reads_parquet_rows_without_positions_and_ignores_positions(robot, tmp_path, capsys):
    code, trial = robot
    table = pa.ipc.open_stream(trials_to_arrow(_arrays(trial))).read_all()  # shard-shaped columns, no position
    pq.write_table(table.append_column("code", pa.array([str(code)])), tmp_path / "imu.parquet")
    assert main(["identify", str(tmp_path / "imu.parquet")]) == 0
    line = json.loads(capsys.readouterr().out.strip())
    assert line["code"] == line["true_code"] == str(code) and line["evidence"] == ["proprioception"]

    with_positions = recording_json({**_arrays(trial), "base_position": trial.base_position[None]})
    (tmp_path / "camera.json").write_text(json.dumps(with_positions))
    assert main(["identify", str(tmp_path / "camera.json"), "--no-position"]) == 0
    assert json.loads(capsys.readouterr().out.strip())["evidence"] == ["proprioception"]
